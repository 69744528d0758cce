"""The reference's forward sweep: the visibility histogram, the image and the transmittance."""

from __future__ import annotations

import time

import numpy as np

from ..histogram import VisibilityHistogram
from ..sampling import (check_background, check_flag, check_min_transmittance, info_record,
                        prepare, resolve_colormap)
from .geometry import _interpolate, _stream
from .voxels import brick_count, voxel_reader
from ..shading import shading_factor

__all__ = ["render", "visibility_histogram", "transmittance", "DESCRIPTION"]

#: The ``description`` of the reference backend.
DESCRIPTION = "reference (numpy)"


def _setup(volume, tf, camera, bins, slices, interpolation, opacity_unit, region=None,
           integration="sampled", substeps=1):
    prep = prepare(volume, tf, camera, bins=bins, slices=slices, interpolation=interpolation,
                   opacity_unit=opacity_unit, region=region, integration=integration,
                   substeps=substeps)
    return prep.bins, prep.plan, prep.opacity, prep.extinction, prep


def _pixels(prep):
    """The flat pixel indices of the call's region, ``None`` for the whole image."""
    return None if prep.region is None else prep.region.pixels(prep.size)


def _forward(volume, plan, bins, interpolation, ext, colours=None, weights=None,
             shading=False, min_transmittance=0.0, pixels=None, prep=None, stream=None):
    """One front-to-back sweep: VH, per-pixel alpha, optional colour and weighted sum.

    ``stream`` replaces the samples or pieces of :func:`_stream` (the 2D functions pass
    theirs, with flat 2D bins); with ``shading`` its items carry the geometry."""
    w, h = plan.camera.size
    npix = w * h
    T = np.ones(npix)
    alpha = np.zeros(npix)
    vh = np.zeros(bins)
    rgb = np.zeros((npix, 3)) if colours is not None else None
    lw = np.zeros(npix) if weights is not None else None
    count = 0
    grad = voxel_reader(volume, "gradient") if shading else None
    if stream is None:
        stream = _stream(volume, plan, bins, interpolation, prep, geometry=shading,
                         pixels=pixels)
    for item in stream:
        pix, b, r = item[:3]
        if min_transmittance > 0.0 and pix.size:
            go = T[pix] > min_transmittance  # early ray termination (image passes only)
            item = tuple(x[go] for x in item)
            pix, b, r = item[:3]
        if pix.size == 0:
            continue
        count += pix.size
        e = ext[b] * r
        c = T[pix] * -np.expm1(-e)
        T[pix] *= np.exp(-e)
        alpha[pix] += c
        vh += np.bincount(b, weights=c, minlength=bins)
        if rgb is not None:
            if shading:
                c_rgb = c * shading_factor(_interpolate(volume, item[3], interpolation, grad),
                                           -item[4])
            else:
                c_rgb = c
            rgb[pix] += c_rgb[:, None] * colours[b]
        if lw is not None:
            lw[pix] += weights[b] * c
    return vh, alpha, rgb, lw, count


def _info(prep, count, seconds):
    info = info_record(prep, method="reference", renderer=DESCRIPTION, seconds=seconds,
                       samples=count)
    info["bricks"] = brick_count(prep.volume)
    return info


def visibility_histogram(volume, tf, camera, *, bins=256, slices=256, interpolation="linear",
                         opacity_unit=None, method=None, region=None, integration="sampled",
                         substeps=1):
    """The visibility histogram of ``volume`` under ``tf`` seen by ``camera`` (paper eq. 4).

    Parameters
    ----------
    volume : Volume
    tf : TransferFunction or array_like of shape (bins,)
        Opacity transfer function (or the opacity table ``A`` itself).
    camera : Camera
    bins : int
        Number of histogram bins ``N`` (>= 2).
    slices : int
        Number of view-aligned slices (>= 1).
    interpolation : {"linear", "nearest"}
    opacity_unit : float, optional
        Opacity unit distance ``u`` (default: smallest voxel spacing).
    method : None or "reference"
        Accepted so that calls can be swapped with :meth:`vdtf.Renderer.visibility_histogram`.
    region : (x0, y0, x1, y1) or ndarray of bool, shape (H, W), optional
        Measure only these pixels (a *region VH*): a half-open pixel rectangle, columns
        ``x0 .. x1 − 1`` and rows ``y0 .. y1 − 1`` with row 0 at the top of the image
        :func:`render` returns (``img[y0:y1, x0:x1]``), or a boolean mask shaped like the
        image. Rays of other pixels are not sampled. The VHs of a partition of the image sum
        to the whole image's VH. See :func:`vdtf.sampling.check_region`.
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
    VisibilityHistogram
        float64 ``values`` in pixel units: ``values.sum()`` is the summed alpha of
        :func:`render` for the same inputs.

    Notes
    -----
    ``VH[b] = Σ_pixels Σ_{k: b_k = b} T_k·α_k`` (paper eq. 2 discretized as eq. 4).

    Examples
    --------
    >>> import vdtf
    >>> vol = vdtf.datasets.box((8, 8, 8), value=1.0)
    >>> tf = vdtf.GaussianMixture([1.0], [0.1], [0.5])
    >>> cam = vdtf.Camera.orbit(0, 0, projection="orthographic", size=(16, 16))
    >>> vh = visibility_histogram(vol, tf, cam, bins=8, slices=32)
    >>> bool(vh.values[-1] > 0 and vh.values[0] == 0)
    True
    """
    if method is not None and not isinstance(method, str):
        raise TypeError(f"method must be None or 'reference' (a string), got {method!r}")
    if not (method is None or method == "reference"):
        raise ValueError(f"the reference has only method='reference', got {method!r}")
    bins, plan, _, ext, prep = _setup(volume, tf, camera, bins, slices, interpolation,
                                      opacity_unit, region, integration, substeps)
    t0 = time.perf_counter()
    vh, _, _, _, count = _forward(volume, plan, bins, interpolation, ext,
                                  pixels=_pixels(prep), prep=prep)
    return VisibilityHistogram(vh, volume.value_range, method="reference", tf=tf, volume=volume,
                               info=_info(prep, count, time.perf_counter() - t0))


