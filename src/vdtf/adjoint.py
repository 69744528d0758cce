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
           "OPACITY_CLAMP"]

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
