"""The GPU copies of one volume, kept and dropped as one object.

A :class:`VolumeTextures` holds the data texture (always), the gradient texture (made on the
first shaded render) and the normalized, filterable copy (made on the first
``render(..., filtering="texture")``). The renderer keeps one of them, for the volume it drew
last; a new volume, :meth:`vdtf.Renderer.invalidate` or a lost context replaces the whole object,
so no texture of an old volume or of a dead context can outlive the others.

Before anything is allocated, :func:`plan_upload` decides from the shape and dtype alone whether
the data texture fits the renderer's memory budget and the driver's 3-D texture limit: it goes
up whole, or (``on_large="downsample"``) every ``f``-th voxel goes up with a
:class:`DownsampledWarning`, or (``on_large="error"``, the default) a ``ValueError`` names the
size, the budget and the keywords that change them. A volume therefore never reaches the driver
when it cannot hold it.
"""

from __future__ import annotations

import math
import warnings
import weakref

import numpy as np

from .. import validation
# the checks of the upload's arguments live in vdtf.validation; importable from here too
from ..validation import check_data_layout, check_memory_budget, check_on_large

__all__ = ["VolumeTextures", "TEX_FORMAT", "FILTER_FORMAT", "rebase_on_upload",
           "rebased_float32", "ON_LARGE", "DownsampledWarning", "UploadPlan", "plan_upload",
           "texture_bytes", "downsample", "check_memory_budget", "check_on_large",
           "DATA_LAYOUTS", "check_data_layout", "cell_corners", "cell_corners_8", "cell_factor",
           "CELL_AUTO_MAX_BYTES", "CELL8_MAX_BYTES", "CELL_LAYOUTS", "takes_cells",
           "texel_layout", "PAIR_FORMATS", "takes_pairs", "z_pairs", "format_bytes",
           "gradient_magnitude_bytes", "needs_bricks", "texture_nbytes"]

#: What a renderer does with a volume over its memory budget or texture limit.
ON_LARGE = validation.ON_LARGE

#: Layouts of the data texture: ``"cell"`` (a cell's corners a texel, so that a trilinear
#: interpolation takes one or two fetches instead of eight: all eight corners for 8-bit unsigned
#: data up to :data:`CELL8_MAX_BYTES`, packed in an RG32UI texel, eight times the memory; the
#: four of a cell's face otherwise, four times the memory), ``"gather"`` (one value a texel in a
#: 2-D array texture, a layer a z slice, whose ``textureGather`` returns a cell face's four
#: corners: two fetches at the voxel layout's memory), ``"pair"`` (as ``"gather"``, but a texel
#: holds a voxel and its z neighbour, so that one ``textureGather`` returns all eight corners
#: of a cell, at twice the memory: 8- and 16-bit integer data, :data:`PAIR_FORMATS`; other
#: data take ``"gather"``), ``"voxel"`` (one value a texel of a 3-D texture, eight fetches),
#: ``"auto"`` (cells where they stay small, :data:`CELL_AUTO_MAX_BYTES`, else pairs where
#: :func:`takes_pairs` says so, else ``"gather"``).
DATA_LAYOUTS = validation.DATA_LAYOUTS

#: ``CELL_LAYOUT`` of ``common.glsl`` for each texel layout.
CELL_LAYOUTS = {"voxel": 0, "cell4": 1, "cell8": 2, "gather": 3, "pair": 4}

#: The ``"pair"`` layout's texel for each data type: (unsigned numpy dtype of a pair, moderngl
#: dtype, ``PAIR_BITS`` of ``common.glsl``). A voxel's bits fill the low half, its z
#: neighbour's the high half (signed data as two's complement, sign-extended in the shader).
PAIR_FORMATS = {
    np.dtype(np.uint8): (np.uint16, "u2", 8), np.dtype(np.int8): (np.uint16, "u2", 8),
    np.dtype(np.uint16): (np.uint32, "u4", 16), np.dtype(np.int16): (np.uint32, "u4", 16),
}

#: ``data_layout="auto"`` takes cells only up to this many bytes of cell texture, and only within
#: a quarter of the memory budget; beyond, the ``"gather"`` layout. A render is bound by the
#: texture's memory traffic once the cells outgrow the caches (llvmpipe, renders and VHs from
#: four views, benchmarks/layout_speed.py: ``"gather"`` takes 0.8-1.4× the time of the tooth's
#: 12 MiB of cells, 1.05-1.4× at 512², and about as much against a crop of the foot with 31 MiB;
#: 0.64-0.99× of the foot's 64 MiB at 256² and 0.91-1.23× at 512²; a crop with 54 MiB ties on
#: average: docs/benchmarks.md).
CELL_AUTO_MAX_BYTES = 32 * 2**20

#: Bytes of data a slab of the upload takes (:meth:`VolumeTextures._layout_texture`).
UPLOAD_SLAB_BYTES = 32 * 2**20

#: Uploads at least this large check the driver's error flag for GL_OUT_OF_MEMORY.
_CHECKED_UPLOAD_BYTES = 256 * 2**20


class DownsampledWarning(UserWarning):
    """A volume went to the GPU downsampled, to fit the memory budget or the texture limit."""

#: numpy dtype -> (moderngl dtype, DATA_KIND of common.glsl)
TEX_FORMAT = {
    np.dtype(np.uint8): ("u1", 1), np.dtype(np.uint16): ("u2", 1), np.dtype(np.uint32): ("u4", 1),
    np.dtype(np.int8): ("i1", 2), np.dtype(np.int16): ("i2", 2), np.dtype(np.int32): ("i4", 2),
    np.dtype(np.float32): ("f4", 0),
}

#: numpy dtype -> (normalized moderngl dtype, value per texel unit, offset) of the filtered copy
FILTER_FORMAT = {
    np.dtype(np.uint8): ("f1", 255.0, 0.0), np.dtype(np.uint16): ("nu2", 65535.0, 0.0),
    # int16 as offset binary in a unorm16 texture (snorm16 filters coarsely on llvmpipe)
    np.dtype(np.int16): ("nu2", 65535.0, -32768.0), np.dtype(np.float32): ("f4", 1.0, 0.0),
}

