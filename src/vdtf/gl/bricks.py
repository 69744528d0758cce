"""Empty-space skipping: the min/max brick grid of a volume and, per transfer function, which
bricks the passes may skip.

The grid is made once per upload (:func:`brick_grid`, on the CPU from the volume's data) and
kept with the renderer's textures; each call with ``skip_threshold > 0`` turns it into one byte
per brick, 1 where the brick must be sampled, 0 where it may be skipped
(:func:`visible_bricks`), uploaded as a small R8UI 3-D texture (:func:`flags_texture`).

A brick is the cube of voxel coordinates ``[8·i, 8·(i + 1)]`` (per axis, :data:`BRICK`), and its
range is the min and max over the voxels ``8·i − 1 .. 8·(i + 1) + 1`` (one voxel of apron on each
side, clipped to the volume): every trilinear or nearest sample within one voxel of the brick
lies in that range, so a float32 rounding of a position near a face can never fetch a value
outside it. NaN voxels are left out of the ranges (a NaN sample is empty space anyway), ±inf
count as the ends of the value range (docs/design.md §2).

**What is skipped, and the error bound.** A brick is skipped when every bin its range can reach
(the range's bins, widened by one bin on each side against rounding) has an opacity
``A[b] < skip_threshold = t``. Every skipped sample (or pre-integration piece) of step ratio
``r`` then has ``α = 1 − (1 − A)^r < 1 − (1 − t)^r``. Along one ray let ``P = Π_skipped (1 − α)``:
the skipped samples' visibility is at most ``1 − P``, and each other sample's visibility grows by
the factor ``1/P_k ≤ 1/P`` of the skipped samples in front of it, so by at most ``1 − P`` in all.
Hence, per pixel,

    |Δ alpha| ≤ 1 − P ≤ 1 − (1 − t)^(L/u),    Σ_b |Δ VH_pixel[b]| ≤ 2·(1 − (1 − t)^(L/u)),

with ``L/u`` the ray's path through skipped bricks in opacity units (at most its chord through
the box). ``t = 0`` skips nothing: the passes are then compiled without skipping and give
bit-identical results. With ``t = 1e-5`` (the value the speed benchmark uses) and a 256-voxel
path the image's alpha moves by at most 2.6e-3, below the 8-bit display step 1/255.

With ``integration="quadratic"`` a piece's value is the quadratic through its values at both
ends and the middle, which lie in the brick's range ``[m, M]``; between them it can leave it, by
at most ``(M − m)/8``: with the Lagrange weights ``l0 + l1 + l2 = 1`` of the three points,
``q − m = Σ l_i (v_i − m) ≤ (M − m)·Σ max(l_i, 0)``, and on ``t ≤ 1/2`` (where only ``l2`` is
negative) ``l0 + l1 = 1 + t·(1 − 2t) ≤ 9/8``, at ``t = 1/4`` (by symmetry the same on the other
half, and below ``m``). Those passes widen each range by that eighth
(:data:`QUADRATIC_WIDEN`), and the bound above holds for them unchanged.

numpy only, except :func:`flags_texture`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BRICK", "QUADRATIC_WIDEN", "BrickGrid", "brick_grid", "visible_bricks",
           "flags_texture", "skipped_fraction"]

#: Brick edge in voxels.
BRICK = 8
#: How far a quadratic piece can leave its three values' range, as a fraction of it: the
#: ``widen`` of :func:`visible_bricks` for ``integration="quadratic"`` (module docstring).
QUADRATIC_WIDEN = 0.125


@dataclass(frozen=True)
class BrickGrid:
    """The min/max value of each brick of one volume.

    Attributes
    ----------
    vmin, vmax : ndarray of float64, shape (nbz, nby, nbx)
        The range of each brick (with its apron) in the data's units; ``vmin > vmax`` for a
        brick of NaN voxels only.
    dims : tuple of int
        ``(nbx, nby, nbz)``: bricks per axis, ``(n − 1) // 8 + 1``.
    """

    vmin: np.ndarray
    vmax: np.ndarray
    dims: tuple


def _windows(a, axis, n, reduce):
    nb = (n - 1) // BRICK + 1
    parts = []
    for i in range(nb):
        lo = max(BRICK * i - 1, 0)
        hi = min(BRICK * (i + 1) + 2, n)
        sl = [slice(None)] * a.ndim
        sl[axis] = slice(lo, hi)
        parts.append(reduce(a[tuple(sl)], axis=axis, keepdims=True))
    return np.concatenate(parts, axis=axis)


def brick_grid(volume):
    """The :class:`BrickGrid` of ``volume`` (made once per upload).

    Examples
    --------
    >>> import numpy as np, vdtf
    >>> g = brick_grid(vdtf.Volume(np.arange(18.0)[None, None, :].repeat(2, 0).repeat(2, 1)))
    >>> g.dims, g.vmin.ravel().tolist(), g.vmax.ravel().tolist()
    ((3, 1, 1), [0.0, 7.0, 15.0], [9.0, 17.0, 17.0])
    """
    data = np.asarray(volume.data)
    lo_v, hi_v = volume.value_range
    nz, ny, nx = data.shape
    vmin = vmax = None
    step = max(1, (1 << 22) // max(1, ny * nx))
    mins, maxs = [], []
    # z in slabs of whole bricks plus their aprons, so the data is never copied whole
    for i0 in range(0, (nz - 1) // BRICK + 1, max(1, step // BRICK)):
        i1 = min(i0 + max(1, step // BRICK), (nz - 1) // BRICK + 1)
        z0 = max(BRICK * i0 - 1, 0)
        z1 = min(BRICK * i1 + 2, nz)
        v = data[z0:z1].astype(np.float64)
        if volume.has_nonfinite:
            v = np.where(np.isposinf(v), hi_v, np.where(np.isneginf(v), lo_v, v))
        nan = np.isnan(v)
        a = np.where(nan, np.inf, v)
        b = np.where(nan, -np.inf, v)
        for arr, red, out in ((a, np.min, mins), (b, np.max, maxs)):
            r = _windows(arr, 2, nx, red)
            r = _windows(r, 1, ny, red)
            # the slab's own z windows, relative to z0
            parts = []
            for i in range(i0, i1):
                lo = max(BRICK * i - 1, 0) - z0
                hi = min(BRICK * (i + 1) + 2, nz) - z0
                parts.append(red(r[lo:hi], axis=0, keepdims=True))
            out.append(np.concatenate(parts, axis=0))
    vmin = np.concatenate(mins, axis=0)
    vmax = np.concatenate(maxs, axis=0)
    return BrickGrid(vmin=vmin, vmax=vmax, dims=(vmin.shape[2], vmin.shape[1], vmin.shape[0]))


def visible_bricks(grid, volume, opacity, threshold, *, widen=0.0):
    """One byte per brick, ``(nbz, nby, nbx)`` uint8: 1 where a sample may have ``A[b] >=
    threshold`` (the brick must be sampled), 0 where it may be skipped (module docstring).

    Parameters
    ----------
    grid : BrickGrid
    volume : Volume
        Its ``value_range`` classifies the ranges as the passes classify samples.
    opacity : ndarray, shape (N,)
        ``A[b]``.
    threshold : float
        ``skip_threshold``; 0 keeps every brick.
    widen : float
        Widen each range by this fraction of its span on both sides before classifying it
        (:data:`QUADRATIC_WIDEN` for ``integration="quadratic"``, see the module docstring).
    """
    a = np.asarray(opacity, dtype=np.float64)
    n = a.size
    if not threshold > 0.0:
        return np.ones(grid.vmin.shape, np.uint8)
    lo, hi = volume.value_range
    span = hi - lo
    empty = grid.vmin > grid.vmax  # NaN voxels only: nothing to sample

    def bin_of(v):
        with np.errstate(invalid="ignore", over="ignore"):
            x = np.clip((np.where(empty, lo, v) - lo) * n / span, 0.0, n)
        return np.minimum(np.floor(x).astype(np.int64), n - 1)

    vmin, vmax = grid.vmin, grid.vmax
    if widen > 0.0:
        with np.errstate(invalid="ignore", over="ignore"):
            pad = np.where(empty, 0.0, widen * (vmax - vmin))
        vmin, vmax = vmin - pad, vmax + pad
    b0 = np.maximum(bin_of(vmin) - 1, 0)
    b1 = np.minimum(bin_of(vmax) + 1, n - 1)
    seen = np.concatenate([[0], np.cumsum(a >= threshold)])
    keep = (seen[b1 + 1] - seen[b0] > 0) & ~empty
    return keep.astype(np.uint8)


def skipped_fraction(flags):
    """The fraction of bricks that :func:`visible_bricks` lets the passes skip."""
    flags = np.asarray(flags)
    return float(1.0 - flags.mean()) if flags.size else 0.0


def flags_texture(resources, flags):
    """The R8UI 3-D texture ``(nbx, nby, nbz)`` of ``flags``, kept in ``resources``' table
    cache (released with it)."""
    nbz, nby, nbx = flags.shape
    key = ("bricks", nbx, nby, nbz)
    tex = resources.tables.pop(key, None)
    if tex is None:
        tex = resources.ctx.texture3d((nbx, nby, nbz), 1, dtype="u1")
        tex.filter = (0x2600, 0x2600)  # GL_NEAREST
    resources.tables[key] = tex
    resources.evict(resources.tables)
    tex.write(np.ascontiguousarray(flags, dtype=np.uint8).tobytes(), alignment=1)
    return tex
