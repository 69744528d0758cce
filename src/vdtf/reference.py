"""The float64 numpy reference renderer: the oracle for every GPU result.

It follows docs/design.md §2 literally and simply, one slice at a time, vectorized over pixels:

* samples from :func:`vdtf.sampling.plan_slices` (view-aligned planes, pixel-centre rays, only
  samples inside the box);
* trilinear (``"linear"``) or ``"nearest"`` interpolation with clamp to edge, in the data's own
  units; NaN voxels make a sample empty, ±inf voxels count as the ends of the value range;
* classification ``b = min(floor(v'·N), N − 1)``, ``α = 1 − (1 − A[b])^(Δs/(u·cos θ))``;
* front-to-back compositing: ``c_k = T_k·α_k`` goes to bin ``b_k`` (paper eq. 4), and
  ``T_{k+1} = T_k·(1 − α_k)``.

The same loop gives the image (:func:`render`), the visibility histogram
(:func:`visibility_histogram`) and the exact gradient of the visibility energy by the adjoint
sweep of docs/design.md §4 (:func:`visibility_gradient`). Nothing here knows of OpenGL.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from .histogram import VisibilityHistogram
from .sampling import (bin_table, check_background, check_flag, check_min_transmittance,
                       check_skip_threshold, info_record, is_preintegrated, prepare,
                       resolve_colormap)

#: Headlight shading: ambient and diffuse weights (``render(..., shading=True)``).
AMBIENT = 0.3
DIFFUSE = 0.7

__all__ = ["render", "visibility_histogram", "visibility_gradient", "transmittance",
           "VisibilityGradient", "ReferenceRenderer", "AdjointWeights", "adjoint_weights",
           "dtau_dopacity", "samples", "OPACITY_CLAMP", "gradient_field", "shading_factor",
           "DESCRIPTION", "segments"]

#: The ``description`` of the reference backend.
DESCRIPTION = "reference (numpy)"

#: Largest opacity used in ``∂τ/∂A = r/(1 − A)`` (design §4): keeps the gradient finite at A = 1.
OPACITY_CLAMP = 1.0 - 1e-6


def _interpolate(volume, c, interpolation, field=None):
    """Values at voxel coordinates ``c`` ``(M, 3)`` ordered (x, y, z), float64.

    ``field`` is an array shaped like the data (optionally with a trailing component axis)
    sampled with the same weights; by default the data relative to the low end of the value
    range, ``v − lo`` (with ±inf replaced by the ends of the range), which keeps the
    interpolation precise for data far from zero.
    """
    data = volume.data if field is None else field
    lo = volume.value_range[0]
    nz, ny, nx = data.shape[:3]
    flat = data.reshape((nz * ny * nx,) + data.shape[3:])
    n = np.array([nx, ny, nz])

    def g(index):
        v = flat[index].astype(np.float64)
        return _finite_ends(volume, v) - lo if field is None else v

    if interpolation == "nearest":
        i = np.minimum(np.floor(c + 0.5).astype(np.int64), n - 1)
        return g((i[:, 2] * ny + i[:, 1]) * nx + i[:, 0])
    i0 = np.minimum(np.floor(c).astype(np.int64), n - 2)
    f = c - i0
    base = (i0[:, 2] * ny + i0[:, 1]) * nx + i0[:, 0]
    sx, sy, sz = 1, nx, nx * ny
    shape = (-1,) + (1,) * (data.ndim - 3)
    fx, fy, fz = (f[:, k].reshape(shape) for k in range(3))

    def mix(a, b, t):
        return a * (1.0 - t) + b * t

    c00 = mix(g(base), g(base + sx), fx)
    c10 = mix(g(base + sy), g(base + sy + sx), fx)
    c01 = mix(g(base + sz), g(base + sz + sx), fx)
    c11 = mix(g(base + sz + sy), g(base + sz + sy + sx), fx)
    return mix(mix(c00, c10, fy), mix(c01, c11, fy), fz)


def gradient_field(volume, dtype=np.float64):
    """Gradient of the normalized value field at the voxels, ``(nz, ny, nx, 3)`` as (x, y, z).

    Central differences in world units (one-sided at the faces, ``numpy.gradient``). Used only
    for shading; NaN voxels give NaN gradients nearby (those samples are left unshaded).
    """
    v = np.asarray(volume.normalize(volume.data), dtype=dtype)
    sx, sy, sz = (float(x) for x in volume.spacing)
    gz, gy, gx = np.gradient(v, sz, sy, sx)
    return np.stack([gx, gy, gz], axis=-1).astype(dtype, copy=False)


def shading_factor(gradient, light):
    """Headlight shading ``AMBIENT + DIFFUSE·|n·l|`` (two-sided Lambert), 1 where ``|∇v| = 0``.

    ``gradient`` and ``light`` are ``(M, 3)``; ``light`` is the unit direction to the eye.
    """
    norm = np.linalg.norm(gradient, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.abs(np.einsum("ij,ij->i", gradient, light)) / norm
    f = AMBIENT + DIFFUSE * cos
    return np.where(np.isfinite(f) & (norm > 1e-12), f, 1.0)


def _finite_ends(volume, v):
    if volume.has_nonfinite:
        lo, hi = volume.value_range
        v = np.where(np.isposinf(v), hi, v)
        v = np.where(np.isneginf(v), lo, v)
    return v


def _rays_in_box(plan, volume, pixels=None):
    """The camera's rays (only those of ``pixels``, flat indices, if given) in voxel
    coordinates, ``c(z) = a + g·z`` at depth ``z``, and the depth interval ``[zlo, zhi]`` of
    each inside the box (empty where ``zhi < zlo``).

    Returns
    -------
    ids, a, g, d, cos, zlo, zhi
        Pixel indices, ``a`` and ``g`` ``(M, 3)``, unit directions ``(M, 3)``, the cosine to the
        view axis ``(M,)`` and the interval ends ``(M,)``.
    """
    cam = plan.camera
    o, d = cam.rays()
    o = o.reshape(-1, 3)
    d = d.reshape(-1, 3)
    ids = np.arange(o.shape[0]) if pixels is None else np.asarray(pixels, dtype=np.int64)
    if pixels is not None:  # only these rays: the others are never sampled
        o, d = o[ids], d[ids]
    cos = d @ cam.forward
    spacing = np.asarray(volume.spacing, dtype=np.float64)
    origin = np.asarray(volume.origin, dtype=np.float64)
    nmax = np.array(volume.dims, dtype=np.float64) - 1.0
    a = (o - origin) / spacing
    g = d / (cos[:, None] * spacing)
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (0.0 - a) / g
        t1 = (nmax - a) / g
    inside = (a >= 0) & (a <= nmax)
    lo = np.where(g != 0, np.minimum(t0, t1), np.where(inside, -np.inf, np.inf))
    hi = np.where(g != 0, np.maximum(t0, t1), np.where(inside, np.inf, -np.inf))
    return ids, a, g, d, cos, lo.max(axis=1), hi.min(axis=1)


def samples(volume, plan, bins, interpolation="linear", *, geometry=False, pixels=None):
    """Iterate over the samples of ``plan``, slice by slice, front to back.

    ``pixels`` (flat indices, row-major over ``(H, W)``, row 0 at the top) restricts the
    samples to those pixels' rays (a region VH); ``None``: every pixel.

    Yields
    ------
    pix : ndarray of int64
        Flat pixel indices (row-major over ``(H, W)``) of the slice's samples that lie inside the
        box and are not NaN.
    b : ndarray of int64
        Their bins.
    r : ndarray of float64
        Their step ratio ``Δs/(u·cos θ)`` (the exponent of the opacity correction).
    c, d : ndarray of float64, only with ``geometry=True``
        Their voxel coordinates ``(M, 3)`` (x, y, z) and unit ray directions ``(M, 3)``.
    """
    if plan.empty:
        return
    ids, a, g, d, cos, zlo, zhi = _rays_in_box(plan, volume, pixels)
    nmax = np.array(volume.dims, dtype=np.float64) - 1.0
    ratio = plan.ds / (cos * plan.unit)
    # the box interval as a conservative prefilter (the inside test below decides)
    pad = 1e-9 * (abs(plan.d0) + plan.ds * plan.slices + 1.0)
    zlo -= pad
    zhi += pad
    keep = np.flatnonzero(zhi >= zlo)
    ids, a, g, ratio, zlo, zhi, d = (x[keep] for x in (ids, a, g, ratio, zlo, zhi, d))
    lo_v, hi_v = volume.value_range
    span = hi_v - lo_v
    for z in plan.depths:
        sel = np.flatnonzero((z >= zlo) & (z <= zhi))
        if sel.size == 0:
            yield (_EMPTY_I, _EMPTY_I, _EMPTY_F) + ((_EMPTY_C, _EMPTY_C) if geometry else ())
            continue
        c = a[sel] + g[sel] * z
        inside = np.all((c >= 0.0) & (c <= nmax), axis=1)
        sel = sel[inside]
        c = c[inside]
        v = _interpolate(volume, c, interpolation)
        ok = ~np.isnan(v)
        sel = sel[ok]
        # (v − lo)·N/(hi − lo), multiplied first: a value on a bin edge (integer data) stays
        # exactly on it, so it lands in the upper bin as the convention says
        with np.errstate(over="ignore", invalid="ignore"):
            x = np.clip(v[ok] * bins / span, 0.0, bins)  # v is already v − lo
        b = np.minimum(np.floor(x).astype(np.int64), bins - 1)
        if geometry:
            yield ids[sel], b, ratio[sel], c[ok], d[sel]
        else:
            yield ids[sel], b, ratio[sel]


def segments(volume, plan, bins, interpolation="linear", substeps=1, *, geometry=False,
             pixels=None, quadratic=False):
    """Iterate over the pieces of pre-integration (``integration="preintegrated"``), front to
    back; the same records as :func:`samples`.

    Along each ray the part of the box between the first and last slab boundaries
    (``[d0, d0 + slices·Δs]``) is cut into **segments** at

    * the slab boundaries ``d0 + k·Δs`` (so more slices give more, shorter segments),
    * the voxel planes the ray crosses: the planes ``x = i``, ``y = j``, ``z = k`` of the voxel
      centres with ``"linear"`` (the cell boundaries of the trilinear interpolant, inside which
      the value along a ray is a smooth cubic), the planes half-way between voxel centres with
      ``"nearest"`` (where the nearest value jumps),

    and each segment into ``substeps`` equal parts. With ``"linear"`` the value is taken linear
    between the segment's end values (exact where the interpolant is linear along the ray, e.g.
    a ramp, or any trilinear field seen along an axis); with ``"nearest"`` it is constant, the
    value at the segment's middle, which is exact. A NaN end value makes the segment empty.

    The integral through the piecewise-constant table ``ε[b]`` is then exact for that value:
    a segment whose normalized value runs linearly from ``x0 = v'(start)·N`` to ``x1`` spends
    the fraction ``|[b, b + 1] ∩ [x0, x1]| / |x1 − x0|`` of its length ``ℓ`` in bin ``b``, so it
    becomes one **piece** per bin it crosses, in the order it crosses them, with the step ratio
    ``r = fraction·ℓ/u``. A piece composites like a sample (``c = T·(1 − exp(−ε[b]·r))`` goes
    to bin ``b``): the segment's visibility is divided among the bins in proportion to what is
    absorbed inside each, and the adjoint of docs/design.md §4 holds piece by piece. A segment with
    ``x0 = x1`` is one piece of bin ``min(floor(x0), N − 1)``, as a sample would be. Values
    outside the value range are clipped at the segment's ends (exact when the data lie in the
    range, the default).

    With ``quadratic`` (``integration="quadratic"``, trilinear data only) the value along each
    part is instead the quadratic through its values at both ends and the middle,
    ``q(t) = x0 + β·t + a·t²`` with ``β = 4·xm − 3·x0 − x1`` and ``a = 2·(x0 − 2·xm + x1)`` for
    ``t ∈ [0, 1]``: exact wherever the trilinear interpolant is at most quadratic along the ray
    (the cubic term of a cell, the product of the ray's three direction cosines and the cell's
    ``xyz`` coefficient, is what it leaves out). The part is split where ``q`` turns
    (``t* = −β/2a``) into pieces on which it is monotonic, and a bin ``b`` of such a piece gets
    the length ``ℓ·|t(hi) − t(lo)|``, ``t(x)`` the root of ``q(t) = x`` on the piece. ``q`` is
    clipped to the value range as a whole: where it leaves the range, the length goes to the
    first or last bin. One interpolation more per part than the linear value buys the error of
    about four times the substeps (docs/benchmarks.md).

    Parameters
    ----------
    volume : Volume
    plan : SlicePlan
    bins : int
    interpolation : {"linear", "nearest"}
    substeps : int
    geometry : bool
        Also yield the pieces' middle points (voxel coordinates) and unit ray directions.
    pixels : ndarray of int, optional
        As :func:`samples`.
    quadratic : bool
        The value quadratic along each part (see above; ignored with ``"nearest"``, whose
        value is constant on a segment).

    Yields
    ------
    pix, b, r[, c, d]
        As :func:`samples`: each yield holds at most one piece per ray, and the pieces of a ray
        come in front-to-back order.
    """
    if plan.empty:
        return
    ids, a, g, d, cos, zlo, zhi = _rays_in_box(plan, volume, pixels)
    dims = np.array(volume.dims, dtype=np.int64)
    nmax = dims.astype(np.float64) - 1.0
    per_depth = 1.0 / (cos * plan.unit)  # ray length per unit depth, in opacity units
    zs = np.maximum(zlo, plan.d0)
    ze = np.minimum(zhi, plan.d0 + plan.slices * plan.ds)
    keep = np.flatnonzero(ze > zs)
    ids, a, g, d, per_depth, zs, ze = (x[keep] for x in (ids, a, g, d, per_depth, zs, ze))
    if interpolation == "nearest":
        planes = [np.arange(n - 1) + 0.5 for n in dims]
    else:
        planes = [np.arange(n, dtype=np.float64) for n in dims]
    slabs = plan.d0 + np.arange(plan.slices + 1) * plan.ds
    width = slabs.size + sum(p.size for p in planes) + 2
    chunk = max(1, (1 << 21) // (width * substeps))
    span = volume.value_range[1] - volume.value_range[0]
    for s0 in range(0, ids.size, chunk):
        sl = slice(s0, s0 + chunk)
        ca, cg, czs, cze = a[sl], g[sl], zs[sl], ze[sl]
        cols = [np.broadcast_to(slabs, (ca.shape[0], slabs.size))]
        with np.errstate(divide="ignore", invalid="ignore"):
            for i, p in enumerate(planes):
                cols.append((p[None, :] - ca[:, i:i + 1]) / cg[:, i:i + 1])
        z = np.concatenate(cols + [czs[:, None], cze[:, None]], axis=1)
        z = np.where((z >= czs[:, None]) & (z <= cze[:, None]), z, np.inf)
        z.sort(axis=1)
        za, zb = z[:, :-1], z[:, 1:]
        if substeps > 1:
            f = np.arange(substeps + 1) / substeps
            with np.errstate(invalid="ignore"):
                zz = za[:, :, None] + (zb - za)[:, :, None] * f[None, None, :]
            zz[:, :, -1] = zb
            za = zz[:, :, :-1].reshape(za.shape[0], -1)
            zb = zz[:, :, 1:].reshape(za.shape[0], -1)
        ok = np.isfinite(zb) & (zb > za)
        ray, _ = np.nonzero(ok)
        za, zb = za[ok], zb[ok]
        if ray.size == 0:
            continue
        pa = np.clip(ca[ray] + cg[ray] * za[:, None], 0.0, nmax)
        pb = np.clip(ca[ray] + cg[ray] * zb[:, None], 0.0, nmax)
        if interpolation == "nearest":
            va = vb = _interpolate(volume, 0.5 * (pa + pb), "nearest")
        else:
            va = _interpolate(volume, pa, "linear")
            vb = _interpolate(volume, pb, "linear")
        quad = quadratic and interpolation != "nearest"
        if quad:
            vm = _interpolate(volume, np.clip(ca[ray] + cg[ray] * (0.5 * (za + zb))[:, None],
                                              0.0, nmax), "linear")
        good = ~(np.isnan(va) | np.isnan(vb))
        if quad:
            good &= ~np.isnan(vm)
            vm = vm[good]
        ray, za, zb, va, vb = ray[good], za[good], zb[good], va[good], vb[good]
        if quad:
            ray, za, zb, x0, x1, t0, t1, qc = _monotone_parts(ray, za, zb, va, vm, vb,
                                                              bins / span)
            x0, x1 = np.clip(x0, 0.0, bins), np.clip(x1, 0.0, bins)
        else:
            with np.errstate(over="ignore", invalid="ignore"):
                x0 = np.clip(va * bins / span, 0.0, bins)
                x1 = np.clip(vb * bins / span, 0.0, bins)
        xmin, xmax = np.minimum(x0, x1), np.maximum(x0, x1)
        flat = xmax <= xmin
        blo = np.minimum(np.floor(xmin).astype(np.int64), bins - 1)
        bhi = np.where(flat, blo, np.maximum(np.minimum(np.ceil(xmax).astype(np.int64) - 1,
                                                        bins - 1), blo))
        count = bhi - blo + 1
        seg = np.repeat(np.arange(ray.size), count)
        j = np.arange(seg.size) - np.repeat(np.cumsum(count) - count, count)
        up = x1[seg] >= x0[seg]
        b = np.where(up, blo[seg] + j, bhi[seg] - j)
        length = (zb - za) * per_depth[sl][ray]
        lo_x = np.maximum(b, xmin[seg])
        hi_x = np.minimum(b + 1.0, xmax[seg])
        if quad:
            # the depths (as t) where the quadratic reaches the piece's bin edges; a piece that
            # starts or ends where the part does takes the part's own end
            ta, tb = t0[seg], t1[seg]
            at_lo = np.where(lo_x <= xmin[seg], np.where(up, ta, tb),
                             _quadratic_root(qc[seg], lo_x, ta, tb))
            at_hi = np.where(hi_x >= xmax[seg], np.where(up, tb, ta),
                             _quadratic_root(qc[seg], hi_x, ta, tb))
            frac = np.where(flat[seg], tb - ta, np.abs(at_hi - at_lo))
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                frac = np.where(flat[seg], 1.0, (hi_x - lo_x) / (xmax - xmin)[seg])
        r = frac * length[seg]
        pray = ray[seg]
        start = np.r_[True, pray[1:] != pray[:-1]]
        first = np.maximum.accumulate(np.where(start, np.arange(pray.size), 0))
        pos = np.arange(pray.size) - first
        order = np.argsort(pos, kind="stable")
        bounds = np.cumsum(np.bincount(pos))
        if geometry:
            if quad:
                t = np.where(flat[seg], 0.5 * (ta + tb), 0.5 * (at_lo + at_hi))
            else:
                with np.errstate(divide="ignore", invalid="ignore"):
                    t = np.where(flat[seg], 0.5,
                                 (0.5 * (lo_x + hi_x) - x0[seg]) / (x1 - x0)[seg])
            zm = za[seg] + t * (zb - za)[seg]
            cm = np.clip(ca[pray] + cg[pray] * zm[:, None], 0.0, nmax)
        cids = ids[sl]
        cd = d[sl]
        begin = 0
        for end in bounds:
            q = order[begin:end]
            begin = end
            if geometry:
                yield cids[pray[q]], b[q], r[q], cm[q], cd[pray[q]]
            else:
                yield cids[pray[q]], b[q], r[q]


def _monotone_parts(ray, za, zb, va, vm, vb, scale):
    """Split each part (depths ``za < zb``, values at its ends and middle) where the quadratic
    through those values turns, into pieces on which it is monotonic (:func:`segments`).

    Returns the pieces' ``ray, za, zb`` (those of their part), their unclipped normalized
    values ``x0, x1`` at their ends ``t0, t1`` (in ``[0, 1]`` along the part) and the
    quadratic's coefficients ``(x(0), β, a)``, one row a piece.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        qa, qm, qb = va * scale, vm * scale, vb * scale
        beta = 4.0 * qm - 3.0 * qa - qb
        a = 2.0 * (qa - 2.0 * qm + qb)
        with np.errstate(divide="ignore"):
            turn = np.where(a != 0.0, -beta / (2.0 * a), np.nan)
    split = (turn > 0.0) & (turn < 1.0)
    n = 1 + split.astype(np.int64)
    part = np.repeat(np.arange(ray.size), n)
    second = np.arange(part.size) - np.repeat(np.cumsum(n) - n, n) == 1
    t0 = np.where(second, turn[part], 0.0)
    t1 = np.where(split[part] & ~second, turn[part], 1.0)
    qc = np.stack([qa, beta, a], axis=1)[part]
    x0 = _quadratic(qc, t0)
    x1 = _quadratic(qc, t1)
    # the ends of the part are its values themselves (not the polynomial's rounding of them)
    x0 = np.where(second, x0, qa[part])
    x1 = np.where(split[part] & ~second, x1, qb[part])
    return ray[part], za[part], zb[part], x0, x1, t0, t1, qc


