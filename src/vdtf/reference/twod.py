"""2D: value × gradient magnitude (Correa & Ma, TVCG 2011) on the reference."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..adjoint import VisibilityGradient, adjoint_weights, dtau_dopacity
from ..sampling import (check_background, check_flag, check_min_transmittance, info_record,
                        prepare, resolve_colormap)
from .adjoint import _adjoint_sweep
from .forward import DESCRIPTION, _forward, _pixels, visibility_histogram  # noqa: F401 (doctest)
from .geometry import _interpolate, samples
from .voxels import brick_count, voxel_reader

__all__ = ["visibility_histogram_2d", "visibility_gradient_2d", "render_2d", "samples_2d",
           "gradient_bins"]

def gradient_bins(volume, c, interpolation, bins_g, field=None):
    """The gradient-magnitude bins of samples at voxel coordinates ``c`` ``(M, 3)``.

    The normalized magnitude ``g'`` (:meth:`vdtf.Volume.normalize_gradient` of the voxels'
    :attr:`~vdtf.Volume.gradient_magnitude`) is interpolated with the same weights as the
    value (trilinear or nearest), and binned as a value is (docs/design.md §2):
    ``c = min(floor(g'·Ng), Ng − 1)``; a voxel's ``g' = q/65535`` (16 bits,
    :data:`vdtf.volume.GRADIENT_LEVELS`), so with nearest interpolation the bin is computed in
    integers, ``min(q·Ng // 65535, Ng − 1)``, exact on the bin edges (as on the GPU).
    """
    from ..volume import GRADIENT_LEVELS

    gn = voxel_reader(volume, "gradmag") if field is None else field
    g = _interpolate(volume, c, interpolation, gn)
    if interpolation == "nearest":
        # a voxel's g' is q/GRADIENT_LEVELS exactly: its bin in integers, exact on the edges
        q = np.rint(g * GRADIENT_LEVELS).astype(np.int64)
        return np.minimum(q * bins_g // GRADIENT_LEVELS, bins_g - 1)
    x = np.clip(g * bins_g, 0.0, bins_g)
    return np.minimum(np.floor(x).astype(np.int64), bins_g - 1)


def samples_2d(volume, plan, bins, interpolation="linear", *, pixels=None, geometry=False):
    """:func:`samples` with each sample's flat 2D bin ``b·Ng + c`` (value bin ``b``, gradient
    bin ``c``, :func:`gradient_bins`) in place of its value bin; ``bins = (Nv, Ng)``. With
    ``geometry`` each item also holds the samples' voxel coordinates and ray directions (as
    :func:`samples`)."""
    nv, ng = bins
    gn = voxel_reader(volume, "gradmag")
    for pix, b, r, c, d in samples(volume, plan, nv, interpolation, geometry=True,
                                   pixels=pixels):
        if pix.size == 0:
            yield (pix, b, r, c, d) if geometry else (pix, b, r)
            continue
        b2 = b * ng + gradient_bins(volume, c, interpolation, ng, gn)
        yield (pix, b2, r, c, d) if geometry else (pix, b2, r)


def _setup_2d(volume, tf, camera, bins, slices, interpolation, opacity_unit, region=None):
    """``(bins2d, Preparation over the flattened table)``: the flat opacity ``A[b·Ng + c]``."""
    from ..transfer2d import opacity_table_2d
    from ..validation import check_bins_2d
    from ..volume import Volume

    if not isinstance(volume, Volume):
        raise TypeError(f"volume must be a vdtf.Volume, got {type(volume).__name__}")
    nv, ng = check_bins_2d(bins)
    table = opacity_table_2d(tf, (nv, ng))
    prep = prepare(volume, table.ravel(), camera, bins=nv * ng, slices=slices,
                   interpolation=interpolation, opacity_unit=opacity_unit, region=region)
    return (nv, ng), replace(prep, bins_2d=(nv, ng))


def _forward_2d(volume, prep, bins2d, weights=None, colours=None, min_transmittance=0.0,
                shading=False):
    """:func:`~vdtf.reference.forward._forward` over the 2D samples (flat bins ``b·Ng + c``):
    ``(vh, alpha, rgb, count)`` with ``colours``, else ``(vh, alpha, weighted sum, count)``."""
    stream = samples_2d(volume, prep.plan, bins2d, prep.interpolation, pixels=_pixels(prep),
                        geometry=shading)
    vh, alpha, rgb, lw, count = _forward(volume, prep.plan, prep.bins, prep.interpolation,
                                         prep.extinction, colours=colours, weights=weights,
                                         shading=shading, min_transmittance=min_transmittance,
                                         stream=stream)
    return (vh, alpha, rgb, count) if colours is not None else (vh, alpha, lw, count)


def render_2d(volume, tf, camera, *, bins=(256, 64), slices=256, colormap=None,
              interpolation="linear", opacity_unit=None, background=None, min_transmittance=1e-6,
              shading=False):
    """Render ``volume`` under a 2D transfer function; float64 ``(H, W, 4)`` premultiplied RGBA,
    row 0 at the top.

    As :func:`render`, with each sample classified by its value and gradient magnitude
    (:func:`samples_2d`): ``alpha = Σ_k c_k`` (so ``alpha.sum()`` is the total of
    :func:`visibility_histogram_2d` with ``min_transmittance=0``) and ``rgb = Σ_k c_k·C[b_k]``
    with ``C`` the transfer function's colour over the value axis
    (:meth:`vdtf.transfer2d.TransferFunction2D.colors`; ``colormap`` overrides it).
    ``shading`` scales each sample's colour by :func:`shading_factor` as in :func:`render`.
    """
    from ..transfer import colormap_table

    bins2d, prep = _setup_2d(volume, tf, camera, bins, slices, interpolation, opacity_unit)
    nv, ng = bins2d
    cmap = resolve_colormap(colormap, tf)
    colours = np.repeat(colormap_table(cmap, nv)[:, None, :], ng, axis=1).reshape(nv * ng, 3)
    stop = check_min_transmittance(min_transmittance)
    _, alpha, rgb, _ = _forward_2d(volume, prep, bins2d, colours=colours, min_transmittance=stop,
                                   shading=check_flag(shading, "shading"))
    w, h = prep.plan.camera.size
    img = np.concatenate([rgb, alpha[:, None]], axis=1).reshape(h, w, 4)
    if background is not None:
        img[..., :3] += (1.0 - img[..., 3:4]) * check_background(background)
    return img


def _info_2d(prep, bins2d, count, seconds, method="reference", renderer=DESCRIPTION):
    info = info_record(prep, method=method, renderer=renderer, seconds=seconds, samples=count)
    info["bins"] = tuple(bins2d)
    info["bricks"] = brick_count(prep.volume)
    return info


def visibility_histogram_2d(volume, tf, camera, *, bins=(256, 64), slices=256,
                            interpolation="linear", opacity_unit=None, method=None, region=None):
    """The 2D visibility histogram over (value, gradient magnitude) (TVCG 2011).

    Each sample's visibility ``c_k = T_k·α_k`` (paper eq. 4) goes to the bin of its value and
    of its gradient magnitude (:func:`gradient_bins`); the samples, their opacity and their
    compositing are those of :func:`visibility_histogram`, with ``A[b, c]`` the 2D table.

    Parameters
    ----------
    volume : Volume
    tf : TransferFunction2D, TransferFunction or array_like
        A 2D transfer function, a 1D one (broadcast along the gradient axis) or an opacity
        table of shape ``(Nv, Ng)`` (:func:`vdtf.transfer2d.opacity_table_2d`).
    camera : Camera
    bins : (int, int)
        ``(Nv, Ng)`` (:func:`vdtf.validation.check_bins_2d`).
    slices, interpolation, opacity_unit, method, region
        As :func:`visibility_histogram`.

    Returns
    -------
    VisibilityHistogram2D
        ``values.sum()`` is the summed alpha of the image; under a 1D transfer function
        ``marginal()`` is :func:`visibility_histogram` of the same call.

    Examples
    --------
    >>> import vdtf
    >>> vol = vdtf.datasets.box((8, 8, 8), value=1.0)
    >>> tf = vdtf.GaussianMixture([1.0], [0.1], [0.5])
    >>> cam = vdtf.Camera.orbit(0, 0, projection="orthographic", size=(16, 16))
    >>> vh2 = visibility_histogram_2d(vol, tf, cam, bins=(8, 4), slices=32)
    >>> vh1 = visibility_histogram(vol, tf, cam, bins=8, slices=32)
    >>> bool(abs(vh2.marginal().values - vh1.values).max() < 1e-12)
    True
    """
    from ..histogram2d import VisibilityHistogram2D

    if method is not None and not isinstance(method, str):
        raise TypeError(f"method must be None or 'reference' (a string), got {method!r}")
    if not (method is None or method == "reference"):
        raise ValueError(f"the reference has only method='reference', got {method!r}")
    bins2d, prep = _setup_2d(volume, tf, camera, bins, slices, interpolation, opacity_unit,
                             region)
    t0 = time.perf_counter()
    vh, _, _, count = _forward_2d(volume, prep, bins2d)
    return VisibilityHistogram2D(vh.reshape(bins2d), volume.value_range, volume.gradient_range,
                                 method="reference", tf=tf, volume=volume,
                                 info=_info_2d(prep, bins2d, count, time.perf_counter() - t0))


def visibility_gradient_2d(volume, tf, camera, importance, *, normalized=True, bins=(256, 64),
                           slices=256, interpolation="linear", opacity_unit=None, region=None):
    """:func:`visibility_gradient` over the 2D bins: ``V = Σ I[b, c]·VH[b, c]`` (normalized or
    raw) and ``∂V/∂A[b, c]`` by one adjoint sweep (docs/design.md §4, with the flat bins
    ``b·Ng + c``).

    Parameters
    ----------
    importance : TransferFunction2D, TransferFunction or array_like of shape (Nv, Ng)
        ``I`` (a 1D one broadcast along the gradient axis).
    volume, tf, camera, bins, slices, interpolation, opacity_unit, region
        As :func:`visibility_histogram_2d`.

    Returns
    -------
    VisibilityGradient
        ``histogram`` a :class:`~vdtf.histogram2d.VisibilityHistogram2D`, ``grad_opacity``
        of shape ``(Nv, Ng)``.
    """
    from ..histogram2d import VisibilityHistogram2D
    from ..transfer2d import table_2d

    bins2d, prep = _setup_2d(volume, tf, camera, bins, slices, interpolation, opacity_unit,
                             region)
    imp = table_2d(importance, bins2d, "importance").ravel()
    normalized = check_flag(normalized, "normalized")
    n = prep.bins
    t0 = time.perf_counter()
    vh, alpha, li, count = _forward_2d(volume, prep, bins2d, weights=imp)
    hist = VisibilityHistogram2D(vh.reshape(bins2d), volume.value_range, volume.gradient_range,
                                 method="reference", tf=tf, volume=volume,
                                 info=_info_2d(prep, bins2d, count, time.perf_counter() - t0))
    aw = adjoint_weights(imp, vh, normalized)
    if not aw.visible and normalized:
        return VisibilityGradient(hist, 0.0, np.zeros(bins2d), True, {"visible": False})
    w = aw.weights
    big_l = (li - aw.ibar * alpha) / aw.total if normalized else li
    stream = samples_2d(volume, prep.plan, bins2d, prep.interpolation, pixels=_pixels(prep))
    grad = _adjoint_sweep(stream, prep.extinction, w, big_l, dtau_dopacity(prep.opacity),
                          prep.plan.camera.size, n)
    return VisibilityGradient(hist, aw.value, grad.reshape(bins2d), normalized,
                              {"visible": aw.visible, "importance_mean": aw.value})


def transmittance_2d(volume, tf, camera, *, bins=(256, 64), slices=256, interpolation="linear",
                     opacity_unit=None):
    """The final transmittance of every pixel under a 2D transfer function, float64
    ``(H, W)``: ``1 − alpha`` of :func:`render_2d` with ``min_transmittance=0``."""
    bins2d, prep = _setup_2d(volume, tf, camera, bins, slices, interpolation, opacity_unit)
    _, alpha, _, _ = _forward_2d(volume, prep, bins2d)
    w, h = prep.plan.camera.size
    return (1.0 - alpha).reshape(h, w)


__all__ += ["transmittance_2d"]
