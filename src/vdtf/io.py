"""Reading volumes from files: VTK/ITK/NRRD/NIfTI formats through pyvista, numpy files, raw bytes,
zarr stores (lazily, through :mod:`vdtf.chunked`).

Every file's header is checked in Python before a reader allocates anything
(:mod:`vdtf.headers`): a header that lies about its sizes gets a :class:`VolumeFileError`, never
an abort or silently wrong data."""

from __future__ import annotations

import contextlib
import warnings
from pathlib import Path

import numpy as np

from .headers import VolumeFileError, available_memory, npz_members, require_memory, verify
from .validation import check_choice, check_dtype, check_int, check_ints, check_path
from .volume import Volume

__all__ = ["read", "SUPPORTED_SUFFIXES", "VolumeFileError"]

# Suffixes read with pyvista.read (VTK readers); the result must be image data.
_PYVISTA_SUFFIXES = (".vti", ".vtk", ".vtr", ".mha", ".mhd", ".nrrd", ".nhdr", ".nii", ".nii.gz",
                     ".dcm")
_NUMPY_SUFFIXES = (".npy", ".npz")
_RAW_SUFFIXES = (".raw",)
_ZARR_SUFFIXES = (".zarr",)
SUPPORTED_SUFFIXES = _PYVISTA_SUFFIXES + _NUMPY_SUFFIXES + _RAW_SUFFIXES + _ZARR_SUFFIXES
"""tuple of str: the file suffixes :func:`read` understands (``.zarr`` covers ``.ome.zarr``;
any directory is read as a zarr store)."""

_BYTE_ORDERS = {"little": "<", "big": ">", "native": "=", "<": "<", ">": ">", "=": "="}


def _suffix(path):
    name = path.name.lower()
    if name.endswith(".nii.gz"):
        return ".nii.gz"
    return path.suffix.lower()


def _stem(path, suffix):
    return path.name[: len(path.name) - len(suffix)] if suffix else path.name


def _is_zarr(path):
    return path.name.lower().endswith(".zarr") or path.is_dir()


def _zarr_name(path):
    name = path.name
    for suffix in (".ome.zarr", ".zarr"):
        if name.lower().endswith(suffix):
            return name[: len(name) - len(suffix)] or name
    return name


def _memory_limit(max_bytes):
    """``(limit, where it came from)``: the keyword, or the memory available on this machine."""
    if max_bytes is not None:
        return check_int(max_bytes, "max_bytes", minimum=0), None
    found = available_memory()
    return found, ("the memory available on this machine" if found is not None else None)