def _quadratic(qc, t):
    """``x(0) + β·t + a·t²`` for rows ``qc = (x(0), β, a)``."""
    return qc[:, 0] + t * (qc[:, 1] + t * qc[:, 2])


def _quadratic_root(qc, x, t0, t1):
    """The ``t`` in ``[t0, t1]`` where the quadratic ``qc`` (monotonic there) reaches ``x``.

    The two roots of ``a·t² + β·t + (x(0) − x) = 0`` are taken in the form that does not
    cancel (``s = −(β + sign(β)·√D)/2``, roots ``s/a`` and ``c/s``), the one nearer the
    interval chosen and clipped into it (rounding may put it just outside).
    """
    c = qc[:, 0] - x
    beta, a = qc[:, 1], qc[:, 2]
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        root = np.sqrt(np.maximum(beta * beta - 4.0 * a * c, 0.0))
        s = -0.5 * (beta + np.where(beta >= 0.0, root, -root))
        r1 = np.where(a != 0.0, s / a, np.nan)
        r2 = np.where(s != 0.0, c / s, np.nan)
    mid = 0.5 * (t0 + t1)
    d1 = np.where(np.isfinite(r1), np.abs(r1 - mid), np.inf)
    d2 = np.where(np.isfinite(r2), np.abs(r2 - mid), np.inf)
    t = np.where(d1 <= d2, r1, r2)
    return np.clip(np.where(np.isfinite(t), t, mid), t0, t1)


