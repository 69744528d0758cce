"""Bricked passes: a volume whose textures do not fit the memory budget goes up brick by brick.

The volume is split into bricks along each axis; the passes run brick by brick in visibility
order for the view (the adjoint's reverse sweep in the opposite order), and each dispatch of
``raycast.comp`` takes only the samples, or pre-integration segments, that its brick owns. The
per-pixel state of the ray (optical depth with its compensation term, transmittance, colour,
the adjoint's sums) is carried from brick to brick in a buffer, so a ray composites exactly the
samples it composites in one texture, in the same order, with the same arithmetic
(docs/design.md, "Volumes larger than memory").

**Ownership.** A sample belongs to the cell its trilinear interpolation reads (its voxel, with
``interpolation="nearest"``): the *owner key* ``clamp(floor(c), 0, n − 2)`` per axis (or
``clamp(floor(c + 1/2), 0, n − 1)``), computed from the whole volume's voxel coordinates in
every brick alike. Brick ``i`` along an axis owns the keys ``[i·e, (i + 1)·e)``, so each sample
has exactly one owner; a pre-integration segment lies in one cell (the walk cuts at every voxel
plane), and the owner of its middle owns all of it.

**Ghost voxels.** A brick's texture holds the voxels ``[i·e − 1, (i + 1)·e + 2)`` (clipped to the
volume): the corners of every owned cell, one voxel more on each side for the central
differences of the shading gradient and of the gradient magnitude (both computed from the
brick's own block, and equal to the whole volume's at the voxels the owned cells read), and the
cell a sample just outside the brick's faces rounds into. Fetches subtract the texture's
integer offset, which is exact in float32, so the interpolation weights are the in-core ones.

**Visibility order.** Along a ray from the eye each brick index moves monotonically away from
the eye's, so the sum over the axes of ``|i − i_eye|`` (``i_eye`` the eye's brick, clamped to
one past the grid) grows strictly from each brick a ray enters to the next: sorting by it is a
front-to-back order for every ray at once (orthographic views: the index counted along the view
direction).

numpy and the renderer's texture objects only; the passes are :mod:`vdtf.gl.compute_pass`'s.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .compute_pass import run_compute
from .textures import PAIR_FORMATS, TEX_FORMAT, VolumeTextures, rebase_on_upload
from .textures import format_bytes as _mib

__all__ = ["Brick", "BrickLayout", "brick_layout", "brick_edge", "BrickedTextures",
           "run_bricks", "MIN_BRICK_EDGE", "APRON_LOW", "APRON_HIGH"]

#: Ghost voxels a brick's texture holds below its first owner key and above its last.
APRON_LOW = 1
APRON_HIGH = 2
#: The smallest brick edge (owner keys per axis) a budget may ask for.
MIN_BRICK_EDGE = 8


@dataclass(frozen=True)
class Brick:
    """One brick: its index ``(i, j, k)`` along (x, y, z), and the voxels its texture holds,
    ``start`` to ``stop`` (x, y, z, half-open)."""

    index: tuple
    start: tuple
    stop: tuple
    edge: int

    @property
    def block(self):
        """The texture's voxels as ``(z, y, x)`` slices of ``Volume.data``."""
        return tuple(slice(int(a), int(b)) for a, b in zip(self.start[::-1], self.stop[::-1]))

    @property
    def voxels(self):
        """Voxels in the texture."""
        return int(np.prod(np.subtract(self.stop, self.start)))

    def owned(self, dims, interpolation):
        """The owner keys ``(lo, hi)`` (x, y, z, half-open) this brick owns for
        ``interpolation`` in a volume of ``dims``: cells ``0 .. n − 2`` for trilinear, voxels
        ``0 .. n − 1`` for nearest."""
        keys = np.asarray(dims) - (1 if interpolation == "linear" else 0)
        lo = np.asarray(self.index) * self.edge
        hi = np.minimum(lo + self.edge, keys)
        return tuple(int(v) for v in lo), tuple(int(v) for v in hi)