def read(path, *, shape=None, dtype=None, scalars=None, spacing=None, origin=None,
         value_range=None, offset=0, byte_order="little", max_bytes=None, level=None):
    """Read a volume from a file.

    Parameters
    ----------
    path : str or os.PathLike
        The file. Its suffix picks the reader:

        - ``.vti .vtk .vtr .mha .mhd .nrrd .nhdr .nii .nii.gz .dcm``: ``pyvista.read``; the file
          must hold image data (a ``.vtr`` rectilinear grid must be evenly spaced); the volume is
          made with :meth:`Volume.from_pyvista`, which also takes spacing and origin from the file.
        - ``.npy``: ``numpy.load``; the array is indexed ``[z, y, x]``.
        - ``.npz``: the array under key ``"data"`` if there is one, else the first 3-D array
          (or the key named by ``scalars``); optional keys ``"spacing"`` and ``"origin"``
          (x, y, z) are honoured.
        - ``.raw``: headerless bytes; ``shape`` and ``dtype`` are required.
        - a directory, or a name ending in ``.zarr`` (``.ome.zarr``): a zarr store or OME-Zarr
          image, opened lazily by :func:`vdtf.chunked.open_zarr` (with ``level``,
          ``value_range`` and the name passed on).

        Every header is checked before a reader allocates (see Notes).
    shape : tuple of 3 int, optional
        ``(nz, ny, nx)`` of a ``.raw`` file (C order, x fastest).
    dtype : numpy dtype, optional
        Voxel type of a ``.raw`` file.
    scalars : str, optional
        Which array to use: a point/cell array name for the pyvista formats (default: the active
        1-component scalars, see :meth:`Volume.from_pyvista`), a key for ``.npz``.
    spacing, origin : sequence of 3 float, optional
        Override the file's spacing and origin (x, y, z). Default: the file's, or ``(1, 1, 1)``
        and ``(0, 0, 0)`` when it has none.
    value_range : tuple of 2 float, optional
        ``(lo, hi)`` of the volume (default: the finite data range).
    offset : int, optional
        Bytes to skip at the start of a ``.raw`` file (a header).
    byte_order : {"little", "big", "native"}, optional
        Byte order of a multi-byte ``.raw`` file. The loaded data is converted to native order.
    max_bytes : int, optional
        The most bytes the data may take in memory; a file whose header implies more is refused
        before anything is read. Default: the memory available on this machine
        (:func:`vdtf.headers.available_memory`, the number is stated in the error). A zarr store
        is read lazily, chunk by chunk, and does not use it.
    level : int, optional
        The resolution level of a multiscale (OME-Zarr) image; zarr stores only.

    Returns
    -------
    Volume
        Named after the file (its name without the suffix).

    Raises
    ------
    TypeError
        If ``path`` is not a str or os.PathLike, or a ``.raw`` keyword has the wrong type
        (``shape`` not integers, ``dtype`` not a dtype, ``offset`` not an integer).
    FileNotFoundError
        If ``path`` does not exist.
    VolumeFileError
        (a ``ValueError``) If the header does not match the data or claims more than
        ``max_bytes``: a size that is not a positive integer, an unknown element type, data
        shorter or longer than the header implies (for compressed data: what it decompresses
        to), a missing data file; the message names the file, the field, the claimed and the
        available sizes.
    ValueError
        If the suffix is not supported (the message lists the supported ones), if a ``.raw``
        file comes without ``shape`` and ``dtype`` or its size does not match them, if the file
        is corrupt or does not hold a 3-D scalar volume (the message names the file), or if a
        keyword is invalid or does not apply to the format.

    Notes
    -----
    Before a reader (VTK through pyvista, or numpy) sees a file, its header is parsed in Python
    (:func:`vdtf.headers.verify`): the sizes must be positive integers, the element type known,
    the bytes they imply must fit in ``max_bytes`` and match the data present: the file size
    for raw encodings, the value count for text, and for compressed data the decompressed size,
    found in bounded chunks so that a compression bomb stops at the claimed size. A data file
    the header names (MetaImage ``ElementDataFile``, NRRD ``data file``) is resolved relative
    to the header. So a file whose header lies gets a clear error, never an abort of the
    process (VTK's ``std::bad_alloc``) or data padded with zeros.

    Examples
    --------
    >>> import numpy as np, tempfile, os
    >>> arr = np.arange(2 * 3 * 4, dtype=np.uint16).reshape(2, 3, 4)
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = os.path.join(d, "ramp.raw")
    ...     arr.astype("<u2").tofile(p)
    ...     vol = read(p, shape=(2, 3, 4), dtype=np.uint16, spacing=(1, 1, 2))
    >>> vol
    Volume(shape=(2, 3, 4), dtype=uint16, spacing=(1, 1, 2), value_range=(0, 23), name='ramp')
    """
    path = Path(check_path(path))
    if _is_zarr(path):
        return _read_zarr(path, level=level, value_range=value_range, spacing=spacing,
                          origin=origin, others=dict(shape=shape, dtype=dtype, scalars=scalars,
                                                     offset=offset, byte_order=byte_order))
    suffix = _suffix(path)
    if suffix not in SUPPORTED_SUFFIXES or suffix in _ZARR_SUFFIXES:
        raise ValueError(
            f"unsupported file type {suffix or '(no suffix)'!r} for {path}; supported: "
            + " ".join(SUPPORTED_SUFFIXES)
        )
    if level is not None:
        raise ValueError(f"level={level!r} applies only to zarr stores, not to {suffix} ({path})")
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    if not path.is_file():
        raise ValueError(f"{path} is not a regular file (a device, socket or pipe); vdtf.read "
                         "reads files")
    is_raw = suffix in _RAW_SUFFIXES
    if not is_raw:
        for key, value, default in (("shape", shape, None), ("dtype", dtype, None),
                                    ("offset", offset, 0), ("byte_order", byte_order, "little")):
            if value is not default and value != default:
                raise ValueError(
                    f"{key}={value!r} applies only to .raw files, not to {suffix} ({path})"
                )
    if scalars is not None and suffix in (".npy", ".raw"):
        raise ValueError(f"scalars={scalars!r} does not apply to {suffix} files ({path})")
    name = _stem(path, suffix)
    limit, source = _memory_limit(max_bytes)

    if suffix in _PYVISTA_SUFFIXES:
        verify(path, suffix, max_bytes=limit, source=source)
        vol = _read_pyvista(path, scalars, name)
        file_spacing = file_origin = None
    elif suffix == ".npy":
        verify(path, suffix, max_bytes=limit, source=source)
        data, file_spacing, file_origin = _read_npy(path), None, None
    elif suffix == ".npz":
        data, file_spacing, file_origin = _read_npz(path, scalars, limit, source)
    else:
        data, file_spacing, file_origin = _read_raw(path, shape, dtype, offset, byte_order, limit,
                                                    source), None, None

    if suffix not in _PYVISTA_SUFFIXES:
        try:
            vol = Volume(data, name=name)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{path} does not hold a usable volume: {exc}") from exc
        if file_spacing is not None:
            try:
                vol.spacing = file_spacing
            except (ValueError, TypeError) as exc:
                raise ValueError(f"{path} has an invalid 'spacing' entry: {exc}") from exc
        if file_origin is not None:
            try:
                vol.origin = file_origin
            except (ValueError, TypeError) as exc:
                raise ValueError(f"{path} has an invalid 'origin' entry: {exc}") from exc
    if spacing is not None:
        vol.spacing = spacing
    if origin is not None:
        vol.origin = origin
    if value_range is not None:
        vol.value_range = value_range
    return vol