def _stream(volume, plan, bins, interpolation, prep, *, geometry=False, pixels=None):
    """The samples (``"sampled"``) or pieces (``"preintegrated"``) of one call's plan."""
    if prep is not None and is_preintegrated(prep.integration):
        return segments(volume, plan, bins, interpolation, prep.substeps, geometry=geometry,
                        pixels=pixels, quadratic=prep.integration == "quadratic")
    return samples(volume, plan, bins, interpolation, geometry=geometry, pixels=pixels)


_EMPTY_I = np.zeros(0, dtype=np.int64)
_EMPTY_F = np.zeros(0, dtype=np.float64)
_EMPTY_C = np.zeros((0, 3), dtype=np.float64)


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
             shading=False, min_transmittance=0.0, pixels=None, prep=None):
    """One front-to-back sweep: VH, per-pixel alpha, optional colour and weighted sum."""
    w, h = plan.camera.size
    npix = w * h
    T = np.ones(npix)
    alpha = np.zeros(npix)
    vh = np.zeros(bins)
    rgb = np.zeros((npix, 3)) if colours is not None else None
    lw = np.zeros(npix) if weights is not None else None
    count = 0
    grad = gradient_field(volume) if shading else None
    for item in _stream(volume, plan, bins, interpolation, prep, geometry=shading,
                        pixels=pixels):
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
    return info_record(prep, method="reference", renderer=DESCRIPTION, seconds=seconds,
                       samples=count)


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
    if not (method is None or (isinstance(method, str) and method == "reference")):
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
    from .transfer import colormap_table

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
    ``V = Ī = Σ_b I[b]·VHn[b]`` (``E_V = −V``, paper eq. 7) has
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