#: dtypes whose 2D texture is packed as RG16UI, with the offset that makes the value unsigned
_PACKED_2D = {np.dtype(np.uint8): 0, np.dtype(np.uint16): 0, np.dtype(np.int8): 32768,
              np.dtype(np.int16): 32768}

#: bytes of one component of each moderngl texture dtype
_TEXEL_BYTES = {"f1": 1, "u1": 1, "i1": 1, "nu1": 1, "ni1": 1, "f2": 2, "u2": 2, "i2": 2,
                "nu2": 2, "ni2": 2, "f4": 4, "u4": 4, "i4": 4}

_NEAREST = 0x2600  # GL_NEAREST
_LINEAR = 0x2601   # GL_LINEAR


def rebase_on_upload(volume):
    """Whether ``volume`` goes to the GPU as float32 ``(v − lo)·2^k`` rather than as its own values.

    So it does when float32 arithmetic on the raw values would lose them: dtypes without a texture
    format (float64, 64-bit integers), float32 data whose range is wider than 2^100 or narrower
    than 2^-100, and 32-bit integers beyond 2^24 (where float32 stops holding every integer).
    """
    dt = np.dtype(volume.dtype)
    if dt not in TEX_FORMAT:
        return True
    lo, hi = volume.value_range
    if dt == np.float32:
        return not 2.0 ** -100 <= hi - lo <= 2.0 ** 100
    if dt.itemsize == 4:
        return max(abs(v) for v in (*volume.data_range, lo, hi)) > 2.0 ** 24
    return False


