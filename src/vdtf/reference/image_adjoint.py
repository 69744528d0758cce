"""The reference's image adjoint: the vector-Jacobian product of ``⟨G, image⟩`` with respect to
the opacity and colour tables, by one forward and one adjoint sweep (docs/design.md §4, "The
image's adjoint"); the float64 oracle of :meth:`vdtf.Renderer.render_gradient`.

Along one ray the image is ``rgb = Σ_k c_k·s_k·C[b_k]`` and ``alpha = Σ_k c_k``, with
``c_k = T_k·α_k`` and ``s_k`` the sample's shading factor (1 unshaded); over a background
``rgb += (1 − alpha)·bg``. So ``⟨G, image⟩`` per pixel is ``Σ_k w_k·c_k`` plus a constant, with
the per-sample weight ``w_k = g_a + G_rgb·s_k·C[b_k]`` (``g_a = G_α − G_rgb·bg``,
:func:`vdtf.adjoint.image_cotangent`): the visibility's adjoint with weights per sample instead
of per bin, ``∂L/∂τ_k = w_k·T_{k+1} − (L − P_k)``. The colour table enters linearly:
``∂L/∂C[b] = Σ_{k: b_k = b} c_k·s_k·G_rgb``.
"""

from __future__ import annotations

import time

import numpy as np

from ..adjoint import dtau_dopacity, image_cotangent
from ..sampling import check_background, check_flag, check_min_transmittance, resolve_colormap
from ..shading import shading_factor
from .forward import _forward, _info, _setup
from .geometry import _interpolate, _stream
from .voxels import voxel_reader

__all__ = ["render_gradient"]