_REFERENCE_METHODS = ("auto", "reference")
_FILTERINGS = ("shader", "texture")


def _check_method(method, name="method"):
    if method is None or (isinstance(method, str) and method in _REFERENCE_METHODS):
        return "reference"
    raise ValueError(f"{name} must be 'auto' or 'reference' on the reference backend (it has "
                     f"only method='reference'), got {method!r}")


class ReferenceRenderer:
    """The float64 reference as a backend object, interchangeable with :class:`vdtf.Renderer`.

    Its methods take the same arguments and keywords as the GPU renderer's and return what the
    module functions of :mod:`vdtf.reference` return for the same call, bit for bit; so an
    energy, an optimizer or an editor can be handed either object.

    Parameters
    ----------
    size : (int, int), optional
        Image size ``(width, height)`` that overrides every camera's size (as
        :class:`vdtf.Renderer`'s ``size``).

    Attributes
    ----------
    description : str
        ``"reference (numpy)"``.
    dtype : numpy.dtype
        float64: the precision of its arithmetic and images (finite-difference steps can be
        sized by it).

    Notes
    -----
    It holds no resources: :meth:`release` only marks it released (later calls raise
    ``RuntimeError``, as on a released :class:`vdtf.Renderer`), and it is a context manager.
    The GPU-only choices are accepted so that calls can be swapped: ``method`` may be
    ``"auto"`` or ``"reference"``, ``filtering`` ``"shader"`` or ``"texture"`` (the reference
    always interpolates exactly).

    Examples
    --------
    >>> import vdtf
    >>> vol = vdtf.datasets.box((8, 8, 8), value=1.0)
    >>> tf = vdtf.GaussianMixture([1.0], [0.1], [0.5])
    >>> cam = vdtf.Camera.orbit(0, 0, projection="orthographic", size=(16, 16))
    >>> with vdtf.ReferenceRenderer() as rr:
    ...     vh = rr.visibility_histogram(vol, tf, cam, bins=8, slices=32)
    >>> bool((vh.values == visibility_histogram(vol, tf, cam, bins=8, slices=32).values).all())
    True
    """

    description = DESCRIPTION
    dtype = np.dtype(np.float64)

    def __init__(self, size=None):
        from .camera import Camera

        # the camera validates a size as it does its own
        self.size = None if size is None else Camera.orbit(size=size).size
        self._released = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()

    def release(self):
        """Mark this backend released (it holds nothing). Idempotent."""
        self._released = True

    def __repr__(self):
        return f"ReferenceRenderer({'released' if self._released else 'numpy float64'})"

    def _camera(self, camera):
        if self._released:
            raise RuntimeError("this ReferenceRenderer has been released; create a new one")
        if self.size is None:
            return camera
        from .camera import Camera

        if not isinstance(camera, Camera):
            raise TypeError(f"camera must be a vdtf.Camera, got {type(camera).__name__}")
        return camera.with_size(self.size)

    def auto_method(self):
        """The histogram method ``"auto"`` runs here: always ``"reference"``."""
        return "reference"

    def visibility_histogram(self, volume, tf, camera, *, bins=256, slices=256,
                             interpolation="linear", opacity_unit=None, method="auto",
                             region=None, integration="sampled", substeps=1,
                             skip_threshold=0.0):
        """:func:`vdtf.reference.visibility_histogram`; ``method`` ``"auto"`` or
        ``"reference"``; ``skip_threshold`` is accepted and checked (the reference never skips:
        it is the exact result that skipping is measured against)."""
        camera = self._camera(camera)
        _check_method(method)
        check_skip_threshold(skip_threshold)
        return visibility_histogram(volume, tf, camera, bins=bins, slices=slices,
                                    interpolation=interpolation, opacity_unit=opacity_unit,
                                    region=region, integration=integration, substeps=substeps)

    def render(self, volume, tf, camera, *, slices=256, colormap=None, bins=256,
               interpolation="linear", opacity_unit=None, background=None, shading=False,
               min_transmittance=1e-6, filtering="shader", method="auto",
               integration="sampled", substeps=1, skip_threshold=0.0):
        """:func:`vdtf.reference.render` (float64 ``(H, W, 4)``); ``filtering``, ``method`` and
        ``skip_threshold`` as :meth:`vdtf.Renderer.render` accepts them, the interpolation
        always exact and nothing skipped."""
        camera = self._camera(camera)
        _check_method(method)
        check_skip_threshold(skip_threshold)
        if not isinstance(filtering, str) or filtering not in _FILTERINGS:
            raise ValueError(f"filtering must be one of {_FILTERINGS}, got {filtering!r}")
        return render(volume, tf, camera, slices=slices, colormap=colormap, bins=bins,
                      interpolation=interpolation, opacity_unit=opacity_unit,
                      background=background, shading=shading,
                      min_transmittance=min_transmittance, integration=integration,
                      substeps=substeps)

    def transmittance(self, volume, tf, camera, *, slices=256, bins=256,
                      interpolation="linear", opacity_unit=None, integration="sampled",
                      substeps=1, skip_threshold=0.0):
        """:func:`vdtf.reference.transmittance` (float64 ``(H, W)``)."""
        camera = self._camera(camera)
        check_skip_threshold(skip_threshold)
        return transmittance(volume, tf, camera, slices=slices, bins=bins,
                             interpolation=interpolation, opacity_unit=opacity_unit,
                             integration=integration, substeps=substeps)

    def visibility_gradient(self, volume, tf, camera, importance, *, normalized=True, bins=256,
                            slices=256, interpolation="linear", opacity_unit=None,
                            region=None, integration="sampled", substeps=1):
        """:func:`vdtf.reference.visibility_gradient`."""
        camera = self._camera(camera)
        return visibility_gradient(volume, tf, camera, importance, normalized=normalized,
                                   bins=bins, slices=slices, interpolation=interpolation,
                                   opacity_unit=opacity_unit, region=region,
                                   integration=integration, substeps=substeps)

    def visibility_histogram_2d(self, volume, tf, camera, *, bins=(256, 64), slices=256,
                                interpolation="linear", opacity_unit=None, method="auto",
                                region=None):
        """:func:`vdtf.reference.visibility_histogram_2d`; ``method`` ``"auto"`` or
        ``"reference"``."""
        camera = self._camera(camera)
        _check_method(method)
        return visibility_histogram_2d(volume, tf, camera, bins=bins, slices=slices,
                                       interpolation=interpolation, opacity_unit=opacity_unit,
                                       region=region)


    def visibility_gradient_2d(self, volume, tf, camera, importance, *, normalized=True,
                               bins=(256, 64), slices=256, interpolation="linear",
                               opacity_unit=None, region=None):
        """:func:`vdtf.reference.visibility_gradient_2d`."""
        camera = self._camera(camera)
        return visibility_gradient_2d(volume, tf, camera, importance, normalized=normalized,
                                      bins=bins, slices=slices, interpolation=interpolation,
                                      opacity_unit=opacity_unit, region=region)


    def render_2d(self, volume, tf, camera, *, bins=(256, 64), slices=256, colormap=None,
                 interpolation="linear", opacity_unit=None, background=None,
                 min_transmittance=1e-6, method="auto"):
        """:func:`vdtf.reference.render_2d`; ``method`` ``"auto"`` or ``"reference"``."""
        camera = self._camera(camera)
        _check_method(method)
        return render_2d(volume, tf, camera, bins=bins, slices=slices, colormap=colormap,
                         interpolation=interpolation, opacity_unit=opacity_unit,
                         background=background, min_transmittance=min_transmittance)


