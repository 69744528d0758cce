"""Where the reference reads voxels: the volume's array, or bricks read on demand.

The reference's sweeps read voxel values only through :func:`voxel_reader`, at flat indices
``(z·ny + y)·nx + x``. For a volume in memory within the budget that is the array itself. For a
lazy volume (a zarr or Dask array, :attr:`vdtf.Volume.is_lazy`), or one over the budget of
:func:`memory_budget` (what ``ReferenceRenderer(memory_budget=...)`` sets for its calls), the
values come from cubic bricks read with ``Volume.read_block`` and kept while they fit the
budget, least recently used first out (:class:`BrickedVoxels`). A voxel has the same value in
whatever brick it is read from, so the sweep computes exactly what it computes on the array:
the same samples, the same weights, bit for bit. The shading gradient and the normalized
gradient magnitude of 2D transfer functions are made brick by brick from a block with one voxel
more on each side, whose central differences at the brick's voxels are the whole volume's.

numpy only.
"""

from __future__ import annotations

import contextlib
import contextvars
import weakref
from collections import OrderedDict

import numpy as np

__all__ = ["BrickedVoxels", "voxel_reader", "memory_budget", "brick_count", "REFERENCE_BRICK",
           "DEFAULT_LAZY_BUDGET"]

#: Largest edge (voxels) of the reference's bricks.
REFERENCE_BRICK = 64
#: Bytes of bricks the reference keeps for a lazy volume when no budget is set.
DEFAULT_LAZY_BUDGET = 512 * 2**20

_BUDGET = contextvars.ContextVar("vdtf_reference_budget", default=None)
_SOURCES = weakref.WeakKeyDictionary()  # volume -> BrickedVoxels


@contextlib.contextmanager
def memory_budget(nbytes):
    """Within the block the reference reads a volume over ``nbytes`` (``None``: no limit)
    brick by brick, keeping at most ``nbytes`` of bricks."""
    token = _BUDGET.set(None if nbytes is None else int(nbytes))
    try:
        yield
    finally:
        _BUDGET.reset(token)