def render_gradient(volume, tf, camera, cotangent, *, slices=256, colormap=None, bins=256,
                    interpolation="linear", opacity_unit=None, background=None, shading=False,
                    min_transmittance=1e-6, integration="sampled", substeps=1):
    """The image of :func:`vdtf.reference.render` and ``∂⟨cotangent, image⟩`` with respect to
    the opacity table ``A`` and the colour table ``C`` the sweep reads.

    Parameters
    ----------
    volume, tf, camera, slices, colormap, bins, interpolation, opacity_unit, background,
    shading, min_transmittance, integration, substeps
        As :func:`vdtf.reference.render` (``bins`` a pair or ``tf`` 2D: the 2D render of
        :func:`vdtf.reference.render_2d`, sampled integration only).
    cotangent : array_like, shape (H, W, 4) or (H, W, 3), or callable
        ``G = ∂L/∂image`` (RGB only: the colour), or a function of the image (float64
        ``(H, W, 4)``) that returns it (a loss's gradient at the image it is about to get).

    Returns
    -------
    (image, value, grad_opacity, grad_colors, info)
        ``image`` float64 ``(H, W, 4)``; ``value = ⟨G, image⟩``; ``grad_opacity`` ``(N,)`` or
        ``(Nv, Ng)``; ``grad_colors`` ``(N, 3)`` or ``(Nv, 3)`` (the colour table over the
        value axis); ``info`` the plan's record.
    """
    from ..transfer import colormap_table

    shading = check_flag(shading, "shading")
    stop = check_min_transmittance(min_transmittance)
    bg = None if background is None else check_background(background)
    two_d = isinstance(bins, tuple) or getattr(tf, "ndim", 1) == 2
    if two_d:
        from .twod import _setup_2d, samples_2d

        bins2d, prep = _setup_2d(volume, tf, camera, bins, slices, interpolation, opacity_unit)
        nv, ng = bins2d
        plan, a, ext = prep.plan, prep.opacity, prep.extinction
        table = colormap_table(resolve_colormap(colormap, tf), nv)
        colours = np.repeat(table[:, None, :], ng, axis=1).reshape(nv * ng, 3)
        nbins = nv * ng

        def stream():
            return samples_2d(volume, plan, bins2d, interpolation, geometry=True)
    else:
        nbins, plan, a, ext, prep = _setup(volume, tf, camera, bins, slices, interpolation,
                                           opacity_unit, None, integration, substeps)
        colours = colormap_table(resolve_colormap(colormap, tf), nbins)

        def stream():
            return _stream(volume, plan, nbins, interpolation, prep, geometry=True)

    w, h = plan.camera.size
    grad_field = voxel_reader(volume, "gradient") if shading else None
    t0 = time.perf_counter()
    if callable(cotangent):  # the image first (one sweep more), then the cotangent at it
        _, alpha, rgb, _, _ = _forward(volume, plan, nbins, interpolation, ext,
                                       colours=colours, shading=shading,
                                       min_transmittance=stop, stream=stream())
        cotangent = cotangent(_compose(rgb, alpha, (w, h), bg))
    g_rgb, g_a = image_cotangent(cotangent, (w, h), bg)

    def weighted(item, T):
        """The item (after early termination) with each sample's shading and weight."""
        if stop > 0.0 and item[0].size:
            go = T[item[0]] > stop
            item = tuple(x[go] for x in item)
        pix, b = item[0], item[1]
        if shading and pix.size:
            s = shading_factor(_interpolate(volume, item[3], interpolation, grad_field),
                               -item[4])
        else:
            s = np.ones(pix.size)
        sc = s[:, None] * colours[b]
        wk = g_a[pix] + np.einsum("ij,ij->i", g_rgb[pix], sc)
        return item, s, sc, wk

    # forward: the image and L = Σ w_k c_k per pixel
    npix = w * h
    T = np.ones(npix)
    alpha = np.zeros(npix)
    rgb = np.zeros((npix, 3))
    big_l = np.zeros(npix)
    count = 0
    for item in stream():
        item, _, sc, wk = weighted(item, T)
        pix, b, r = item[:3]
        if pix.size == 0:
            continue
        count += pix.size
        e = ext[b] * r
        c = T[pix] * -np.expm1(-e)
        T[pix] *= np.exp(-e)
        alpha[pix] += c
        rgb[pix] += c[:, None] * sc
        big_l[pix] += wk * c
    # adjoint: ∂L/∂τ_k = w_k T_{k+1} − (L − P_k); the colour table linearly
    dtau = dtau_dopacity(a)
    T = np.ones(npix)
    P = np.zeros(npix)
    g_op = np.zeros(nbins)
    g_col = np.zeros((nbins, 3))
    for item in stream():
        item, s, _, wk = weighted(item, T)
        pix, b, r = item[:3]
        if pix.size == 0:
            continue
        e = ext[b] * r
        tk = T[pix]
        c = tk * -np.expm1(-e)
        P[pix] += wk * c
        tn = tk * np.exp(-e)
        T[pix] = tn
        g_tau = wk * tn - (big_l[pix] - P[pix])
        g_op += np.bincount(b, weights=g_tau * r * dtau[b], minlength=nbins)
        cs = (c * s)[:, None] * g_rgb[pix]
        for ch in range(3):
            g_col[:, ch] += np.bincount(b, weights=cs[:, ch], minlength=nbins)
    img = _compose(rgb, alpha, (w, h), bg)
    g = np.asarray(cotangent, dtype=np.float64)
    value = float((g * img[..., :g.shape[2]]).sum())
    info = _info(prep, count, time.perf_counter() - t0)
    if two_d:
        info["bins"] = (nv, ng)
        return img, value, g_op.reshape(nv, ng), g_col.reshape(nv, ng, 3).sum(axis=1), info
    return img, value, g_op, g_col, info



def _compose(rgb, alpha, size, bg):
    """The ``(H, W, 4)`` image of a sweep's ``rgb`` and ``alpha``, over ``bg`` if given."""
    w, h = size
    img = np.concatenate([rgb, alpha[:, None]], axis=1).reshape(h, w, 4)
    if bg is not None:
        img[..., :3] += (1.0 - img[..., 3:4]) * bg
    return img