def _read_zarr(path, *, level, value_range, spacing, origin, others):
    """A zarr store or OME-Zarr image, opened lazily by :func:`vdtf.chunked.open_zarr`."""
    defaults = dict(shape=None, dtype=None, scalars=None, offset=0, byte_order="little")
    for key, value in others.items():
        if value is not defaults[key] and value != defaults[key]:
            raise ValueError(f"{key}={value!r} does not apply to a zarr store ({path})")
    if not path.exists():
        raise FileNotFoundError(f"no such zarr store or directory: {path}")
    try:
        from .chunked import open_zarr
    except ModuleNotFoundError as exc:
        if exc.name != f"{__package__}.chunked":
            raise
        raise ValueError(f"{path} is a directory or zarr store; reading one needs "
                         "vdtf.chunked, which this installation lacks") from None
    vol = open_zarr(path, level=level, value_range=value_range, name=_zarr_name(path))
    if spacing is not None:
        vol.spacing = spacing
    if origin is not None:
        vol.origin = origin
    return vol


@contextlib.contextmanager
def _quiet_vtk():
    """Silence VTK's console output while reading; errors are checked by the caller."""
    import pyvista as pv
    from vtkmodules.vtkCommonCore import vtkObject

    previous = vtkObject.GetGlobalWarningDisplay()
    verbosity = getattr(pv, "vtk_verbosity", None)
    ctx = verbosity("off") if verbosity is not None else contextlib.nullcontext()
    vtkObject.GlobalWarningDisplayOff()
    try:
        with ctx:
            yield
    finally:
        vtkObject.SetGlobalWarningDisplay(previous)


def _read_pyvista(path, scalars, name):
    import pyvista as pv

    try:
        with _quiet_vtk(), warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            mesh = pv.read(str(path))
    except Exception as exc:  # VTK readers fail with assorted exception types
        raise ValueError(f"could not read {path}: {exc}") from exc
    for w in caught:
        text = str(w.message)
        if "error" in text.lower():
            raise ValueError(f"could not read {path}: {text}")
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if isinstance(mesh, pv.MultiBlock):
        blocks = [b for b in mesh if b is not None]
        if len(blocks) != 1:
            raise ValueError(f"{path} holds {len(blocks)} data sets; expected one image")
        mesh = blocks[0]
    if not isinstance(mesh, (pv.ImageData, pv.RectilinearGrid)):
        raise ValueError(
            f"{path} holds a {type(mesh).__name__}, not image data (pyvista.ImageData)"
        )
    if mesh.n_points == 0:
        raise ValueError(f"could not read {path}: the file holds no points (corrupt or empty)")
    try:
        return Volume.from_pyvista(mesh, scalars, name=name)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{path}: {exc}") from exc


