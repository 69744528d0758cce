"""The reference's ray geometry: rays in the box, interpolation, and the samples
(:func:`samples`) or pre-integration pieces (:func:`segments`, with the quadratic pieces of
``integration="quadratic"``) that every sweep walks, front to back."""

from __future__ import annotations

import numpy as np

from ..sampling import is_preintegrated
from .voxels import voxel_reader

__all__ = ["samples", "segments"]

def _interpolate(volume, c, interpolation, field=None):
    """Values at voxel coordinates ``c`` ``(M, 3)`` ordered (x, y, z), float64.

    ``field`` is an array shaped like the data (optionally with a trailing component axis), or
    a function of flat voxel indices (:func:`vdtf.reference.voxels.voxel_reader`), sampled
    with the same weights; by default the data relative to the low end of the value range,
    ``v − lo`` (with ±inf replaced by the ends of the range), which keeps the interpolation
    precise for data far from zero. The data is read through
    :func:`~vdtf.reference.voxels.voxel_reader`: from bricks for a lazy volume or one over the
    reference's memory budget, with the same values.
    """
    raw = field is None
    if raw:
        take = voxel_reader(volume)
    elif callable(field):
        take = field
    else:
        nz, ny, nx = field.shape[:3]
        take = field.reshape((nz * ny * nx,) + field.shape[3:]).__getitem__
    lo = volume.value_range[0]
    nz, ny, nx = volume.shape
    n = np.array([nx, ny, nz])

    def g(index):
        v = take(index).astype(np.float64)
        return _finite_ends(volume, v) - lo if raw else v

    if interpolation == "nearest":
        i = np.minimum(np.floor(c + 0.5).astype(np.int64), n - 1)
        return g((i[:, 2] * ny + i[:, 1]) * nx + i[:, 0])
    i0 = np.minimum(np.floor(c).astype(np.int64), n - 2)
    f = c - i0
    base = (i0[:, 2] * ny + i0[:, 1]) * nx + i0[:, 0]
    sx, sy, sz = 1, nx, nx * ny
    fx, fy, fz = (f[:, k] for k in range(3))

    def mix(a, b, t):
        t = t.reshape(t.shape + (1,) * (a.ndim - 1))
        return a * (1.0 - t) + b * t

    c00 = mix(g(base), g(base + sx), fx)
    c10 = mix(g(base + sy), g(base + sy + sx), fx)
    c01 = mix(g(base + sz), g(base + sz + sx), fx)
    c11 = mix(g(base + sz + sy), g(base + sz + sy + sx), fx)
    return mix(mix(c00, c10, fy), mix(c01, c11, fy), fz)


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