@dataclass(frozen=True)
class BrickLayout:
    """The bricks of a volume of ``dims`` (x, y, z) with ``edge`` owner keys per brick and axis."""

    dims: tuple
    edge: int
    counts: tuple
    bricks: tuple

    def order(self, camera, volume):
        """The bricks front to back for ``camera`` (module docstring), as a list."""
        spacing = np.asarray(volume.spacing, dtype=np.float64)
        origin = np.asarray(volume.origin, dtype=np.float64)
        counts = np.asarray(self.counts)
        idx = np.array([b.index for b in self.bricks])
        if camera.projection == "perspective":
            eye = (np.asarray(camera.eye, dtype=np.float64) - origin) / spacing
            e = np.clip(np.floor(eye / self.edge), -1, counts).astype(np.int64)
            key = np.abs(idx - e).sum(axis=1)
        else:
            f = np.asarray(camera.forward, dtype=np.float64) / spacing
            key = np.where(f >= 0, idx, counts - 1 - idx).sum(axis=1)
        return [self.bricks[i] for i in np.argsort(key, kind="stable")]


def brick_layout(dims, edge):
    """The :class:`BrickLayout` of a volume of ``dims`` (x, y, z) with ``edge`` keys a brick.

    Along an axis of ``n`` voxels there are ``ceil(n / edge)`` bricks (the nearest
    interpolation's ``n`` owner keys; trilinear's ``n − 1`` cells leave the last brick empty
    when ``edge`` divides ``n − 1``, and it then owns nothing).

    Examples
    --------
    >>> lay = brick_layout((20, 10, 10), 8)
    >>> lay.counts, len(lay.bricks)
    ((3, 2, 2), 12)
    >>> b = lay.bricks[1]
    >>> b.index, b.start, b.stop
    ((1, 0, 0), (7, 0, 0), (18, 10, 10))
    >>> b.owned((20, 10, 10), "linear")
    ((8, 0, 0), (16, 8, 8))
    """
    dims = tuple(int(n) for n in dims)
    edge = int(edge)
    counts = tuple(-(-n // edge) for n in dims)
    bricks = []
    for k in range(counts[2]):
        for j in range(counts[1]):
            for i in range(counts[0]):
                index = (i, j, k)
                start = tuple(max(0, a * edge - APRON_LOW) for a in index)
                stop = tuple(min(n, (a + 1) * edge + APRON_HIGH) for a, n in zip(index, dims))
                # a texture needs two voxels on each axis (a brick that owns only the last voxel)
                start = tuple(min(s, n - 2) for s, n in zip(start, dims))
                bricks.append(Brick(index, start, stop, edge))
    return BrickLayout(dims, edge, counts, tuple(bricks))


def _bytes_per_voxel(volume, extra):
    """Bytes a voxel of a brick takes on the GPU: the data texture in its widest layout the
    budget may pick (pairs: twice the data) and ``extra`` (gradient copies)."""
    dt = np.dtype(volume.dtype)
    per = 4 if rebase_on_upload(volume) else dt.itemsize
    if dt in PAIR_FORMATS:
        per *= 2
    return per + extra


def brick_edge(volume, budget, *, extra=0, max_size=None, max_layers=None, resident=2,
               max_bytes=None):
    """The brick edge (owner keys per axis, a multiple of 8) for ``volume`` under ``budget``:
    the largest whose texture, with its ghost voxels and ``extra`` bytes a voxel, takes at most
    ``budget / resident`` (so that ``resident`` bricks fit at once), within the driver's
    ``max_size`` per axis and ``max_layers``, and no texture over ``max_bytes`` (the driver's
    largest, :func:`vdtf.gl.context.max_texture_bytes`).

    Raises
    ------
    ValueError
        When not even a brick of :data:`MIN_BRICK_EDGE` fits, naming the budget and what a
        brick of that edge needs.
    """
    per = _bytes_per_voxel(volume, extra)
    if resident > 1 and (MIN_BRICK_EDGE + APRON_LOW + APRON_HIGH) ** 3 * per * resident > budget:
        resident = 1  # a tiny budget: one brick at a time
    share = int(budget) // resident
    if max_bytes is not None:
        share = min(share, int(max_bytes))
    limit = min(v for v in (max_size, max_layers, max(volume.dims) + 8) if v is not None)
    edge = MIN_BRICK_EDGE
    need = (edge + APRON_LOW + APRON_HIGH) ** 3 * per
    if need > share:
        raise ValueError(f"memory budget of {_mib(budget)} is smaller than one brick of "
                         f"{edge}^3 voxels of this {volume.dtype} volume with its ghost voxels "
                         f"({_mib(need)}, {per} bytes a voxel); raise "
                         f"Renderer(memory_budget=<bytes>) to at least {_mib(need)}")
    while True:
        nxt = edge * 2
        if nxt + APRON_LOW + APRON_HIGH > limit:
            break
        if (nxt + APRON_LOW + APRON_HIGH) ** 3 * per > share:
            break
        edge = nxt
    # grow by steps of 8 up to what the share holds (a power of two can waste up to 7/8)
    while (edge + 8 + APRON_LOW + APRON_HIGH) ** 3 * per <= share \
            and edge + 8 + APRON_LOW + APRON_HIGH <= limit:
        edge += 8
    return edge


class BrickedTextures:
    """What a renderer holds for a volume that goes up brick by brick: the layout and the
    bricks' textures resident at the moment (least recently used first out, within the budget).

    It stands where :class:`~vdtf.gl.textures.VolumeTextures` stands for a volume in one
    texture (``holds``, ``release``, ``reupload``, ``key``, ``nbytes``), and gives each brick's
    :class:`~vdtf.gl.textures.VolumeTextures` to the passes (:meth:`brick_textures`).
    """

    proxy = None
    downsampled = None
    filtered = None
    gradient = None
    filter_scale = (1.0, 0.0)

    def __init__(self, ctx, volume, *, budget, budget_source=None, layout="auto",
                 max_size=None, max_layers=None, extra=0, reason=None, max_bytes=None):
        from .textures import volume_key

        self.ctx = ctx
        self.budget = int(budget)
        self.budget_source = budget_source
        self.layout = layout
        self.max_size = max_size
        self.max_layers = max_layers
        self.extra = int(extra)
        self.reason = reason
        self.max_bytes = max_bytes
        edge = brick_edge(volume, self.budget, extra=self.extra, max_size=max_size,
                          max_layers=max_layers, max_bytes=max_bytes)
        self.layout_ = brick_layout(volume.dims, edge)
        self._volume = volume
        self._resident = OrderedDict()  # brick index -> VolumeTextures
        self.uploads = 0          # brick uploads so far
        self.upload_seconds = 0.0  # their time (reading, layout, upload)
        fmt = TEX_FORMAT.get(np.dtype(volume.dtype))
        self.kind = 0 if rebase_on_upload(volume) or fmt is None else fmt[1]
        self.cell_layout = 0
        self.pair_bits = 0
        self.gradmag_packed = False
        self.value_range = volume.value_range
        self.key = volume_key(volume)

    # -- what the renderer asks of any texture holder
    def holds(self, volume):
        from .textures import volume_key

        return self.key is not None and self._volume is volume and self.key == volume_key(volume)

    @property
    def bricks(self):
        """The number of bricks."""
        return len(self.layout_.bricks)

    @property
    def nbytes(self):
        """Bytes of the bricks' textures resident now."""
        return sum(t.nbytes for t in self._resident.values())

    def objects(self):
        return [o for t in self._resident.values() for o in t.objects()]

    def release(self):
        for tex in self._resident.values():
            tex.release()
        self._resident.clear()
        self.key = None

    def reupload(self, ctx):
        """A fresh holder on ``ctx`` (after a lost context: nothing resident), or ``None``."""
        if self.key is None:
            return None
        return BrickedTextures(ctx, self._volume, budget=self.budget,
                               budget_source=self.budget_source, layout=self.layout,
                               max_size=self.max_size, max_layers=self.max_layers,
                               extra=self.extra, reason=self.reason, max_bytes=self.max_bytes)

    def gradient_texture(self, volume):  # made per brick by brick_textures(shading=True)
        return None

    def gradient_magnitude_texture(self, volume):  # made per brick (two_d=True)
        return None

    def filtered_texture(self, volume):  # bricked passes interpolate in the shader
        return None

    def sampled(self, volume):
        return volume

    # -- the bricks
    def order(self, camera):
        """The bricks front to back for ``camera``."""
        return self.layout_.order(camera, self._volume)

    def brick_textures(self, brick, *, shading=False, two_d=False, ahead=()):
        """The :class:`VolumeTextures` of ``brick``, uploaded unless resident, with the
        gradient texture (``shading``) and the value-and-gradient texture (``two_d``).

        Where the budget is full, the bricks the pass has done go first, the one done last
        first (a pass visits every brick in turn, and the next pass does so again: so the
        bricks it starts with stay), then the least recently used of those still ``ahead``.
        """
        import time

        from ..volume import Volume

        tex = self._resident.get(brick.index)
        if tex is not None and ((shading and tex.gradient is None)
                                or (two_d and tex.gradmag is None)):
            self._resident.pop(brick.index).release()
            tex = None
        if tex is not None:
            self._resident.move_to_end(brick.index)
            return tex
        vol = self._volume
        data = np.ascontiguousarray(vol.read_block(brick.block))  # from its store if lazy
        spacing = np.asarray(vol.spacing, dtype=np.float64)
        origin = np.asarray(vol.origin, dtype=np.float64) + np.asarray(brick.start) * spacing
        sub = Volume(data, spacing=spacing, origin=origin, value_range=vol.value_range)
        if two_d:
            sub.gradient_range = vol.gradient_range
        t0 = time.perf_counter()
        need = brick.voxels * _bytes_per_voxel(vol, (12 if shading else 0)
                                               + (8 if two_d else 0))
        ahead = set(ahead)
        while self._resident and self.nbytes + need > self.budget:
            done = [k for k in self._resident if k not in ahead]
            key = done[-1] if done else next(iter(self._resident))
            self._resident.pop(key).release()
        tex = VolumeTextures(self.ctx, sub, self.max_size, budget=None, on_large="error",
                             layout=self._brick_layout(sub), max_layers=self.max_layers)
        if shading:
            tex.gradient_texture(sub)
        if two_d:
            tex.gradient_magnitude_texture(sub)
        self._resident[brick.index] = tex
        self.uploads += 1
        self.upload_seconds += time.perf_counter() - t0
        return tex

    def _brick_layout(self, sub):
        """The texel layout of a brick: the renderer's, but never the cells (four to eight
        times the memory); ``"auto"`` takes the pairs where the data has them (twice the data,
        as :func:`brick_edge` counts), else ``"gather"``."""
        if self.layout in ("auto", "cell"):
            return "pair" if np.dtype(sub.dtype) in PAIR_FORMATS else "gather"
        return self.layout

    def memory_report(self):
        """What is held: one row per resident brick texture."""
        rows = []
        for index, tex in self._resident.items():
            for name, obj in (("data", tex.data), ("gradient", tex.gradient),
                              ("gradmag", getattr(tex, "gradmag", None))):
                if obj is not None:
                    rows.append({"what": f"brick {index} {name}", "bytes": _tex_bytes(obj)})
        return rows


_TEXEL = {"f1": 1, "u1": 1, "i1": 1, "f2": 2, "u2": 2, "i2": 2, "f4": 4, "u4": 4, "i4": 4}


def _tex_bytes(t):
    """Bytes of one moderngl texture."""
    return int(t.width * t.height * getattr(t, "depth", getattr(t, "layers", 1)) * t.components
               * _TEXEL.get(t.dtype, 4))


def screen_box(lo, hi, prep):
    """The GL pixel box ``(x0, y0, x1, y1)`` (rows from the bottom, half-open) that holds the
    rays meeting the box of owner keys ``[lo, hi)`` widened as ``brick_depths()`` of
    ``common.glsl`` widens it, a pixel more on each side; ``None`` (every pixel) where a
    corner lies at or behind the eye of a perspective camera."""
    from .geometry import view_half_extents

    cam = prep.plan.camera
    vol = prep.volume
    w, h = cam.size
    a = np.asarray(lo, dtype=np.float64) - 1.5
    b = np.asarray(hi, dtype=np.float64) + 1.0
    corners = np.array([[(a, b)[i][0], (a, b)[j][1], (a, b)[k][2]]
                        for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    p = np.asarray(vol.origin) + corners * np.asarray(vol.spacing)
    d = p - np.asarray(cam.eye, dtype=np.float64)
    hw, hh = view_half_extents(cam)
    x = d @ np.asarray(cam.right)
    y = d @ np.asarray(cam.up)
    if cam.projection == "perspective":
        depth = d @ np.asarray(cam.forward)
        if np.any(depth <= 1e-9 * max(1.0, float(np.abs(d).max()))):
            return None
        x, y = x / depth, y / depth
    u = (x / hw + 1.0) * 0.5 * w
    v = (y / hh + 1.0) * 0.5 * h
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(v))):
        return None
    x0 = int(np.clip(np.floor(u.min()) - 1, 0, w))
    x1 = int(np.clip(np.ceil(u.max()) + 1, 0, w))
    y0 = int(np.clip(np.floor(v.min()) - 1, 0, h))
    y1 = int(np.clip(np.ceil(v.max()) + 1, 0, h))
    return (x0, y0, x1, y1)


def run_bricks(resources, holder, prep, defines, **kw):
    """:func:`~vdtf.gl.compute_pass.run_compute` brick by brick: front to back (back to front
    for the adjoint), every brick's dispatch starting from the state the one before left.

    Parameters
    ----------
    resources : vdtf.gl.resources.Resources
    holder : BrickedTextures
    prep : vdtf.sampling.Preparation
    defines : dict
        The call's defines; the data texture's (``DATA_KIND``, ``CELL_LAYOUT``, ``PAIR_BITS``,
        ``TF2D_PACKED``) are each brick's own.
    **kw
        As :func:`run_compute` (``histogram``, ``color``, ``weights``, ``adjoint``, ``bare``,
        ``min_transmittance``, ``skip``).

    Returns
    -------
    dict
        :func:`run_compute`'s outputs after the last brick.
    """
    order = holder.order(prep.plan.camera)
    if kw.get("adjoint") is not None:
        order = order[::-1]
    volume = prep.volume
    shading = bool(defines.get("SHADING"))
    two_d = bool(defines.get("TF2D"))
    out = {}
    last = len(order) - 1
    for i, brick in enumerate(order):
        ahead = [b.index for b in order[i + 1:]]
        tex = holder.brick_textures(brick, shading=shading, two_d=two_d, ahead=ahead)
        lo, hi = brick.owned(volume.dims, prep.interpolation)
        d = dict(defines, DATA_KIND=tex.kind, CELL_LAYOUT=tex.cell_layout,
                 PAIR_BITS=tex.pair_bits, HW_FILTER=0, FILTER_PAIRS=0,
                 HAS_NONFINITE=int(bool(volume.has_nonfinite) and tex.kind == 0))
        if two_d:
            d["TF2D_PACKED"] = int(tex.gradmag_packed)
        nz, ny, nx = (s.stop - s.start for s in brick.block)
        out = run_compute(resources, tex, prep, d, brick={
            "offset": brick.start, "dims": (nx, ny, nz), "lo": lo, "hi": hi,
            "first": i == 0, "last": i == last, "box": screen_box(lo, hi, prep)}, **kw)
    return out
