"""The energy of a transfer function and its gradient (paper §4.1, docs/design.md §3–4).

For a parametric transfer function ``A(θ)`` (its opacity table over ``N`` bins), a target
opacity ``O`` (the user's transfer function), an importance ``I`` (default ``O``) and the
normalized visibility histogram ``VHn`` under ``A``:

* ``E_S = (1/N)·Σ_b (A[b] − O[b])²``                         user satisfaction (paper eq. 5)
* ``E_V = −Σ_b I[b]·VHn[b]``                                 visibility (paper eq. 6)
* ``E_C = Σ_i [θ_i^min − θ_i]₊² + [θ_i − θ_i^max]₊²``         constraints (paper eq. 7)
* ``E = β1·E_S + β2·E_V + β3·E_C``                           (paper eq. 8)

Normalization: ``E_S`` is the *mean* over the bins (so it lies in ``[0, 1]`` whatever ``N``)
and ``E_V`` uses the VH divided by its total (so ``−E_V`` is the importance-weighted share of
the image's opacity and lies in ``[min I, max I]``). Both terms are thus O(1) and the weights
``β`` compare like with like. When nothing is visible (``Σ VH = 0``) ``E_V = 0`` and so is its
gradient.

Beyond the paper (``docs/optimization.md``, "Design that holds on data it has never seen"):

* with ``importance=`` the default ``E_V`` is ``−ln Σ_b Î[b]·VHn[b]`` (``Î = I/max I``): the
  log of the important share, scale-free, so a feature hidden at a share of 1e-5 is pulled out
  where eq. 6 stops at a local minimum; ``visibility_energy="paper"`` names eq. 6 (the default
  without an importance), ``"kl"`` the divergence to the importance-weighted bins;
* ``visibility_target=`` replaces ``E_V`` by ``KL(target ‖ achieved)`` over the component shares
  of a mixture (:mod:`vdtf.shares`) or over the bins;
* ``region=`` measures everything on a screen region's rays (one region, or one per view);
* the *context term* ``E_K = Σ_j ([f − share_j]₊/f)²`` over the bells that held ``>= 5 %`` of
  the visibility at the start (floor ``f = 2 %``) is added to ``E_C``, and the default bounds
  come from the start (:func:`start_bounds`);
* ``camera=`` may be a sequence: ``E_V`` and ``E_K`` are the weighted means over the views;
* ``fit=`` names the free parameters; the gradient of the others is 0;
* ``image_target=`` adds an image term ``β_I·E_I`` (:class:`ImageTerm`): the mean loss between
  each view's render and a given picture, with its exact gradient by the image's adjoint
  (:meth:`vdtf.backend.BackendBase.render_gradient`), so that a design can ask for the
  visibility of a feature while staying close to a look.

The gradient ``∂E/∂θ`` comes either from the adjoint sweep of design §4 (``gradient="adjoint"``:
one forward and one adjoint sweep, then the chain rule through the analytic ``∂A/∂θ``) or from
central finite differences of ``E`` through the backend (``gradient="fd"``: ``2P`` more sweeps).

A *backend* is anything with the two methods ``visibility_histogram`` and
``visibility_gradient`` (the :class:`vdtf.backend.Backend` protocol): a
:class:`vdtf.ReferenceRenderer` (float64; what ``renderer=None`` means) or a
:class:`vdtf.Renderer`.

This module imports numpy only (no OpenGL).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .sampling import bin_table
from . import validation
from .validation import (CONTEXT_FLOOR, CONTEXT_MIN_SHARE, FIT_CHOICES, GRADIENTS, check_bins,
                         check_cameras, check_context, check_fit, check_gradient, check_real,
                         check_tf, check_weights, describe)
from .shares import (BIN_TARGET_FLOOR, SHARE_FLOOR, check_visibility_target, component_shares,
                     kl_divergence, responsibilities, shares_vjp)
from .transfer import GaussianMixture, TransferFunction
from .transfer2d import GaussianMixture2D, TransferFunction2D, table_2d

__all__ = ["Energy", "Objective", "ImageTerm", "IMAGE_LOSSES", "evaluate", "GRADIENTS", "OPEN_BOUND_MARGIN", "MAX_PEAK",
           "VISIBILITY_ENERGIES", "resolve_visibility_energy", "view_regions",
           "FD_STEP_FLOAT64", "FD_STEP_FLOAT32", "FIT_CHOICES", "CONTEXT_FLOOR",
           "CONTEXT_MIN_SHARE", "check_cameras", "check_fit", "check_context", "start_bounds",
           "check_bounds", "check_weights", "check_gradient", "check_tf", "fd_scales"]

#: Parameters whose domain is open at the lower end (widths: a Gaussian's ``σ > 0``) are kept at
#: least this far above it by :meth:`Objective.project` (normalized value units), and at least
#: half a bin (``0.5/bins``): a bell narrower than that falls between the bin centres, where the
#: opacity table is evaluated, and would vanish from the rendering.
OPEN_BOUND_MARGIN = 1e-4

#: The largest peak of a bell in the default bounds (:func:`start_bounds`): an opacity of 1 is
#: an infinite extinction, a point where the pre-integrated energy is not continuous.
MAX_PEAK = 0.999

#: Default relative finite-difference step on the float64 reference.
FD_STEP_FLOAT64 = 1e-5

#: Default relative finite-difference step on a float32 (GPU) backend.
FD_STEP_FLOAT32 = 1e-3


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------

def _table(value, bins, name, tf):
    """An (N,) float64 table from None (tf's opacity), a TF or an array; for 2D bins
    ``(Nv, Ng)`` the flat ``(Nv·Ng,)`` table (:func:`vdtf.transfer2d.table_2d`)."""
    if np.ndim(bins) == 1:
        return table_2d(tf if value is None else value, bins, name).ravel()
    return bin_table(tf if value is None else value, bins, name)


def check_bounds(bounds, tf):
    """Bounds ``(θmin, θmax)`` of E_C as two float64 ``(P,)`` arrays:
    :func:`vdtf.validation.check_bounds` with ``None`` meaning :func:`start_bounds` (the
    energy's default, so it is bound here)."""
    return validation.check_bounds(bounds, tf, default=start_bounds)


def _all_zero(weights):
    """Whether ``weights`` are three numbers, all 0."""
    try:
        w = np.asarray(weights, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return w.shape == (3,) and not np.any(w)


def _is_mixture(tf):
    """Whether ``tf`` is a Gaussian mixture, 1D or 2D (it has component shares)."""
    return isinstance(tf, (GaussianMixture, GaussianMixture2D))


def _bins_2d(tf, bins):
    """``(Nv, Ng)`` for a 2D call (a 2D transfer function, or ``bins`` given as a pair), else
    ``None``; a 2D transfer function with a single bin count is an error naming ``bins``."""
    from .validation import check_bins_2d, is_integer

    if isinstance(tf, TransferFunction2D):
        if is_integer(bins):
            raise TypeError(f"bins must be a pair (Nv, Ng) for a 2D transfer function "
                            f"({type(tf).__name__}), e.g. bins=(256, 64); got {describe(bins)}")
        return check_bins_2d(bins)
    if isinstance(bins, (tuple, list, np.ndarray)):
        return check_bins_2d(bins)
    return None


def fd_scales(tf):
    """The natural scale of each parameter, used to size finite-difference steps.

    For a :class:`~vdtf.transfer.GaussianMixture` the mean and width of bell ``j`` vary on the
    scale of ``σ_j`` and the amplitude on the scale 1; otherwise ``max(1, |θ_i|)``.
    """
    theta = tf.params
    if isinstance(tf, GaussianMixture2D):
        return tf.fd_scales()
    if isinstance(tf, GaussianMixture):
        s = np.repeat(tf.sigmas, 3).astype(np.float64)
        s[2::3] = 1.0
        return s
    return np.maximum(1.0, np.abs(theta))


#: The visibility terms ``visibility_energy=`` names (see :func:`resolve_visibility_energy`).
VISIBILITY_ENERGIES = ("auto", "log", "paper", "kl")


def resolve_visibility_energy(choice, visibility_target, importance_given, importance):
    """Which visibility term ``E_V`` an energy uses.

    Parameters
    ----------
    choice : {"auto", "log", "paper", "kl"}
        ``"log"``: ``E_V = −ln s`` with the important share ``s = Σ_b Î[b]·VHn[b]``,
        ``Î = I/max I`` (scale-free: what reveals a hidden feature, docs/optimization.md);
        ``"paper"``: ``E_V = −Σ_b I[b]·VHn[b]`` (paper eq. 6, linear);
        ``"kl"``: ``KL(t ‖ VHn)`` to the importance-weighted bin distribution ``t = Î/Σ Î``;
        ``"auto"``: ``"log"`` when ``importance=`` is given (a feature to reveal), else the
        paper's eq. 6 with ``I = O``, and the divergence to the target with a visibility target.
    visibility_target : VisibilityTarget or None
    importance_given : bool
        Whether the caller gave ``importance=`` (else ``I = O``).
    importance : ndarray
        The importance table ``I``.

    Returns
    -------
    {"log", "paper", "kl", "target"}

    Raises
    ------
    ValueError
        For an unknown name, a term other than ``"auto"`` with a visibility target, or ``"log"``
        / ``"kl"`` with an importance that is negative somewhere or nowhere positive.
    """
    validation.check_choice(choice, "visibility_energy", VISIBILITY_ENERGIES)
    if visibility_target is not None:
        if choice != "auto":
            raise ValueError(f"visibility_energy={choice!r} cannot be combined with a "
                             f"visibility_target (E_V is then the divergence KL(target ‖ "
                             f"achieved)); leave visibility_energy='auto'")
        return "target"
    if choice == "auto":
        choice = "log" if importance_given else "paper"
    if choice in ("log", "kl"):
        if np.any(importance < 0.0) or not np.any(importance > 0.0):
            raise ValueError(f"visibility_energy={choice!r} needs an importance >= 0 and not 0 "
                             f"everywhere (the important share Σ Î·VHn is a share), got values "
                             f"in [{importance.min():.6g}, {importance.max():.6g}]; use "
                             f"visibility_energy='paper' for a signed importance")
    return choice


def view_regions(region, cameras, size=None):
    """``region=`` of the energy as one region per view (each ``None``, a box or a mask).

    Parameters
    ----------
    region : None, (x0, y0, x1, y1), ndarray of bool or sequence of them
        One region for every view (a half-open pixel box, rows from the top, or a boolean
        ``(H, W)`` mask, as :func:`vdtf.sampling.check_region` takes them), or one per view:
        a sequence of ``len(cameras)`` regions (``None`` for a whole image), or a boolean
        ``(V, H, W)`` array of masks.
    cameras : list of Camera
    size : (int, int), optional
        The backend's image size, which replaces the cameras' (a renderer's ``size``).

    Returns
    -------
    list
        ``len(cameras)`` regions, each validated against its view's image (a box as a tuple of
        4 ints, a mask as a boolean array, or ``None``).

    Raises
    ------
    TypeError, ValueError
        For a region outside its image or empty, a mask of the wrong shape, or a sequence whose
        length is not the number of views; the message names the view (``region[v]``).
    """
    from .sampling import check_region

    n = len(cameras)
    if region is None:
        return [None] * n
    per_view = None
    if isinstance(region, np.ndarray):
        if region.dtype == np.bool_ and region.ndim == 3:
            per_view = list(region)
    elif isinstance(region, (list, tuple)) and len(region) > 0 and not all(
            validation.is_integer(v) for v in region):
        if all(r is None or isinstance(r, (list, tuple, np.ndarray)) for r in region):
            per_view = list(region)
    if per_view is not None and len(per_view) != n:
        raise ValueError(f"region must be one region for every view or one per view "
                         f"({n} view{'s' if n != 1 else ''}), got {len(per_view)} regions")
    regions = per_view if per_view is not None else [region] * n
    out = []
    for v, (r, cam) in enumerate(zip(regions, cameras)):
        name = f"region[{v}]" if per_view is not None else "region"
        w, h = size if size is not None else cam.size
        try:
            checked = check_region(r, (w, h))
        except (TypeError, ValueError) as exc:
            text = str(exc)
            if name != "region" or n > 1:
                text = (f"{name} (for camera {v}, a {w}x{h} image): {text}")
            raise type(exc)(text) from None
        if checked is None:
            out.append(None)
        elif isinstance(r, np.ndarray) and r.dtype == np.bool_:
            out.append(np.array(r, dtype=bool))
        else:
            out.append(tuple(int(x) for x in r))
    return out


# --------------------------------------------------------------------------------------------
# the result
# --------------------------------------------------------------------------------------------

#: The image losses :class:`ImageTerm` names (a callable is the other choice).
IMAGE_LOSSES = ("l2", "l1")


class ImageTerm:
    """An image term ``E_I``: how far each view's render is from a picture.

    ``E_I = Σ_v ω_v·loss(I_v(θ), P_v) + λ·Σ_b (A[b+1] − A[b])²`` with ``I_v`` the render of view
    ``v`` (premultiplied RGBA over ``background``, the channels the picture has), ``P_v`` the
    picture, ``ω_v`` the view weights and ``λ`` the smoothness of the opacity table (the prior
    of DiffDVR's reconstructions). ``"l2"`` is the mean squared difference over the pixels and
    channels, ``"l1"`` the mean absolute difference (its gradient the sign); a callable
    ``loss(image, picture)`` returns ``(value, ∂value/∂image)``.

    Parameters
    ----------
    images : array_like of shape (H, W, C), or a sequence of them (one per view)
        The pictures, ``C`` = 3 (RGB) or 4 (RGBA), values in ``[0, 1]``; one for every view or
        one per view, each of its camera's size.
    weight : float
        ``β_I`` (>= 0).
    loss : {"l2", "l1"} or callable
    colormap : str or array_like, optional
        The colour map of the renders (held fixed; default the transfer function's at the
        start, :func:`vdtf.sampling.resolve_colormap`).
    background : sequence of 3 float, optional
        The colour the renders are composited over (the pictures' background).
    shading : bool
        Shade the renders (headlight).
    smoothness : float
        ``λ`` (>= 0).

    Raises
    ------
    TypeError, ValueError
        For pictures of the wrong type, size or channel count or with values that are not
        finite, an unknown loss, or negative weights.
    """

    def __init__(self, images, *, weight=1.0, loss="l2", colormap=None, background=None,
                 shading=False, smoothness=0.0):
        self.images = images
        self.weight = check_real(weight, "image weight", ge=0.0)
        if callable(loss):
            self.loss = loss
        else:
            self.loss = validation.check_choice(loss, "loss", IMAGE_LOSSES)
        self.colormap = colormap
        self.background = background
        self.shading = validation.check_flag(shading, "shading")
        self.smoothness = check_real(smoothness, "smoothness", ge=0.0)
        self.pictures = None
        self.colormap_fixed = colormap

    def bind(self, cameras, size=None, *, tf=None, bins=None):
        """Check the pictures against the views (their count and each camera's size), and
        fix the renders' colour map: :attr:`colormap`, else ``tf``'s at the start over
        ``bins`` (:func:`vdtf.sampling.resolve_colormap`), held as θ moves."""
        from .sampling import resolve_colormap
        from .validation import real_array

        if tf is not None:
            self.colormap_fixed = resolve_colormap(self.colormap, tf, bins=bins)

        imgs = self.images
        arr = None
        if isinstance(imgs, np.ndarray) or (not isinstance(imgs, (list, tuple))):
            arr = real_array(imgs, "image_target", what="an (H, W, 3|4) image or one per view",
                             finite=False)
            imgs = list(arr) if arr.ndim == 4 else [arr]
        pics = []
        for i, img in enumerate(imgs):
            pics.append(real_array(img, f"image_target[{i}]", what="an (H, W, 3|4) image",
                                   finite=False))
        if len(pics) == 1 and len(cameras) > 1:
            pics = pics * len(cameras)
        if len(pics) != len(cameras):
            raise ValueError(f"image_target holds {len(pics)} images for {len(cameras)} views; "
                             f"give one per view (or one for all)")
        out = []
        for i, (pic, cam) in enumerate(zip(pics, cameras)):
            w, h = size if size is not None else cam.size
            if pic.ndim != 3 or pic.shape[:2] != (h, w) or pic.shape[2] not in (3, 4):
                raise ValueError(f"image_target[{i}] must be an (H, W, 3) or (H, W, 4) image "
                                 f"of view {i}'s size (H, W) = ({h}, {w}), got shape "
                                 f"{pic.shape}")
            if not np.all(np.isfinite(pic)):
                raise ValueError(f"image_target[{i}] must be finite; it holds "
                                 f"{int(np.count_nonzero(~np.isfinite(pic)))} NaN or ±inf")
            out.append(np.asarray(pic, dtype=np.float64))
        self.pictures = out
        return self

    def loss_and_grad(self, image, v):
        """``(loss, ∂loss/∂image)`` of view ``v``'s render ``image`` (``(H, W, 4)``); the
        gradient has the picture's channels."""
        pic = self.pictures[v]
        img = np.asarray(image, dtype=np.float64)[..., :pic.shape[2]]
        if callable(self.loss):
            out = self.loss(img, pic)
            try:
                value, grad = out
                value = float(np.asarray(value).item())
            except (TypeError, ValueError) as exc:
                raise TypeError(f"the image loss must return (value, gradient) with a scalar "
                                f"value, got {describe(out)}") from exc
            grad = np.asarray(grad, dtype=np.float64)
            if grad.shape != img.shape or not np.all(np.isfinite(grad)):
                raise ValueError(f"the image loss's gradient must be finite and of the "
                                 f"image's shape {img.shape}, got {grad.shape}")
            return value, grad
        d = img - pic
        n = d.size
        if self.loss == "l2":
            return float(np.sum(d * d)) / n, (2.0 / n) * d
        return float(np.sum(np.abs(d))) / n, np.sign(d) / n

    def smooth(self, a):
        """``(λ·Σ (A[b+1] − A[b])², its gradient over A)`` (over the value axis for 2D)."""
        a = np.asarray(a, dtype=np.float64)
        if self.smoothness == 0.0:
            return 0.0, np.zeros_like(a)
        d = np.diff(a, axis=0)
        g = np.zeros_like(a)
        g[:-1] -= 2.0 * d
        g[1:] += 2.0 * d
        return self.smoothness * float(np.sum(d * d)), self.smoothness * g


@dataclass
class Energy:
    """The energy of one transfer function (paper eq. 8) and its parts.

    Attributes
    ----------
    total : float
        ``E = β1·E_S + β2·E_V + β3·E_C`` (``+ β_I·E_I`` with an image term).
    terms : dict
        Unweighted terms ``{"S": E_S, "V": E_V, "C": E_C}`` (and ``"I": E_I`` with an image
        term, whose renders are in ``info["images"]``).
    grad : ndarray of shape (P,) or None
        ``∂E/∂θ`` (``None`` when evaluated with ``gradient=None``).
    grad_terms : dict or None
        Unweighted ``∂E_S/∂θ``, ``∂E_V/∂θ``, ``∂E_C/∂θ`` (adjoint only; 0 for fixed
        parameters).
    grad_opacity : ndarray of shape (N,) or None
        ``∂(β1·E_S + β2·E_V)/∂A[b]`` (adjoint only): the gradient with respect to the opacity
        table, before the chain rule.
    histogram : VisibilityHistogram or list of VisibilityHistogram
        The VH under ``A(θ)``; one per view when the camera was a sequence (``None`` for an
        image term alone, ``β2 = 0`` without a context term: no VH is computed then).
    opacity : ndarray of shape (N,)
        The fitted opacity table ``A``.
    target, importance : ndarray of shape (N,)
        ``O`` and ``I``.
    params : ndarray of shape (P,)
        ``θ``.
    tf : TransferFunction
        The transfer function with parameters ``θ``.
    weights : tuple of float
        ``(β1, β2, β3)``.
    bounds : tuple of ndarray
        ``(θmin, θmax)`` of E_C.
    gradient : {"adjoint", "fd", None}
        How ``grad`` was computed.
    visibility : float
        ``Σ I·VHn`` (``−E_V`` with ``visibility_energy="paper"``).
    important_share : float or None
        ``s = Σ Î·VHn`` with ``Î = I/max I``: the share of the visibility in the important
        bins (``E_V = −ln s`` with ``"log"``); the weighted mean over the views; ``None`` when
        ``I`` is nowhere positive.
    visibility_energy : {"log", "paper", "kl", "target"}
        Which ``E_V`` was used (:func:`resolve_visibility_energy`).
    visible : bool
        Whether anything is visible (``Σ VH > 0``).
    shares : ndarray of shape (K,) or None
        The component shares ``share_j = Σ_b VHn[b]·r_j[b]`` of a mixture (the weighted mean
        over the views); ``None`` for other transfer functions.
    info : dict
        ``passes`` (backend calls), ``time`` (seconds), ``fd_steps`` (the steps used by
        ``"fd"``), ``samples`` (the backend's sample count, when it reports one), ``views``
        (per view: ``E_V``, ``context``, ``shares``, ``visibility``; several views only),
        ``context`` (``floor``, ``protected`` (V, K), ``shares`` (V, K): each view's shares,
        and ``penalty``, when the context term is on) and ``regions`` (each view's region, or
        ``None``).
    """

    total: float
    terms: dict
    grad: np.ndarray | None
    histogram: object
    opacity: np.ndarray
    target: np.ndarray
    importance: np.ndarray
    params: np.ndarray
    tf: TransferFunction
    weights: tuple
    bounds: tuple
    gradient: str | None
    visibility: float
    visible: bool
    grad_terms: dict | None = None
    grad_opacity: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    shares: np.ndarray | None = None
    important_share: float | None = None
    visibility_energy: str = "paper"

    @property
    def weighted_terms(self) -> dict:
        """``{"S": β1·E_S, "V": β2·E_V, "C": β3·E_C}`` (and ``"I": β_I·E_I``); they sum to
        :attr:`total`."""
        b1, b2, b3 = self.weights
        out = {"S": b1 * self.terms["S"], "V": b2 * self.terms["V"],
               "C": b3 * self.terms["C"]}
        if "I" in self.terms:
            out["I"] = self.info.get("image_weight", 1.0) * self.terms["I"]
        return out

    def __repr__(self):
        t = self.terms
        g = "None" if self.grad is None else f"|grad|={np.linalg.norm(self.grad):.3g}"
        return (f"Energy(total={self.total:.6g}, S={t['S']:.4g}, V={t['V']:.4g}, "
                f"C={t['C']:.4g}, {g}, gradient={self.gradient!r})")


# --------------------------------------------------------------------------------------------
# several views, fixed parameters, context
# --------------------------------------------------------------------------------------------

def start_bounds(tf):
    """The default E_C bounds, from the start transfer function (context by default).

    For a :class:`~vdtf.GaussianMixture` bell ``j`` of the start keeps its place and its
    width: ``μ_j ∈ [μ_j⁰ − σ_j⁰, μ_j⁰ + σ_j⁰]``, ``σ_j ∈ [σ_j⁰/2, 2σ_j⁰]``; its peak may take any
    value in ``[0, MAX_PEAK]`` (a visibility target may need it 100× smaller), and the context
    term keeps a bell the user drew from vanishing from the image. Other transfer functions use
    ``tf.default_bounds()``.

    The peak stops at :data:`MAX_PEAK` = 0.999, not 1: an opacity of exactly 1 in a bin is an
    infinite extinction ``ε = −ln(1 − A)``, where the energy of the pre-integrated passes
    jumps as a bell's mean moves (measured on the head of ``benchmarks/design_quality.py``: a
    step of ~5e-4 in E, so a line search there finds no decrease); at 0.999 it is smooth.
    """
    if isinstance(tf, GaussianMixture2D):
        return tf.start_bounds()
    if not isinstance(tf, GaussianMixture):
        lo, hi = tf.default_bounds()
        return np.array(lo, dtype=np.float64), np.array(hi, dtype=np.float64)
    m, s = tf.means, tf.sigmas
    k = tf.n_components
    lo = np.stack([m - s, 0.5 * s, np.zeros(k)], axis=1).ravel()
    hi = np.stack([m + s, np.minimum(2.0 * s, 1e3), np.full(k, MAX_PEAK)], axis=1).ravel()
    return lo, hi


class _View:
    """What one view contributes: ``E_V`` and the context penalty ``E_K`` (part of E_C), and
    their unweighted gradients through the opacity table (``*_a``) and through the
    responsibilities of the shares (``*_t``)."""

    __slots__ = ("value", "penalty", "gv_a", "gv_t", "gk_a", "gk_t", "hist", "vhn", "shares",
                 "visibility", "important")


# --------------------------------------------------------------------------------------------
# the objective
# --------------------------------------------------------------------------------------------

class Objective:
    """The energy ``E(θ)`` of paper eq. 8 as a function of the parameters of one transfer
    function, with everything but ``θ`` fixed and validated once.

    :func:`evaluate` and :func:`vdtf.optimize` are built on it; it can also be handed to other
    optimizers (``Objective(...)(theta).total`` and ``.grad``).

    Parameters
    ----------
    volume : Volume
    tf : TransferFunction
        Gives the parametrization (``tf.with_params``) and the defaults of ``target`` and
        ``bounds``.
    camera : Camera or sequence of Camera
        One view, or several (the visibility term is then the weighted mean over the views).
    renderer : Renderer, optional
        The backend; ``None`` uses :mod:`vdtf.reference` (float64, exact, slow).
    target : TransferFunction or array_like of shape (bins,), optional
        The user's opacity ``O`` (default: ``tf``'s opacity).
    importance : TransferFunction or array_like of shape (bins,), optional
        ``I`` (default: ``O``).
    weights : sequence of 3 floats
        ``(β1, β2, β3)``, finite, ``>= 0``, not all zero.
    bounds : see :func:`check_bounds`
        ``[θmin, θmax]`` of E_C (default :func:`start_bounds`).
    bins, slices, interpolation, opacity_unit
        Passed to the backend.
    fd_step : float, optional
        Relative finite-difference step (default :data:`FD_STEP_FLOAT64` on the reference,
        :data:`FD_STEP_FLOAT32` on a renderer); see :meth:`fd_steps`.
    visibility_target : array_like, optional
        ``K`` shares (one per component of a mixture) or an ``(N,)`` distribution over the
        bins; ``E_V`` is then the divergence ``KL(target ‖ achieved)``
        (:func:`vdtf.shares.kl_divergence`) instead of ``−Σ I·VHn``.
    fit : str or array_like of bool
        Which parameters are free (:func:`check_fit`); the gradient of the others is 0.
    context : "auto", float, None or False
        The context term (:func:`check_context`), on by default for a mixture of two or more
        bells without a visibility target.
    view_weights : sequence of float, optional
        ``ω_v`` of several views (default equal).
    visibility_energy : {"auto", "log", "paper", "kl"}
        The visibility term (:func:`resolve_visibility_energy`).
    region : box, mask or a sequence of them, optional
        The screen region(s) the energy is measured on (:func:`view_regions`).
    image_target : ImageTerm, image or sequence of images, optional
        An image term ``β_I·E_I`` (:class:`ImageTerm`), with its exact gradient through the
        image's adjoint; the backend needs ``render_gradient``.
    integration : {"sampled", "preintegrated", "quadratic"}
        Passed to the backend (:func:`vdtf.reference.visibility_histogram`).

    Attributes
    ----------
    nfev : int
        Number of energy evaluations (calls).
    passes : int
        Number of backend calls (histograms and value+gradient sweeps).
    """

    def __init__(self, volume, tf, camera, *, renderer="auto", sampling=None, target=None,
                 importance=None, weights=(0.5, 0.5, 1.0), bounds=None, fd_step=None,
                 visibility_target=None, fit="all", context="auto", view_weights=None,
                 visibility_energy="auto", region=None, image_target=None, **options):
        from .backend import as_backend
        from .sampling import Sampling

        self.tf = check_tf(tf)
        self.volume = volume
        self.cameras, self.view_weights, self.several = check_cameras(camera, view_weights)
        self.camera = camera
        unknown = [k for k in options if k not in Sampling.fields()]
        if unknown:
            raise TypeError(f"unexpected keyword argument {unknown[0]!r} (the energy takes "
                            f"sampling=, region=, visibility_energy= and the fields of "
                            f"vdtf.Sampling: {', '.join(Sampling.fields())})")
        self.sampling = Sampling.merge(sampling, **options)
        self.image_term = image_target
        if image_target is not None and not isinstance(image_target, ImageTerm):
            self.image_term = ImageTerm(image_target)
        required = ("visibility_histogram", "visibility_gradient")
        if self.image_term is not None:
            required += ("render_gradient",)
        self.backend, self._owned = as_backend(renderer, required=required)
        try:
            self._setup(tf, target, importance, weights, bounds, fd_step, visibility_target,
                        fit, context, visibility_energy, region)
        except BaseException:
            self.close()
            raise

    def _setup(self, tf, target, importance, weights, bounds, fd_step, visibility_target, fit,
               context, visibility_energy, region):
        """The rest of ``__init__`` (validated after the backend is open, which is released
        again when a check fails)."""
        # the region: one per view, measured on that view's rays (its plan carries it)
        self.regions = view_regions(self.sampling.region if region is None else region,
                                    self.cameras, getattr(self.backend, "size", None))
        self.sampling = self.sampling.replace(region=None)
        bins = self.sampling.bins_for(tf)
        self.bins_2d = _bins_2d(tf, bins)
        self.bins = check_bins(bins) if self.bins_2d is None else int(np.prod(self.bins_2d))
        self.sampling = self.sampling.replace(bins=self.bins_2d or self.bins)
        term = self.image_term
        if term is not None:
            term.bind(self.cameras, getattr(self.backend, "size", None), tf=tf,
                      bins=self.bins_2d[0] if self.bins_2d else bins)
        # with an image term of weight > 0 the paper's three weights may all be 0
        zero = term is not None and term.weight > 0.0 and _all_zero(weights)
        self.weights = (0.0, 0.0, 0.0) if zero else check_weights(weights)
        self.target = _table(target, self.bins_2d or self.bins, "target", tf)
        if target is not None and (self.target.min() < 0.0 or self.target.max() > 1.0):
            raise ValueError("target must hold opacities in [0, 1], got values in "
                             f"[{self.target.min():.6g}, {self.target.max():.6g}]")
        self.visibility_target = check_visibility_target(visibility_target, tf, self.bins)
        if self.visibility_target is not None and importance is not None:
            raise ValueError("give importance or visibility_target, not both: with a "
                             "visibility target E_V measures the divergence from it")
        self.importance = (self.target.copy() if importance is None
                           else _table(importance, self.bins_2d or self.bins, "importance", tf))
        if importance is not None and not np.any(self.importance != 0.0):
            raise ValueError(f"importance is zero in every one of the {self.bins} bins, so "
                             f"E_V would not depend on the transfer function: give the "
                             f"importance of the feature to reveal (a transfer function or "
                             f"{self.bins} numbers, not all 0)")
        self.visibility_energy = resolve_visibility_energy(
            visibility_energy, self.visibility_target, importance is not None, self.importance)
        top = float(np.max(self.importance))
        # Î = I/max I: the important share Σ Î·VHn lies in [0, 1] (None where I <= 0)
        self.unit_importance = self.importance / top if top > 0.0 else None
        self._importance_target = None
        if self.visibility_energy == "kl":      # the importance-weighted bin distribution
            self._importance_target = self.unit_importance / self.unit_importance.sum()
        self.bounds = check_bounds(bounds, tf)
        self.free = check_fit(fit, tf)
        floor = check_context(context)
        if (self.visibility_target is not None or not _is_mixture(tf)
                or tf.n_components < 2):
            floor = None if context == "auto" else floor
            if floor is not None and not _is_mixture(tf):
                raise TypeError(f"context needs a vdtf.GaussianMixture (its bells are the "
                                f"context), got {type(tf).__name__}")
        self.context_floor = floor
        self._protected = None          # (V, K) bool: the context bells of each view
        if fd_step is None:
            exact = np.dtype(getattr(self.backend, "dtype", np.float32)) == np.float64
            fd_step = FD_STEP_FLOAT64 if exact else FD_STEP_FLOAT32
        self.fd_step = check_real(fd_step, "fd_step (a relative step)", gt=0.0, lt=1.0)
        self.domain = self._domain(tf, self.bins_2d or self.bins)
        self.nfev = 0
        self.passes = 0
        self.time = 0.0
        self._plans = None              # one fixed Sampling per view, chosen at the start
        self.plan_reports = None

    @property
    def renderer(self):
        """The backend (the name of the second round; :attr:`backend` is the one to use)."""
        return self.backend

    @property
    def integration(self):
        """The integration of the first view's plan."""
        return self.plans()[0].integration

    @property
    def slices(self):
        """The slices of the first view's plan."""
        return self.plans()[0].slices

    def plans(self):
        """The fixed :class:`~vdtf.Sampling` of each view, chosen once (under
        ``slices="auto"`` by the backend's estimate for the start's transfer function, so the
        energy is one function throughout)."""
        if self._plans is None:
            views = [self.sampling.replace(region=r) for r in self.regions]
            if not self.sampling.auto:
                self._plans = [s.resolved() for s in views]
                self.plan_reports = [None for _ in self.cameras]
            else:
                plans, reports = [], []
                planner = getattr(self.backend, "plan", None)
                for cam, s in zip(self.cameras, views):
                    if callable(planner):  # the backend chooses without computing a VH
                        plan, report = planner(self.volume, self.tf, cam, sampling=s)
                        plans.append(plan)
                        reports.append(report)
                        continue
                    # a backend without plan(): the plan its own "auto" call reports
                    hist = self._call(self.backend.visibility_histogram, self.tf, cam,
                                      sampling=s)
                    info = getattr(hist, "info", {}) or {}
                    if isinstance(info.get("slices"), int):
                        plan = s.replace(slices=info["slices"],
                                         integration=info.get("integration") or "sampled",
                                         substeps=info.get("substeps") or 1)
                    else:
                        plan = s.resolved()
                    plans.append(plan)
                    reports.append(info.get("auto"))
                self._plans, self.plan_reports = plans, reports
        return self._plans

    def error_estimate(self):
        """The largest error estimate of the views' plans (``None`` for fixed plans)."""
        self.plans()
        vals = [r["error_estimate"] for r in self.plan_reports if r]
        return max(vals) if vals else None

    def close(self):
        """Release the backend if this objective created it. Idempotent."""
        if self._owned:
            self._owned = False
            self.backend.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ---- parameters -------------------------------------------------------------------------

    @property
    def n_params(self) -> int:
        return self.tf.n_params

    @property
    def param_names(self) -> list:
        return self.tf.param_names

    @property
    def mixture(self) -> bool:
        """Whether the transfer function is a Gaussian mixture (it has component shares)."""
        return _is_mixture(self.tf)

    def opacity_table(self, tf_theta):
        """``A`` over the bins, float64 ``(N,)``, or flat ``(Nv·Ng,)`` for 2D bins (a 1D
        transfer function broadcast along the gradient axis)."""
        if self.bins_2d is None:
            return np.asarray(tf_theta.opacity(self.bins), dtype=np.float64)
        return table_2d(tf_theta, self.bins_2d, "tf", unit_interval=True).ravel()

    def _bin_arg(self, table):
        """A flat table over the bins as the backend takes it: ``(Nv, Ng)`` for 2D bins."""
        return table if self.bins_2d is None else table.reshape(self.bins_2d)

    def jacobian_table(self, tf_theta):
        """``∂A/∂θ``, float64 ``(N, P)`` (flat 2D bins for ``bins=(Nv, Ng)``)."""
        if self.bins_2d is None:
            return np.asarray(tf_theta.jacobian(self.bins), dtype=np.float64)
        nv, ng = self.bins_2d
        if isinstance(tf_theta, TransferFunction2D):
            jac = tf_theta.jacobian((nv, ng))
        else:
            jac = np.repeat(np.asarray(tf_theta.jacobian(nv))[:, None, :], ng, axis=1)
        return np.asarray(jac, dtype=np.float64).reshape(nv * ng, -1)

    @staticmethod
    def _domain(tf, bins):
        try:
            lo, hi, lo_open = tf.param_domain()
        except (AttributeError, NotImplementedError):
            p = tf.n_params
            return np.full(p, -np.inf), np.full(p, np.inf)
        lo = np.array(lo, dtype=np.float64)
        hi = np.array(hi, dtype=np.float64)
        margin = max(OPEN_BOUND_MARGIN, 0.5 / (bins if np.ndim(bins) == 0 else min(bins)))
        lo = np.where(np.asarray(lo_open, dtype=bool), lo + margin, lo)
        return lo, hi

    def project(self, theta):
        """Clip ``θ`` onto the parameters' domain (``σ >= max(1e-4, 0.5/bins)``, amplitudes in ``[0, 1]``,
        means free for a Gaussian mixture); see :data:`OPEN_BOUND_MARGIN`."""
        lo, hi = self.domain
        return np.clip(np.asarray(theta, dtype=np.float64), lo, hi)

    def tf_at(self, theta):
        """The transfer function with parameters ``θ`` (validated by ``tf.with_params``)."""
        return self.tf.with_params(theta)

    def fd_steps(self, theta):
        """Finite-difference steps ``h_i = fd_step·s_i``.

        ``s_i`` is the parameter's natural scale (:func:`fd_scales`: ``σ_j`` for the mean and
        width of Gaussian ``j``, 1 for an amplitude, ``max(1, |θ_i|)`` otherwise). On the float64
        reference ``fd_step = 1e-5`` balances truncation (``∝ h²``) and rounding (``∝ ε/h``);
        on a float32 renderer ``1e-3`` keeps the rounding noise of the VH (~1e-7 relative) below
        1e-3 of the derivative.
        """
        return self.fd_step * fd_scales(self.tf_at(theta))

    # ---- terms ------------------------------------------------------------------------------

    def constraint(self, theta):
        """The bound part of ``E_C`` (paper eq. 7) and its gradient."""
        lo, hi = self.bounds
        below = np.maximum(lo - theta, 0.0)
        above = np.maximum(theta - hi, 0.0)
        return float(below @ below + above @ above), 2.0 * (above - below)

    def _call(self, fn, *args, **kw):
        t = time.perf_counter()
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            out = fn(self.volume, *args, **kw)
        self.passes += 1
        self.time += time.perf_counter() - t
        return out

    def _plan_of(self, view):
        """The fixed plan of view ``view`` (its index), its region included."""
        return self.plans()[view]

    def _gradient_of(self, tf_theta, view, w):
        """``∂(Σ w·VHn)/∂A`` of view ``view`` by one value+adjoint sweep (``w`` scaled to
        O(1) for the sweep)."""
        scale = float(np.max(np.abs(w), initial=0.0))
        if not scale > 0.0 or not np.isfinite(scale):
            return np.zeros(self.bins)
        vg = self._call(self.backend.visibility_gradient, tf_theta, self.cameras[view],
                        self._bin_arg(w / scale), normalized=True,
                        sampling=self._plan_of(view))
        return scale * np.asarray(vg.grad_opacity, dtype=np.float64).ravel()

    def protected(self):
        """``(V, K)`` bool: the context bells of each view (start share ``>= 5 %`` of that
        view's visibility, on its region's rays), or None."""
        if self.context_floor is None:
            return None
        if self._protected is None:
            rows = []
            for v, cam in enumerate(self.cameras):
                hist = self._call(self.backend.visibility_histogram, self.tf, cam,
                                  sampling=self._plan_of(v))
                rows.append(component_shares(hist.normalized(), self.tf) >= CONTEXT_MIN_SHARE)
            self._protected = np.array(rows)
        return self._protected

    def share_gradients(self, theta, pairs):
        """The exact gradients ``∂share_j/∂θ`` of the component shares of some views.

        Used by the optimizers to treat the context floor as a constraint
        (:mod:`vdtf.optimization._constraints`). Each row costs one value+adjoint sweep with
        the bin weights ``r_j`` (design §4) plus the analytic path through the
        responsibilities (:func:`vdtf.shares.shares_vjp`).

        Parameters
        ----------
        theta : array_like of shape (P,)
        pairs : sequence of (int, int)
            ``(view, bell)`` pairs.

        Returns
        -------
        ndarray of shape (len(pairs), P)
            One gradient per pair, 0 for the parameters that ``fit`` holds.
        """
        if not self.mixture:
            raise TypeError(f"share gradients need a Gaussian mixture, got "
                            f"{type(self.tf).__name__}")
        theta = np.asarray(theta, dtype=np.float64)
        tf_theta = self.tf_at(theta)
        jac = self.jacobian_table(tf_theta)
        r = responsibilities(tf_theta, self.bins_2d or self.bins)
        out = np.zeros((len(pairs), self.n_params))
        hists = {}
        for row, (v, j) in enumerate(pairs):
            scale = float(np.max(np.abs(r[j]), initial=0.0))
            if not scale > 0.0:
                continue
            vg = self._call(self.backend.visibility_gradient, tf_theta, self.cameras[v],
                            self._bin_arg(r[j] / scale), normalized=True,
                            sampling=self._plan_of(v))
            hists.setdefault(v, vg.histogram)
            u = np.zeros(r.shape[0])
            u[j] = 1.0
            g = jac.T @ (scale * np.asarray(vg.grad_opacity, dtype=np.float64).ravel())
            g += shares_vjp(tf_theta, hists[v].normalized(), u)
            out[row] = np.where(self.free, g, 0.0)
        return out

    def _view(self, v, tf_theta, with_grad):
        """E_V, the context penalty and their gradients for view ``v``."""
        cam = self.cameras[v]
        n, p = self.bins, self.n_params
        out = _View()
        out.gv_a, out.gk_a = np.zeros(n), np.zeros(n)
        out.gv_t, out.gk_t = np.zeros(p), np.zeros(p)
        mode = self.visibility_energy
        one_sweep = mode in ("paper", "log")   # E_V's gradient comes with its value
        g_share = None
        if one_sweep and with_grad:
            weights = self.importance if mode == "paper" else self.unit_importance
            vg = self._call(self.backend.visibility_gradient, tf_theta, cam,
                            self._bin_arg(weights), normalized=True, sampling=self._plan_of(v))
            hist = vg.histogram
            g_share = np.asarray(vg.grad_opacity, dtype=np.float64).ravel()
        else:
            hist = self._call(self.backend.visibility_histogram, tf_theta, cam,
                              sampling=self._plan_of(v))
        vhn_2d = hist.normalized()      # (Nv, Ng) for 2D bins: shares_vjp needs the shape
        vhn = vhn_2d.ravel()
        out.hist, out.vhn = hist, vhn
        out.visibility = float(self.importance @ vhn)
        out.important = (None if self.unit_importance is None
                         else float(self.unit_importance @ vhn))
        r = responsibilities(tf_theta, self.bins_2d or n) if self.mixture else None
        out.shares = r @ vhn if self.mixture else None      # component_shares, r made once
        visible = hist.total > 0.0
        if mode == "paper":
            out.value = -out.visibility
            if g_share is not None:
                out.gv_a = -g_share
        elif mode == "log":
            # E_V = −ln s, s = Σ Î·VHn: scale-free, so a share of 1e-5 pulls as hard as 0.1
            out.value = 0.0
            if visible:
                share = max(out.important, SHARE_FLOOR)
                out.value = -math.log(share)
                if g_share is not None:
                    out.gv_a = -g_share / share
        else:
            target = self.visibility_target
            if target is not None and target.kind == "shares":
                out.value, u = kl_divergence(target.values, out.shares, SHARE_FLOOR)
                w = r.T @ u
            else:
                values = target.values if target is not None else self._importance_target
                out.value, w = kl_divergence(values, vhn, BIN_TARGET_FLOOR)
                out.value += math.log1p(n * BIN_TARGET_FLOOR)
                u = None
            if with_grad and visible:
                out.gv_a = self._gradient_of(tf_theta, v, w)
                if u is not None:
                    out.gv_t = shares_vjp(tf_theta, vhn_2d, u)
        out.penalty = 0.0
        prot = self._protected
        if prot is not None and visible:
            f = self.context_floor
            gap = np.where(prot[v], np.maximum(f - out.shares, 0.0), 0.0) / f
            out.penalty = float(gap @ gap)
            if with_grad and out.penalty > 0.0:
                u = -2.0 * gap / f
                out.gk_a = self._gradient_of(tf_theta, v, r.T @ u)
                out.gk_t = shares_vjp(tf_theta, vhn_2d, u)
        return out

    def _blank_views(self):
        """Views with no visibility term (an image fit that weighs neither E_V nor E_K): zero
        terms and gradients, no histogram."""
        out = []
        for _ in self.cameras:
            o = _View()
            o.value = o.penalty = o.visibility = 0.0
            o.gv_a, o.gk_a = np.zeros(self.bins), np.zeros(self.bins)
            o.gv_t, o.gk_t = np.zeros(self.n_params), np.zeros(self.n_params)
            o.hist = o.vhn = o.shares = o.important = None
            out.append(o)
        return out

    def _views(self, theta, tf_theta, with_grad):
        """Every view's :class:`_View`; fixes the context bells on the first call."""
        at_start = np.array_equal(theta, self.tf.params)
        if self.context_floor is not None and self._protected is None and not at_start:
            self.protected()
        views = [self._view(v, tf_theta, with_grad) for v in range(len(self.cameras))]
        if self.context_floor is not None and self._protected is None:
            # at the start itself: every context share is >= 5 % > the floor, so E_K = 0 here
            self._protected = np.array([o.shares >= CONTEXT_MIN_SHARE for o in views])
        return views

    def _total(self, theta):
        """E(θ) alone, for finite differences (skips the backend when β2 = β3 = 0)."""
        tf_theta = self.tf_at(theta)
        a = self.opacity_table(tf_theta)
        d = a - self.target
        e_s = float(d @ d) / self.bins
        e_c, _ = self.constraint(theta)
        b1, b2, b3 = self.weights
        e_v = 0.0
        if b2 > 0.0 or (b3 > 0.0 and self.context_floor is not None):
            views = self._views(theta, tf_theta, False)
            e_v = float(sum(w * o.value for w, o in zip(self.view_weights, views)))
            e_c += float(sum(w * o.penalty for w, o in zip(self.view_weights, views)))
        total = b1 * e_s + b2 * e_v + b3 * e_c
        if self.image_term is not None and self.image_term.weight > 0.0:
            total += self.image_term.weight * self._image(tf_theta, False)[0]
        return total

    def _image(self, tf_theta, with_grad):
        """``(E_I, ∂E_I/∂A (flat), the views' renders)`` of the image term."""
        term = self.image_term
        n = self.bins
        value, g_a, images = 0.0, np.zeros(n), []
        opts = dict(colormap=term.colormap_fixed, background=term.background,
                    shading=term.shading)
        for v, (w, cam) in enumerate(zip(self.view_weights, self.cameras)):
            plan = self._plan_of(v).replace(region=None)
            if with_grad:
                seen = {}

                def cotangent(img, v=v, seen=seen):
                    seen["loss"], g = term.loss_and_grad(img, v)
                    return g

                rg = self._call(self.backend.render_gradient, tf_theta, cam, cotangent,
                                sampling=plan, **opts)
                value += w * seen["loss"]
                g_a += w * np.asarray(rg.opacity, dtype=np.float64).ravel()
                images.append(np.asarray(rg.image))
            else:
                img = np.asarray(self._call(self.backend.render, tf_theta, cam,
                                            sampling=plan, **opts))
                value += w * term.loss_and_grad(img, v)[0]
                images.append(img)
        a = self.opacity_table(tf_theta).reshape(self.bins_2d or (n,))
        sv, sg = term.smooth(a)
        return value + sv, g_a + sg.ravel(), images

    def __call__(self, theta=None, gradient="adjoint"):
        """The energy at ``θ`` (default: the transfer function's own parameters).

        Parameters
        ----------
        theta : array_like of shape (P,), optional
            Must lie in the parameters' domain (``tf.with_params`` checks it).
        gradient : {"adjoint", "fd", None}

        Returns
        -------
        Energy
        """
        gradient = check_gradient(gradient)
        t0 = time.perf_counter()
        theta = self.tf.params if theta is None else np.array(theta, dtype=np.float64)
        tf_theta = self.tf_at(theta)
        n = self.bins
        b1, b2, b3 = self.weights
        a = self.opacity_table(tf_theta)
        diff = a - self.target
        e_s = float(diff @ diff) / n
        e_c, g_c = self.constraint(theta)
        passes0 = self.passes
        # E_V's and E_K's gradients only where they count; an image fit that weighs neither
        # (fit_images) takes no visibility histogram at all
        vgrad = gradient == "adjoint" and (b2 > 0.0 or (b3 > 0.0 and self.context_floor
                                                       is not None))
        image_only = (self.image_term is not None and b2 == 0.0
                      and self.context_floor is None)
        views = (self._blank_views() if image_only
                 else self._views(theta, tf_theta, vgrad))
        vw = self.view_weights

        def mean(attr):
            return sum(w * getattr(o, attr) for w, o in zip(vw, views))

        e_v = float(mean("value"))
        e_k = float(mean("penalty"))
        e_c += e_k
        total = b1 * e_s + b2 * e_v + b3 * e_c
        term = self.image_term
        e_i = gi_a = images = None
        if term is not None:
            e_i, gi_a, images = self._image(tf_theta, gradient == "adjoint")
            total += term.weight * e_i
        grad = grad_terms = grad_opacity = None
        steps = None
        if gradient == "adjoint":
            jac = self.jacobian_table(tf_theta)
            dS_dA = (2.0 / n) * diff
            gv_a, gk_a = mean("gv_a"), mean("gk_a")
            grad_terms = {"S": jac.T @ dS_dA, "V": jac.T @ gv_a + mean("gv_t"),
                          "C": g_c + jac.T @ gk_a + mean("gk_t")}
            grad_terms = {k: np.where(self.free, g, 0.0) for k, g in grad_terms.items()}
            grad_opacity = b1 * dS_dA + b2 * gv_a + b3 * gk_a
            grad = b1 * grad_terms["S"] + b2 * grad_terms["V"] + b3 * grad_terms["C"]
            if term is not None:
                grad_terms["I"] = np.where(self.free, jac.T @ gi_a, 0.0)
                grad_opacity = grad_opacity + term.weight * gi_a
                grad = grad + term.weight * grad_terms["I"]
        elif gradient == "fd":
            steps = self.fd_steps(theta)
            grad = self._fd_gradient(theta, total, steps)
        self.nfev += 1
        hists = [o.hist for o in views]
        shares = mean("shares") if self.mixture and not image_only else None
        samples = [None if h is None else h.info.get("samples") for h in hists]
        info = {"passes": self.passes - passes0, "time": time.perf_counter() - t0,
                "samples": None if any(s is None for s in samples) else int(sum(samples))}
        if self.several:
            info["views"] = [{"E_V": o.value, "context": o.penalty, "shares": o.shares,
                              "visibility": o.visibility, "important_share": o.important}
                             for o in views]
        if self.context_floor is not None:
            info["context"] = {"floor": self.context_floor, "protected": self._protected,
                               "penalty": e_k, "shares": np.array([o.shares for o in views])}
        info["regions"] = list(self.regions)
        terms = {"S": e_s, "V": e_v, "C": e_c}
        if term is not None:
            terms["I"] = float(e_i)
            info["images"] = images
            info["image_weight"] = term.weight
        if steps is not None:
            info["fd_steps"] = steps
        plan = self.plans()[0]
        info["sampling"] = {"slices": plan.slices, "integration": plan.integration,
                            "substeps": plan.substeps, "error_estimate": self.error_estimate(),
                            "tolerance": (self.sampling.tolerance_for("histogram")
                                          if self.sampling.auto else None)}
        info["backend"] = getattr(self.backend, "description", type(self.backend).__name__)
        if self.bins_2d is not None:  # the tables as (Nv, Ng)
            a = a.reshape(self.bins_2d)
            grad_opacity = None if grad_opacity is None else grad_opacity.reshape(self.bins_2d)
        return Energy(total=float(total), terms=terms, grad=grad,
                      histogram=hists if self.several else hists[0], opacity=a,
                      target=self._bin_arg(self.target),
                      importance=self._bin_arg(self.importance), params=theta,
                      tf=tf_theta, weights=self.weights, bounds=self.bounds,
                      gradient=gradient, visibility=float(mean("visibility")),
                      visible=(any(float(np.max(np.asarray(i)[..., 3])) > 0.0 for i in images)
                               if image_only else any(h.total > 0.0 for h in hists)),
                      grad_terms=grad_terms,
                      grad_opacity=grad_opacity, info=info, shares=shares,
                      important_share=(None if self.unit_importance is None or image_only
                                       else float(mean("important"))),
                      visibility_energy=self.visibility_energy)

    def _fd_gradient(self, theta, e0, steps):
        """Central differences of E, one-sided (second order) within 2h of the domain's edge;
        fixed parameters (``fit``) get 0 without any pass."""
        lo, hi = self.domain
        grad = np.zeros(theta.size)
        for i in range(theta.size):
            if not self.free[i]:
                continue
            h = float(steps[i])
            width = hi[i] - lo[i]
            if 4.0 * h > width:
                h = width / 4.0

            def f(delta):
                t = theta.copy()
                t[i] = theta[i] + delta
                return self._total(t)

            if theta[i] - h >= lo[i] and theta[i] + h <= hi[i]:
                grad[i] = (f(h) - f(-h)) / (2.0 * h)
            elif theta[i] + 2.0 * h <= hi[i]:
                grad[i] = (-3.0 * e0 + 4.0 * f(h) - f(2.0 * h)) / (2.0 * h)
            else:
                grad[i] = (3.0 * e0 - 4.0 * f(-h) + f(-2.0 * h)) / (2.0 * h)
        return grad


def evaluate(volume, tf, camera, *, renderer="auto", sampling=None, target=None,
             importance=None, weights=(0.5, 0.5, 1.0), bounds=None, gradient="adjoint",
             fd_step=None, visibility_target=None, fit="all", context="auto",
             view_weights=None, visibility_energy="auto", region=None, image_target=None,
             **options):
    """The energy of ``tf`` (paper eq. 8), its terms and its gradient.

    Parameters
    ----------
    volume : Volume
    tf : TransferFunction
        The transfer function ``A(θ)`` being scored.
    camera : Camera or sequence of Camera
        One view, or several: ``E_V`` and the context term are then the weighted means over
        the views (``view_weights``), with their exact gradient, and ``histogram`` is a list.
    renderer : "auto", "gpu", "reference", Backend, backend class or factory
        Where the passes run (:func:`vdtf.backend.as_backend`): ``"auto"`` (default) the GPU
        when an OpenGL context can be made, else the float64 reference with a warning.
    sampling : Sampling, optional
        How the backend integrates (:class:`vdtf.Sampling`); the sampling keywords
        (``**options``) replace its fields. Under ``slices="auto"`` (the default) the plan is
        chosen once for the start and its ``error_estimate`` is in ``info["sampling"]``.
    target : TransferFunction or array_like of shape (bins,), optional
        The user's opacity ``O`` in ``[0, 1]``; default ``tf`` itself (then ``E_S = 0``).
    importance : TransferFunction or array_like of shape (bins,), optional
        The importance ``I`` of E_V: the feature to reveal (not zero everywhere); default
        ``O``.
    visibility_energy : {"auto", "log", "paper", "kl"}
        The visibility term (:func:`resolve_visibility_energy`). ``"auto"`` (default):
        ``E_V = −ln s`` of the important share ``s = Σ Î·VHn`` when ``importance`` is given
        (scale-free, so a feature hidden at a share of 1e-5 is pulled out; see Notes),
        else the paper's ``E_V = −Σ I·VHn`` (eq. 6) with ``I = O``; ``"paper"`` names eq. 6
        whatever the importance; ``"kl"`` the divergence ``KL(t ‖ VHn)`` to the
        importance-weighted bin distribution ``t = Î/Σ Î``.
    region : (x0, y0, x1, y1), ndarray of bool, or a sequence of them, optional
        Measure the visibility on these pixels only: E_V, the shares, the context term and the
        target are those of the region's rays, with their exact adjoint (the backends' region
        histograms and gradients). A half-open pixel box (rows from the top) or a boolean
        ``(H, W)`` mask for every view, or one per view (a sequence of ``V`` regions, ``None``
        for a whole image, or a ``(V, H, W)`` mask array); see :func:`view_regions`. Replaces
        ``sampling.region``.
    image_target : ImageTerm, image or sequence of images, optional
        Adds ``β_I·E_I`` (:class:`ImageTerm`): the mean loss between each view's render and a
        picture, with its gradient by the image's adjoint; ``terms["I"]`` and
        ``info["images"]`` (the renders).
    weights : sequence of 3 floats
        ``(β1, β2, β3)``: finite, ``>= 0`` and not all zero.
    bounds : optional
        ``[θmin, θmax]`` of E_C: ``(lo, hi)`` arrays, a sequence of ``P`` ``(lo, hi)`` pairs
        (``None`` = unbounded) or a :class:`scipy.optimize.Bounds`; default
        :func:`start_bounds` (each bell of a mixture keeps its place and width).
    gradient : {"adjoint", "fd", None}
        ``"adjoint"``: exact, one forward and one adjoint sweep (design §4); ``"fd"``: central
        differences through the backend, ``2P`` extra histograms (one-sided at the edge of a
        parameter's domain), steps from :meth:`Objective.fd_steps`; ``None``: no gradient.
    fd_step : float, optional
        Relative step of ``"fd"`` (default 1e-5 on the reference, 1e-3 on a renderer).
    visibility_target : array_like, optional
        What share of the visibility each feature should get: ``K`` numbers (one per component
        of a :class:`~vdtf.GaussianMixture`) or an ``(N,)`` distribution over the bins, ``>= 0``
        and normalized to sum 1. ``E_V`` is then ``KL(target ‖ achieved)`` (see Notes) and
        ``importance`` must not be given.
    fit : {"all", "amplitudes", "means", "sigmas"} or array_like of bool
        The free parameters; the gradient of the others is 0 (and ``"fd"`` spends no pass on
        them).
    context : "auto", float, None or False
        The context term: a bell of the mixture that holds at least 5 % of the visibility of a
        view under ``tf`` is pulled back when its share there falls below the floor
        (:data:`CONTEXT_FLOOR` = 2 % for ``"auto"``), with ``E_K = Σ_j ([f − share_j]₊/f)²``
        added to E_C. ``"auto"`` turns it on for a mixture of two or more bells without a
        visibility target; ``None``/``False`` turns it off (the paper's plain E_V).
    view_weights : sequence of float, optional
        Weights of several views (default equal), normalized to sum 1.
    **options
        Fields of :class:`vdtf.Sampling` (``bins``, ``slices``, ``tolerance``,
        ``integration``, ``substeps``, ``interpolation``, ``opacity_unit``,
        ``skip_threshold``, ``histogram_method``).

    Returns
    -------
    Energy
        ``total``, ``terms`` (``{"S", "V", "C"}``, unweighted), ``grad`` (``(P,)`` or ``None``),
        ``histogram``, ``opacity`` and more.

    Raises
    ------
    TypeError
        If ``tf`` is not a transfer function, or ``target``/``importance``/``renderer`` have the
        wrong type.
    ValueError
        For bad ``weights``, ``gradient``, ``bounds``, tables of the wrong shape, an importance
        that is zero everywhere, a region outside its image or empty (or a mask of the wrong
        shape), or sampling keywords out of range.

    Notes
    -----
    ``E_S = (1/N)·Σ_b (A[b] − O[b])²`` (eq. 5, averaged over the bins), ``E_V = −Σ_b I[b]·VHn[b]``
    (eq. 6 with the normalized VH and a general importance), ``E_V = −ln Σ_b Î[b]·VHn[b]``
    (``"log"``: eq. 6's important share on a log scale, ``Î = I/max I``; its gradient is
    eq. 6's divided by the share, one sweep as well) or, with a visibility target ``t``,
    ``E_V = Σ_j t_j·ln(t_j/share_j)`` (shares) or ``Σ_b t_b·ln(t_b/VHn[b])`` (bins, with
    ``VHn`` floored at 1e-6 per bin), ``E_C = Σ_i [θ_i^min − θ_i]₊² +
    [θ_i − θ_i^max]₊²`` (eq. 7), ``E = β1·E_S + β2·E_V + β3·E_C`` (eq. 8). With the adjoint,
    ``∂E/∂θ = Jᵀ·(β1·(2/N)·(A − O) − β2·∂(Σ I·VHn)/∂A) + β3·∂E_C/∂θ`` where ``J = ∂A/∂θ`` is the
    transfer function's analytic Jacobian (``tf.jacobian``) and ``∂(Σ I·VHn)/∂A`` comes from
    the backend's ``visibility_gradient``.

    Floating-point warnings inside the backend are silenced: when the image's total opacity is
    so small (~1e-300 pixels) that ``1/Σ VH`` overflows, the gradient comes back non-finite, and
    :func:`vdtf.optimize` rejects such points instead of stepping to them.

    Examples
    --------
    >>> import numpy as np, vdtf
    >>> vol = vdtf.Volume(np.linspace(0, 1, 8**3).reshape(8, 8, 8))
    >>> tf = vdtf.GaussianMixture([0.3, 0.7], [0.1, 0.1], [0.4, 0.8])
    >>> cam = vdtf.Camera.orbit(30, 20, size=(12, 12))
    >>> e = vdtf.energy.evaluate(vol, tf, cam, bins=32, slices=16, renderer="reference")
    >>> e.terms["S"], e.grad.shape
    (0.0, (6,))
    >>> bool(-1.0 <= e.terms["V"] <= 0.0)
    True
    """
    check_gradient(gradient)
    with Objective(volume, tf, camera, renderer=renderer, sampling=sampling, target=target,
                   importance=importance, weights=weights, bounds=bounds, fd_step=fd_step,
                   visibility_target=visibility_target, fit=fit, context=context,
                   view_weights=view_weights, visibility_energy=visibility_energy,
                   region=region, image_target=image_target, **options) as obj:
        return obj(tf.params, gradient=gradient)