class BrickedVoxels:
    """A volume's voxels read in bricks of ``edge`` voxels, at most ``budget`` bytes kept.

    Parameters
    ----------
    volume : vdtf.Volume
    budget : int
        Bytes of bricks (raw data, gradients and gradient magnitudes together) kept at once.
    edge : int, optional
        Voxels per brick and axis; default: what lets eight bricks of values and gradients fit
        the budget, from 8 to :data:`REFERENCE_BRICK`.
    """

    def __init__(self, volume, budget, edge=None):
        self._volume = weakref.ref(volume)
        self.budget = int(budget)
        if edge is None:  # eight bricks of values and gradients fit the budget, 8 to 64 voxels
            per = np.dtype(volume.dtype).itemsize + 32
            edge = int((self.budget / (8 * per)) ** (1 / 3)) // 8 * 8
            edge = min(max(edge, 8), REFERENCE_BRICK)
        self.edge = int(edge)
        self.shape = tuple(int(n) for n in volume.shape)
        self.counts = tuple(-(-n // self.edge) for n in self.shape)  # (z, y, x)
        self._cache = OrderedDict()  # (kind, bz, by, bx) -> array
        self._held = 0
        self.reads = 0
        self._key = (volume.value_range, tuple(volume.spacing.tolist()))

    @property
    def bricks(self):
        """Bricks in the volume."""
        return int(np.prod(self.counts))

    def _block(self, kind, b):
        key = (kind,) + b
        arr = self._cache.get(key)
        if arr is not None:
            self._cache.move_to_end(key)
            return arr
        vol = self._volume()
        e = self.edge
        lo = [k * e for k in b]
        hi = [min((k + 1) * e, n) for k, n in zip(b, self.shape)]
        if kind == "values":
            block = tuple(slice(a, z) for a, z in zip(lo, hi))
            arr = np.ascontiguousarray(vol.read_block(block))
        else:  # central differences need one voxel more on each side
            alo = [max(a - 1, 0) for a in lo]
            ahi = [min(z + 1, n) for z, n in zip(hi, self.shape)]
            crop = tuple(slice(a - c, a - c + (z - a)) for a, z, c in zip(lo, hi, alo))
            arr = _derived(vol, kind, tuple(slice(a, z) for a, z in zip(alo, ahi)))[crop]
            arr = np.ascontiguousarray(arr)
        self.reads += 1
        while self._cache and self._held + arr.nbytes > self.budget:
            self._held -= self._cache.popitem(last=False)[1].nbytes
        self._cache[key] = arr
        self._held += arr.nbytes
        return arr

    def take(self, flat, kind="values"):
        """The voxels at flat indices ``flat`` (``kind``: ``"values"`` the data, ``"gradient"``
        the shading gradient ``(M, 3)``, ``"gradmag"`` the normalized gradient magnitude)."""
        flat = np.asarray(flat, dtype=np.int64)
        nz, ny, nx = self.shape
        z, rest = np.divmod(flat, ny * nx)
        y, x = np.divmod(rest, nx)
        e = self.edge
        bz, by, bx = z // e, y // e, x // e
        code = (bz * self.counts[1] + by) * self.counts[2] + bx
        order = np.argsort(code, kind="stable")
        starts = np.flatnonzero(np.r_[True, code[order][1:] != code[order][:-1]])
        out = None
        for i, s0 in enumerate(starts):
            s1 = starts[i + 1] if i + 1 < len(starts) else order.size
            sel = order[s0:s1]
            b = (int(bz[sel[0]]), int(by[sel[0]]), int(bx[sel[0]]))
            arr = self._block(kind, b)
            v = arr[z[sel] - b[0] * e, y[sel] - b[1] * e, x[sel] - b[2] * e]
            if out is None:
                out = np.empty((flat.size,) + v.shape[1:], dtype=v.dtype)
            out[sel] = v
        if out is None:
            trail = (3,) if kind == "gradient" else ()
            dtype = self._volume().dtype if kind == "values" else np.float64
            out = np.empty((0,) + trail, dtype=dtype)
        return out


def _derived(volume, kind, block):
    """The shading gradient or the normalized gradient magnitude of a block of ``volume``
    (computed on the block, exact in its interior)."""
    from ..shading import gradient_field
    from ..volume import Volume

    spacing = np.asarray(volume.spacing, dtype=np.float64)
    sub = Volume(np.ascontiguousarray(volume.read_block(block)), spacing=spacing,
                 value_range=volume.value_range)
    if kind == "gradient":
        return gradient_field(sub)
    sub.gradient_range = volume.gradient_range
    return sub.normalize_gradient()


def source(volume):
    """The :class:`BrickedVoxels` the reference reads ``volume`` through, or ``None`` for the
    array itself (in memory and within the budget)."""
    budget = _BUDGET.get()
    lazy = bool(getattr(volume, "is_lazy", False))
    if not lazy and (budget is None or volume.nbytes <= budget):
        return None
    if budget is None:
        budget = DEFAULT_LAZY_BUDGET
    src = _SOURCES.get(volume)
    key = (volume.value_range, tuple(volume.spacing.tolist()))
    if src is None or src.budget != budget or src._key != key:
        src = BrickedVoxels(volume, budget)
        _SOURCES[volume] = src
    return src


def voxel_reader(volume, kind="values"):
    """A function of flat voxel indices giving ``volume``'s voxels of ``kind`` (``"values"``,
    ``"gradient"``, ``"gradmag"``): from the array (the gradients computed whole, once per
    call) or, for a lazy volume or one over the budget, from its bricks."""
    src = source(volume)
    if src is not None:
        return lambda flat: src.take(flat, kind)
    if kind == "values":
        data = volume.data
    elif kind == "gradient":
        from ..shading import gradient_field

        data = gradient_field(volume)
    else:
        data = volume.normalize_gradient()
    nz, ny, nx = data.shape[:3]
    flat = data.reshape((nz * ny * nx,) + data.shape[3:])
    return flat.__getitem__


def brick_count(volume):
    """``info["bricks"]`` of a reference call: the bricks of :func:`source` (1: the array)."""
    src = source(volume)
    return 1 if src is None else src.bricks
