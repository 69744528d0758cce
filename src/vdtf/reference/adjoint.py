"""The reference's gradient of the importance-weighted visibility by the adjoint sweep
(docs/design.md §4); the weights and the opacity derivative come from :mod:`vdtf.adjoint`."""

from __future__ import annotations

import time

import numpy as np

from ..adjoint import VisibilityGradient, adjoint_weights, dtau_dopacity
from ..histogram import VisibilityHistogram
from ..sampling import bin_table, check_flag
from .forward import _forward, _info, _pixels, _setup
from .geometry import _stream

__all__ = ["visibility_gradient"]

def visibility_gradient(volume, tf, camera, importance, *, normalized=True, bins=256,
                        slices=256, interpolation="linear", opacity_unit=None, region=None,
                        integration="sampled", substeps=1):
    """``V = Σ_b I[b]·VH[b]`` (normalized or raw) and ``∂V/∂A`` by one adjoint sweep.

    Parameters
    ----------
    volume, tf, camera, bins, slices, interpolation, opacity_unit
        As :func:`visibility_histogram`.
    importance : TransferFunction or array_like of shape (bins,)
        The importance ``I`` (paper §4.1); ``E_V = −V`` with the normalized VH.
    normalized : bool
        Use the normalized VH (``VH/Σ VH``, the paper's E_V) or the raw VH.
    region : (x0, y0, x1, y1) or ndarray of bool, optional
        The value and gradient of the region's VH only, as in :func:`visibility_histogram`.
    integration : {"sampled", "preintegrated", "quadratic"}
        ``"sampled"`` (default, the paper's method): point samples on the slice planes.
        ``"preintegrated"``: the exact integral through the bin table of a value taken
        piecewise linear between voxel planes and slab boundaries (:func:`segments`).
        ``"quadratic"``: the same for a value quadratic along each piece, through its ends
        and its middle (one interpolation more a piece, far more accurate).
    substeps : int
        With ``"preintegrated"`` or ``"quadratic"``, equal pieces per segment (>= 1).

    Returns
    -------
    VisibilityGradient

    Notes
    -----
    Along one ray with weights ``w_k`` (``I[b_k]`` raw, ``(I[b_k] − Ī)/S`` normalized, where
    ``S = Σ VH`` and ``Ī = Σ I·VH/S``), ``L = Σ_k w_k·c_k`` and ``P_k = Σ_{i≤k} w_i·c_i``:
    ``∂L/∂τ_k = w_k·T_{k+1} − (L − P_k)``, with ``τ_k = −ln(1 − α_k)`` and
    ``∂τ_k/∂A[b] = r_k/(1 − A[b])``. ``A`` is clamped to :data:`OPACITY_CLAMP` in that
    denominator only, so the forward value is exact and the gradient finite at ``A = 1``.
    When nothing is visible (``S = 0``) the normalized value and gradient are 0.
    """
    bins, plan, a, ext, prep = _setup(volume, tf, camera, bins, slices, interpolation,
                                      opacity_unit, region, integration, substeps)
    imp = bin_table(importance, bins, "importance")
    normalized = check_flag(normalized, "normalized")
    pixels = _pixels(prep)
    t0 = time.perf_counter()
    vh, alpha, _, li, count = _forward(volume, plan, bins, interpolation, ext, weights=imp,
                                       pixels=pixels, prep=prep)
    hist = VisibilityHistogram(vh, volume.value_range, method="reference", tf=tf, volume=volume,
                               info=_info(prep, count, time.perf_counter() - t0))
    aw = adjoint_weights(imp, vh, normalized)
    if not aw.visible and normalized:  # nothing (measurably) visible
        return VisibilityGradient(hist, 0.0, np.zeros(bins), True, {"visible": False})
    w = aw.weights
    value = aw.value
    big_l = (li - aw.ibar * alpha) / aw.total if normalized else li
    grad = _adjoint_sweep(_stream(volume, plan, bins, interpolation, prep, pixels=pixels),
                          ext, w, big_l, dtau_dopacity(a), plan.camera.size, bins)
    return VisibilityGradient(hist, value, grad, normalized, {"visible": aw.visible,
                                                             "importance_mean": value})


def _adjoint_sweep(stream, ext, w, big_l, dtau_da, size, bins):
    """``∂L/∂A[b]`` by one front-to-back sweep over ``stream`` (design §4).

    ``∂L/∂τ_k = w_k·T_{k+1} − (L − P_k)`` per sample, scattered into its bin with
    ``∂τ_k/∂A[b] = r_k·dtau_da[b]``; ``big_l`` is ``L`` per pixel from the forward pass.
    """
    w_px, h_px = size
    T = np.ones(w_px * h_px)
    P = np.zeros(w_px * h_px)
    grad = np.zeros(bins)
    for pix, b, r in stream:
        if pix.size == 0:
            continue
        e = ext[b] * r
        tk = T[pix]
        wk = w[b]
        P[pix] += wk * (tk * -np.expm1(-e))
        tn = tk * np.exp(-e)
        T[pix] = tn
        g_tau = wk * tn - (big_l[pix] - P[pix])
        grad += np.bincount(b, weights=g_tau * r * dtau_da[b], minlength=bins)
    return grad
