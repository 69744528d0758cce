"""The scalar volume: a 3-D array on a uniform grid, with the value range used for classification.

Conventions (design §2): ``Volume.data`` is indexed ``[z, y, x]`` (C order, x fastest in memory);
``spacing`` and ``origin`` are given as ``(x, y, z)`` in world units, as in pyvista/VTK; voxel
centres sit at ``origin + index·spacing`` and the box spans ``[origin, origin + (n − 1)·spacing]``
on each axis. The normalized value of a sample is ``v' = clip((v − lo)/(hi − lo), 0, 1)`` and its
bin is ``b = min(floor(v'·N), N − 1)``.

A volume is *in core* (a numpy array) or *lazy*: backed by a chunked array-like (a Dask array,
a zarr array, :func:`vdtf.chunked.open_zarr`'s store reader) that is read a block at a time
(:meth:`Volume.read_block`), never as a whole unless :attr:`Volume.data` is asked for.

This module needs numpy only (it reads a lazy source through its ``__getitem__``, whatever
library made it); pyvista is imported inside :meth:`Volume.from_pyvista` and
:meth:`Volume.to_pyvista`, tqdm for the progress bar of a long chunk-wise read.
"""

from __future__ import annotations

import numpy as np

from .validation import (check_bins, check_instance, check_int, check_value_range,
                         check_vector3, describe, is_integer, numeric_array)

__all__ = ["Volume", "GRADIENT_LEVELS", "volume_dtype"]

#: The normalized gradient magnitude ``g'`` is a multiple of ``1/GRADIENT_LEVELS`` (16 bits).
GRADIENT_LEVELS = 65535

# Number of voxels handled at a time by the scans over the data (min/max, histogram, filling);
# keeps temporaries at a few tens of MiB whatever the size of the volume.
_CHUNK_VOXELS = 1 << 21

# Bytes of a lazy volume's source read at a time by its chunk-wise scans: whole chunks, grouped
# up to this size (a chunk larger than it is read alone).
_READ_BYTES = 8 << 20

# A chunk-wise read of more blocks or bytes than these shows a progress bar.
_PROGRESS_BLOCKS = 64
_PROGRESS_BYTES = 256 << 20

_KIND_NAMES = {"c": "complex", "O": "object", "S": "bytes", "U": "string", "T": "string",
               "V": "structured/void", "M": "datetime", "m": "timedelta"}


def _slabs(data):
    """Yield consecutive views ``data[z0:z1]`` of at most about ``_CHUNK_VOXELS`` voxels."""
    nz = data.shape[0]
    per_slice = max(1, data.shape[1] * data.shape[2])
    step = max(1, _CHUNK_VOXELS // per_slice)
    for z0 in range(0, nz, step):
        yield data[z0:z0 + step]


def volume_dtype(dtype):
    """The dtype a :class:`Volume` holds for data of ``dtype``.

    bool becomes uint8, float16 becomes float32, long double becomes float64 and a non-native
    byte order becomes native; every other integer or float dtype stays as it is.

    Parameters
    ----------
    dtype : numpy dtype
        The dtype of the data (a numpy array's, or a lazy source's).

    Returns
    -------
    numpy.dtype

    Raises
    ------
    TypeError
        If ``dtype`` is not a numpy dtype, or not made of real numbers (complex, object,
        string, structured, datetime).

    Examples
    --------
    >>> volume_dtype(bool), volume_dtype(">f2"), volume_dtype(">i2")
    (dtype('uint8'), dtype('float32'), dtype('int16'))
    """
    try:
        dt = np.dtype(dtype)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"data must have a numpy dtype, got {dtype!r}: {exc}") from exc
    kind = dt.kind
    if kind not in "biuf":
        what = _KIND_NAMES.get(kind, kind)
        raise TypeError(
            f"data must hold real numbers (bool, integer or float), got dtype {dt} ({what})"
        )
    if kind == "b":
        return np.dtype(np.uint8)
    if kind == "f" and dt.itemsize == 2:  # float16, of either byte order
        return np.dtype(np.float32)
    if kind == "f" and dt.itemsize > 8:
        return np.dtype(np.float64)  # long double: no GPU or VTK type holds it
    return dt.newbyteorder("=") if not dt.isnative else dt


def _check_shape(shape):
    """Refuse a shape that is not 3-D with at least 2 voxels per axis."""
    if len(shape) != 3:
        raise ValueError(
            f"data must be a 3-D array indexed [z, y, x], got a {len(shape)}-D array of shape "
            f"{shape}"
        )
    if 0 in shape:
        raise ValueError(f"data is empty (shape {shape}); a volume needs at least 2 voxels per axis")
    if min(shape) < 2:
        raise ValueError(
            f"data has shape {shape} (z, y, x): a volume needs at least 2 voxels per axis"
        )


def _as_volume_array(data):
    """Validate ``data`` and return it as a C-contiguous, native-endian 3-D array (no needless copy)."""
    if isinstance(data, Volume):
        data = data.data
    try:
        arr = np.asarray(data)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"data must be a 3-D numeric array, got {type(data).__name__}: {exc}") from exc
    dtype = volume_dtype(arr.dtype)
    _check_shape(arr.shape)
    return _converted(arr, dtype)


def _converted(arr, dtype):
    """``arr`` (a numpy array) as a C-contiguous array of ``dtype`` (:func:`volume_dtype`'s)."""
    if arr.dtype.kind == "b":
        arr = np.ascontiguousarray(arr).view(np.uint8)
    elif arr.dtype != dtype:
        arr = arr.astype(dtype)
    if not arr.flags.c_contiguous:
        arr = np.ascontiguousarray(arr)
    return arr


def _is_lazy_array(data):
    """Whether ``data`` is a chunked array-like to read block by block (not a numpy array)."""
    if isinstance(data, np.ndarray):
        return False
    return (getattr(data, "chunks", None) is not None and hasattr(data, "shape")
            and hasattr(data, "dtype") and hasattr(data, "__getitem__"))


def _chunk_grid(source, shape):
    """The chunk boundaries of ``source`` along (z, y, x): three tuples ``(0, …, n)``.

    ``source.chunks`` is a chunk shape (zarr, h5py: ints) or the chunk sizes along each axis
    (Dask: tuples of ints).
    """
    chunks = source.chunks
    try:
        chunks = tuple(chunks)
        if len(chunks) != 3:
            raise ValueError
        grid = []
        for c, n in zip(chunks, shape):
            if isinstance(c, (tuple, list)):
                sizes = [int(k) for k in c]
                if sum(sizes) != n or min(sizes) < 1:
                    raise ValueError
                grid.append(tuple(np.cumsum([0, *sizes]).tolist()))
            else:
                step = int(c)
                if step < 1:
                    raise ValueError
                grid.append(tuple(range(0, n, step)) + (n,))
    except (TypeError, ValueError, OverflowError):
        raise ValueError(
            f"data has chunks {source.chunks!r}, which do not tile its shape {shape}; expected "
            "a chunk shape (3 ints >= 1) or the chunk sizes along each axis (3 tuples of ints "
            "summing to the shape, as Dask gives; a Dask array with unknown chunk sizes needs "
            "compute_chunk_sizes() first)"
        ) from None
    return tuple(grid)