# --------------------------------------------------------------------------------------------
# 2D: value × gradient magnitude (Correa & Ma, TVCG 2011)
# --------------------------------------------------------------------------------------------

def gradient_bins(volume, c, interpolation, bins_g, field=None):
    """The gradient-magnitude bins of samples at voxel coordinates ``c`` ``(M, 3)``.

    The normalized magnitude ``g'`` (:meth:`vdtf.Volume.normalize_gradient` of the voxels'
    :attr:`~vdtf.Volume.gradient_magnitude`) is interpolated with the same weights as the
    value (trilinear or nearest), and binned as a value is (docs/design.md §2):
    ``c = min(floor(g'·Ng), Ng − 1)``; a voxel's ``g' = q/65535`` (16 bits,
    :data:`vdtf.volume.GRADIENT_LEVELS`), so with nearest interpolation the bin is computed in
    integers, ``min(q·Ng // 65535, Ng − 1)``, exact on the bin edges (as on the GPU).
    """
    from .volume import GRADIENT_LEVELS

    gn = volume.normalize_gradient() if field is None else field
    g = _interpolate(volume, c, interpolation, gn)
    if interpolation == "nearest":
        # a voxel's g' is q/GRADIENT_LEVELS exactly: its bin in integers, exact on the edges
        q = np.rint(g * GRADIENT_LEVELS).astype(np.int64)
        return np.minimum(q * bins_g // GRADIENT_LEVELS, bins_g - 1)
    x = np.clip(g * bins_g, 0.0, bins_g)
    return np.minimum(np.floor(x).astype(np.int64), bins_g - 1)


def samples_2d(volume, plan, bins, interpolation="linear", *, pixels=None):
    """:func:`samples` with each sample's flat 2D bin ``b·Ng + c`` (value bin ``b``, gradient
    bin ``c``, :func:`gradient_bins`) in place of its value bin; ``bins = (Nv, Ng)``."""
    nv, ng = bins
    gn = volume.normalize_gradient()
    for pix, b, r, c, _ in samples(volume, plan, nv, interpolation, geometry=True,
                                   pixels=pixels):
        if pix.size == 0:
            yield pix, b, r
            continue
        yield pix, b * ng + gradient_bins(volume, c, interpolation, ng, gn), r


def _setup_2d(volume, tf, camera, bins, slices, interpolation, opacity_unit, region=None):
    """``(bins2d, Preparation over the flattened table)``: the flat opacity ``A[b·Ng + c]``."""
    from .transfer2d import opacity_table_2d
    from .validation import check_bins_2d
    from .volume import Volume

    if not isinstance(volume, Volume):
        raise TypeError(f"volume must be a vdtf.Volume, got {type(volume).__name__}")
    nv, ng = check_bins_2d(bins)
    table = opacity_table_2d(tf, (nv, ng))
    prep = prepare(volume, table.ravel(), camera, bins=nv * ng, slices=slices,
                   interpolation=interpolation, opacity_unit=opacity_unit, region=region)
    return (nv, ng), replace(prep, bins_2d=(nv, ng))


def _forward_2d(volume, prep, bins2d, weights=None, colours=None, min_transmittance=0.0):
    plan = prep.plan
    w, h = plan.camera.size
    T = np.ones(w * h)
    alpha = np.zeros(w * h)
    lw = np.zeros(w * h) if weights is not None else None
    rgb = np.zeros((w * h, 3)) if colours is not None else None
    n = prep.bins
    vh = np.zeros(n)
    count = 0
    ext = prep.extinction
    for pix, b, r in samples_2d(volume, plan, bins2d, prep.interpolation, pixels=_pixels(prep)):
        if min_transmittance > 0.0 and pix.size:
            go = T[pix] > min_transmittance  # early ray termination (image passes only)
            pix, b, r = pix[go], b[go], r[go]
        if pix.size == 0:
            continue
        count += pix.size
        e = ext[b] * r
        c = T[pix] * -np.expm1(-e)
        T[pix] *= np.exp(-e)
        alpha[pix] += c
        vh += np.bincount(b, weights=c, minlength=n)
        if lw is not None:
            lw[pix] += weights[b] * c
        if rgb is not None:
            rgb[pix] += c[:, None] * colours[b]
    if colours is not None:
        return vh, alpha, rgb, count
    return vh, alpha, lw, count


def render_2d(volume, tf, camera, *, bins=(256, 64), slices=256, colormap=None,
              interpolation="linear", opacity_unit=None, background=None, min_transmittance=1e-6):
    """Render ``volume`` under a 2D transfer function; float64 ``(H, W, 4)`` premultiplied RGBA,
    row 0 at the top.

    As :func:`render`, with each sample classified by its value and gradient magnitude
    (:func:`samples_2d`): ``alpha = Σ_k c_k`` (so ``alpha.sum()`` is the total of
    :func:`visibility_histogram_2d` with ``min_transmittance=0``) and ``rgb = Σ_k c_k·C[b_k]``
    with ``C`` the transfer function's colour over the value axis
    (:meth:`vdtf.transfer2d.TransferFunction2D.colors`; ``colormap`` overrides it).
    """
    from .transfer import colormap_table

    bins2d, prep = _setup_2d(volume, tf, camera, bins, slices, interpolation, opacity_unit)
    nv, ng = bins2d
    cmap = resolve_colormap(colormap, tf)
    colours = np.repeat(colormap_table(cmap, nv)[:, None, :], ng, axis=1).reshape(nv * ng, 3)
    stop = check_min_transmittance(min_transmittance)
    _, alpha, rgb, _ = _forward_2d(volume, prep, bins2d, colours=colours, min_transmittance=stop)
    w, h = prep.plan.camera.size
    img = np.concatenate([rgb, alpha[:, None]], axis=1).reshape(h, w, 4)
    if background is not None:
        img[..., :3] += (1.0 - img[..., 3:4]) * check_background(background)
    return img


def _info_2d(prep, bins2d, count, seconds, method="reference", renderer=DESCRIPTION):
    info = info_record(prep, method=method, renderer=renderer, seconds=seconds, samples=count)
    info["bins"] = tuple(bins2d)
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
    from .histogram2d import VisibilityHistogram2D

    if not (method is None or (isinstance(method, str) and method == "reference")):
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
    from .histogram2d import VisibilityHistogram2D
    from .transfer2d import table_2d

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


__all__ += ["visibility_histogram_2d", "visibility_gradient_2d", "render_2d", "samples_2d",
            "gradient_bins"]
