"""What the adjoint of the visibility energy needs on every backend (docs/design.md §4).

Plain numpy, shared by the float64 reference (:mod:`vdtf.reference`) and the GPU path
(:mod:`vdtf.gl`): the weights ``w[b]`` that turn the forward pass's VH into the adjoint sweep
(:func:`adjoint_weights`), the opacity derivative of the optical depth (:func:`dtau_dopacity`,
with its clamp :data:`OPACITY_CLAMP`) and the result record (:class:`VisibilityGradient`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .histogram import VisibilityHistogram

__all__ = ["VisibilityGradient", "AdjointWeights", "adjoint_weights", "dtau_dopacity",
           "OPACITY_CLAMP", "ImageGradient", "image_cotangent", "colormap_matrix", "colormap_vjp"]

#: Largest opacity used in ``∂τ/∂A = r/(1 − A)`` (design §4): keeps the gradient finite at A = 1.
OPACITY_CLAMP = 1.0 - 1e-6


@dataclass
class VisibilityGradient:
    """Value and exact gradient of the importance-weighted visibility (docs/design.md §4).

    Attributes
    ----------
    histogram : VisibilityHistogram
        The forward pass's VH.
    value : float
        ``Σ_b I[b]·VHn[b]`` (normalized) or ``Σ_b I[b]·VH[b]`` (raw). ``E_V = −value``.
    grad_opacity : ndarray, shape (N,)
        ``∂value/∂A[b]``.
    normalized : bool
    info : dict
    """

    histogram: VisibilityHistogram
    value: float
    grad_opacity: np.ndarray
    normalized: bool
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class AdjointWeights:
    """The per-bin weights ``w[b]`` of the adjoint sweep (design §4) and the value they belong to.

    Attributes
    ----------
    value : float
        ``V``: ``Ī = Σ I·VH / S`` (normalized) or ``Σ I·VH`` (raw).
    weights : ndarray, shape (N,)
        ``w[b] = (I[b] − Ī)/S`` (normalized) or ``I[b]`` (raw).
    ibar : float
        ``Ī`` (0 for the raw VH).
    total : float
        ``S = Σ VH`` (1 for the raw VH, where nothing is divided by it).
    visible : bool
        Whether anything is (measurably) visible: ``S > 0`` with a finite ``1/S``.
    """

    value: float
    weights: np.ndarray
    ibar: float
    total: float
    visible: bool

    @property
    def inv_total(self) -> float:
        """``1/S``."""
        return 1.0 / self.total


def adjoint_weights(importance, vh, normalized=True) -> AdjointWeights:
    """The adjoint sweep's weights for the importance-weighted visibility (docs/design.md §4).

    The one place where both backends turn the forward pass's VH into the weights of the
    adjoint pass. With ``S = Σ_b VH[b]`` and ``Ī = Σ_b I[b]·VH[b]/S``, the normalized value
    ``V = Ī = Σ_b I[b]·VHn[b]`` (``E_V = −V``, paper eq. 6) has
    ``∂V/∂c_k = (I[b_k] − Ī)/S``, so one sweep with ``w_k = (I[b_k] − Ī)/S`` gives ``∂V/∂A``;
    the raw value ``Σ_b I[b]·VH[b]`` uses ``w_k = I[b_k]``.

    Parameters
    ----------
    importance : ndarray, shape (N,)
        ``I[b]``.
    vh : ndarray, shape (N,)
        The forward pass's visibility histogram (pixel units).
    normalized : bool

    Returns
    -------
    AdjointWeights
        For the normalized VH with nothing visible, ``visible`` is False, the value 0 and the
        weights 0 (the gradient is then 0).

    Examples
    --------
    >>> import numpy as np
    >>> aw = adjoint_weights(np.array([1.0, 0.0]), np.array([1.0, 3.0]))
    >>> aw.value, aw.weights.tolist()
    (0.25, [0.1875, -0.0625])
    """
    imp = np.asarray(importance, dtype=np.float64)
    vh = np.asarray(vh, dtype=np.float64)
    total = float(vh.sum())
    if normalized:
        if not total > 0.0 or not np.isfinite(1.0 / total):
            return AdjointWeights(0.0, np.zeros_like(imp), 0.0, 1.0, False)
        ibar = float(imp @ vh) / total
        return AdjointWeights(ibar, (imp - ibar) / total, ibar, total, True)
    return AdjointWeights(float(imp @ vh), imp, 0.0, 1.0, total > 0.0)


def dtau_dopacity(opacity):
    """``∂τ/∂A`` per opacity unit, ``1/(1 − A)``, with ``A`` clamped to :data:`OPACITY_CLAMP`.

    A sample's optical depth is ``τ = r·ε = −r·ln(1 − A)``, so ``∂τ/∂A = r/(1 − A)``
    (docs/design.md §4); the clamp keeps it finite at ``A = 1``.
    """
    a = np.asarray(opacity, dtype=np.float64)
    return 1.0 / (1.0 - np.minimum(a, OPACITY_CLAMP))


@dataclass
class ImageGradient:
    """An image and the vector-Jacobian product of ``⟨cotangent, image⟩`` (docs/design.md §4,
    "The image's adjoint").

    Attributes
    ----------
    image : ndarray, shape (H, W, 4)
        The rendered image (premultiplied RGBA, composited over the background if one was
        given), row 0 at the top: what :meth:`render` returns for the same call.
    value : float
        ``⟨cotangent, image⟩``.
    opacity : ndarray, shape (N,) or (Nv, Ng)
        ``∂value/∂A``: per bin of the opacity table.
    colors : ndarray, shape (N, 3) or (Nv, 3)
        ``∂value/∂C``: per bin of the colour table the passes read (over the value axis).
    params : ndarray, shape (P,), or None
        ``∂value/∂θ`` for the transfer function's parameters (:attr:`params`); ``None`` for a
        table.
    colormap : ndarray, shape (M, 3), or None
        ``∂value/∂colormap`` where the colour map is an ``(M, 3)`` array (its entries are
        interpolated to the bins linearly); ``None`` for a named colour map.
    info : dict
        The plan that ran, as a render's ``info``.
    """

    image: np.ndarray
    value: float
    opacity: np.ndarray
    colors: np.ndarray
    params: "np.ndarray | None" = None
    colormap: "np.ndarray | None" = None
    info: dict = field(default_factory=dict)


def image_cotangent(cotangent, size, background=None):
    """The cotangent of an image as the adjoint sweeps read it: per pixel (row 0 at the top,
    flat) the colour part ``G_rgb`` ``(P, 3)`` and ``g_a = G_α − G_rgb·background``, the
    weight of a sample's alpha once the background's ``(1 − alpha)·background`` is counted.

    Parameters
    ----------
    cotangent : array_like, shape (H, W, 4) or (H, W, 3)
        ``∂L/∂image``; an RGB cotangent weighs the colour only (``G_α = 0``).
    size : (int, int)
        The image's ``(W, H)``.
    background : ndarray of shape (3,), optional

    Raises
    ------
    ValueError
        If the shape does not match the image or a value is not finite.
    TypeError
        If it is not an array of real numbers.
    """
    from .validation import real_array

    w, h = size
    g = real_array(cotangent, "cotangent", what="an (H, W, 4) or (H, W, 3) array of numbers",
                   finite=False)
    if g.ndim != 3 or g.shape[:2] != (h, w) or g.shape[2] not in (3, 4):
        raise ValueError(f"cotangent must have the image's shape (H, W, 4) = ({h}, {w}, 4) "
                         f"(or (H, W, 3) for the colour only), got {g.shape}")
    if not np.all(np.isfinite(g)):
        bad = int(np.count_nonzero(~np.isfinite(g)))
        raise ValueError(f"cotangent must be finite; {bad} entries are NaN or ±inf")
    g = g.reshape(h * w, g.shape[2]).astype(np.float64)
    rgb = g[:, :3]
    ga = g[:, 3].copy() if g.shape[1] == 4 else np.zeros(h * w)
    if background is not None:
        ga -= rgb @ np.asarray(background, dtype=np.float64)
    return rgb, ga


def colormap_matrix(colormap, bins):
    """``W`` of ``colormap_table(colormap, bins) = W @ colormap`` for an ``(M, 3)`` array
    colour map (linear interpolation between the entries' centres, constant beyond the first
    and last): ``(N, M)``, dense (see :func:`colormap_vjp` for the product alone)."""
    m = np.asarray(colormap).shape[0]
    n = int(bins)
    out = np.zeros((n, m))
    j, t = _interp_weights(m, n)
    np.add.at(out, (np.arange(n), j), 1.0 - t)
    np.add.at(out, (np.arange(n), np.minimum(j + 1, m - 1)), t)
    return out


def colormap_vjp(colormap, grad_table):
    """``W.T @ grad_table`` of :func:`colormap_matrix` without making ``W``: the gradient of an
    ``(M, 3)`` colour map from that of its table over ``N`` bins, ``(N, 3)``."""
    m = np.asarray(colormap).shape[0]
    g = np.asarray(grad_table, dtype=np.float64)
    j, t = _interp_weights(m, g.shape[0])
    out = np.zeros((m, g.shape[1]))
    np.add.at(out, j, (1.0 - t)[:, None] * g)
    np.add.at(out, np.minimum(j + 1, m - 1), t[:, None] * g)
    return out


def _interp_weights(m, n):
    """Entry ``j`` and weight ``t`` of entry ``j + 1`` for each of ``n`` bin centres
    interpolated between ``m`` entries at their centres (as ``colormap_table``)."""
    x = (np.arange(n) + 0.5) / n
    if m == 1:
        return np.zeros(n, dtype=np.int64), np.zeros(n)
    s = (np.arange(m) + 0.5) / m
    j = np.clip(np.searchsorted(s, x, side="right") - 1, 0, m - 2)
    t = np.clip((x - s[j]) / (s[j + 1] - s[j]), 0.0, 1.0)
    return j, t