def _group(bounds, k):
    """Every ``k``-th boundary of ``bounds`` (and its last)."""
    out = list(bounds[::k])
    if out[-1] != bounds[-1]:
        out.append(bounds[-1])
    return out


def _xyz(value, name, *, positive):
    """Validate a length-3 (x, y, z) vector and return it as a read-only float64 array."""
    vec = check_vector3(value, name, positive=positive)
    vec.flags.writeable = False
    return vec


def _scan(data):
    """Finite minimum and maximum of ``data`` and whether it holds NaN / ±inf, chunk by chunk."""
    if data.dtype.kind != "f":
        return float(data.min()), float(data.max()), False, False
    lo = hi = None
    has_nan = has_inf = False
    for chunk in _slabs(data):
        finite = np.isfinite(chunk)
        if finite.all():
            cmin, cmax = chunk.min(), chunk.max()
        else:
            has_nan = has_nan or bool(np.isnan(chunk).any())
            has_inf = has_inf or bool(np.isinf(chunk).any())
            vals = chunk[finite]
            if vals.size == 0:
                continue
            cmin, cmax = vals.min(), vals.max()
        lo = cmin if lo is None else min(lo, cmin)
        hi = cmax if hi is None else max(hi, cmax)
    if lo is None:
        return None, None, has_nan, has_inf
    return float(lo), float(hi), has_nan, has_inf


def _small_int(dtype):
    """Whether integer data of ``dtype`` is counted per distinct value (8 and 16 bits)."""
    return dtype.kind in "ui" and dtype.itemsize <= 2


def _value_counts(chunks, dtype):
    """Number of voxels holding each value of an 8- or 16-bit integer ``dtype``, int64.

    ``chunks`` yields arrays of that dtype; entry ``k`` counts the value ``iinfo.min + k``.
    """
    info = np.iinfo(dtype)
    nvals = int(info.max) - int(info.min) + 1
    per_value = np.zeros(nvals, dtype=np.int64)
    for chunk in chunks:
        flat = chunk.reshape(-1)
        if info.min < 0:
            flat = flat.astype(np.int32) - int(info.min)
        per_value += np.bincount(flat, minlength=nvals)
    return per_value


def _gradient_of(v, spacing):
    """``|∇v|`` of the float64 array ``v`` ``[z, y, x]`` by :func:`numpy.gradient` (design §2).

    The one formula of :attr:`Volume.gradient_magnitude` and its blocks: the squared
    derivatives along x, y, z are summed in that order, so a block computed with its apron
    holds the same bits as the whole volume. NaN (a difference touching a NaN voxel) gives 0.
    """
    g2 = np.zeros(v.shape, dtype=np.float64)
    # data[z, y, x]; spacing is (x, y, z)
    for axis, step in zip((2, 1, 0), spacing):
        d = np.gradient(v, float(step), axis=axis)
        d *= d
        g2 += d
        del d
    np.sqrt(g2, out=g2)
    g2[np.isnan(g2)] = 0.0
    return g2


def _progress(iterable, total, desc, show):
    """``iterable``, wrapped in a tqdm progress bar when ``show``."""
    if not show:
        return iterable
    from tqdm.auto import tqdm

    return tqdm(iterable, total=total, desc=desc, unit="block", leave=False)


