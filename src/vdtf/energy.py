"""The energy of a transfer function and its gradient (paper §4.1, DESIGN §3–4).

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

The gradient ``∂E/∂θ`` comes either from the adjoint sweep of DESIGN §4 (``gradient="adjoint"``:
one forward and one adjoint sweep, then the chain rule through the analytic ``∂A/∂θ``) or from
central finite differences of ``E`` through the backend (``gradient="fd"``: ``2P`` more sweeps).

A *backend* is anything with the two methods ``visibility_histogram`` and
``visibility_gradient`` of :mod:`vdtf.reference`: the float64 reference module itself (the
default) or a :class:`vdtf.Renderer`.

This module imports numpy only (no OpenGL).
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field

import numpy as np

from .sampling import bin_table, check_bins, check_interpolation, check_slices
from .transfer import GaussianMixture, TransferFunction

__all__ = ["Energy", "Objective", "evaluate", "GRADIENTS", "OPEN_BOUND_MARGIN",
           "FD_STEP_FLOAT64", "FD_STEP_FLOAT32"]

#: Accepted values of ``gradient=``.
GRADIENTS = ("adjoint", "fd", None)

#: Parameters whose domain is open at the lower end (widths: a Gaussian's ``σ > 0``) are kept at
#: least this far above it by :meth:`Objective.project` (normalized value units), and at least
#: half a bin (``0.5/bins``): a bell narrower than that falls between the bin centres, where the
#: opacity table is evaluated, and would vanish from the rendering.
OPEN_BOUND_MARGIN = 1e-4

#: Default relative finite-difference step on the float64 reference.
FD_STEP_FLOAT64 = 1e-5

#: Default relative finite-difference step on a float32 (GPU) backend.
FD_STEP_FLOAT32 = 1e-3


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------

def _describe(value):
    text = repr(value)
    if len(text) > 80:
        text = text[:77] + "..."
    return f"{text} ({type(value).__name__})"


def check_weights(weights):
    """Validate ``(β1, β2, β3)``: three finite numbers ``>= 0``, not all zero."""
    try:
        w = np.array(weights, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError("weights must be three numbers (β1, β2, β3), got "
                        f"{_describe(weights)}") from None
    if w.shape != (3,):
        raise ValueError("weights must be three numbers (β1, β2, β3) for E_S, E_V, E_C, got "
                         f"{weights!r}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ValueError(f"weights must be finite and >= 0, got {weights!r}")
    if not np.any(w > 0):
        raise ValueError(f"weights must not all be zero, got {weights!r}")
    return tuple(float(v) for v in w)


def check_gradient(gradient):
    """Validate ``gradient=``: ``"adjoint"``, ``"fd"`` or ``None``."""
    if not (isinstance(gradient, str) or gradient is None) or gradient not in GRADIENTS:
        raise ValueError(f"gradient must be one of 'adjoint', 'fd' or None, got {gradient!r}")
    return gradient


def _table(value, bins, name, tf):
    """An (N,) float64 table from None (tf's opacity), a TF or an array."""
    return bin_table(tf if value is None else value, bins, name)


def check_bounds(bounds, tf):
    """Bounds ``(θmin, θmax)`` of E_C as two float64 ``(P,)`` arrays.

    Accepts ``None`` (``tf.default_bounds()``), a pair ``(lo, hi)`` of ``(P,)`` arrays (or
    scalars, broadcast), a sequence of ``P`` pairs ``(lo_i, hi_i)`` as in
    :func:`scipy.optimize.minimize` (``None`` for no bound), or a :class:`scipy.optimize.Bounds`.
    When ``P = 2`` both readings fit a 2×2 input: a ``list`` is read as pairs (scipy's
    convention), anything else as ``(lo, hi)``.
    """
    p = tf.n_params
    if bounds is None:
        lo, hi = tf.default_bounds()
        return np.array(lo, dtype=np.float64), np.array(hi, dtype=np.float64)
    if hasattr(bounds, "lb") and hasattr(bounds, "ub"):          # scipy.optimize.Bounds
        pair = (bounds.lb, bounds.ub)
        pairs = None
    else:
        try:
            seq = list(bounds)
        except TypeError:
            raise TypeError(f"bounds must be (lo, hi) arrays or a sequence of {p} (lo, hi) pairs, "
                            f"got {_describe(bounds)}") from None
        pairs_ok = len(seq) == p and all(_is_pair(s) for s in seq)
        if pairs_ok and (p != 2 or isinstance(bounds, list)):
            pairs, pair = seq, None
        elif len(seq) == 2:
            pairs, pair = None, seq
        else:
            raise ValueError(f"bounds must be (lo, hi) arrays or a sequence of {p} (lo, hi) "
                             f"pairs for the {p} parameters, got {len(seq)} entries")
    if pairs is not None:
        lo = [-np.inf if s[0] is None else s[0] for s in pairs]
        hi = [np.inf if s[1] is None else s[1] for s in pairs]
    else:
        lo, hi = pair
        lo = -np.inf if lo is None else lo
        hi = np.inf if hi is None else hi
    try:
        lo = np.broadcast_to(np.array(lo, dtype=np.float64), (p,)).copy()
        hi = np.broadcast_to(np.array(hi, dtype=np.float64), (p,)).copy()
    except (TypeError, ValueError):
        raise ValueError(f"bounds must give {p} lower and {p} upper values (one per parameter "
                         f"{tf.param_names[:3]}...), got {_describe(bounds)}") from None
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)):
        raise ValueError("bounds must not contain NaN (use None or ±inf for no bound)")
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"bounds for theta[{i}] ({tf.param_names[i]}) have lo > hi: "
                         f"({lo[i]!r}, {hi[i]!r})")
    return lo, hi