def rebased_float32(volume):
    """float32 ``(v − lo)·2^k`` with ``2^k`` the power of two nearest below ``1/(hi − lo)``, ±inf
    voxels first set to ``hi``/``lo`` (design §2), NaN kept; and the range ``(0, (hi − lo)·2^k)``
    the shaders use for it. Scaling by a power of two is exact, so integer values on a bin edge
    stay on it."""
    scale, rng = rebase_scale(volume)
    nz = volume.shape[0]
    out = np.empty(volume.shape, np.float32)
    step = max(1, (1 << 21) // max(1, volume.shape[1] * volume.shape[2]))
    for z0 in range(0, nz, step):
        out[z0:z0 + step] = rebased_slab(volume, z0, min(z0 + step, nz), scale)
    return out, rng


def rebase_scale(volume):
    """The power of two ``2^k`` of :func:`rebased_float32` and the range ``(0, (hi − lo)·2^k)``."""
    lo, hi = volume.value_range
    span = hi - lo
    if not math.isfinite(span):
        raise ValueError(f"value_range {volume.value_range} is wider than a float64 can hold")
    scale = 2.0 ** -math.floor(math.log2(span))
    return scale, (0.0, span * scale)


def source_slab(volume, z0, z1):
    """The voxels ``z0 .. z1 − 1`` of ``volume`` (``Volume.read_block``: from its store for a
    lazy volume, a view of ``Volume.data`` otherwise)."""
    ny, nx = volume.shape[1:]
    return volume.read_block((slice(z0, z1), slice(0, ny), slice(0, nx)))


def rebased_slab(volume, z0, z1, scale):
    """The slices ``z0 .. z1 − 1`` of :func:`rebased_float32` (``scale`` from
    :func:`rebase_scale`)."""
    lo, hi = volume.value_range
    with np.errstate(over="ignore", invalid="ignore"):
        v = source_slab(volume, z0, z1).astype(np.float64)
        if volume.has_nonfinite:
            v[np.isposinf(v)] = hi
            v[np.isneginf(v)] = lo
        v = (v - lo) * scale
        np.clip(v, -2.0 ** 100, 2.0 ** 100, out=v)
    return v.astype(np.float32)


def volume_key(volume):
    """What identifies an upload: the object, its data buffer, shape and dtype (and the value
    range where the upload is rebased on it)."""
    rebase = rebase_on_upload(volume)
    if getattr(volume, "is_lazy", False):  # read from its store: nothing in memory to point at
        return (id(volume), None, tuple(volume.shape), np.dtype(volume.dtype).str,
                volume.value_range if rebase else None)
    return (id(volume), volume.data.__array_interface__["data"][0], volume.data.shape,
            volume.data.dtype.str, volume.value_range if rebase else None)


def format_bytes(nbytes):
    """``nbytes`` for a message: bytes below 1 MiB, else MiB or GiB.

    Examples
    --------
    >>> format_bytes(1000), format_bytes(3 * 2**20), format_bytes(2**31)
    ('1,000 bytes', '3.0 MiB', '2.00 GiB')
    """
    if nbytes < 2**20:
        return f"{int(nbytes):,} bytes"
    return f"{nbytes / 2**20:,.1f} MiB" if nbytes < 2**30 else f"{nbytes / 2**30:,.2f} GiB"


_mib = format_bytes

#: uint8 data packs all eight corners of a cell in a texel up to this many bytes of texture, and
#: a face's four beyond: one fetch a sample is faster while the texture is small enough for the
#: caches, two fetches from a texture half the size beyond (llvmpipe, the foot's 256³: 55 ms
#: against 66 ms a 256² render; the tooth's 12 MiB: 17 ms against 21 ms).
CELL8_MAX_BYTES = 64 * 2**20


def cell_factor(dtype, nbytes=0):
    """How many times the voxel layout's memory the cell layout takes for ``nbytes`` of data of
    ``dtype`` (as uploaded): 8 for uint8 up to :data:`CELL8_MAX_BYTES` of cells (all eight
    corners), else 4 (the four of a face)."""
    if np.dtype(dtype) == np.uint8 and 8 * int(nbytes) <= CELL8_MAX_BYTES:
        return 8
    return 4


def takes_cells(layout, dtype, nbytes, budget=None):
    """Whether a data texture of ``nbytes`` of ``dtype`` goes up in the cell layout: always for
    ``layout="cell"``, never for ``"voxel"`` or ``"gather"``, and for ``"auto"`` where the cells
    take at most :data:`CELL_AUTO_MAX_BYTES` and a quarter of ``budget`` (``None``: no budget).

    Examples
    --------
    >>> import numpy as np
    >>> takes_cells("auto", np.uint8, 128**3), takes_cells("auto", np.uint8, 256**3)
    (True, False)
    >>> takes_cells("auto", np.float32, 4 * 64**3, budget=2**20)
    False
    >>> takes_cells("cell", np.uint8, 512**3)
    True
    """
    layout = check_data_layout(layout)
    if layout != "auto":
        return layout == "cell"
    need = cell_factor(dtype, nbytes) * int(nbytes)
    return need <= CELL_AUTO_MAX_BYTES and (budget is None or 4 * need <= budget)


def texel_layout(layout, dtype, shape, budget=None, max_layers=None, max_bytes=None):
    """The texel layout a data texture of ``shape`` ``(nz, ny, nx)`` and ``dtype`` goes up in
    (a key of :data:`CELL_LAYOUTS`) for ``data_layout=layout``.

    ``"cell"`` gives ``"cell8"`` or ``"cell4"`` (:func:`cell_factor`); ``"auto"`` the cells
    where :func:`takes_cells` says so, else ``"pair"`` where :func:`takes_pairs` says so, else
    ``"gather"``; ``"pair"`` for data without a pair format gives ``"gather"``. ``"gather"`` and
    ``"pair"`` need a layer a z slice: with more slices than ``max_layers`` (the driver's
    ``GL_MAX_ARRAY_TEXTURE_LAYERS``) they fall back to ``"voxel"``. ``"auto"`` takes no layout
    wider than ``max_bytes`` (the driver's largest texture) where the voxels fit it.

    Examples
    --------
    >>> import numpy as np
    >>> texel_layout("auto", np.uint8, (64, 64, 64)), texel_layout("auto", np.uint8, (256,) * 3)
    ('cell8', 'pair')
    >>> texel_layout("auto", np.float32, (256,) * 3), texel_layout("pair", np.float32, (8,) * 3)
    ('gather', 'gather')
    >>> texel_layout("cell", np.float32, (64, 64, 64)), texel_layout("voxel", np.uint8, (8,) * 3)
    ('cell4', 'voxel')
    >>> texel_layout("gather", np.uint8, (4096, 64, 64), max_layers=2048)
    'voxel'
    """
    layout = check_data_layout(layout)
    nbytes = int(np.prod(shape)) * np.dtype(dtype).itemsize
    if layout == "auto" and max_bytes is not None and budget is not None:
        budget = min(budget, 2 * int(max_bytes))  # pairs (twice the data) within max_bytes
    elif layout == "auto" and max_bytes is not None:
        budget = 2 * int(max_bytes)
    if takes_cells(layout, dtype, nbytes, budget):
        return "cell8" if cell_factor(dtype, nbytes) == 8 else "cell4"
    if layout == "voxel" or (max_layers is not None and int(shape[0]) > int(max_layers)):
        return "voxel"
    return "pair" if takes_pairs(layout, dtype, nbytes, budget) else "gather"


def takes_pairs(layout, dtype, nbytes, budget=None):
    """Whether a data texture of ``nbytes`` of ``dtype``, not in cells, goes up in the
    ``"pair"`` layout: for 8- and 16-bit integer data (:data:`PAIR_FORMATS`), with
    ``layout="pair"`` always and with ``"auto"`` where the pairs (twice ``nbytes``) take at most
    half of ``budget`` (``None``: no budget). One ``textureGather`` a trilinear sample instead
    of two: on llvmpipe 0.67-0.91× the render time of the ``"gather"`` layout on the foot
    (256³ uint8), the same images (docs/benchmarks.md).

    Examples
    --------
    >>> import numpy as np
    >>> takes_pairs("auto", np.uint8, 256**3), takes_pairs("auto", np.float32, 4 * 256**3)
    (True, False)
    >>> takes_pairs("auto", np.int16, 2 * 256**3, budget=2**26), takes_pairs("gather", np.uint8, 8)
    (False, False)
    """
    layout = check_data_layout(layout)
    if layout not in ("auto", "pair") or np.dtype(dtype) not in PAIR_FORMATS:
        return False
    return layout == "pair" or budget is None or 4 * int(nbytes) <= budget


def z_pairs(data):
    """The ``"pair"`` layout of 8- or 16-bit integer ``data`` (``(nz, ny, nx)``): an array of
    the same shape and twice the bits whose texel ``(k, j, i)`` holds the bits of
    ``v(i, j, k)`` in its low half and those of ``v(i, j, k + 1)`` in its high half (the last
    slice repeats: trilinear interpolation never weights it, common.glsl clamps the cell index
    to ``n − 2``).

    Examples
    --------
    >>> import numpy as np
    >>> z_pairs(np.array([1, 2, 3], dtype=np.uint8).reshape(3, 1, 1)).ravel().tolist()
    [513, 770, 771]
    >>> hex(int(z_pairs(np.array([-1, 1], dtype=np.int16).reshape(2, 1, 1))[0, 0, 0]))
    '0x1ffff'
    """
    data = np.asarray(data)
    if data.dtype not in PAIR_FORMATS:
        raise TypeError(f"the pair layout takes 8- or 16-bit integer data, not {data.dtype}")
    wide, _, bits = PAIR_FORMATS[data.dtype]
    raw = data.view(np.dtype(f"u{data.dtype.itemsize}")).astype(wide)
    out = raw.copy()
    out[:-1] |= raw[1:] << wide(bits)
    out[-1:] |= raw[-1:] << wide(bits)
    return out


def z_pair_channels(data):
    """The pairs of the filtered copy: an ``(nz, ny, nx, 2)`` array of ``data``'s dtype whose
    texel ``(k, j, i)`` holds ``v(i, j, k)`` and ``v(i, j, k + 1)`` as two channels (the last
    slice repeats, as in :func:`z_pairs`). Uploaded as a 2-D array texture, a layer a z slice,
    the texture unit filters both channels bilinearly in one fetch and the shader interpolates
    between them in z, at full precision.

    Examples
    --------
    >>> import numpy as np
    >>> z_pair_channels(np.array([1, 2, 3], dtype=np.uint8).reshape(3, 1, 1))[:, 0, 0].tolist()
    [[1, 2], [2, 3], [3, 3]]
    """
    data = np.asarray(data)
    out = np.empty(data.shape + (2,), dtype=data.dtype)
    out[..., 0] = data
    out[:-1, ..., 1] = data[1:]
    out[-1, ..., 1] = data[-1]
    return out


def cell_corners(data):
    """The cell layout of ``data`` (``(nz, ny, nx)``): an ``(nz, ny, nx, 4)`` array whose
    texel ``(k, j, i)`` holds ``v(i, j, k), v(i+1, j, k), v(i, j+1, k), v(i+1, j+1, k)``, the
    corners of the face ``z = k`` of the cell at ``(i, j, k)``; a neighbour past the last voxel
    of an axis repeats that voxel (trilinear interpolation never weights it: common.glsl
    clamps the cell index to ``n − 2``).

    Examples
    --------
    >>> import numpy as np
    >>> cell_corners(np.arange(4, dtype=np.uint8).reshape(1, 2, 2))[0, 0, 0].tolist()
    [0, 1, 2, 3]
    """
    out = np.empty(data.shape + (4,), dtype=data.dtype)
    for c, (dy, dx) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
        ny, nx = data.shape[1] - dy, data.shape[2] - dx      # by slices, without copies
        out[:, :ny, :nx, c] = data[:, dy:, dx:]
        if dx:                                               # the last column repeats
            out[:, :ny, nx:, c] = data[:, dy:, -1:]
        if dy:                                               # the last row repeats
            out[:, ny:, :nx, c] = data[:, -1:, dx:]
        if dx and dy:
            out[:, ny:, nx:, c] = data[:, -1:, -1:]
    return out


def cell_corners_8(data):
    """The cell layout of 8-bit unsigned ``data``: an ``(nz, ny, nx, 2)`` uint32 array whose
    texel ``(k, j, i)`` holds the eight corners of the cell at ``(i, j, k)``, byte ``c`` of word
    ``w`` the corner ``c`` of :func:`cell_corners` on the face ``z = k + w`` (the last face
    repeats), so that common.glsl reads a cell in one fetch.

    Examples
    --------
    >>> import numpy as np
    >>> t = cell_corners_8(np.arange(8, dtype=np.uint8).reshape(2, 2, 2))[0, 0, 0]
    >>> [int(w >> (8 * c)) & 255 for w in t for c in range(4)]
    [0, 1, 2, 3, 4, 5, 6, 7]
    """
    q0 = cell_corners(np.asarray(data, np.uint8))
    q1 = np.concatenate([q0[1:], q0[-1:]], axis=0)
    both = np.ascontiguousarray(np.concatenate([q0, q1], axis=-1)).astype("<u1", copy=False)
    return both.view("<u4")


def texture_bytes(shape, dtype, *, rebased=False):
    """Bytes of the data texture of a volume of ``shape`` and ``dtype`` (float32, 4 bytes a
    voxel, for a dtype without a texture format or a ``rebased`` upload)."""
    dtype = np.dtype(dtype)
    per = 4 if rebased or dtype not in TEX_FORMAT else dtype.itemsize
    return int(np.prod([int(n) for n in shape], dtype=np.int64)) * per


class UploadPlan:
    """What :func:`plan_upload` decided.

    Attributes
    ----------
    factor : int
        1: the volume goes up whole; ``f > 1``: every ``f``-th voxel on each axis.
    shape : tuple of int
        ``(nz, ny, nx)`` uploaded.
    nbytes : int
        Bytes of the data texture.
    budget : int or None
        The budget it was held to.
    reason : str or None
        Why it was downsampled.
    """

    def __init__(self, factor, shape, nbytes, budget, reason=None):
        self.factor, self.shape, self.nbytes, self.budget, self.reason = \
            factor, shape, nbytes, budget, reason

    def __repr__(self):
        return f"UploadPlan(factor={self.factor}, shape={self.shape}, nbytes={self.nbytes})"


def plan_upload(volume, *, max_size, budget=None, on_large="error", budget_source=None):
    """Decide, from the shape and dtype alone, how ``volume`` goes to the GPU.

    Parameters
    ----------
    volume : Volume
    max_size : int
        The driver's 3-D texture limit per axis.
    budget : int, optional
        Bytes the data texture may take (``None``: no limit but ``max_size``).
    on_large : {"error", "downsample"}
        Over the budget or the limit: raise, or take every ``f``-th voxel with the smallest
        ``f`` that fits.
    budget_source : str, optional
        Where the budget comes from, for the message.

    Returns
    -------
    UploadPlan

    Raises
    ------
    ValueError
        With ``on_large="error"``, for a volume over the budget or the limit; the message
        names the size, the budget and the keywords ``memory_budget`` and ``on_large``.
    """
    on_large = check_on_large(on_large)
    shape = tuple(int(n) for n in volume.shape)
    rebased = rebase_on_upload(volume)
    need = texture_bytes(shape, volume.dtype, rebased=rebased)
    over_budget = budget is not None and need > budget
    over_limit = max(shape) > max_size
    if not over_budget and not over_limit:
        return UploadPlan(1, shape, need, budget)
    nz, ny, nx = shape
    if over_limit:
        what = (f"{nx}x{ny}x{nz} voxels (x, y, z) exceeds this driver's 3-D texture limit of "
                f"{max_size} per axis")
    else:
        src = f" ({budget_source})" if budget_source else ""
        what = (f"{nx}x{ny}x{nz} {volume.dtype} voxels need a texture of {_mib(need)}, "
                f"over the memory budget of {_mib(budget)}{src}")
    if on_large == "error":
        raise ValueError(f"volume of {what}. Pass Renderer(on_large='downsample') to upload "
                         f"every f-th voxel, Renderer(memory_budget=<bytes>) to change the "
                         f"budget, or downsample the volume first")
    for f in range(2, max(shape) + 1):
        sub = tuple(-(-n // f) for n in shape)
        if min(sub) < 2:
            break
        nbytes = texture_bytes(sub, volume.dtype, rebased=rebased)
        if max(sub) <= max_size and (budget is None or nbytes <= budget):
            return UploadPlan(f, sub, nbytes, budget, reason=what)
    raise ValueError(f"volume of {what}, and even the coarsest downsampling (2 voxels on the "
                     f"shortest axis) does not fit; raise Renderer(memory_budget=<bytes>)")


def gradient_magnitude_bytes(volume):
    """Bytes a voxel of the value-and-gradient texture of 2D transfer functions takes
    (:meth:`VolumeTextures.gradient_magnitude_texture`): 4 for 8- and 16-bit integer data
    (packed), else 8."""
    return 4 if np.dtype(volume.dtype) in _PACKED_2D and not rebase_on_upload(volume) else 8


def needs_bricks(volume, budget, extra, max_size, max_bytes=None):
    """Why ``volume`` must go up in bricks under ``budget`` with ``extra`` bytes a voxel of
    gradient copies beside its data texture, or ``None`` when it fits in one texture.

    Examples
    --------
    >>> from vdtf import Volume
    >>> vol = Volume(np.zeros((64, 64, 64), np.uint8))
    >>> needs_bricks(vol, 2**20, 0, 2048) is None, needs_bricks(vol, 2**17, 0, 2048) is None
    (True, False)
    >>> needs_bricks(vol, 2**20, 12, 2048)
    '64x64x64 uint8 voxels with 12 bytes a voxel of gradient copies need 3.2 MiB, over the memory budget of 1.0 MiB'
    """
    shape = tuple(int(n) for n in volume.shape)
    nz, ny, nx = shape
    if max(shape) > max_size:
        return (f"{nx}x{ny}x{nz} voxels exceed this driver's 3-D texture limit of {max_size} "
                f"per axis")
    data = texture_bytes(shape, volume.dtype, rebased=rebase_on_upload(volume))
    if max_bytes is not None and data > max_bytes:
        return (f"{nx}x{ny}x{nz} {volume.dtype} voxels need a texture of {_mib(data)}, over "
                f"this driver's largest texture ({_mib(max_bytes)})")
    need = data + int(extra) * nx * ny * nz
    if need <= budget:
        return None
    with_extra = f" with {int(extra)} bytes a voxel of gradient copies" if extra else ""
    return (f"{nx}x{ny}x{nz} {volume.dtype} voxels{with_extra} need {_mib(need)}, over the "
            f"memory budget of {_mib(budget)}")


def texture_nbytes(tex):
    """Bytes of one moderngl texture (3-D or 2-D array)."""
    return int(tex.width * tex.height * getattr(tex, "depth", getattr(tex, "layers", 1))
               * tex.components * _TEXEL_BYTES.get(tex.dtype, 4))


def downsample(volume, factor):
    """Every ``factor``-th voxel of ``volume`` on each axis, as a new Volume over (almost) the
    same box.

    The kept voxels are exact values of the original (no averaging, so the distribution of
    values, which the visibility histogram bins, is a subsample of the original's); the
    spacing grows ``factor`` times, and the grid is centred in the original box (at most
    ``factor − 1`` voxels are left out per axis, split between both ends). The value range is
    the original's, so normalized values and bins are the same.
    """
    factor = int(factor)
    if factor == 1:
        return volume
    from ..volume import Volume

    data = volume.data
    starts = [((n - 1) % factor) // 2 for n in data.shape]       # (z, y, x)
    sub = np.ascontiguousarray(data[starts[0]::factor, starts[1]::factor, starts[2]::factor])
    spacing = np.asarray(volume.spacing, dtype=np.float64)
    origin = np.asarray(volume.origin, dtype=np.float64) + np.array(starts[::-1]) * spacing
    return Volume(sub, spacing=spacing * factor, origin=origin, value_range=volume.value_range,
                  name=volume.name, metadata=dict(volume.metadata, downsampled=factor))


class VolumeTextures:
    """The data, gradient and filtered textures of one volume on one context.

    Parameters
    ----------
    ctx : moderngl.Context
    volume : Volume
    max_size : int
        The driver's 3-D texture limit per axis.
    budget : int, optional
        Bytes these textures may take together (``None``: no limit).
    on_large : {"error", "downsample"}
        What a volume over the budget or the limit gets (:func:`plan_upload`).
    budget_source : str, optional
        Where the budget comes from, for messages.
    max_layers : int, optional
        The driver's 2-D array texture limit (``GL_MAX_ARRAY_TEXTURE_LAYERS``): a deeper volume
        cannot take the ``"gather"`` or ``"pair"`` layouts (:func:`texel_layout`); ``None``: no
        limit.
    layout : {"auto", "cell", "voxel", "gather", "pair"}
        The data texture's layout (:data:`DATA_LAYOUTS`, :func:`texel_layout`); ``"auto"``:
        cells where the cell texture is at most :data:`CELL_AUTO_MAX_BYTES` and a quarter of
        the budget, else pairs (8- and 16-bit integers, within half the budget), else
        ``"gather"``.

    Attributes
    ----------
    data : moderngl.Texture3D or moderngl.TextureArray
        The values in the data's own dtype (uint8 stays one byte a voxel), or float32
        ``(v − lo)·2^k`` where :func:`rebase_on_upload` says so; in the cell layout four of them
        a texel (:func:`cell_corners`); in the ``"gather"`` layout a 2-D array texture, a layer
        a z slice; in the ``"pair"`` layout the same with a voxel and its z neighbour a texel
        (:func:`z_pairs`).
    cell : bool
        Whether ``data`` has the cell layout.
    texels : str
        The texel layout ``data`` went up in (a key of :data:`CELL_LAYOUTS`,
        :func:`texel_layout`).
    cell_layout : int
        ``CELL_LAYOUT`` of ``common.glsl`` for ``texels`` (:data:`CELL_LAYOUTS`): 0 voxels, 1 a
        face's four corners a texel, 2 all eight corners of a uint8 cell in an RG32UI texel, 3
        voxels in a 2-D array texture read by ``textureGather``, 4 the same with z pairs.
    kind : int
        ``DATA_KIND`` of ``common.glsl`` (0 float, 1 unsigned, 2 signed integers).
    pair_bits : int
        ``PAIR_BITS`` of ``common.glsl``: the bits of a voxel in a pair texel (8 or 16; 0
        outside the ``"pair"`` layout).
    value_range : tuple of float
        The ``(lo, hi)`` the shaders normalize with (the volume's, or the rebased one).
    gradient : moderngl.Texture3D or None
        Made by :meth:`gradient_texture`.
    filtered : moderngl.TextureArray, moderngl.Texture3D or None
        Made by :meth:`filtered_texture`: z pairs in a 2-D array texture
        (:func:`z_pair_channels`), or a 3-D texture where the pairs do not fit.
    filter_pairs : bool
        Whether ``filtered`` holds z pairs (``FILTER_PAIRS`` of ``common.glsl``).
    filter_scale : (float, float)
        Value of a filtered texel ``t``: ``t·scale + offset``.
    plan : UploadPlan
        How the volume went up.
    proxy : Volume or None
        The downsampled volume that went up in its place (``None``: the volume itself); the
        passes sample it, with its own dims and spacing.

    Raises
    ------
    ValueError
        For a volume beyond the texture limit or the budget (``on_large="error"``).
    TypeError
        For data of a dtype that cannot be uploaded.
    MemoryError
        When the driver cannot hold the texture.
    """

    def __init__(self, ctx, volume, max_size, *, budget=None, on_large="error",
                 budget_source=None, layout="auto", max_layers=None, max_bytes=None):
        dtype = np.dtype(volume.dtype)
        fmt = TEX_FORMAT.get(dtype)
        if fmt is None and dtype.kind not in "uifb":
            raise TypeError(f"cannot upload volume data of dtype {dtype}")
        self.max_bytes = max_bytes
        self.ctx = ctx
        self.key = None
        self.budget = budget
        self.budget_source = budget_source
        self.layout = check_data_layout(layout)
        self.max_layers = max_layers
        self.data = self.gradient = self.filtered = None
        self.plan = plan_upload(volume, max_size=max_size, budget=budget, on_large=on_large,
                                budget_source=budget_source)
        self.proxy = None
        if self.plan.factor > 1:
            self.proxy = downsample(volume, self.plan.factor)
            nz, ny, nx = self.plan.shape
            warnings.warn(f"vdtf.Renderer: {self.plan.reason}; uploading every f-th voxel "
                          f"(f = {self.plan.factor}: {nx}x{ny}x{nz}, {_mib(self.plan.nbytes)}) "
                          f"instead (on_large='downsample')",
                          DownsampledWarning, stacklevel=6)
        self._ref = weakref.ref(volume)
        self._upload(self.proxy if self.proxy is not None else volume)
        self.key = volume_key(volume)

    @property
    def cell(self):
        """Whether ``data`` has the cell layout (``texels`` ``"cell4"`` or ``"cell8"``)."""
        return self.texels in ("cell4", "cell8")

    @property
    def pair_bits(self):
        """``PAIR_BITS`` of ``common.glsl``: half the bits of a pair texel (0 outside the
        ``"pair"`` layout)."""
        return 4 * _TEXEL_BYTES[self.data.dtype] if self.texels == "pair" else 0

    @property
    def filter_pairs(self):
        """Whether the filtered copy holds z pairs in a 2-D array texture
        (:func:`z_pair_channels`), ``FILTER_PAIRS`` of ``common.glsl``."""
        return hasattr(self.filtered, "layers")

    @property
    def cell_layout(self):
        """``CELL_LAYOUT`` of ``common.glsl`` for ``texels``."""
        return CELL_LAYOUTS[self.texels]

    def _upload(self, volume):
        nz, ny, nx = volume.shape
        dtype = np.dtype(volume.dtype)
        fmt = TEX_FORMAT.get(dtype)
        self.value_range = volume.value_range
        scale = None
        if rebase_on_upload(volume):  # float64, 64-bit ints, extreme ranges
            scale, self.value_range = rebase_scale(volume)
            fmt = TEX_FORMAT[np.dtype(np.float32)]
            dtype = np.dtype(np.float32)
        texels = texel_layout(self.layout, dtype, volume.shape, self.budget, self.max_layers,
                              max_bytes=self.max_bytes)
        try:
            tex = self._layout_texture(texels, volume, dtype, fmt, scale)
        except MemoryError:
            if texels in ("gather", "voxel"):
                raise
            # the driver refused the wider layout: one value a texel (on_large="bricks" then
            # goes up in bricks where even that is refused)
            texels = "voxel" if self.max_layers is not None and nz > self.max_layers \
                else "gather"
            tex = self._layout_texture(texels, volume, dtype, fmt, scale)
        self.texels = texels
        tex.filter = (_NEAREST, _NEAREST)
        tex.repeat_x = tex.repeat_y = False
        if texels not in ("gather", "pair"):  # a 2-D array has no third wrap mode (layers clamp)
            tex.repeat_z = False
        self.data = tex
        self.kind = fmt[1]
        self.gradient = None
        self.gradmag = None
        self.gradmag_packed = False
        self.gradmag_offset = 0.0
        self.filtered = None
        self.filter_scale = (1.0, 0.0)
        self._filter_tried = False

    def _layout_texture(self, texels, volume, dtype, fmt, scale):
        """The data texture in the texel layout ``texels``, allocated empty and filled a slab
        of z slices at a time (:data:`UPLOAD_SLAB_BYTES` of data), so that the layout's copy
        (pairs, cells, the rebased float32 values) never exists for the whole volume at once,
        and a lazy volume is read slab by slab from its store."""
        nz, ny, nx = volume.shape
        what = f"{nx}x{ny}x{nz} {volume.dtype} volume"
        if texels == "cell8":
            layout, components, tdtype, array = cell_corners_8, 2, "u4", False
            what += " (cell layout)"
        elif texels == "cell4":
            layout, components, tdtype, array = cell_corners, 4, fmt[0], False
            what += " (cell layout)"
        elif texels == "pair":
            layout, components, tdtype, array = z_pairs, 1, PAIR_FORMATS[dtype][1], True
            what += " (pair layout)"
        else:
            layout, components, tdtype, array = None, 1, fmt[0], texels == "gather"
        per = int(ny) * int(nx) * dtype.itemsize * (8 if texels.startswith("cell") else 2)
        step = int(max(1, min(nz, UPLOAD_SLAB_BYTES // max(per, 1))))
        nbytes = texture_bytes(volume.shape, dtype) * {"cell8": 8, "cell4": 4, "pair": 2}.get(
            texels, 1)
        tex = self._texture((nx, ny, nz), components, None, tdtype, what, array=array,
                            nbytes=nbytes)
        for z0 in range(0, nz, step):
            z1 = min(z0 + step, nz)
            top = min(z1 + 1, nz) if layout is not None else z1  # the next slice, for z pairs
            src = source_slab(volume, z0, top) if scale is None \
                else rebased_slab(volume, z0, top, scale)
            src = np.ascontiguousarray(src)
            if dtype.kind == "b" or src.dtype != dtype:
                src = src.astype(dtype)
            block = src if layout is None else layout(src)[: z1 - z0]
            tex.write(np.ascontiguousarray(block), viewport=(0, 0, z0, nx, ny, z1 - z0),
                      alignment=1)
        return tex

    def _texture(self, size, components, data, dtype, what, array=False, nbytes=None):
        """A 3-D texture of ``data`` (passed by buffer, no copy; ``None``: allocated empty, of
        ``nbytes``), or with ``array`` a 2-D array texture of its z slices; MemoryError when
        the driver cannot hold it (large uploads check the GL error flag for
        GL_OUT_OF_MEMORY)."""
        nbytes = data.nbytes if data is not None else int(nbytes or 0)
        if self.max_bytes is not None and nbytes > self.max_bytes:
            raise MemoryError(f"a {what} of {_mib(nbytes)} is over this driver's largest "
                              f"texture ({_mib(self.max_bytes)})")
        try:
            make = self.ctx.texture_array if array else self.ctx.texture3d
            tex = make(size, components, data=data, dtype=dtype, alignment=1)
        except Exception as exc:
            raise MemoryError(f"could not upload a {what} ({_mib(nbytes)}) to the GPU: "
                              f"{exc}") from exc
        if nbytes >= _CHECKED_UPLOAD_BYTES and self.ctx.error == "GL_OUT_OF_MEMORY":
            tex.release()
            raise MemoryError(f"the driver ran out of memory uploading a {what} "
                              f"({_mib(nbytes)}); lower Renderer(memory_budget=...)")
        return tex

    @property
    def nbytes(self):
        """Bytes of the textures held."""
        return sum(t.width * t.height * getattr(t, "depth", getattr(t, "layers", 1))
                   * t.components * _TEXEL_BYTES.get(t.dtype, 4) for t in self.objects())

    def sampled(self, volume):
        """The volume the passes sample for ``volume``: the downsampled proxy, or itself."""
        return self.proxy if self.proxy is not None else volume

    def holds(self, volume):
        """Whether these are the textures of ``volume`` as it is now."""
        return self.key is not None and self._ref() is volume and self.key == volume_key(volume)

    def gradient_texture(self, volume):
        """The gradient of the normalized values as an RGB32F 3-D texture (shading only),
        made on first use.

        Raises
        ------
        ValueError
            When it does not fit the memory budget beside the data texture.
        """
        if self.gradient is None:
            from ..shading import gradient_field

            volume = self.sampled(volume)
            nz, ny, nx = volume.shape
            need = nx * ny * nz * 12
            if self.budget is not None and self.nbytes + need > self.budget:
                src = f" ({self.budget_source})" if self.budget_source else ""
                raise ValueError(f"shading needs a gradient texture of {_mib(need)} (12 bytes "
                                 f"a voxel); beside the {_mib(self.nbytes)} of the volume it is "
                                 f"over the memory budget of {_mib(self.budget)}{src}. Render "
                                 f"with shading=False or pass Renderer(memory_budget=<bytes>)")
            g = np.ascontiguousarray(gradient_field(volume, dtype=np.float32))
            tex = self._texture((nx, ny, nz), 3, g, "f4", f"{nx}x{ny}x{nz} gradient")
            tex.filter = (_NEAREST, _NEAREST)
            self.gradient = tex
        return self.gradient

    def gradient_magnitude_texture(self, volume):
        """The 3-D texture of 2D transfer functions, made on first use: per voxel the value and
        the normalized gradient magnitude ``g' = q/65535``
        (:meth:`vdtf.Volume.normalize_gradient`), so that one set of fetches interpolates
        both. 8- and 16-bit integer data go as RG16UI (the raw value, offset binary for signed
        data, and ``q``: 4 bytes a voxel, ``packed``), other data as RG32F (``v − lo`` in
        float32 as the shaders' ``fetch()`` computes it, ±inf at the ends of the range, NaN
        kept, and ``g'``). Only 2D transfer functions need it; it is remade when the gradient
        range changes."""
        from ..volume import GRADIENT_LEVELS

        if self.gradmag is not None and self._gradmag_range != volume.gradient_range:
            self.gradmag.release()     # the range was set anew
            self.gradmag = None
        if self.gradmag is None:
            nz, ny, nx = volume.shape
            dt = volume.data.dtype
            packed = dt in _PACKED_2D and not rebase_on_upload(volume)
            need = nx * ny * nz * (4 if packed else 8)
            if self.budget is not None and self.nbytes + need > self.budget:
                src = f" ({self.budget_source})" if self.budget_source else ""
                raise ValueError(f"a 2D transfer function needs a value and gradient texture of "
                                 f"{_mib(need)} ({4 if packed else 8} bytes a voxel); beside "
                                 f"the {_mib(self.nbytes)} of the volume it is over the memory "
                                 f"budget of {_mib(self.budget)}{src}. Pass "
                                 f"Renderer(memory_budget=<bytes>) or downsample the volume")
            g = volume.normalize_gradient()
            self.gradmag_packed = packed
            if self.gradmag_packed:
                vg = np.empty((nz, ny, nx, 2), dtype=np.uint16)
                raw = volume.data.astype(np.int32)
                vg[..., 0] = raw + _PACKED_2D[dt]
                vg[..., 1] = np.rint(g * GRADIENT_LEVELS).astype(np.uint16)
                self.gradmag_offset = -float(_PACKED_2D[dt])
                fmt = "u2"
            else:
                lo, hi = (np.float32(v) for v in self.value_range)
                vg = np.empty((nz, ny, nx, 2), dtype=np.float32)
                if rebase_on_upload(volume):
                    v = rebased_float32(volume)[0]
                else:
                    v = volume.data.astype(np.float32)
                    if volume.has_inf:
                        v[np.isposinf(v)] = hi
                        v[np.isneginf(v)] = lo
                vg[..., 0] = v - lo  # float32 arithmetic, as fetch() computes it
                vg[..., 1] = g
                self.gradmag_offset = 0.0
                fmt = "f4"
            tex = self.ctx.texture3d((nx, ny, nz), 2, data=vg.tobytes(), dtype=fmt,
                                     alignment=1)
            tex.filter = (_NEAREST, _NEAREST)
            tex.repeat_x = tex.repeat_y = tex.repeat_z = False
            self.gradmag = tex
            self._gradmag_range = volume.gradient_range
        return self.gradmag

    def filtered_texture(self, volume):
        """A normalized copy of the data that the texture unit can filter, made on first use,
        or ``None`` when the data has no such format (non-finite values, rebased uploads, other
        dtypes) or the copy does not fit the memory budget: then the shader interpolates.

        The copy holds z pairs (:func:`z_pair_channels`) in a 2-D array texture, twice the
        bytes of the data: one bilinear fetch of four texels gives the two z faces of a
        sample's cell, where a 3-D texture's trilinear fetch reads eight (on llvmpipe the
        render took 0.79-1.04x the 3-D copy's time, ``benchmarks/filter_speed.py``), and the z
        weight is the shader's float rather than the texture unit's fixed point. A 3-D
        texture of the data itself is the fallback where the pairs exceed the budget or the
        driver's array layers."""
        if self._filter_tried:
            return self.filtered
        self._filter_tried = True
        volume = self.sampled(volume)
        fmt = FILTER_FORMAT.get(volume.data.dtype)
        if fmt is None or volume.has_nonfinite or rebase_on_upload(volume):
            return None
        nz, ny, nx = volume.shape
        pairs = ((self.budget is None or self.nbytes + 2 * volume.data.nbytes <= self.budget)
                 and (self.max_layers is None or nz <= self.max_layers))
        if not pairs and self.budget is not None \
                and self.nbytes + volume.data.nbytes > self.budget:
            return None
        data = np.ascontiguousarray(volume.data)
        if data.dtype == np.int16:
            data = data.view(np.uint16) ^ np.uint16(0x8000)  # v + 32768, exactly
        if pairs:
            tex = self._texture((nx, ny, nz), 2, z_pair_channels(data), fmt[0],
                                f"{nx}x{ny}x{nz} filtered copy (z pairs)", array=True)
            tex.repeat_x = tex.repeat_y = False  # layers clamp; the shader picks them exactly
        else:
            tex = self._texture((nx, ny, nz), 1, data, fmt[0], f"{nx}x{ny}x{nz} filtered copy")
            tex.repeat_x = tex.repeat_y = tex.repeat_z = False
        tex.filter = (_LINEAR, _LINEAR)
        self.filtered = tex
        self.filter_scale = (fmt[1], fmt[2])
        return tex

    @property
    def downsampled(self):
        """``None`` for a volume uploaded whole, else the dims ``(nx, ny, nz)`` uploaded."""
        return None if self.proxy is None else tuple(self.proxy.dims)

    def reupload(self, ctx):
        """These textures' volume uploaded again on ``ctx`` (after a lost context) from the
        host data kept here, so a downsampled proxy is not made again; ``None`` when the volume
        is gone or has changed since. Gradient and filtered copies are made again on first
        use. Nothing of the old context is touched (its objects died with it)."""
        volume = self._ref()
        if volume is None or not self.holds(volume):
            return None
        new = object.__new__(VolumeTextures)
        new.ctx = ctx
        new.key = None
        new.budget, new.budget_source = self.budget, self.budget_source
        new.layout, new.max_layers = self.layout, self.max_layers
        new.max_bytes = self.max_bytes
        new.data = new.gradient = new.filtered = None
        new.plan, new.proxy = self.plan, self.proxy
        new._ref = weakref.ref(volume)
        new._upload(new.sampled(volume))
        new.key = volume_key(volume)
        return new

    def objects(self):
        """The GL objects held, for release."""
        return [t for t in (self.data, self.gradient, self.filtered,
                            getattr(self, "gradmag", None)) if t is not None]

    def release(self):
        """Release every texture (the context must be current and alive)."""
        for tex in self.objects():
            try:
                tex.release()
            except Exception:  # pragma: no cover - best effort at teardown
                pass
        self.data = self.gradient = self.filtered = None
        self.gradmag = None
        self.key = None