class Volume:
    """A scalar field sampled on a uniform grid.

    Parameters
    ----------
    data : array_like, shape (nz, ny, nx)
        The voxel values, indexed ``[z, y, x]``. The array keeps its own dtype (uint8, uint16,
        int16, int32, float32, float64, ...) and is not copied when it is already a C-contiguous,
        native-endian numeric array (``vol.data is data``). Otherwise it is made C-contiguous;
        bool becomes a uint8 view, float16 becomes float32, long double becomes float64 and
        non-native byte order becomes native. Every axis needs at least 2 voxels.

        A chunked array-like that is not a numpy array (a Dask array, a zarr array, the reader
        of :func:`vdtf.chunked.open_zarr`: anything with ``shape``, ``dtype``, ``chunks`` and
        ``__getitem__``) makes a *lazy* volume: it is not loaded, but read a block at a time
        (see Notes).
    spacing : sequence of 3 float, optional
        Distance between voxel centres along (x, y, z), each finite and > 0.
    origin : sequence of 3 float, optional
        World position (x, y, z) of the centre of voxel ``[0, 0, 0]``.
    value_range : tuple of 2 float, optional
        ``(lo, hi)`` mapped to normalized values 0 and 1 (design §2), finite with ``lo < hi``.
        Default: the finite minimum and maximum of the data (see Notes for a constant volume).
    name : str, optional
        A label (file name, data set name) shown in the repr and plots.
    metadata : dict, optional
        Free-form facts about the volume (a shallow copy is stored); the phantoms of
        :mod:`vdtf.datasets` put their analytic geometry here.

    Raises
    ------
    TypeError
        If ``data`` has a complex, object, string or other non-real dtype; if ``spacing``,
        ``origin`` or ``value_range`` are not made of real numbers, ``name`` is not a str or
        ``metadata`` not a dict (the policy of :mod:`vdtf.validation`).
    ValueError
        If ``data`` is not 3-D, is empty, has an axis with fewer than 2 voxels or has no finite
        value; if ``spacing``, ``origin`` or ``value_range`` have the wrong length or values.

    Notes
    -----
    *Geometry.* Voxel ``[k, j, i]`` sits at world position ``origin + (i, j, k)·spacing`` (VTK's
    point-data convention), so :attr:`bounds` is ``(origin, origin + (dims − 1)·spacing)``.

    *Constant volumes.* When every finite voxel holds the same value ``c`` and no
    ``value_range`` is given, the default range is ``(c, c + h)`` with
    ``h = max(1, |c|·2**-20)``: every voxel normalizes to 0 and falls in bin 0, and the range
    stays a valid interval.

    *Non-finite voxels.* NaN voxels are empty space: a sample whose interpolation touches a
    NaN voxel is NaN, gets opacity 0 and belongs to no bin (:meth:`bin_index` returns -1 for it,
    :meth:`data_histogram` skips it). ``+inf`` and ``-inf`` voxels are replaced by ``hi`` and
    ``lo`` of :attr:`value_range` before interpolation (:meth:`sampling_data`), so they sit at
    the ends of the range (bins ``N − 1`` and 0). The default value range ignores them.
    :attr:`has_nonfinite` tells whether a volume has any.

    The volume treats ``data`` as immutable: the cached data range and :attr:`has_nonfinite`
    do not follow in-place changes to the array.

    *Lazy volumes.* For a chunked source (:attr:`is_lazy`) the constructor reads the data once,
    whole chunks at a time (grouped up to 8 MiB, with a progress bar when the read is long), for
    the data range, the NaN/inf flags and, for 8- and 16-bit integers, the count of each value
    (so :meth:`data_histogram` needs no second read). Memory stays at a few chunks whatever the
    size of the source. :attr:`shape`, :attr:`dtype`, :attr:`nbytes`, :attr:`chunks`,
    :meth:`read_block`, :meth:`sampling_block`, :meth:`gradient_magnitude_block`,
    :attr:`gradient_range`, :meth:`data_histogram` and :meth:`data_histogram_2d` work
    block by block and give the same values, bit for bit, as the in-core volume of the same
    data; :attr:`data`, :meth:`sampling_data`, :attr:`gradient_magnitude` and
    :meth:`to_pyvista` load the whole volume. A lazy volume pickles its source, not loaded
    data: a store opened with :func:`vdtf.chunked.open_zarr` pickles as a reference to the
    store, so each process that unpickles it reads its own blocks.

    Examples
    --------
    >>> import numpy as np
    >>> vol = Volume(np.arange(24, dtype=np.uint8).reshape(2, 3, 4), spacing=(1.0, 2.0, 3.0))
    >>> vol.dims, vol.shape
    ((4, 3, 2), (2, 3, 4))
    >>> vol.value_range
    (0.0, 23.0)
    >>> vol.bounds[1]
    array([3., 4., 3.])
    >>> vol.bin_index([0, 11.5, 23], bins=4)
    array([0, 2, 3])
    """

    def __init__(self, data, spacing=(1, 1, 1), origin=(0, 0, 0), value_range=None, *, name=None,
                 metadata=None):
        self._source = None
        self._value_counts = None
        if isinstance(data, Volume) and data.is_lazy:
            self._take_source(data)
        elif _is_lazy_array(data):
            self._open_source(data)
        else:
            self._data = _as_volume_array(data)
            self._shape = tuple(int(n) for n in self._data.shape)
            self._dtype = self._data.dtype
            self._stats = _scan(self._data)
        lo, hi, self._has_nan, self._has_inf = self._stats
        if lo is None:
            raise ValueError(
                f"data has no finite value (all {int(np.prod(self._shape))} voxels are NaN or "
                "±inf); a volume needs at least one finite voxel"
            )
        if lo == hi:
            hi = lo + max(1.0, abs(lo) * 2.0**-20)
        if value_range is None and not np.isfinite(float(hi) - float(lo)):
            raise ValueError(
                f"data spans [{lo!r}, {hi!r}], wider than float64 can measure (hi - lo "
                "overflows); pass a value_range"
            )
        self._data_range = (lo, hi)
        self.spacing = spacing
        self.origin = origin
        self.value_range = value_range
        self.name = check_instance(name, "name", str, allow_none=True)
        metadata = check_instance(metadata, "metadata", dict, allow_none=True)
        self.metadata = dict(metadata or {})

    def _open_source(self, source):
        """Take the chunked ``source`` (not loaded) and scan it chunk by chunk."""
        self._dtype = volume_dtype(source.dtype)
        try:
            shape = tuple(int(n) for n in source.shape)
        except (TypeError, ValueError) as exc:  # Dask's unknown sizes are NaN
            raise ValueError(
                f"data has shape {source.shape!r}; a lazy volume needs a known shape (a Dask "
                "array with unknown chunk sizes needs compute_chunk_sizes() first)"
            ) from exc
        _check_shape(shape)
        self._shape = shape
        self._grid = _chunk_grid(source, shape)
        self._source = source
        self._data = None
        lo = hi = None
        has_nan = has_inf = False
        count = _small_int(self._dtype)
        if count:
            info = np.iinfo(self._dtype)
            self._value_counts = np.zeros(int(info.max) - int(info.min) + 1, dtype=np.int64)
        for index in self._blocks("scanning the volume"):
            block = self.read_block(index)
            blo, bhi, bnan, binf = _scan(block)
            has_nan = has_nan or bnan
            has_inf = has_inf or binf
            if blo is not None:
                lo = blo if lo is None else min(lo, blo)
                hi = bhi if hi is None else max(hi, bhi)
            if count:
                self._value_counts += _value_counts(_slabs(block), self._dtype)
            del block
        self._stats = (lo, hi, has_nan, has_inf)

    def _take_source(self, other):
        """Share the source and the scan of the lazy volume ``other`` (no second read)."""
        self._source = other._source
        self._grid = other._grid
        self._shape = other._shape
        self._dtype = other._dtype
        self._data = None
        self._stats = other._stats
        self._value_counts = other._value_counts

    def __getstate__(self):
        state = self.__dict__.copy()
        if self._source is not None:
            # the source travels, not what was loaded or counted from it (the 16-bit value
            # counts alone are 512 KiB; the first data_histogram of the copy counts again)
            state["_data"] = None
            state["_value_counts"] = None
            state.pop("_gradient_cache", None)
        return state

    # ------------------------------------------------------------------ basic properties
    @property
    def data(self):
        """numpy.ndarray, shape (nz, ny, nx): the voxel values, indexed ``[z, y, x]``.

        For a lazy volume (:attr:`is_lazy`) the first access **loads the whole volume** into
        one array (read chunk by chunk into it, so the peak is the array plus a few chunks) and
        keeps it; use :meth:`read_block` to read a part.
        """
        if self._data is None:
            out = np.empty(self._shape, dtype=self._dtype)
            for index in self._blocks("loading the volume"):
                out[index] = self.read_block(index)
            self._data = out
        return self._data

    @property
    def is_lazy(self):
        """bool: whether the volume reads a chunked source block by block (see the class Notes)."""
        return self._source is not None

    @property
    def chunks(self):
        """tuple of 3 int or None: the source's chunk shape ``(z, y, x)``; None when in core.

        For a source with uneven chunks (a Dask array) the size of the first chunk along each
        axis; :meth:`block_indices` follows the exact boundaries.
        """
        if self._source is None:
            return None
        return tuple(int(b[1] - b[0]) for b in self._grid)

    @property
    def shape(self):
        """tuple of int: ``(nz, ny, nx)``, the shape of :attr:`data`."""
        return self._shape

    @property
    def dims(self):
        """tuple of int: ``(nx, ny, nz)``, the grid size in (x, y, z) order (pyvista's ``dimensions``)."""
        nz, ny, nx = self.shape
        return (nx, ny, nz)

    @property
    def dtype(self):
        """numpy.dtype: the dtype of :attr:`data` (:func:`volume_dtype` of the source's)."""
        return self._dtype

    @property
    def nbytes(self):
        """int: bytes held by :attr:`data` (for a lazy volume, the bytes it would hold)."""
        return int(np.prod(self._shape, dtype=np.int64)) * self._dtype.itemsize

    @property
    def spacing(self):
        """numpy.ndarray, shape (3,): voxel spacing (x, y, z), float64, read-only."""
        return self._spacing

    @spacing.setter
    def spacing(self, value):
        self._spacing = _xyz(value, "spacing", positive=True)

    @property
    def origin(self):
        """numpy.ndarray, shape (3,): world position (x, y, z) of voxel ``[0, 0, 0]``, read-only."""
        return self._origin

    @origin.setter
    def origin(self, value):
        self._origin = _xyz(value, "origin", positive=False)

    @property
    def value_range(self):
        """tuple of float: ``(lo, hi)`` mapped to normalized values 0 and 1.

        Settable with a pair of finite numbers ``lo < hi``; setting ``None`` restores the
        default (the finite data range, widened for a constant volume as described in the class
        Notes).
        """
        return self._value_range

    @value_range.setter
    def value_range(self, value):
        self._value_range = self._data_range if value is None else check_value_range(value)

    @property
    def data_range(self):
        """tuple of float: the default value range (finite min/max, widened if constant)."""
        return self._data_range

    @property
    def has_nonfinite(self):
        """bool: whether any voxel is NaN or ±inf (computed once, at construction)."""
        return self._has_nan or self._has_inf

    @property
    def has_nan(self):
        """bool: whether any voxel is NaN."""
        return self._has_nan

    @property
    def has_inf(self):
        """bool: whether any voxel is +inf or -inf."""
        return self._has_inf

    # ------------------------------------------------------------------ blocks
    def block_indices(self, max_bytes=None):
        """The blocks of a chunk-wise pass: index tuples ``(z, y, x)`` of slices that tile the volume.

        Whole source chunks, grouped along x, then y, then z while a block holds at most
        ``max_bytes`` (a chunk larger than that is a block alone), in C order (z slowest). For an
        in-core volume the chunks are its z planes.

        Parameters
        ----------
        max_bytes : int, optional
            Bytes of a block in :attr:`dtype` (default 8 MiB).

        Returns
        -------
        list of tuple of 3 slice
            ``(slice(z0, z1), slice(y0, y1), slice(x0, x1))``, for :meth:`read_block` and its
            relatives.

        Examples
        --------
        >>> import numpy as np
        >>> vol = Volume(np.zeros((4, 3, 2), np.uint8))
        >>> vol.block_indices(max_bytes=12)
        [(slice(0, 2, None), slice(0, 3, None), slice(0, 2, None)), \
(slice(2, 4, None), slice(0, 3, None), slice(0, 2, None))]
        """
        limit = _READ_BYTES if max_bytes is None else check_int(max_bytes, "max_bytes",
                                                                 minimum=1)
        if self._source is None:
            nz, ny, nx = self._shape
            grid = (tuple(range(nz + 1)), (0, ny), (0, nx))
        else:
            grid = self._grid
        # the size of a typical chunk (the largest along each axis)
        sizes = [max(b - a for a, b in zip(bounds[:-1], bounds[1:])) for bounds in grid]
        room = max(1, limit // (self._dtype.itemsize * int(np.prod(sizes))))
        group = [1, 1, 1]
        for axis in (2, 1, 0):
            group[axis] = max(1, min(len(grid[axis]) - 1, room))
            room = max(1, room // group[axis])
        zb, yb, xb = (_group(bounds, k) for bounds, k in zip(grid, group))
        return [(slice(z0, z1), slice(y0, y1), slice(x0, x1))
                for z0, z1 in zip(zb[:-1], zb[1:])
                for y0, y1 in zip(yb[:-1], yb[1:])
                for x0, x1 in zip(xb[:-1], xb[1:])]

    def _blocks(self, desc, max_bytes=None):
        """:meth:`block_indices`, with a progress bar when the pass is long."""
        blocks = self.block_indices(max_bytes)
        show = self._source is not None and (len(blocks) > _PROGRESS_BLOCKS
                                             or self.nbytes > _PROGRESS_BYTES)
        return _progress(blocks, len(blocks), desc, show)

    def _check_block(self, index):
        """``index`` as a tuple of 3 slices with explicit bounds ``0 <= start < stop <= n``."""
        expected = ("index must be a tuple of 3 slices (z, y, x) with step 1 and bounds "
                    f"0 <= start < stop <= n inside the shape {self._shape}")
        if not isinstance(index, tuple) or len(index) != 3 \
                or not all(isinstance(s, slice) for s in index):
            raise ValueError(f"{expected}, got {describe(index)}")
        out = []
        for axis, s, n in zip("zyx", index, self._shape):
            start = 0 if s.start is None else s.start
            stop = n if s.stop is None else s.stop
            if not (is_integer(start) and is_integer(stop)) \
                    or not (s.step is None or (is_integer(s.step) and s.step == 1)):
                raise ValueError(f"{expected}, got {s!r} along {axis}")
            start, stop = int(start), int(stop)
            if not 0 <= start < stop <= n:
                raise ValueError(f"{expected}, got {s!r} along {axis} (size {n})")
            out.append(slice(start, stop))
        return tuple(out)

    def read_block(self, index):
        """The voxels ``data[index]`` of a block, read from the source alone.

        Parameters
        ----------
        index : tuple of 3 slice
            ``(z, y, x)`` slices with step 1 (or None) and bounds ``0 <= start < stop <= n``
            (None for the whole axis).

        Returns
        -------
        numpy.ndarray
            C-contiguous, of :attr:`dtype` (native byte order, bool as uint8, float16 as
            float32, as :attr:`data`), equal to ``data[index]``. For an in-core volume it may be
            a view of :attr:`data`: treat it as read-only.

        Raises
        ------
        ValueError
            If ``index`` is not such a tuple of slices inside :attr:`shape`.

        Notes
        -----
        A lazy volume reads the block from its source (decoding the chunks it touches: a
        chunk-aligned block, see :meth:`block_indices`, decodes each chunk once). A store opened
        by :func:`vdtf.chunked.open_zarr` checks on each read that it has not changed since it
        was opened (:class:`vdtf.chunked.StoreChangedError`).

        Examples
        --------
        >>> import numpy as np
        >>> vol = Volume(np.arange(24, dtype=np.uint8).reshape(2, 3, 4))
        >>> vol.read_block((slice(1, 2), slice(0, 2), slice(None))).tolist()
        [[[12, 13, 14, 15], [16, 17, 18, 19]]]
        """
        index = self._check_block(index)
        if self._data is not None:
            return np.ascontiguousarray(self._data[index])
        block = np.asarray(self._source[index])
        expected = tuple(s.stop - s.start for s in index)
        if block.shape != expected:
            raise RuntimeError(
                f"the source {type(self._source).__name__} returned a block of shape "
                f"{block.shape} for {index}, expected {expected}"
            )
        return _converted(block, self._dtype)

    def sampling_block(self, index, dtype=None):
        """A block of :meth:`sampling_data`: ``sampling_data(dtype)[index]``, read alone.

        Parameters
        ----------
        index : tuple of 3 slice
            As in :meth:`read_block`.
        dtype : numpy dtype, optional
            Dtype of the result (default: the data's own dtype).

        Returns
        -------
        numpy.ndarray
            C-contiguous; ``+inf`` is ``hi`` and ``-inf`` is ``lo`` of :attr:`value_range`, NaN
            stays NaN; the same values, bit for bit, as the block of :meth:`sampling_data`.
        """
        return self._sampling(self.read_block(index), dtype)

    def _sampling(self, values, dtype=None):
        """``values`` (voxels of this volume) as the samplers see them (:meth:`sampling_data`)."""
        dtype = self._dtype if dtype is None else np.dtype(dtype)
        if not self._has_inf:
            return values.astype(dtype, copy=False)
        lo, hi = self._value_range
        out = values.astype(dtype)
        out[np.isposinf(values)] = hi
        out[np.isneginf(values)] = lo
        return out

    def gradient_magnitude_block(self, index):
        """A block of :attr:`gradient_magnitude`: ``gradient_magnitude[index]``, read alone.

        The block is read with a one-voxel apron on each side that is not a face of the volume,
        so the central differences inside it see their neighbours and the one-sided ones
        happen at the volume's faces only, as for the whole volume.

        Parameters
        ----------
        index : tuple of 3 slice
            As in :meth:`read_block`.

        Returns
        -------
        numpy.ndarray, float64
            The same values, bit for bit, as ``gradient_magnitude[index]`` (computed by the one
            formula of :attr:`gradient_magnitude`, a slab at a time).

        Examples
        --------
        >>> import numpy as np
        >>> vol = Volume(np.random.default_rng(0).random((6, 5, 4)))
        >>> block = (slice(2, 4), slice(0, 5), slice(1, 3))
        >>> bool((vol.gradient_magnitude_block(block) == vol.gradient_magnitude[block]).all())
        True
        """
        raw, core = self._read_window(self._check_block(index))
        out = np.empty(tuple(s.stop - s.start for s in core), dtype=np.float64)
        for zs, g in self._gradient_slabs(raw, core):
            out[zs] = g
        return out

    def _read_window(self, index):
        """The voxels of block ``index`` with its one-voxel apron, and ``index`` in that window.

        In core, a view of the window. A lazy volume reads the block, then each of its (up to
        six) apron faces on its own, so a read decodes the block's chunks or one face's
        neighbours at a time, not the 3×3×3 chunks around it at once; the window's edges and
        corners, which no central difference inside the block uses, hold 0.
        """
        window, core = self._apron(index)
        if self._data is not None:
            return self.read_block(window), core
        out = np.zeros(tuple(w.stop - w.start for w in window), dtype=self._dtype)
        out[core] = self.read_block(index)
        for axis in range(3):
            for face, there in ((slice(index[axis].start - 1, index[axis].start), slice(0, 1)),
                                (slice(index[axis].stop, index[axis].stop + 1),
                                 slice(out.shape[axis] - 1, out.shape[axis]))):
                if window[axis].start <= face.start and face.stop <= window[axis].stop:
                    src = index[:axis] + (face,) + index[axis + 1:]
                    out[core[:axis] + (there,) + core[axis + 1:]] = self.read_block(src)
        return out, core

    def _apron(self, index):
        """The window of ``index`` grown by one voxel inside the volume, and ``index`` in it."""
        window = tuple(slice(max(s.start - 1, 0), min(s.stop + 1, n))
                       for s, n in zip(index, self._shape))
        core = tuple(slice(s.start - w.start, s.stop - w.start) for s, w in zip(index, window))
        return window, core

    def _gradient_slabs(self, raw, core):
        """Yield ``(z slice of core, |∇v| there)`` for ``raw``, a window of the voxels.

        ``raw`` is a block whose faces are faces of the volume or apron voxels outside ``core``
        (its slices in the window, :meth:`_read_window`); each slab is computed with its own
        one-plane apron taken from ``raw``, so the float64 temporaries stay at about
        ``_CHUNK_VOXELS`` voxels.
        """
        cz, cy, cx = core
        step = max(1, _CHUNK_VOXELS // max(1, raw.shape[1] * raw.shape[2]))
        for z0 in range(cz.start, cz.stop, step):
            z1 = min(z0 + step, cz.stop)
            w0, w1 = max(z0 - 1, 0), min(z1 + 1, raw.shape[0])
            g = _gradient_of(self._sampling(raw[w0:w1], np.float64), self._spacing)
            yield slice(z0 - cz.start, z1 - cz.start), g[z0 - w0:z1 - w0, cy, cx]

    def _gradient_key(self):
        """What the gradient magnitudes depend on besides the data."""
        return (tuple(self._spacing.tolist()), self._value_range if self._has_inf else None)

    # ------------------------------------------------------------------ geometry
    @property
    def bounds(self):
        """tuple of 2 numpy.ndarray: ``(lo, hi)`` corners (x, y, z) of the box of voxel centres."""
        lo = self._origin.copy()
        hi = self._origin + (np.asarray(self.dims, dtype=np.float64) - 1.0) * self._spacing
        return lo, hi

    @property
    def extent(self):
        """numpy.ndarray, shape (3,): box size ``(dims − 1)·spacing`` along (x, y, z)."""
        return (np.asarray(self.dims, dtype=np.float64) - 1.0) * self._spacing

    @property
    def center(self):
        """numpy.ndarray, shape (3,): centre (x, y, z) of the box."""
        return self._origin + 0.5 * self.extent

    @property
    def diagonal(self):
        """float: length of the box diagonal."""
        return float(np.linalg.norm(self.extent))

    @property
    def opacity_unit(self):
        """float: default opacity unit distance ``u`` = the smallest spacing (docs/design.md §2).

        A step of length ``u`` through a voxel of opacity ``A`` blocks a fraction ``A`` of the
        light: ``α = 1 − (1 − A)^(Δs/u)``.
        """
        return float(self._spacing.min())

    def index_to_world(self, ijk):
        """World positions (x, y, z) of (fractional) voxel indices ``(i, j, k)`` = (x, y, z) order.

        Parameters
        ----------
        ijk : array_like, shape (..., 3)

        Returns
        -------
        numpy.ndarray, shape (..., 3), float64
            ``origin + ijk·spacing``.
        """
        return self._origin + np.asarray(ijk, dtype=np.float64) * self._spacing

    def world_to_index(self, xyz):
        """Fractional voxel indices ``(i, j, k)`` of world positions; inverse of :meth:`index_to_world`."""
        return (np.asarray(xyz, dtype=np.float64) - self._origin) / self._spacing

    # ------------------------------------------------------------------ values
    def normalize(self, values):
        """Normalized values ``v' = clip((v − lo)/(hi − lo), 0, 1)`` (docs/design.md §2).

        Parameters
        ----------
        values : array_like
            Values in data units.

        Returns
        -------
        numpy.ndarray, float64
            Same shape as ``values``; NaN stays NaN, ``+inf`` gives 1 and ``-inf`` gives 0.

        Examples
        --------
        >>> import numpy as np
        >>> vol = Volume(np.zeros((2, 2, 2)), value_range=(0, 10))
        >>> vol.normalize([-5, 2.5, 10, 20, np.nan])
        array([0.  , 0.25, 1.  , 1.  ,  nan])
        """
        lo, hi = self._value_range
        out = np.array(numeric_array(values, "values"), dtype=np.float64)
        out -= lo
        out /= hi - lo
        np.clip(out, 0.0, 1.0, out=out)
        return out if out.ndim else out[()]

    def bin_index(self, values, bins):
        """Bin of each value: ``b = min(floor(v'·N), N − 1)``, with -1 for NaN (docs/design.md §2).

        Parameters
        ----------
        values : array_like
            Values in data units.
        bins : int
            Number of bins ``N``, an integer in [2, 65536].

        Returns
        -------
        numpy.ndarray, int64
            Same shape as ``values``, in ``0..N−1``, or -1 where the value is NaN.

        Notes
        -----
        Computed as ``min(floor(clip((v − lo)·N/(hi − lo), 0, N)), N − 1)``, multiplying before
        dividing, exactly as :mod:`vdtf.reference` bins its samples, so that integer data on a
        bin edge falls in the bin above it.

        Raises
        ------
        TypeError
            If ``bins`` is not an integer or ``values`` not real numbers.
        ValueError
            If ``bins`` lies outside [2, 65536] (:data:`vdtf.validation.MAX_BINS`).
        """
        n = check_bins(bins)
        lo, hi = self._value_range
        vn = np.array(numeric_array(values, "values"), dtype=np.float64)
        if vn.ndim == 0:
            vn = vn.reshape(1)
            scalar = True
        else:
            scalar = False
        nan = np.isnan(vn)
        # x = (v − lo)·N/(hi − lo), multiplied first as in vdtf.reference: a value on a bin
        # edge (integer data) stays exactly on it and lands in the upper bin
        with np.errstate(over="ignore", invalid="ignore"):
            vn -= lo
            vn *= n
            vn /= hi - lo
            np.clip(vn, 0.0, n, out=vn)
        np.floor(vn, out=vn)
        np.minimum(vn, n - 1, out=vn)
        vn[nan] = -1
        out = vn.astype(np.int64)
        return out[0] if scalar else out

    def data_histogram(self, bins):
        """Number of voxels in each bin (NaN voxels excluded), for plots.

        Parameters
        ----------
        bins : int
            Number of bins ``N`` in [2, 65536]; bin ``b`` covers ``lo + (hi − lo)·[b, b + 1)/N`` (the last
            bin is closed and also holds everything above ``hi``; bin 0 everything below ``lo``).

        Returns
        -------
        numpy.ndarray, shape (N,), float64
            Voxel counts; their sum is the number of non-NaN voxels.

        Notes
        -----
        The data is scanned a slab at a time, so memory stays small for large volumes; 8- and
        16-bit integer data is counted per distinct value, then the values are binned. A lazy
        volume reads its source block by block (:meth:`block_indices`); it keeps its 8- and
        16-bit integer counts (taken by the scan at construction, or by the first call in an
        unpickled copy), so it reads nothing for them after that.
        """
        n = check_bins(bins)
        counts = np.zeros(n, dtype=np.int64)
        if _small_int(self._dtype):
            info = np.iinfo(self._dtype)
            per_value = self._value_counts
            if per_value is None:
                per_value = _value_counts(self._slabs("histogram of the volume"), self._dtype)
                if self._source is not None:
                    self._value_counts = per_value
            values = np.arange(int(info.min), int(info.max) + 1, dtype=np.float64)
            np.add.at(counts, self.bin_index(values, n), per_value)
        else:
            for chunk in self._slabs("histogram of the volume"):
                b = self.bin_index(chunk.reshape(-1), n)
                counts += np.bincount(b[b >= 0], minlength=n)
        return counts.astype(np.float64)

    def _slabs(self, desc):
        """The voxels a slab at a time: of :attr:`data` in core, block by block when lazy."""
        if self._source is None:
            yield from _slabs(self._data)
            return
        for index in self._blocks(desc):
            yield from _slabs(self.read_block(index))

    def sampling_data(self, dtype=None):
        """The voxel values as the samplers see them: ``±inf`` replaced by ``hi``/``lo``.

        Parameters
        ----------
        dtype : numpy dtype, optional
            Dtype of the result (default: the data's own dtype).

        Returns
        -------
        numpy.ndarray, shape (nz, ny, nx)
            :attr:`data` itself when it has no infinite voxel and ``dtype`` matches; otherwise a
            copy in which ``+inf`` is ``hi`` and ``-inf`` is ``lo`` of :attr:`value_range`. NaN
            voxels stay NaN (empty space, see the class Notes). A lazy volume loads
            :attr:`data` first; :meth:`sampling_block` reads a block alone.
        """
        data = self.data
        dtype = data.dtype if dtype is None else np.dtype(dtype)
        if not self._has_inf:
            return data.astype(dtype, copy=False)
        lo, hi = self._value_range
        out = np.empty(data.shape, dtype=dtype)
        for src, dst in zip(_slabs(data), _slabs(out)):
            dst[...] = src
            dst[np.isposinf(src)] = hi
            dst[np.isneginf(src)] = lo
        return out

    # ------------------------------------------------------------------ gradient magnitude
    @property
    def gradient_magnitude(self):
        """float64 ``(nz, ny, nx)``: ``|∇v|`` at the voxels, in data units per world unit.

        Central differences in physical units (``(v[i+1] − v[i−1])/(2·spacing)`` along each axis,
        one-sided differences at the faces, as :func:`numpy.gradient`), so the spacing counts:
        the same data with twice the spacing has half the magnitude. ``±inf`` voxels count as the
        ends of :attr:`value_range` (as in :meth:`sampling_data`); where a difference touches a
        NaN voxel (empty space) the magnitude is 0. Computed once per volume and cached
        (recomputed only when ``spacing`` or ``value_range`` change); read-only. A lazy volume
        fills it block by block (float64: 8 bytes a voxel, without loading :attr:`data`);
        :meth:`gradient_magnitude_block` computes a block alone.

        Examples
        --------
        >>> import numpy as np
        >>> ramp = np.broadcast_to(np.arange(4.0), (3, 3, 4))     # v = x
        >>> Volume(ramp, spacing=(2, 1, 1)).gradient_magnitude[1, 1].tolist()
        [0.5, 0.5, 0.5, 0.5]
        """
        key = self._gradient_key()
        cached = getattr(self, "_gradient_cache", None)
        if cached is not None and cached[0] == key:
            return cached[1]
        if self._source is None:
            g2 = _gradient_of(self.sampling_data(np.float64), self._spacing)
        else:
            g2 = np.empty(self._shape, dtype=np.float64)
            for index in self._blocks("gradient of the volume"):
                g2[index] = self.gradient_magnitude_block(index)
        g2.flags.writeable = False
        self._gradient_cache = (key, g2)
        return g2

    @property
    def gradient_range(self):
        """tuple of float: ``(lo, hi)`` of the gradient-magnitude axis of a 2D transfer function.

        The normalized gradient magnitude is ``g' = clip((|∇v| − lo)/(hi − lo), 0, 1)``
        (:meth:`normalize_gradient`). Default: ``(0, max |∇v|)`` over the voxels (``(0, 1)``
        for a constant volume). Zero is the natural low end (a homogeneous material), and the
        maximum, like the default :attr:`value_range`, clips no voxel and is the same on every
        backend, so a 2D histogram covers all the data. A robust upper end (a high percentile
        of :attr:`gradient_magnitude`, when a few outliers such as metal in CT would squeeze the
        boundaries into the first bins) is one assignment away:
        ``vol.gradient_range = (0, np.percentile(vol.gradient_magnitude, 99.5))``; the samples
        above it land in the last gradient bin. Settable with a pair of finite numbers
        ``lo < hi``; ``None`` restores the default. A lazy volume finds the maximum block by
        block (the same value, a few blocks in memory) and keeps it.
        """
        rng = getattr(self, "_gradient_range", None)
        if rng is not None:
            return rng
        if self._source is None:
            top = float(self.gradient_magnitude.max())
        else:
            key = self._gradient_key()
            cached = getattr(self, "_gradient_top", None)
            if cached is None or cached[0] != key:
                top = 0.0
                for _, g in self._gradient_blocks("gradient range of the volume"):
                    top = max(top, float(g.max()))
                cached = self._gradient_top = (key, top)
            top = cached[1]
        return (0.0, top if top > 0.0 else 1.0)

    @gradient_range.setter
    def gradient_range(self, value):
        self._gradient_range = None if value is None else check_value_range(
            value, "gradient_range")

    def normalize_gradient(self, magnitudes=None):
        """Normalized gradient magnitudes ``g' = clip((g − lo)/(hi − lo), 0, 1)``.

        Parameters
        ----------
        magnitudes : array_like, optional
            Gradient magnitudes in data units per world unit; default: the voxels'
            :attr:`gradient_magnitude`.

        Returns
        -------
        numpy.ndarray, float64
            Multiples of ``1/GRADIENT_LEVELS`` (16 bits, steps of 1.5e-5 of the range: far
            finer than any gradient bin, ``Ng <= 1024``), so that both renderers hold the
            voxels' ``g'`` exactly (docs/design.md §2: the GPU stores it as a 16-bit integer).
        """
        lo, hi = self.gradient_range
        g = self.gradient_magnitude if magnitudes is None else numeric_array(
            magnitudes, "magnitudes")
        out = np.array(g, dtype=np.float64)
        out -= lo
        out /= hi - lo
        np.clip(out, 0.0, 1.0, out=out)
        # 16 bits: exact in every texture format the renderers use
        np.round(out * GRADIENT_LEVELS, out=out)
        out /= GRADIENT_LEVELS
        return out if out.ndim else out[()]

    def data_histogram_2d(self, bins=(256, 64)):
        """Voxel counts over (value, gradient magnitude) bins, float64 ``(Nv, Ng)``.

        The value bin is :meth:`bin_index`'s; the gradient bin is
        ``min(floor(g'·Ng), Ng − 1)`` of :meth:`normalize_gradient`. NaN voxels are skipped.

        Parameters
        ----------
        bins : (int, int)
            ``(Nv, Ng)``, see :func:`vdtf.validation.check_bins_2d`.

        Notes
        -----
        A lazy volume counts block by block (:meth:`gradient_magnitude_block` and the values of
        each block): the same counts, a few blocks in memory.
        """
        from .validation import check_bins_2d

        nv, ng = check_bins_2d(bins)
        if self._source is None:
            pairs = [(self._data, self.normalize_gradient())]
        else:
            pairs = ((values, self.normalize_gradient(g))
                     for values, g in self._gradient_blocks("2D histogram of the volume",
                                                            values=True))
        counts = np.zeros(nv * ng, dtype=np.int64)
        for values, gn in pairs:
            b = self.bin_index(values.reshape(-1), nv)
            gb = np.minimum(np.floor(gn.reshape(-1) * ng).astype(np.int64), ng - 1)
            ok = b >= 0
            counts += np.bincount(b[ok] * ng + gb[ok], minlength=nv * ng)
        return counts.astype(np.float64).reshape(nv, ng)

    def _gradient_blocks(self, desc, values=False):
        """Yield the gradient magnitudes of a lazy volume a slab at a time, block by block.

        Each block of :meth:`block_indices` is read once with its apron and cut into slabs
        (:meth:`_gradient_slabs`); with ``values`` the voxels of the slab come along:
        ``(voxels, |∇v|)``, else ``(None, |∇v|)``.
        """
        for index in self._blocks(desc):
            raw, core = self._read_window(index)
            for zs, g in self._gradient_slabs(raw, core):
                if values:
                    z0 = core[0].start
                    yield raw[z0 + zs.start:z0 + zs.stop, core[1], core[2]], g
                else:
                    yield None, g

    # ------------------------------------------------------------------ pyvista
    @classmethod
    def from_pyvista(cls, grid, scalars=None, *, value_range=None, name=None):
        """Make a volume from a ``pyvista.ImageData`` (formerly ``UniformGrid``).

        Parameters
        ----------
        grid : pyvista.ImageData or vtkImageData
            The grid. A ``pyvista.RectilinearGrid`` with evenly spaced coordinates is accepted too.
        scalars : str, optional
            Name of the array to use. Default: the active scalars if they have one component,
            else the first one-component array.
        value_range : tuple of 2 float, optional
            Passed to :class:`Volume`.
        name : str, optional
            Volume name; default the array's name.

        Returns
        -------
        Volume
            ``data[k, j, i]`` is the grid's value at point ``(i, j, k)`` (VTK flat index
            ``i + nx·(j + ny·k)``); spacing and origin are the grid's. The data shares memory with
            the grid's array (pass ``grid.copy()`` to decouple them).

        Raises
        ------
        TypeError
            If ``grid`` is not image data.
        ValueError
            If the grid has a direction matrix other than the identity, has no data array, if
            ``scalars`` names no array, or if the chosen array has several components.

        Notes
        -----
        Point data is used when the grid has any point array. Only when it has none is cell data
        used: cell values sit at the cell centres, so the volume has ``dims − 1`` voxels per axis
        and its origin is shifted by half a spacing.

        Examples
        --------
        >>> import numpy as np, pyvista as pv
        >>> grid = pv.ImageData(dimensions=(4, 3, 2), spacing=(1, 2, 3))
        >>> grid.point_data["v"] = np.arange(24, dtype=np.float32)
        >>> vol = Volume.from_pyvista(grid)
        >>> vol.shape, vol.data[1, 0, 0]   # point (0, 0, 1): flat index 0 + 4·(0 + 3·1) = 12
        ((2, 3, 4), np.float32(12.0))
        """
        import pyvista as pv

        if not isinstance(grid, pv.DataSet):
            from vtkmodules.vtkCommonDataModel import vtkDataSet

            if not isinstance(grid, vtkDataSet):
                raise TypeError(f"grid must be a pyvista.ImageData, got {type(grid).__name__}")
            grid = pv.wrap(grid)
        if isinstance(grid, pv.RectilinearGrid):
            coords = [np.asarray(grid.x), np.asarray(grid.y), np.asarray(grid.z)]
            spacing = []
            for axis, c in zip("xyz", coords):
                d = np.diff(c)
                if d.size == 0 or not np.allclose(d, d[0], rtol=1e-6, atol=0) or d[0] <= 0:
                    raise ValueError(
                        f"grid is a RectilinearGrid whose {axis} coordinates are not evenly "
                        "spaced; resample it to a pyvista.ImageData first"
                    )
                spacing.append(float(d.mean()))
            dims = tuple(int(c.size) for c in coords)
            origin = tuple(float(c[0]) for c in coords)
        elif isinstance(grid, pv.ImageData):
            direction = np.asarray(getattr(grid, "direction_matrix", np.eye(3)), dtype=np.float64)
            if not np.allclose(direction, np.eye(3)):
                raise ValueError(
                    "grid has a direction matrix other than the identity "
                    f"({direction.tolist()}); vdtf volumes are axis-aligned, resample the grid first"
                )
            dims = tuple(int(n) for n in grid.dimensions)
            spacing = tuple(float(s) for s in grid.spacing)
            origin = tuple(float(o) for o in grid.origin)
        else:
            raise TypeError(f"grid must be a pyvista.ImageData, got {type(grid).__name__}")

        use_points = len(grid.point_data.keys()) > 0
        if scalars is not None and not use_points and scalars not in grid.cell_data.keys():
            use_points = True  # report the missing name against the point data below
        if scalars is not None and use_points and scalars not in grid.point_data.keys() \
                and scalars in grid.cell_data.keys():
            use_points = False
        arrays = grid.point_data if use_points else grid.cell_data
        names = list(arrays.keys())
        if not names:
            raise ValueError("grid has no point or cell data array to make a volume from")

        def ncomp(key):
            a = np.asarray(arrays[key])
            return 1 if a.ndim == 1 else int(np.prod(a.shape[1:]))

        where = "point" if use_points else "cell"
        listing = ", ".join(f"{k!r} ({ncomp(k)} component{'s' if ncomp(k) != 1 else ''})"
                            for k in names)
        if scalars is None:
            active = arrays.active_scalars_name
            if active is not None and active in names and ncomp(active) == 1:
                scalars = active
            else:
                single = [k for k in names if ncomp(k) == 1]
                if not single:
                    raise ValueError(
                        f"grid has only multi-component {where} arrays: {listing}; pass "
                        "scalars=<name> naming a 1-component array, e.g. add one first with "
                        "grid['magnitude'] = numpy.linalg.norm(grid['vectors'], axis=1)"
                    )
                scalars = single[0]
        elif scalars not in names:
            raise ValueError(f"scalars={scalars!r} is not a {where} array of the grid; it has {listing}")
        elif ncomp(scalars) != 1:
            raise ValueError(
                f"scalars={scalars!r} has {ncomp(scalars)} components; a volume needs a "
                f"1-component array (the grid has {listing}); add one, e.g. "
                f"grid['{scalars}_0'] = grid['{scalars}'][:, 0], and pass its name"
            )

        flat = np.asarray(arrays[scalars])
        if use_points:
            nx, ny, nz = dims
        else:
            nx, ny, nz = (max(n - 1, 1) for n in dims)
            origin = tuple(o + 0.5 * s for o, s in zip(origin, spacing))
        if flat.size != nx * ny * nz:
            raise ValueError(
                f"{where} array {scalars!r} has {flat.size} values, expected {nx * ny * nz} for "
                f"grid dimensions {dims}"
            )
        data = flat.reshape(nz, ny, nx)
        return cls(data, spacing=spacing, origin=origin, value_range=value_range,
                   name=scalars if name is None else name)

    def to_pyvista(self, name="values"):
        """This volume as a ``pyvista.ImageData`` with point data (VTK order, x fastest).

        Parameters
        ----------
        name : str, optional
            Name of the point-data array (made the active scalars).

        Returns
        -------
        pyvista.ImageData
            ``dimensions == dims``, same spacing and origin; point ``(i, j, k)`` holds
            ``data[k, j, i]``. The array shares memory with :attr:`data` (which a lazy volume
            loads first).
        """
        import pyvista as pv

        grid = pv.ImageData(dimensions=self.dims, spacing=tuple(self._spacing.tolist()),
                            origin=tuple(self._origin.tolist()))
        grid.point_data[name] = self.data.reshape(-1)
        grid.point_data.active_scalars_name = name
        return grid

    # ------------------------------------------------------------------ misc
    def __repr__(self):
        sp = ", ".join(f"{s:g}" for s in self._spacing)
        lo, hi = self._value_range
        parts = [f"shape={self.shape}", f"dtype={self.dtype}", f"spacing=({sp})",
                 f"value_range=({lo:g}, {hi:g})"]
        if np.any(self._origin != 0):
            parts.insert(3, "origin=(" + ", ".join(f"{o:g}" for o in self._origin) + ")")
        if self._source is not None:
            parts.append(f"chunks={self.chunks}, lazy")
        if self.name is not None:
            parts.append(f"name={self.name!r}")
        return "Volume(" + ", ".join(parts) + ")"