def _read_npy(path):
    try:
        return np.load(path, allow_pickle=False)
    except Exception as exc:  # ValueError, OSError, EOFError, ... from a corrupt file
        raise ValueError(f"could not read {path} as a .npy file: {exc}") from exc


def _read_npz(path, scalars, limit, source):
    members = npz_members(path, max_bytes=limit, source=source)
    keys = list(members)
    if scalars is not None:
        if scalars not in members:
            raise ValueError(f"scalars={scalars!r} is not a key of {path}; it has {keys}")
        key = scalars
    elif "data" in members:
        key = "data"
    else:
        key = next((k for k in keys if k not in ("spacing", "origin")
                    and len(members[k][0]) == 3), None)
    if key is None:
        shapes = ", ".join(f"{k!r} {members[k][0]}" for k in keys) or "none"
        raise ValueError(f"{path} holds no 3-D array among its arrays: {shapes}")
    shape, dt, nbytes = members[key]
    require_memory(path, f"array {key!r}", nbytes, limit,
                   f"{' × '.join(map(str, shape))} values of {dt}", source=source)
    for small in ("spacing", "origin"):
        if small in members and members[small][2] > 4096:
            raise VolumeFileError(path, f"array {small!r}", f"has shape {members[small][0]}, "
                                                           "expected 3 numbers (x, y, z)")
    try:
        with np.load(path, allow_pickle=False) as archive:
            data = archive[key]
            spacing = archive["spacing"] if "spacing" in members else None
            origin = archive["origin"] if "origin" in members else None
    except Exception as exc:  # BadZipFile, ValueError, OSError, EOFError, ...
        raise ValueError(f"could not read {path} as a .npz file: {exc}") from exc
    return data, spacing, origin


def _read_raw(path, shape, dtype, offset, byte_order, limit, source):
    if shape is None or dtype is None:
        missing = " and ".join(k for k, v in (("shape", shape), ("dtype", dtype)) if v is None)
        raise ValueError(
            f"reading {path} needs both shape=(nz, ny, nx) and dtype= (missing {missing}): a "
            ".raw file has no header"
        )
    try:
        shape_t = check_ints(shape, "shape", length=3, minimum=1,
                             what="3 integers (nz, ny, nx)")
        dt = check_dtype(dtype, kinds="biuf")
        check_choice(byte_order, "byte_order", tuple(_BYTE_ORDERS))
        offset = check_int(offset, "offset", minimum=0)
    except (TypeError, ValueError) as exc:       # the same error, naming the file too
        raise type(exc)(f"{exc} (reading {path})") from None
    if dt.itemsize > 1:
        dt = dt.newbyteorder(_BYTE_ORDERS[byte_order])
    size = path.stat().st_size
    available = size - offset
    count = 1
    for n in shape_t:
        count *= n
    expected = count * dt.itemsize
    what = f"{' × '.join(map(str, shape_t))} voxels of {np.dtype(dtype)}"
    require_memory(path, "shape", expected, limit, what, source=source)
    if available != expected:
        after = f" after offset {offset}" if offset else ""
        end = "the data is truncated" if available < expected else \
            "the data is longer than shape and dtype say"
        raise VolumeFileError(path, "shape", f"= {shape_t} with dtype {np.dtype(dtype)} needs "
                                             f"{expected} bytes, but the file holds "
                                             f"{max(available, 0)}{after}: {end}",
                              claimed=expected, available=max(available, 0))
    try:
        data = np.fromfile(path, dtype=dt, count=count, offset=offset)
    except Exception as exc:
        raise ValueError(f"could not read {path}: {exc}") from exc
    return data.reshape(shape_t)