def _is_pair(s):
    try:
        return len(s) == 2
    except TypeError:
        return False


def _check_tf(tf, name="tf"):
    if not isinstance(tf, TransferFunction):
        raise TypeError(f"{name} must be a vdtf TransferFunction (its parameters θ are what the "
                        f"energy is a function of), got {_describe(tf)}")
    return tf


def _backend(renderer):
    if renderer is None:
        from . import reference

        return reference
    for meth in ("visibility_histogram", "visibility_gradient"):
        if not callable(getattr(renderer, meth, None)):
            raise TypeError(f"renderer must be a vdtf.Renderer (or None for the reference), with "
                            f"a {meth}() method; got {_describe(renderer)}")
    return renderer


def fd_scales(tf):
    """The natural scale of each parameter, used to size finite-difference steps.

    For a :class:`~vdtf.transfer.GaussianMixture` the mean and width of bell ``j`` vary on the
    scale of ``σ_j`` and the amplitude on the scale 1; otherwise ``max(1, |θ_i|)``.
    """
    theta = tf.params
    if isinstance(tf, GaussianMixture):
        s = np.repeat(tf.sigmas, 3).astype(np.float64)
        s[2::3] = 1.0
        return s
    return np.maximum(1.0, np.abs(theta))


# --------------------------------------------------------------------------------------------
# the result
# --------------------------------------------------------------------------------------------

