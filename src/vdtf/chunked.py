"""Volumes larger than memory: zarr stores and OME-Zarr images opened without loading them.

:func:`open_zarr` opens a zarr array (format 2 or 3), a group holding one 3-D array, or an
OME-Zarr image (NGFF 0.4 and 0.5 multiscales; ``level=`` picks a scale of its pyramid) as a lazy
:class:`vdtf.Volume`: the volume scans the store once, chunk by chunk, for its value range (and,
for 8- and 16-bit integers, its histogram), then reads blocks on demand
(:meth:`vdtf.Volume.read_block`). The array it reads is a :class:`ZarrSource`, which

* pickles as a reference to the store (its path, the array's path in it, the channel and time
  point chosen), so each Dask worker re-opens the store and reads its own blocks;
* checks on each read that the store has not changed since it was opened (the array's metadata,
  and the chunk files the read touches), raising :class:`StoreChangedError` rather than mixing
  two versions of the data.

This module needs numpy and, when a store is opened, zarr (``pip install 'vdtf[large]'``);
``import vdtf`` imports neither it nor zarr. It knows nothing of rendering.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import time as _time
import warnings
from pathlib import Path

import numpy as np

from .validation import check_int, check_memory_budget, check_path, describe
from .volume import Volume, volume_dtype

__all__ = ["open_zarr", "ZarrSource", "StoreChangedError", "LevelWarning",
           "DEFAULT_MEMORY_BUDGET"]

#: Bytes of a pyramid level that :func:`open_zarr` opens when no ``level`` or
#: ``memory_budget`` is given: the finest level that fits; the GPU renderer's default budget
#: when its driver reports no memory size (:data:`vdtf.gl.context.DEFAULT_MEMORY_BUDGET`).
DEFAULT_MEMORY_BUDGET = 4 * 2**30

_METADATA_FILES = ("zarr.json", ".zarray", ".zgroup")
_SPATIAL = ("z", "y", "x")


class StoreChangedError(RuntimeError):
    """A zarr store changed while a volume was reading it (its metadata or a chunk it read)."""


class LevelWarning(UserWarning):
    """:func:`open_zarr` opened a coarser level than the finest one, to fit the memory budget."""


def _import_zarr():
    try:
        import zarr
    except ImportError as exc:  # pragma: no cover - zarr is in the test extra
        raise ImportError(
            "reading zarr stores needs zarr >= 3; install it with pip install 'vdtf[large]'"
        ) from exc
    return zarr


def _size(nbytes):
    """``nbytes`` in words: '1.5 GiB', '12 MiB', '800 bytes'."""
    for unit, scale in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if nbytes >= scale:
            return f"{nbytes / scale:.3g} {unit}"
    return f"{int(nbytes)} bytes"


def _metadata_stamp(data):
    """A hash of an array's metadata document (``zarr.json`` or ``.zarray``), attributes left out.

    Shape, dtype, chunks, codecs and fill value count; the free-form attributes do not.
    """
    doc = json.loads(data)
    if isinstance(doc, dict):
        doc.pop("attributes", None)
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def _stat_key(st):
    return (st.st_mtime_ns, st.st_size, st.st_ino)


#: The most voxels a store may claim: a scan of more (at about 1 GB/s) takes days, and a
#: claim that large in a few bytes of metadata is a lie to refuse at once.
MAX_VOXELS = 2**48


def _check_geometry(raw, where):
    """Refuse metadata whose shape or chunk shape no array can have: sizes that are not
    integers in ``[0, 2**31 − 1]``, chunks that are not positive, or more than
    :data:`MAX_VOXELS` voxels (a ``ValueError`` naming the store). Malformed documents are
    left to zarr, whose error :func:`open_zarr` reports."""
    import json

    try:
        meta = json.loads(raw)
    except ValueError:
        return
    if not isinstance(meta, dict):
        return
    shape = meta.get("shape")
    grid = meta.get("chunk_grid")
    chunks = meta.get("chunks")  # zarr v2
    if isinstance(grid, dict):
        chunks = (grid.get("configuration") or {}).get("chunk_shape", chunks)
    limit = 2**31 - 1
    for name, values, low in (("shape", shape, 0), ("chunks", chunks, 1)):
        if not isinstance(values, list) or not all(
                isinstance(v, int) and not isinstance(v, bool) for v in values):
            continue  # zarr names what is wrong with it
        bad = [v for v in values if not low <= v <= limit]
        if bad:
            raise ValueError(f"{where} has {name} {tuple(values)}: each size must be an "
                             f"integer in [{low}, {limit}]")
    if isinstance(shape, list) and all(isinstance(v, int) for v in shape) and shape:
        total = 1
        for v in shape:
            total *= v
        if total > MAX_VOXELS:
            raise ValueError(f"{where} claims shape {tuple(shape)}: {total:.3e} voxels, more "
                             f"than vdtf reads from one store ({MAX_VOXELS:.3e})")


class ZarrSource:
    """One 3-D selection of a zarr array in a local store, read by reference.

    The array-like a lazy :class:`vdtf.Volume` made by :func:`open_zarr` reads: ``shape``,
    ``dtype``, ``chunks`` (z, y, x) and ``source[z, y, x]`` for a tuple of 3 slices (step 1),
    returning a numpy array ``[z, y, x]``.

    Parameters
    ----------
    store : str or os.PathLike
        The store's directory.
    array_path : str, optional
        The array's path inside the store ("" for an array at the root; "0" or "s0" for a level
        of an OME-Zarr image).
    axes : sequence, optional
        For each axis of the array, ``"z"``, ``"y"`` or ``"x"`` (each once) or the integer index
        kept along it (a channel, a time point). Default ``("z", "y", "x")``.

    Raises
    ------
    FileNotFoundError
        If the store holds no array at ``array_path``.
    ValueError
        If ``axes`` does not name z, y and x once each, or an index lies outside its axis.

    Notes
    -----
    *Pickling.* A source pickles as ``(store, array_path, axes)`` plus the metadata stamp and
    the time it was opened; unpickling re-opens the store and raises
    :class:`StoreChangedError` if the array's metadata differs.

    *Change detection.* Opening records a hash of the array's metadata document and the time.
    Each read stats the metadata file (and re-hashes it if its size or time changed) and stats
    the chunk (or shard) files the read touches: a chunk written after the store was opened,
    an absent chunk whose folder changed since (a chunk removed, or written beside it), or
    other metadata, raises :class:`StoreChangedError` naming the store and what changed. A
    removed chunk is noticed where chunks live in folders of their own (zarr v3's default
    ``c/…`` keys, zarr v2 with the ``/`` separator), not beside the metadata (zarr v2's ``.``
    separator). A write within the file system's timestamp resolution of the opening may go
    unnoticed, and the check assumes the writer's clock and this process's agree (a local
    disk).
    """

    def __init__(self, store, array_path="", *, axes=("z", "y", "x"), _expect=None):
        zarr = _import_zarr()
        self._store = Path(check_path(store, "store"))
        self._array_path = str(array_path).strip("/")
        self._dir = self._store / self._array_path if self._array_path else self._store
        self._where = f"zarr store {str(self._store)!r}" + (
            f" (array {self._array_path!r})" if self._array_path else "")
        opened = _time.time_ns()
        self._meta_file = next((self._dir / f for f in ("zarr.json", ".zarray")
                                if (self._dir / f).is_file()), None)
        if self._meta_file is None:
            raise FileNotFoundError(
                f"no zarr array at {str(self._dir)!r}: it has no zarr.json (zarr v3) or .zarray "
                "(zarr v2)"
            )
        st = os.stat(self._meta_file)
        self._stat = _stat_key(st)
        raw = self._meta_file.read_bytes()
        self._stamp = _metadata_stamp(raw)
        _check_geometry(raw, self._where)
        self._array = zarr.open_array(store=str(self._store), path=self._array_path or None,
                                      mode="r")
        self._opened_ns = opened
        if _expect is not None:
            stamp, opened_ns = _expect
            if stamp != self._stamp:
                raise StoreChangedError(f"{self._where} changed since it was opened: its "
                                        f"metadata {self._meta_file.name} differs")
            self._opened_ns = opened_ns
        axes = tuple(axes)
        ndim = len(self._array.shape)
        names = [a for a in axes if isinstance(a, str)]
        if len(axes) != ndim or sorted(names) != sorted(_SPATIAL):
            raise ValueError(
                f"axes must give, for each of the {ndim} axes of the array (shape "
                f"{tuple(self._array.shape)}), 'z', 'y' or 'x' (each once) or an index to keep; "
                f"got {axes!r}"
            )
        for i, a in enumerate(axes):
            if not isinstance(a, str) and not 0 <= int(a) < self._array.shape[i]:
                raise ValueError(
                    f"axes[{i}] = {a!r} is outside axis {i} of the array (size "
                    f"{self._array.shape[i]})"
                )
        self._axes = tuple(a if isinstance(a, str) else int(a) for a in axes)
        self._spatial = tuple(self._axes.index(k) for k in _SPATIAL)
        order = sorted(self._spatial)
        self._perm = tuple(order.index(p) for p in self._spatial)
        # the unit of storage: a shard when the array is sharded, else a chunk
        self._stored = tuple(int(c) for c in (getattr(self._array, "shards", None)
                                              or self._array.chunks))
        self._local = type(self._array.store).__name__ == "LocalStore"

    # ------------------------------------------------------------------ array-like
    @property
    def shape(self):
        """tuple of 3 int: ``(nz, ny, nx)``."""
        return tuple(int(self._array.shape[p]) for p in self._spatial)

    @property
    def dtype(self):
        """numpy.dtype: the array's dtype as stored."""
        try:
            return np.dtype(self._array.dtype)
        except TypeError as exc:
            raise TypeError(f"{self._where} has dtype {self._array.dtype!r}, which numpy cannot "
                            "hold as numbers") from exc

    @property
    def chunks(self):
        """tuple of 3 int: the chunk shape ``(z, y, x)`` (the inner chunks of a sharded array)."""
        return tuple(int(self._array.chunks[p]) for p in self._spatial)

    @property
    def ndim(self):
        """int: 3."""
        return 3

    @property
    def store(self):
        """pathlib.Path: the store's directory."""
        return self._store

    @property
    def array_path(self):
        """str: the array's path inside the store."""
        return self._array_path

    @property
    def axes(self):
        """tuple: for each axis of the array, ``"z"``, ``"y"``, ``"x"`` or the index kept."""
        return self._axes

    def __getitem__(self, index):
        if not isinstance(index, tuple) or len(index) != 3 \
                or not all(isinstance(s, slice) and s.step in (None, 1) for s in index):
            raise IndexError(f"a ZarrSource is read with a tuple of 3 slices (z, y, x) of step 1, "
                             f"got {describe(index)}")
        index = tuple(slice(*s.indices(n)[:2]) for s, n in zip(index, self.shape))
        full = list(self._axes)
        for k, p in enumerate(self._spatial):
            full[p] = index[k]
        full = tuple(full)
        self.check(full)
        block = np.asarray(self._array[full])
        return np.transpose(block, self._perm) if self._perm != (0, 1, 2) else block

    def check(self, selection=None):
        """Raise :class:`StoreChangedError` if the store changed since it was opened.

        Parameters
        ----------
        selection : tuple, optional
            An index of the whole array (ints and slices): the chunk files it touches are
            checked too.
        """
        try:
            st = os.stat(self._meta_file)
        except FileNotFoundError:
            raise StoreChangedError(f"{self._where} changed while being read: its metadata "
                                    f"{self._meta_file.name} was removed") from None
        if _stat_key(st) != self._stat:
            if _metadata_stamp(self._meta_file.read_bytes()) != self._stamp:
                raise StoreChangedError(
                    f"{self._where} changed while being read: its metadata "
                    f"{self._meta_file.name} (shape, dtype or chunks) differs from when it was "
                    "opened; open it again"
                )
            self._stat = _stat_key(st)
        if selection is None or not self._local:
            return
        ranges = []
        for s, c in zip(selection, self._stored):
            if isinstance(s, slice):
                ranges.append(range(s.start // c, (s.stop - 1) // c + 1))
            else:
                ranges.append((s // c,))
        encode = self._array.metadata.encode_chunk_key
        folders = {}
        for coords in itertools.product(*ranges):
            key = encode(coords)
            try:
                changed = os.stat(self._dir / key).st_mtime_ns > self._opened_ns
                what = "was written after the store was opened"
            except FileNotFoundError:
                # no file: the fill value, unless the chunk was removed since the opening,
                # which changed the folder that held it
                changed = self._folder_mtime((self._dir / key).parent, folders) > self._opened_ns
                what = ("is absent and its folder changed after the store was opened (a chunk "
                        "removed or written there)")
            if changed:
                raise StoreChangedError(f"{self._where} changed while being read: chunk "
                                        f"{key!r} {what}; open it again to read the new data")

    def _folder_mtime(self, folder, cache):
        """Modification time of ``folder`` or, if it is gone, of its nearest existing parent.

        0 for the array's own folder, which also changes when its attributes are rewritten.
        """
        if folder not in cache:
            if folder == self._dir or self._dir not in folder.parents:
                cache[folder] = 0
            else:
                try:
                    cache[folder] = os.stat(folder).st_mtime_ns
                except FileNotFoundError:
                    cache[folder] = self._folder_mtime(folder.parent, cache)
        return cache[folder]

    def __reduce__(self):
        return (_reopen, (str(self._store), self._array_path, self._axes,
                          (self._stamp, self._opened_ns)))

    def __repr__(self):
        return (f"ZarrSource({str(self._store)!r}, {self._array_path!r}, axes={self._axes!r}, "
                f"shape={self.shape})")


def _reopen(store, array_path, axes, expect):
    """Unpickle a :class:`ZarrSource`: open the store again, checking its metadata stamp."""
    return ZarrSource(store, array_path, axes=axes, _expect=expect)


# ---------------------------------------------------------------------------------- open_zarr
def _is_store(path):
    return any((path / f).is_file() for f in _METADATA_FILES)


def _node_format(node):
    return int(node.metadata.zarr_format)


def _multiscales(attrs):
    """``(multiscales list, NGFF version)`` of a group's attributes, or ``(None, None)``."""
    ome = attrs.get("ome")
    if isinstance(ome, dict) and "multiscales" in ome:
        return ome["multiscales"], str(ome.get("version", "0.5"))
    if "multiscales" in attrs:
        ms = attrs["multiscales"]
        version = ms[0].get("version") if isinstance(ms, list) and ms and \
            isinstance(ms[0], dict) else None
        return ms, str(version or "0.4")
    return None, None


def _parse_axes(ms, ndim, where):
    """``[(name, type)]`` of a multiscale's axes (NGFF 0.3 strings, 0.4+ dicts, none before)."""
    axes = ms.get("axes")
    if axes is None:  # NGFF 0.1/0.2: always t, c, z, y, x
        axes = ["t", "c", "z", "y", "x"][-ndim:]
    if not isinstance(axes, list):
        raise ValueError(f"{where}: multiscales axes must be a list, got {describe(axes)}")
    kinds = {"t": "time", "c": "channel", "z": "space", "y": "space", "x": "space"}
    out = []
    for a in axes:
        if isinstance(a, dict) and "name" in a:
            name = str(a["name"])
            out.append((name, a.get("type") or kinds.get(name.lower())))
        elif isinstance(a, str):
            out.append((a, kinds.get(a.lower())))
        else:
            raise ValueError(f"{where}: an axis must be a name or a dict with 'name', got {a!r}")
    return out


def _affine(transforms, ndim, where):
    """``(scale, translation)`` of a list of NGFF coordinateTransformations, applied in order."""
    scale = np.ones(ndim)
    shift = np.zeros(ndim)
    for t in transforms or []:
        kind = t.get("type") if isinstance(t, dict) else None
        if kind == "identity":
            continue
        if kind not in ("scale", "translation"):
            raise ValueError(f"{where}: coordinateTransformation {t!r} is not supported; "
                             "expected type 'scale', 'translation' or 'identity'")
        if kind not in t:
            raise ValueError(f"{where}: coordinateTransformation {t!r} gives no {kind!r} list "
                             "(a transformation stored in a file is not supported)")
        values = np.asarray(t[kind], dtype=np.float64)
        if values.shape != (ndim,):
            raise ValueError(f"{where}: {kind} {t[kind]!r} has {values.size} values, expected "
                             f"{ndim} (one per axis)")
        if kind == "scale":
            scale *= values
            shift *= values
        else:
            shift += values
    return scale, shift


def _parent_level(path):
    """``(image path, level)`` when ``path`` is a level of an OME-Zarr image above it, else None."""
    parent = path.parent
    if parent == path or not _is_store(parent):
        return None
    zarr = _import_zarr()
    try:
        node = zarr.open_group(store=str(parent), mode="r")
    except Exception:  # not a group: no image above
        return None
    ms, _ = _multiscales(node.attrs.asdict())
    if not isinstance(ms, list) or not ms or not isinstance(ms[0], dict):
        return None
    for k, ds in enumerate(ms[0].get("datasets") or []):
        if isinstance(ds, dict) and str(ds.get("path", "")).strip("/") == path.name:
            return parent, k
    return None


def open_zarr(path, *, level=None, memory_budget=None, name=None, value_range=None,
              channel=None, time=None):
    """Open a zarr store or an OME-Zarr image as a lazy :class:`vdtf.Volume`.

    Parameters
    ----------
    path : str or os.PathLike
        A local zarr store: a 3-D array (zarr format 2 or 3), a group holding one 3-D array, an
        OME-Zarr image (NGFF 0.4: ``multiscales`` in ``.zattrs``; 0.5: under ``"ome"`` in the
        attributes of ``zarr.json``), or one level of such an image (``image.zarr/0``).
    level : int, optional
        The level of the image's pyramid, 0 the finest (the order of its ``datasets``).
        Default: the finest level whose voxels fit ``memory_budget`` (the coarsest when none
        does); a :class:`LevelWarning` says so when that is not level 0.
    memory_budget : int, optional
        Bytes a level may hold to be the default, and the most one chunk may hold (a read
        decodes whole chunks). Default :data:`DEFAULT_MEMORY_BUDGET` (4 GiB).
    name : str, optional
        Volume name; default the store's directory name without ``.zarr``/``.ome.zarr``.
    value_range : tuple of 2 float, optional
        Passed to :class:`vdtf.Volume` (default: the data range, from a chunk-wise scan).
    channel, time : int, optional
        The channel and the time point of an image whose ``c`` or ``t`` axis has several; an
        axis of size 1 needs none.

    Returns
    -------
    Volume
        Lazy (:attr:`vdtf.Volume.is_lazy`), reading a :class:`ZarrSource`. Spacing and origin
        (x, y, z) come from the level's ``coordinateTransformations`` (its ``scale`` and
        ``translation``, then the multiscale's own); a plain array has spacing 1 and origin 0.
        ``metadata`` holds ``"source"`` (the path), ``"format"`` (``"OME-Zarr 0.4"``,
        ``"zarr v3"``...), ``"array_path"``, ``"level"``, ``"levels"`` (one dict per level:
        ``path``, ``shape`` (z, y, x), ``spacing`` (x, y, z), ``nbytes``), ``"level_reason"``
        (why this level), ``"memory_budget"``, ``"axes"``, ``"channel"`` and ``"time"``.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If ``path`` is no zarr store; if the array (or the image's space axes) is not 3-D; if a
        group holds no array or several; if a channel or time axis has several entries and none
        was chosen, or ``channel``/``time`` lies outside it; if ``level`` is not a level of the
        image; if one chunk holds more than ``memory_budget``; if the metadata cannot be read.
    TypeError
        If the array's dtype is not made of real numbers (complex, object, string...), or an
        argument has the wrong type.

    Warns
    -----
    LevelWarning
        When the default level is not level 0.

    Notes
    -----
    The volume is scanned once at opening, whole chunks at a time (a progress bar shows on a
    long scan), for its value range, its NaN/inf flags and the histogram of 8- and 16-bit
    integer data; host memory stays at a few chunks. Nothing else is read until a block is
    asked for; :attr:`vdtf.Volume.data` loads the whole level.

    Examples
    --------
    >>> import numpy as np, zarr, tempfile, os
    >>> store = os.path.join(tempfile.mkdtemp(), "ramp.zarr")
    >>> z = zarr.create_array(store, shape=(8, 8, 8), chunks=(4, 4, 4), dtype="uint8")
    >>> z[:] = np.broadcast_to(np.arange(8, dtype=np.uint8), (8, 8, 8))   # v = x
    >>> vol = open_zarr(store)
    >>> vol.is_lazy, vol.chunks, vol.value_range, vol.name
    (True, (4, 4, 4), (0.0, 7.0), 'ramp')
    """
    path = Path(check_path(path)).expanduser()
    level = check_int(level, "level", minimum=0, allow_none=True)
    channel = check_int(channel, "channel", minimum=0, allow_none=True)
    time = check_int(time, "time", minimum=0, allow_none=True)
    budget = check_memory_budget(memory_budget)
    budget = DEFAULT_MEMORY_BUDGET if budget is None else budget
    if not path.exists():
        raise FileNotFoundError(f"no zarr store at {str(path)!r}: the path does not exist")
    if not path.is_dir():
        raise ValueError(
            f"{str(path)!r} is a file, not a zarr store (a directory with zarr.json, .zarray or "
            ".zgroup)"
        )
    if not _is_store(path):
        raise ValueError(
            f"{str(path)!r} is not a zarr store: it has no zarr.json (zarr v3), .zarray or "
            ".zgroup (zarr v2)"
        )
    parent = _parent_level(path)
    if parent is not None:  # a level of an image: open the image, for its geometry
        image, k = parent
        if level is not None and level != k:
            raise ValueError(
                f"{str(path)!r} is level {k} of the OME-Zarr image {str(image)!r}; level="
                f"{level} contradicts it (open the image itself to choose a level)"
            )
        return open_zarr(image, level=k, memory_budget=budget, name=name,
                         value_range=value_range, channel=channel, time=time)

    if name is None:
        name = path.name
        for suffix in (".ome.zarr", ".zarr"):
            if name.lower().endswith(suffix) and len(name) > len(suffix):
                name = name[:-len(suffix)]
                break
    zarr = _import_zarr()
    try:
        node = zarr.open(store=str(path), mode="r")
    except Exception as exc:  # zarr's own errors vary by version
        raise ValueError(f"cannot open the zarr store {str(path)!r}: {exc}") from exc
    where = f"zarr store {str(path)!r}"
    fmt = f"zarr v{_node_format(node)}"

    # the levels: (array path, array, scale, translation) and the axes
    if isinstance(node, zarr.Array):
        if len(node.shape) != 3:
            raise ValueError(
                f"{where} holds an array of shape {tuple(node.shape)} ({len(node.shape)}-D); a "
                "volume needs a 3-D array (z, y, x), or an OME-Zarr image whose axes name the "
                "others"
            )
        arrays = [("", node, np.ones(3), np.zeros(3))]
        axes = [("z", "space"), ("y", "space"), ("x", "space")]
    else:
        ms_list, version = _multiscales(node.attrs.asdict())
        if ms_list is None:
            keys = sorted(node.array_keys())
            if len(keys) != 1:
                listing = ", ".join(repr(k) for k in keys) or "none"
                raise ValueError(
                    f"{where} is a group with {len(keys)} arrays ({listing}) and no OME-Zarr "
                    "multiscales; open one array by its path, e.g. "
                    f"open_zarr({str(path / (keys[0] if keys else 'name'))!r})"
                )
            arr = node[keys[0]]
            if len(arr.shape) != 3:
                raise ValueError(
                    f"{where}: its array {keys[0]!r} has shape {tuple(arr.shape)} "
                    f"({len(arr.shape)}-D); a volume needs a 3-D array (z, y, x)"
                )
            arrays = [(keys[0], arr, np.ones(3), np.zeros(3))]
            axes = [("z", "space"), ("y", "space"), ("x", "space")]
        else:
            fmt = f"OME-Zarr {version}"
            if not isinstance(ms_list, list) or not ms_list or not isinstance(ms_list[0], dict):
                raise ValueError(f"{where}: multiscales must be a non-empty list of dicts, got "
                                 f"{describe(ms_list)}")
            ms = ms_list[0]
            datasets = ms.get("datasets")
            if not isinstance(datasets, list) or not datasets:
                raise ValueError(f"{where}: multiscales[0] lists no datasets")
            arrays = []
            for k, ds in enumerate(datasets):
                if not isinstance(ds, dict) or "path" not in ds:
                    raise ValueError(f"{where}: dataset {k} of multiscales[0] has no path: {ds!r}")
                dpath = str(ds["path"]).strip("/")
                try:
                    arr = node[dpath]
                except KeyError:
                    raise ValueError(f"{where}: level {k}'s dataset path {dpath!r} is not in "
                                     "the store") from None
                if not isinstance(arr, zarr.Array):
                    raise ValueError(f"{where}: level {k}'s path {dpath!r} is a group, not an "
                                     "array")
                arrays.append((dpath, arr, ds.get("coordinateTransformations"), None))
            ndim = len(arrays[0][1].shape)
            axes = _parse_axes(ms, ndim, where)
            for k, (dpath, arr, _, _) in enumerate(arrays):
                if len(arr.shape) != len(axes):
                    raise ValueError(
                        f"{where}: level {k} ({dpath!r}) has shape {tuple(arr.shape)}, but the "
                        f"image has {len(axes)} axes {[a for a, _ in axes]}"
                    )
            top = ms.get("coordinateTransformations") or []
            arrays = [(dpath, arr, *_affine(list(tr or []) + list(top), len(axes),
                                            f"{where}, level {k}"))
                      for k, (dpath, arr, tr, _) in enumerate(arrays)]

    # which axis is z, y, x; what is kept along the others
    names = [a for a, _ in axes]
    space = [i for i, (a, kind) in enumerate(axes) if kind == "space"]
    if len(space) != 3:
        raise ValueError(
            f"{where}: the image has {len(space)} space axes (axes {names}); a volume needs 3 "
            "(z, y, x)"
        )
    by_name = {names[i].lower(): i for i in space}
    if sorted(by_name) == ["x", "y", "z"]:
        spatial = {k: by_name[k] for k in _SPATIAL}
    else:  # other names: in the order of the axes, which NGFF puts as z, y, x
        spatial = dict(zip(_SPATIAL, space))
    shape0 = arrays[0][1].shape
    chosen = {"channel": channel, "time": time}
    selection = [None] * len(axes)
    for k, i in spatial.items():
        selection[i] = k
    for i, (axis, kind) in enumerate(axes):
        if i in space:
            continue
        n = int(shape0[i])
        key = kind if kind in ("channel", "time") else None
        pick = chosen.pop(key, None) if key else None
        if pick is not None:
            if pick >= n:
                raise ValueError(f"{key}={pick} is outside axis {axis!r} of {where}: it has {n} "
                                 f"{key}{'s' if key == 'channel' else ' points'}, 0..{n - 1}")
            selection[i] = pick
        elif n == 1:
            selection[i] = 0
        elif key:
            raise ValueError(
                f"{where}: axis {axis!r} ({kind}) has {n} entries; a volume is one of them: pass "
                f"{key}=0..{n - 1}"
            )
        else:
            raise ValueError(
                f"{where}: axis {axis!r} (type {kind!r}) has {n} entries; a volume is 3-D, and "
                "only a channel or time axis can be chosen from (channel=, time=)"
            )
    for key, pick in chosen.items():
        if pick is not None:
            raise ValueError(f"{key}={pick} was given, but {where} has no {key} axis (axes "
                             f"{names})")

    # the levels in numbers; the dtype once (every level shares it)
    try:
        dtype = volume_dtype(np.dtype(arrays[0][1].dtype))
    except TypeError as exc:
        raise TypeError(f"{where} holds dtype {arrays[0][1].dtype!r}: a volume needs real "
                        f"numbers (bool, integer or float); {exc}") from None
    levels = []
    for dpath, arr, scale, shift in arrays:
        zyx = tuple(int(arr.shape[spatial[k]]) for k in _SPATIAL)
        spacing = tuple(float(scale[spatial[k]]) for k in ("x", "y", "z"))
        origin = tuple(float(shift[spatial[k]]) for k in ("x", "y", "z"))
        levels.append({"path": dpath, "shape": zyx, "spacing": spacing, "origin": origin,
                       "nbytes": int(np.prod(zyx, dtype=np.int64)) * dtype.itemsize})

    def listing():
        return "; ".join(f"{k}: {lv['shape']} ({_size(lv['nbytes'])})"
                         for k, lv in enumerate(levels))

    if level is None:
        fits = [k for k, lv in enumerate(levels) if lv["nbytes"] <= budget]
        level = fits[0] if fits else len(levels) - 1
        if level == 0:
            reason = f"the finest level, which fits memory_budget ({_size(budget)})"
        elif fits:
            reason = (f"the finest level that fits memory_budget ({_size(budget)}); level 0 "
                      f"holds {_size(levels[0]['nbytes'])}")
        else:
            reason = (f"the coarsest level: none fits memory_budget ({_size(budget)}), and this "
                      "one is read in blocks")
        if level != 0:
            warnings.warn(LevelWarning(
                f"{where}: opened level {level} {levels[level]['shape']} "
                f"({_size(levels[level]['nbytes'])}), {reason}; pass level=0 for the full "
                "resolution (read in blocks) or a larger memory_budget"), stacklevel=2)
    elif level >= len(levels):
        raise ValueError(
            f"level={level} is not a level of {where}: it has {len(levels)} level"
            f"{'s' if len(levels) != 1 else ''}, 0..{len(levels) - 1} ({listing()})"
        )
    else:
        reason = "asked for"
    chosen_level = levels[level]
    dpath, arr = arrays[level][0], arrays[level][1]
    chunk_bytes = int(np.prod(arr.chunks, dtype=np.int64)) * dtype.itemsize
    if chunk_bytes > budget:
        raise ValueError(
            f"{where}: a chunk of level {level}, of shape {tuple(arr.chunks)}, holds "
            f"{_size(chunk_bytes)}, more than memory_budget ({_size(budget)}); a read decodes "
            "whole chunks: rechunk the store to smaller chunks or raise memory_budget"
        )
    if min(chosen_level["spacing"]) <= 0:
        raise ValueError(
            f"{where}: level {level}'s coordinateTransformations give the spacing (x, y, z) "
            f"{chosen_level['spacing']}; a volume needs positive spacing"
        )
    source = ZarrSource(path, dpath, axes=selection)
    metadata = {
        "source": str(path), "format": fmt, "array_path": dpath, "level": level,
        "levels": levels, "level_reason": reason, "memory_budget": budget, "axes": names,
        "channel": next((selection[i] for i, (_, k) in enumerate(axes) if k == "channel"), None),
        "time": next((selection[i] for i, (_, k) in enumerate(axes) if k == "time"), None),
    }
    return Volume(source, spacing=chosen_level["spacing"], origin=chosen_level["origin"],
                  value_range=value_range, name=name, metadata=metadata)