def render(volume, tf, camera, *, slices=256, colormap=None, bins=256, interpolation="linear",
           opacity_unit=None, background=None, shading=False, min_transmittance=1e-6,
           integration="sampled", substeps=1):
    """Render ``volume`` front to back; float64 ``(H, W, 4)`` premultiplied RGBA.

    Row 0 is the top of the image. ``rgb = Σ_k c_k·C[b_k]`` and ``alpha = Σ_k c_k`` with
    ``c_k = T_k·α_k`` (docs/design.md §2), so ``alpha.sum()`` equals the VH's total. With a
    ``background`` colour ``(r, g, b)`` the image is composited over it
    (``rgb += (1 − alpha)·background``; alpha is unchanged).

    Parameters
    ----------
    volume, tf, camera, slices, bins, interpolation, opacity_unit
        As :func:`visibility_histogram`.
    colormap : str or array_like, optional
        Colour map name or ``(M, 3)`` array; default: the TF's own ``colormap`` or
        ``"viridis"``.
    background : sequence of 3 floats, optional
    shading : bool
        Headlight gradient shading of the colour (never of the opacity, so the VH is
        unchanged): each sample's colour is scaled by :func:`shading_factor` of the
        interpolated :func:`gradient_field`.
    min_transmittance : float
        Early ray termination: a ray stops once its transmittance is at most this, so each
        pixel's alpha falls short of the full sum by at most ``min_transmittance``
        (0: composite every sample; histograms never stop early).
    integration : {"sampled", "preintegrated", "quadratic"}
        ``"sampled"`` (default, the paper's method): point samples on the slice planes.
        ``"preintegrated"``: the exact integral through the bin table of a value taken
        piecewise linear between voxel planes and slab boundaries (:func:`segments`).
        ``"quadratic"``: the same for a value quadratic along each piece, through its ends
        and its middle (one interpolation more a piece, far more accurate).
    substeps : int
        With ``"preintegrated"`` or ``"quadratic"``, equal pieces per segment (>= 1).
    """
    from ..transfer import colormap_table

    bins, plan, _, ext, prep = _setup(volume, tf, camera, bins, slices, interpolation,
                                      opacity_unit, None, integration, substeps)
    colours = colormap_table(resolve_colormap(colormap, tf), bins)
    stop = check_min_transmittance(min_transmittance)
    _, alpha, rgb, _, _ = _forward(volume, plan, bins, interpolation, ext, colours=colours,
                                   shading=check_flag(shading, "shading"), min_transmittance=stop,
                                   prep=prep)
    w, h = plan.camera.size
    img = np.concatenate([rgb, alpha[:, None]], axis=1).reshape(h, w, 4)
    if background is not None:
        img[..., :3] += (1.0 - img[..., 3:4]) * check_background(background)
    return img


def transmittance(volume, tf, camera, *, slices=256, bins=256, interpolation="linear",
                  opacity_unit=None, integration="sampled", substeps=1):
    """The final transmittance ``T`` of every pixel, float64 ``(H, W)``, row 0 at the top.

    ``T = Π_k (1 − α_k) = 1 − alpha`` of :func:`render` with ``min_transmittance=0``: only
    sampling, classification and compositing (the lower bound of any histogram pass).
    ``integration`` and ``substeps`` as :func:`visibility_histogram`.
    """
    bins, plan, _, ext, prep = _setup(volume, tf, camera, bins, slices, interpolation,
                                      opacity_unit, None, integration, substeps)
    w, h = plan.camera.size
    T = np.ones(w * h)
    for pix, b, r in _stream(volume, plan, bins, interpolation, prep):
        if pix.size:
            T[pix] *= np.exp(-ext[b] * r)
    return T.reshape(h, w)