@dataclass
class Energy:
    """The energy of one transfer function (paper eq. 8) and its parts.

    Attributes
    ----------
    total : float
        ``E = β1·E_S + β2·E_V + β3·E_C``.
    terms : dict
        Unweighted terms ``{"S": E_S, "V": E_V, "C": E_C}``.
    grad : ndarray of shape (P,) or None
        ``∂E/∂θ`` (``None`` when evaluated with ``gradient=None``).
    grad_terms : dict or None
        Unweighted ``∂E_S/∂θ``, ``∂E_V/∂θ``, ``∂E_C/∂θ`` (adjoint only).
    grad_opacity : ndarray of shape (N,) or None
        ``∂(β1·E_S + β2·E_V)/∂A[b]`` (adjoint only): the gradient with respect to the opacity
        table, before the chain rule.
    histogram : VisibilityHistogram or None
        The VH under ``A(θ)`` (``None`` only if the backend was not needed, ``β2 = 0`` inside a
        finite-difference evaluation).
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
        ``Σ I·VHn = −E_V``.
    visible : bool
        Whether anything is visible (``Σ VH > 0``).
    info : dict
        ``passes`` (backend calls), ``time`` (seconds), ``fd_steps`` (the steps used by
        ``"fd"``), ``samples`` (the backend's sample count, when it reports one).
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

    @property
    def weighted_terms(self) -> dict:
        """``{"S": β1·E_S, "V": β2·E_V, "C": β3·E_C}``; they sum to :attr:`total`."""
        b1, b2, b3 = self.weights
        return {"S": b1 * self.terms["S"], "V": b2 * self.terms["V"], "C": b3 * self.terms["C"]}

    def __repr__(self):
        t = self.terms
        g = "None" if self.grad is None else f"|grad|={np.linalg.norm(self.grad):.3g}"
        return (f"Energy(total={self.total:.6g}, S={t['S']:.4g}, V={t['V']:.4g}, "
                f"C={t['C']:.4g}, {g}, gradient={self.gradient!r})")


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
    camera : Camera
    renderer : Renderer, optional
        The backend; ``None`` uses :mod:`vdtf.reference` (float64, exact, slow).
    target : TransferFunction or array_like of shape (bins,), optional
        The user's opacity ``O`` (default: ``tf``'s opacity).
    importance : TransferFunction or array_like of shape (bins,), optional
        ``I`` (default: ``O``).
    weights : sequence of 3 floats
        ``(β1, β2, β3)``, finite, ``>= 0``, not all zero.
    bounds : see :func:`check_bounds`
        ``[θmin, θmax]`` of E_C (default ``tf.default_bounds()``).
    bins, slices, interpolation, opacity_unit
        Passed to the backend.
    fd_step : float, optional
        Relative finite-difference step (default :data:`FD_STEP_FLOAT64` on the reference,
        :data:`FD_STEP_FLOAT32` on a renderer); see :meth:`fd_steps`.

    Attributes
    ----------
    nfev : int
        Number of energy evaluations (calls).
    passes : int
        Number of backend calls (histograms and value+gradient sweeps).
    """

    def __init__(self, volume, tf, camera, *, renderer=None, target=None, importance=None,
                 weights=(0.5, 0.5, 1.0), bounds=None, bins=256, slices=256,
                 interpolation="linear", opacity_unit=None, fd_step=None):
        self.tf = _check_tf(tf)
        self.volume = volume
        self.camera = camera
        self.renderer = renderer
        self.backend = _backend(renderer)
        self.bins = check_bins(bins)
        self.slices = check_slices(slices)
        self.interpolation = check_interpolation(interpolation)
        self.opacity_unit = opacity_unit
        self.weights = check_weights(weights)
        self.target = _table(target, self.bins, "target", tf)
        if target is not None and (self.target.min() < 0.0 or self.target.max() > 1.0):
            raise ValueError("target must hold opacities in [0, 1], got values in "
                             f"[{self.target.min():.6g}, {self.target.max():.6g}]")
        self.importance = (self.target.copy() if importance is None
                           else _table(importance, self.bins, "importance", tf))
        self.bounds = check_bounds(bounds, tf)
        if fd_step is None:
            fd_step = FD_STEP_FLOAT64 if renderer is None else FD_STEP_FLOAT32
        if (isinstance(fd_step, bool) or not isinstance(fd_step, numbers.Real)
                or not math.isfinite(fd_step) or not 0.0 < fd_step < 1.0):
            raise ValueError(f"fd_step must be a relative step in (0, 1), got {fd_step!r}")
        self.fd_step = float(fd_step)
        self.domain = self._domain(tf, self.bins)
        self.nfev = 0
        self.passes = 0
        self.time = 0.0
        self._kw = dict(bins=self.bins, slices=self.slices, interpolation=self.interpolation,
                        opacity_unit=self.opacity_unit)

    # ---- parameters -------------------------------------------------------------------------

    @property
    def n_params(self) -> int:
        return self.tf.n_params

    @property
    def param_names(self) -> list:
        return self.tf.param_names

    @staticmethod
    def _domain(tf, bins):
        try:
            lo, hi, lo_open = tf.param_domain()
        except (AttributeError, NotImplementedError):
            p = tf.n_params
            return np.full(p, -np.inf), np.full(p, np.inf)
        lo = np.array(lo, dtype=np.float64)
        hi = np.array(hi, dtype=np.float64)
        margin = max(OPEN_BOUND_MARGIN, 0.5 / bins)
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
        """``E_C`` (paper eq. 7) and its gradient."""
        lo, hi = self.bounds
        below = np.maximum(lo - theta, 0.0)
        above = np.maximum(theta - hi, 0.0)
        return float(below @ below + above @ above), 2.0 * (above - below)

    def _visibility(self, tf_theta, with_grad):
        """(value, grad_opacity or None, histogram) from the backend."""
        t = time.perf_counter()
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            out = self._backend_call(tf_theta, with_grad)
        self.passes += 1
        self.time += time.perf_counter() - t
        return out

    def _backend_call(self, tf_theta, with_grad):
        if with_grad:
            vg = self.backend.visibility_gradient(self.volume, tf_theta, self.camera,
                                                  self.importance, normalized=True, **self._kw)
            out = float(vg.value), np.asarray(vg.grad_opacity, dtype=np.float64), vg.histogram
        else:
            hist = self.backend.visibility_histogram(self.volume, tf_theta, self.camera,
                                                     **self._kw)
            out = float(self.importance @ hist.normalized()), None, hist
        return out

    def _total(self, theta):
        """E(θ) alone, for finite differences (skips the backend when β2 = 0)."""
        tf_theta = self.tf_at(theta)
        a = np.asarray(tf_theta.opacity(self.bins), dtype=np.float64)
        d = a - self.target
        e_s = float(d @ d) / self.bins
        e_c, _ = self.constraint(theta)
        b1, b2, b3 = self.weights
        e_v = 0.0
        if b2 > 0.0:
            e_v = -self._visibility(tf_theta, False)[0]
        return b1 * e_s + b2 * e_v + b3 * e_c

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
        a = np.asarray(tf_theta.opacity(n), dtype=np.float64)
        diff = a - self.target
        e_s = float(diff @ diff) / n
        e_c, g_c = self.constraint(theta)
        passes0 = self.passes
        value, g_a, hist = self._visibility(tf_theta, gradient == "adjoint")
        e_v = -value
        total = b1 * e_s + b2 * e_v + b3 * e_c
        grad = grad_terms = grad_opacity = None
        steps = None
        if gradient == "adjoint":
            jac = np.asarray(tf_theta.jacobian(n), dtype=np.float64)
            dS_dA = (2.0 / n) * diff
            dV_dA = -g_a
            grad_terms = {"S": jac.T @ dS_dA, "V": jac.T @ dV_dA, "C": g_c}
            grad_opacity = b1 * dS_dA + b2 * dV_dA
            grad = jac.T @ grad_opacity + b3 * g_c
        elif gradient == "fd":
            steps = self.fd_steps(theta)
            grad = self._fd_gradient(theta, total, steps)
        self.nfev += 1
        info = {"passes": self.passes - passes0, "time": time.perf_counter() - t0,
                "samples": hist.info.get("samples") if hist is not None else None}
        if steps is not None:
            info["fd_steps"] = steps
        return Energy(total=float(total), terms={"S": e_s, "V": e_v, "C": e_c}, grad=grad,
                      histogram=hist, opacity=a, target=self.target, importance=self.importance,
                      params=theta, tf=tf_theta, weights=self.weights, bounds=self.bounds,
                      gradient=gradient, visibility=value, visible=hist.total > 0.0,
                      grad_terms=grad_terms, grad_opacity=grad_opacity, info=info)

    def _fd_gradient(self, theta, e0, steps):
        """Central differences of E, one-sided (second order) within 2h of the domain's edge."""
        lo, hi = self.domain
        grad = np.zeros(theta.size)
        for i in range(theta.size):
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


def evaluate(volume, tf, camera, *, renderer=None, target=None, importance=None,
             weights=(0.5, 0.5, 1.0), bounds=None, gradient="adjoint", bins=256, slices=256,
             interpolation="linear", opacity_unit=None, fd_step=None):
    """The energy of ``tf`` (paper eq. 8), its terms and its gradient.

    Parameters
    ----------
    volume : Volume
    tf : TransferFunction
        The transfer function ``A(θ)`` being scored.
    camera : Camera
    renderer : Renderer, optional
        GPU backend; ``None`` runs on the float64 reference (:mod:`vdtf.reference`).
    target : TransferFunction or array_like of shape (bins,), optional
        The user's opacity ``O`` in ``[0, 1]``; default ``tf`` itself (then ``E_S = 0``).
    importance : TransferFunction or array_like of shape (bins,), optional
        The importance ``I`` of E_V; default ``O``.
    weights : sequence of 3 floats
        ``(β1, β2, β3)``: finite, ``>= 0`` and not all zero.
    bounds : optional
        ``[θmin, θmax]`` of E_C: ``(lo, hi)`` arrays, a sequence of ``P`` ``(lo, hi)`` pairs
        (``None`` = unbounded) or a :class:`scipy.optimize.Bounds`; default
        ``tf.default_bounds()``.
    gradient : {"adjoint", "fd", None}
        ``"adjoint"``: exact, one forward and one adjoint sweep (DESIGN §4); ``"fd"``: central
        differences through the backend, ``2P`` extra histograms (one-sided at the edge of a
        parameter's domain), steps from :meth:`Objective.fd_steps`; ``None``: no gradient.
    bins, slices, interpolation, opacity_unit
        Sampling, passed to the backend (see :func:`vdtf.reference.visibility_histogram`).
    fd_step : float, optional
        Relative step of ``"fd"`` (default 1e-5 on the reference, 1e-3 on a renderer).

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
        For bad ``weights``, ``gradient``, ``bounds``, tables of the wrong shape, or sampling
        keywords out of range.

    Notes
    -----
    ``E_S = (1/N)·Σ_b (A[b] − O[b])²`` (eq. 5, averaged over the bins), ``E_V = −Σ_b I[b]·VHn[b]``
    (eq. 6 with the normalized VH and a general importance), ``E_C = Σ_i [θ_i^min − θ_i]₊² +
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
    >>> e = vdtf.energy.evaluate(vol, tf, cam, bins=32, slices=16)
    >>> e.terms["S"], e.grad.shape
    (0.0, (6,))
    >>> bool(-1.0 <= e.terms["V"] <= 0.0)
    True
    """
    check_gradient(gradient)
    obj = Objective(volume, tf, camera, renderer=renderer, target=target, importance=importance,
                    weights=weights, bounds=bounds, bins=bins, slices=slices,
                    interpolation=interpolation, opacity_unit=opacity_unit, fd_step=fd_step)
    return obj(tf.params, gradient=gradient)
