"""Checking a volume file before it is read: its header against its data and a memory limit.

A reader that trusts a header hands any file the power to end the process. VTK allocates what a
header claims (a ``std::bad_alloc`` aborts the interpreter, a Jupyter kernel or a Dask worker)
and reads past the end of short data into zeros or stale memory. :func:`verify` parses the
header of every format :func:`vdtf.read` takes, in Python and with bounded reads, and checks it
before any reader allocates:

- every size is a positive integer of at most :data:`MAX_AXIS` (VTK's extents are C ``int``),
  and the element type is one the reader handles correctly;
- the bytes the header implies fit in ``max_bytes`` (by default the memory available on this
  machine, :func:`available_memory`);
- the data present matches the header exactly: the file size for raw encodings, the token
  count for text encodings, and for compressed streams the decompressed size, found by
  decompressing in bounded chunks so that a compression bomb stops at the claimed size;
- a data file that the header names (MetaImage ``ElementDataFile``, NRRD ``data file``) is
  resolved relative to the header and must be a regular file.

Every refusal is a :class:`VolumeFileError`, a ``ValueError`` that names the file, the header
field, the claimed and the available sizes. Memory stays bounded by a few MiB whatever the
header claims: nothing here allocates by a header's numbers.

Formats: MetaImage (``.mha .mhd``), NRRD (``.nrrd .nhdr``), VTK XML image data and rectilinear
grids (``.vti .vtr``, inline or appended, raw or base64, zlib, LZ4 or LZMA compressed), legacy
VTK (``.vtk``), NIfTI-1 and NIfTI-2 (``.nii .nii.gz``), DICOM (``.dcm``, uncompressed transfer
syntaxes) and numpy (``.npy .npz``). Raw files are checked by :func:`vdtf.read` itself with
:func:`require_memory`.
"""

from __future__ import annotations

import base64
import binascii
import ctypes
import lzma
import math
import os
import re
import stat
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np

__all__ = ["VolumeFileError", "verify", "available_memory", "require_memory", "npz_members",
           "describe_bytes", "MAX_AXIS", "MAX_COUNT"]

MAX_AXIS = 2 ** 31 - 1
"""int: the largest size of one axis a header may claim (VTK's extents are C ``int``)."""
MAX_COUNT = 2 ** 62
"""int: the largest count of values (tuples, points) a header may claim."""

_CHUNK = 1 << 20            # bytes read (or decompressed) at a time
_HEADER_LIMIT = 1 << 20     # a text header longer than this is not a header
_LINE_LIMIT = 1 << 16       # one header line
_TAG_LIMIT = 1 << 16        # one XML tag
# deflate (zlib, gzip) expands one input byte to at most 1032 output bytes, LZ4 to at most 255
_DEFLATE_RATIO = 1032
_LZ4_RATIO = 255
_WHITESPACE = np.zeros(256, dtype=bool)
_WHITESPACE[[9, 10, 11, 12, 13, 32]] = True


class VolumeFileError(ValueError):
    """A volume file whose header does not match its data, or claims too much.

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    field : str
        The header field at fault (``"DimSize"``, ``"sizes"``, ``"WholeExtent"``, ...), or a
        short name of the part of the file (``"data"``, ``"header"``).
    problem : str
        What is wrong, as a sentence fragment that follows the field.
    claimed, available : int, optional
        The size the header claims and the size the file or the memory limit provides (bytes,
        values or voxels, as the message says).

    Attributes
    ----------
    path, field, problem, claimed, available
        As given (``path`` as a str).

    Examples
    --------
    >>> err = VolumeFileError("scan.mhd", "DimSize", "claims 1000 bytes, the file holds 10",
    ...                       claimed=1000, available=10)
    >>> str(err)
    'scan.mhd: DimSize claims 1000 bytes, the file holds 10'
    >>> isinstance(err, ValueError), err.claimed, err.available
    (True, 1000, 10)
    """

    def __init__(self, path, field, problem, *, claimed=None, available=None):
        self.path = os.fspath(path) if not isinstance(path, str) else path
        self.field = field
        self.problem = problem
        self.claimed = claimed
        self.available = available
        super().__init__(f"{self.path}: {field} {problem}")

    def __reduce__(self):
        return (_rebuild_error, (self.path, self.field, self.problem, self.claimed,
                                 self.available))


def _rebuild_error(path, field, problem, claimed, available):
    return VolumeFileError(path, field, problem, claimed=claimed, available=available)


def describe_bytes(n):
    """A byte count in words: ``"1048576 bytes (1 MiB)"``.

    Examples
    --------
    >>> describe_bytes(3 * 2 ** 30)
    '3221225472 bytes (3 GiB)'
    >>> describe_bytes(100)
    '100 bytes'
    """
    n = int(n)
    if abs(n) < 1024:
        return f"{n} bytes"
    value, unit = float(n), "bytes"
    for unit in ("KiB", "MiB", "GiB", "TiB", "PiB", "EiB"):
        value /= 1024.0
        if abs(value) < 1024.0:
            break
    text = f"{value:.1f}".rstrip("0").rstrip(".")
    return f"{n} bytes ({text} {unit})"


# ------------------------------------------------------------------------------ memory
def _cgroup_left():
    """Bytes the cgroup (container) limit leaves, or None without a limit."""
    for limit_file, usage_file in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                                   ("/sys/fs/cgroup/memory/memory.limit_in_bytes",
                                    "/sys/fs/cgroup/memory/memory.usage_in_bytes")):
        try:
            limit = Path(limit_file).read_text().strip()
            usage = int(Path(usage_file).read_text().strip())
        except (OSError, ValueError):
            continue
        if not limit.isdigit() or int(limit) >= 2 ** 60:    # "max", or v1's "no limit"
            return None
        return max(int(limit) - usage, 0)
    return None


def available_memory():
    """Bytes of memory this process can still take: the default ``max_bytes`` of
    :func:`vdtf.read`.

    Returns
    -------
    int or None
        The memory available on the machine (``psutil.virtual_memory().available``, else
        Linux's ``MemAvailable``, else ``os.sysconf``), lowered to what a container's cgroup
        limit leaves; None when the platform tells neither.

    Examples
    --------
    >>> n = available_memory()
    >>> n is None or n >= 0
    True
    """
    found = None
    try:
        import psutil

        found = int(psutil.virtual_memory().available)
    except Exception:  # noqa: BLE001 - psutil absent or unable to tell
        try:
            with open("/proc/meminfo", encoding="ascii") as fh:
                for line in fh:
                    if line.startswith("MemAvailable:"):
                        found = int(line.split()[1]) * 1024
                        break
        except (OSError, ValueError, IndexError):
            pass
        if found is None:
            try:
                found = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
            except (ValueError, OSError, AttributeError):
                found = None
    left = _cgroup_left()
    if left is not None:
        found = left if found is None else min(found, left)
    return found


def _limit_text(max_bytes, source):
    """``max_bytes=N (3 GiB, <source>)`` for the messages."""
    size = describe_bytes(max_bytes)
    human = size.split("(")[-1].rstrip(")") if "(" in size else size
    return f"max_bytes={max_bytes} ({human}{', ' + source if source else ''})"


def require_memory(path, field, nbytes, max_bytes, what, *, source=None):
    """Refuse a read that needs more than ``max_bytes``.

    Parameters
    ----------
    path : str or os.PathLike
        The file (for the message).
    field : str
        The header field or keyword that implies the size.
    nbytes : int
        The bytes the reader would allocate.
    max_bytes : int or None
        The limit (None: no limit).
    what : str
        What needs the bytes, e.g. ``"64 × 64 × 64 voxels of float32"``.
    source : str, optional
        Where ``max_bytes`` came from, e.g. ``"the memory available on this machine"``.

    Raises
    ------
    VolumeFileError
        If ``nbytes > max_bytes``.

    Examples
    --------
    >>> require_memory("a.raw", "shape", 800, 1000, "100 voxels of float64")
    >>> require_memory("a.raw", "shape", 8000, 1000, "1000 voxels of float64")
    Traceback (most recent call last):
    ...
    vdtf.headers.VolumeFileError: a.raw: shape claims 1000 voxels of float64, 8000 bytes \
(7.8 KiB), more than max_bytes=1000 (1000 bytes)
    """
    if max_bytes is not None and nbytes > max_bytes:
        raise VolumeFileError(path, field, f"claims {what}, {describe_bytes(nbytes)}, more than "
                                           f"{_limit_text(max_bytes, source)}", claimed=nbytes,
                              available=max_bytes)


# ------------------------------------------------------------------------------ the checker
class _Checker:
    """One file's checks: the path and limit for the messages, and the shared steps."""

    def __init__(self, path, max_bytes, source):
        self.path = Path(path)
        self.max_bytes = max_bytes
        self.source = source

    def fail(self, field, problem, *, claimed=None, available=None):
        raise VolumeFileError(self.path, field, problem, claimed=claimed, available=available)

    # ---- numbers
    def integer(self, field, token, *, minimum=None, maximum=None, what="an integer"):
        text = token.decode("latin-1") if isinstance(token, bytes) else str(token)
        text = text.strip()
        if not re.fullmatch(r"[+-]?[0-9]+", text):
            self.fail(field, f"must be {what}, got {_short(text, 40)!r}")
        if len(text) > 40:
            self.fail(field, f"must be {what} in range, got a {len(text)}-digit number")
        value = int(text)
        if minimum is not None and value < minimum:
            bound = f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]"
            self.fail(field, f"must be {bound}, got {value}", claimed=value)
        if maximum is not None and value > maximum:
            bound = f"<= {maximum}" if minimum is None else f"in [{minimum}, {maximum}]"
            self.fail(field, f"must be {bound}, got {value}", claimed=value)
        return value

    def sizes(self, field, text, count=None, *, minimum=1):
        tokens = text.split()
        if count is not None and len(tokens) != count:
            self.fail(field, f"must hold {count} sizes, got {len(tokens)}: {_short(text)!r}")
        if not tokens:
            self.fail(field, "holds no sizes")
        return [self.integer(f"{field}[{i}]", t, minimum=minimum, maximum=MAX_AXIS,
                             what="a positive integer size") for i, t in enumerate(tokens)]

    def need(self, field, nbytes, what):
        require_memory(self.path, field, nbytes, self.max_bytes, what, source=self.source)

    # ---- data against the header
    def exact(self, field, claimed, available, what, where, *, unit="bytes", at_least=False):
        """``available`` bytes (or values) must equal ``claimed`` (at least, with
        ``at_least``)."""
        available = max(available, 0)
        said = what if what.startswith(f"{claimed} {unit}") else f"{what} ({claimed} {unit})"
        if available < claimed:
            self.fail(field, f"claims {said}, but {where} holds {available}: the data is "
                             "truncated", claimed=claimed, available=available)
        if available > claimed and not at_least:
            self.fail(field, f"claims {said}, but {where} holds {available}: the data is longer "
                             "than the header says", claimed=claimed, available=available)

    def data_file(self, field, name):
        """A data file named in the header, relative to the header's folder."""
        raw = name.strip()
        if not raw:
            self.fail(field, "names no data file")
        target = Path(raw)
        if not target.is_absolute():
            target = self.path.parent / target
        try:
            st = target.stat()
        except OSError:
            self.fail(field, f"names the data file {raw!r}, which does not exist (looked for "
                             f"{target})")
        if not stat.S_ISREG(st.st_mode):
            self.fail(field, f"names {target}, which is not a regular file")
        return target, st.st_size

    def inflate(self, field, fh, start, length, claimed, codec, what, where):
        """Decompress ``fh[start:start + length]`` in bounded chunks, stopping just past
        ``claimed`` bytes, and compare."""
        if codec in ("zlib", "gzip") and claimed > _DEFLATE_RATIO * length + 64:
            self.fail(field, f"claims {what} ({claimed} bytes), but {where} holds a {length}-byte "
                             f"deflate stream, which expands to at most {_DEFLATE_RATIO * length}"
                             ": the data is truncated", claimed=claimed,
                      available=_DEFLATE_RATIO * length)
        produced = _decompressed_size(self, field, fh, start, length, claimed + 1, codec, where)
        if produced < claimed:
            self.fail(field, f"claims {what} ({claimed} bytes), but the compressed data in "
                             f"{where} expands to {produced}: the data is truncated",
                      claimed=claimed, available=produced)
        if produced > claimed:
            self.fail(field, f"claims {what} ({claimed} bytes), but the compressed data in "
                             f"{where} expands to more: the data is longer than the header says",
                      claimed=claimed, available=produced)


def _short(text, n=60):
    text = text.decode("latin-1") if isinstance(text, bytes) else str(text)
    return text if len(text) <= n else text[:n] + "..."


def _times(dims):
    return " × ".join(str(d) for d in dims)


def _decompressor(codec):
    if codec in ("zlib", "gzip"):
        return zlib.decompressobj(47)          # zlib or gzip header, detected
    return lzma.LZMADecompressor()


class _Inflater:
    """Decompress fed bytes without ever producing more than a limit; counts what it made.

    Concatenated gzip members count together (``gzip`` reads them as one stream)."""

    def __init__(self, codec):
        self.codec = codec
        self.d = _decompressor(codec)
        self.produced = 0
        self.eof = False

    def feed(self, data, limit):
        """Decompress ``data``; stop once ``limit`` bytes were produced in all."""
        if self.codec in ("zlib", "gzip"):
            pending = data
            while pending and self.produced < limit and not self.eof:
                out = self.d.decompress(pending, min(_CHUNK, limit - self.produced))
                self.produced += len(out)
                pending = self.d.unconsumed_tail
                if self.d.eof:
                    rest = self.d.unused_data
                    if self.codec == "gzip" and rest[:2] == b"\x1f\x8b":
                        self.d, pending = _decompressor(self.codec), rest
                    else:
                        self.eof = True
            return self.produced
        if self.eof:
            return self.produced
        out = self.d.decompress(data, min(_CHUNK, max(limit - self.produced, 0)))
        self.produced += len(out)
        while not self.d.eof and not self.d.needs_input and self.produced < limit:
            out = self.d.decompress(b"", min(_CHUNK, limit - self.produced))
            self.produced += len(out)
        self.eof = self.d.eof
        return self.produced


def _decompressed_size(ck, field, fh, start, length, limit, codec, where):
    """Bytes the stream at ``fh[start:start + length]`` decompresses to, counted up to
    ``limit`` (never more is produced)."""
    fh.seek(start)
    left = length
    inflater = _Inflater(codec)
    try:
        while left > 0 and inflater.produced < limit and not inflater.eof:
            data = fh.read(min(max(_CHUNK // 4, 1), left))
            if not data:
                break
            left -= len(data)
            inflater.feed(data, limit)
    except (zlib.error, lzma.LZMAError, EOFError) as exc:
        ck.fail(field, f"has compressed data in {where} that is corrupt ({exc}) after "
                       f"{inflater.produced} bytes", available=inflater.produced)
    return inflater.produced


def _count_tokens(fh, start, end, limit):
    """Whitespace-separated tokens in ``fh[start:end]`` (``end`` None: to the end of the
    file), counted up to ``limit``; returns ``(count, offset just past the limit-th token)``."""
    fh.seek(start)
    pos = start
    count = 0
    prev_ws = True
    token_end = None            # searching for the end of the limit-th token
    while end is None or pos < end:
        chunk = fh.read(_CHUNK if end is None else min(_CHUNK, end - pos))
        if not chunk:
            break
        w = _WHITESPACE[np.frombuffer(chunk, dtype=np.uint8)]
        if token_end is None:
            starts = ~w & np.concatenate(([prev_ws], w[:-1]))
            n = int(np.count_nonzero(starts))
            if count + n >= limit:
                k = int(np.flatnonzero(starts)[limit - count - 1])
                count = limit
                after = np.flatnonzero(w[k:])
                if after.size:
                    return count, pos + k + int(after[0])
                token_end = "pending"
            else:
                count += n
        else:
            after = np.flatnonzero(w)
            if after.size:
                return count, pos + int(after[0])
        prev_ws = bool(w[-1])
        pos += len(chunk)
    return count, pos


# ------------------------------------------------------------------------------ MetaImage
_MET_TYPES = {"MET_CHAR": "i1", "MET_UCHAR": "u1", "MET_SHORT": "i2", "MET_USHORT": "u2",
              "MET_INT": "i4", "MET_UINT": "u4", "MET_FLOAT": "f4", "MET_DOUBLE": "f8"}
# VTK's MetaImage reader reads MET_LONG/MET_ULONG into 64-bit arrays from 32-bit data and
# overruns its buffer on MET_LONG_LONG/MET_ULONG_LONG (a heap corruption): refused
_MET_REFUSED = ("MET_LONG", "MET_ULONG", "MET_LONG_LONG", "MET_ULONG_LONG")
_TRUE, _FALSE = ("true", "1", "yes"), ("false", "0", "no")


def _header_lines(ck, fh, stop, what):
    """``(raw line, offset just after it)`` for the lines of a text header, at most
    :data:`_HEADER_LIMIT` bytes in all; the line for which ``stop(line)`` is true is the last."""
    fh.seek(0)
    pos = 0
    while pos < _HEADER_LIMIT:
        line = fh.readline(_LINE_LIMIT)
        if not line:
            return
        pos += len(line)
        if len(line) >= _LINE_LIMIT and not line.endswith(b"\n"):
            ck.fail("header", f"has a line longer than {_LINE_LIMIT} bytes at byte "
                              f"{pos - len(line)}: not a {what} header")
        yield line, pos
        if stop(line):
            return
    ck.fail("header", f"is longer than {_HEADER_LIMIT} bytes without its end: not a {what} "
                      "header")


def _metaimage(ck):
    size = ck.path.stat().st_size
    fields = {}
    header_end = None
    with open(ck.path, "rb") as fh:
        for line, pos in _header_lines(ck, fh, lambda ln: ln.split(b"=", 1)[0].strip()
                                       == b"ElementDataFile", "MetaImage"):
            text = line.decode("latin-1").strip()
            if not text:
                continue
            if "=" not in text:
                ck.fail("header", f"line {_short(text)!r} is not 'Key = Value': not a "
                                  "MetaImage header")
            key, value = (s.strip() for s in text.split("=", 1))
            fields[key] = value
            if key == "ElementDataFile":
                header_end = pos
        if header_end is None:
            ck.fail("ElementDataFile", "is missing (the header's last line names the data): "
                                       "not a MetaImage header, or a truncated one")

    ndims = ck.integer("NDims", fields.get("NDims", "3"), minimum=1, maximum=16)
    if ndims != 3:
        ck.fail("NDims", f"is {ndims}: vdtf reads 3-D images", claimed=ndims)
    if "DimSize" not in fields:
        ck.fail("DimSize", "is missing")
    dims = ck.sizes("DimSize", fields["DimSize"], ndims)
    etype = fields.get("ElementType")
    if etype is None:
        ck.fail("ElementType", "is missing")
    if etype in _MET_REFUSED:
        ck.fail("ElementType", f"{etype} is not read correctly by VTK's MetaImage reader "
                               "(64-bit and 'long' element types); save the volume as .nrrd, "
                               ".vti or .npy")
    if etype not in _MET_TYPES:
        ck.fail("ElementType", f"{_short(etype)!r} is not a known scalar element type (expected "
                               f"one of {', '.join(_MET_TYPES)})")
    dtype = np.dtype(_MET_TYPES[etype])
    channels = ck.integer("ElementNumberOfChannels", fields.get("ElementNumberOfChannels", "1"),
                          minimum=1, maximum=4096)

    def flag(key, default):
        value = fields.get(key)
        if value is None:
            return default
        if value.lower() in _TRUE:
            return True
        if value.lower() in _FALSE:
            return False
        ck.fail(key, f"must be True or False, got {_short(value)!r}")

    binary = flag("BinaryData", True)
    compressed = flag("CompressedData", False)
    for key in ("BinaryDataByteOrderMSB", "ElementByteOrderMSB"):
        flag(key, False)
    header_size = ck.integer("HeaderSize", fields.get("HeaderSize", "0"), minimum=-1)
    count = math.prod(dims) * channels
    nbytes = count * dtype.itemsize
    what = (f"{_times(dims)} voxels of {etype}" + (f" × {channels} channels" if channels > 1
                                                     else ""))
    ck.need("DimSize", nbytes, what)

    source = fields["ElementDataFile"]
    first = source.split()[0] if source.split() else ""
    if first.upper() == "LIST" or "%" in source:
        ck.fail("ElementDataFile", f"= {_short(source)!r} (one file per slice) is not "
                                   "supported; join the slices into one data file")
    if first == "LOCAL":
        data_path, data_size, start = ck.path, size, header_end
        where = f"{ck.path.name} after its header"
        if header_size > 0:
            ck.fail("HeaderSize", f"= {header_size} with ElementDataFile = LOCAL is not "
                                  "supported (VTK's reader misplaces the data)")
    else:
        data_path, data_size = ck.data_file("ElementDataFile", source)
        start = max(header_size, 0)
        where = f"the data file {data_path}"
        if start > data_size:
            ck.fail("HeaderSize", f"= {header_size} skips past the end of {data_path} "
                                  f"({data_size} bytes)", claimed=start, available=data_size)
    if compressed:
        if not binary:
            ck.fail("CompressedData", "= True with BinaryData = False is not supported")
        if "CompressedDataSize" not in fields:
            ck.fail("CompressedDataSize", "is missing; VTK's reader needs it with "
                                          "CompressedData = True")
        csize = ck.integer("CompressedDataSize", fields["CompressedDataSize"], minimum=1)
        if header_size == -1:
            start = data_size - csize
        ck.exact("CompressedDataSize", csize, data_size - start, "compressed data", where)
        with open(data_path, "rb") as fh:
            ck.inflate("DimSize", fh, start, csize, nbytes, "zlib", what, where)
        return
    if not binary:
        with open(data_path, "rb") as fh:
            found, _ = _count_tokens(fh, start, None, count + 1)
        ck.exact("DimSize", count, found, what, f"the text in {where}", unit="values")
        return
    if header_size == -1:       # the data is the last bytes of the file
        ck.exact("DimSize", nbytes, data_size - start, what, where, at_least=True)
        return
    ck.exact("DimSize", nbytes, data_size - start, what, where)


# ------------------------------------------------------------------------------ NRRD
_NRRD_TYPES = {}
for _names, _code in (
        (("signed char", "int8", "int8_t"), "i1"),
        (("uchar", "unsigned char", "uint8", "uint8_t"), "u1"),
        (("short", "short int", "signed short", "signed short int", "int16", "int16_t"), "i2"),
        (("ushort", "unsigned short", "unsigned short int", "uint16", "uint16_t"), "u2"),
        (("int", "signed int", "int32", "int32_t"), "i4"),
        (("uint", "unsigned int", "uint32", "uint32_t"), "u4"),
        (("longlong", "long long", "long long int", "signed long long", "signed long long int",
          "int64", "int64_t"), "i8"),
        (("ulonglong", "unsigned long long", "unsigned long long int", "uint64", "uint64_t"),
         "u8"),
        (("float",), "f4"), (("double",), "f8")):
    for _n in _names:
        _NRRD_TYPES[_n] = _code
del _names, _code, _n
_NRRD_ENCODINGS = {"raw": "raw", "gz": "gzip", "gzip": "gzip"}
_NRRD_REFUSED = {"txt": "VTK's NRRD reader reads text data as raw bytes",
                 "text": "VTK's NRRD reader reads text data as raw bytes",
                 "ascii": "VTK's NRRD reader reads text data as raw bytes",
                 "hex": "VTK's NRRD reader does not read it",
                 "bz2": "VTK's NRRD reader does not read it",
                 "bzip2": "VTK's NRRD reader does not read it"}


def _nrrd(ck):
    size = ck.path.stat().st_size
    fields = {}
    header_end = None
    with open(ck.path, "rb") as fh:
        magic = fh.read(8)
        if not re.fullmatch(rb"NRRD000[1-9]", magic):
            ck.fail("header", f"starts with {magic[:8]!r}, not a NRRD magic ('NRRD0004'): not a "
                              "NRRD file")
        for line, pos in _header_lines(ck, fh, lambda ln: ln.strip() == b"", "NRRD"):
            text = line.decode("latin-1").rstrip("\r\n")
            if pos <= len(line):            # the magic line
                continue
            if not text.strip():
                header_end = pos
                break
            if text.startswith("#"):
                continue
            if ":=" in text and (": " not in text or text.index(":=") < text.index(": ")):
                continue                    # a key:=value pair, not a field
            if ": " not in text:
                ck.fail("header", f"line {_short(text)!r} is not 'field: value'")
            key, value = text.split(": ", 1)
            fields[key.strip().lower()] = value.strip()
            if key.strip().lower() in ("data file", "datafile") \
                    and value.split()[:1] == ["LIST"]:
                break                       # the file names follow, one a line
    if "type" not in fields:
        ck.fail("type", "is missing")
    tname = fields["type"].lower()
    if tname == "block":
        ck.fail("type", "'block' is not supported (vdtf reads scalar voxels)")
    if tname not in _NRRD_TYPES:
        ck.fail("type", f"{_short(fields['type'])!r} is not a known NRRD scalar type")
    dtype = np.dtype(_NRRD_TYPES[tname])
    dim = ck.integer("dimension", fields.get("dimension", ""), minimum=1, maximum=16)
    if "sizes" not in fields:
        ck.fail("sizes", "is missing")
    dims = ck.sizes("sizes", fields["sizes"], dim)
    if dim == 3 and dims[0] <= 9:
        ck.fail("sizes", f"starts with {dims[0]}: VTK's NRRD reader takes a fastest axis of at "
                         "most 9 samples as the components of vectors, so this cannot be read as a "
                         "3-D volume; save it as .mha, .vti or .npy")
    enc_name = fields.get("encoding", "").lower()
    if enc_name in _NRRD_REFUSED:
        ck.fail("encoding", f"{enc_name!r} is not supported ({_NRRD_REFUSED[enc_name]}); "
                            "use encoding raw or gzip")
    if enc_name not in _NRRD_ENCODINGS:
        ck.fail("encoding", f"{_short(fields.get('encoding', ''))!r} is not a known NRRD "
                            "encoding (expected raw or gzip)")
    encoding = _NRRD_ENCODINGS[enc_name]
    if dtype.itemsize > 1:
        endian = fields.get("endian", "").lower()
        if endian not in ("little", "big"):
            ck.fail("endian", f"must be little or big for {tname} data, got "
                              f"{_short(fields.get('endian', '(missing)'))!r}")
        if endian == "big" and encoding == "gzip":
            ck.fail("endian", f"big with encoding {enc_name} is not supported (VTK's NRRD reader "
                              "reads compressed data in little-endian order); use encoding raw")
    for key, alt in (("byte skip", "byteskip"), ("line skip", "lineskip")):
        value = fields.get(key, fields.get(alt))
        if value is not None and ck.integer(key, value, minimum=-1) != 0:
            ck.fail(key, f"= {value} is not supported by VTK's NRRD reader")
    count = math.prod(dims)
    nbytes = count * dtype.itemsize
    what = f"{_times(dims)} voxels of {tname}"
    ck.need("sizes", nbytes, what)
    source = fields.get("data file", fields.get("datafile"))
    if source is not None:
        if source.split()[0].upper() == "LIST" or len(source.split()) > 1:
            ck.fail("data file", f"= {_short(source)!r} (several data files) is not supported; "
                                 "join them into one")
        data_path, data_size = ck.data_file("data file", source)
        start, where = 0, f"the data file {data_path}"
    else:
        if header_end is None:
            ck.fail("header", "has no blank line before the data and no 'data file': the data "
                              "is missing", claimed=nbytes, available=0)
        data_path, data_size, start = ck.path, size, header_end
        where = f"{ck.path.name} after its header"
    if encoding == "raw":
        ck.exact("sizes", nbytes, data_size - start, what, where)
    else:
        with open(data_path, "rb") as fh:
            ck.inflate("sizes", fh, start, data_size - start, nbytes, "gzip", what, where)


# ------------------------------------------------------------------------------ NIfTI
_NIFTI_TYPES = {2: "u1", 4: "i2", 8: "i4", 16: "f4", 64: "f8", 256: "i1", 512: "u2", 768: "u4",
                1024: "i8", 1280: "u8"}
_NIFTI_NAMES = {32: "complex64", 128: "RGB24", 1536: "float128", 1792: "complex128",
                2048: "complex256", 2304: "RGBA32", 1: "binary"}


def _nifti(ck, gz):
    import gzip

    size = ck.path.stat().st_size
    opener = gzip.open if gz else open
    try:
        with opener(ck.path, "rb") as fh:
            head = fh.read(544)
    except (OSError, EOFError, zlib.error) as exc:
        ck.fail("header", f"cannot be read ({exc})")
    if len(head) < 348:
        ck.fail("header", f"holds {len(head)} bytes, fewer than a NIfTI header (348)",
                claimed=348, available=len(head))
    for order in "<>":
        sizeof_hdr = struct.unpack(order + "i", head[:4])[0]
        if sizeof_hdr in (348, 540):
            break
    else:
        ck.fail("sizeof_hdr", f"is {struct.unpack('<i', head[:4])[0]}, not 348 (NIfTI-1) or 540 "
                              "(NIfTI-2): not a NIfTI file")
    if sizeof_hdr == 348:
        magic = head[344:348]
        if magic == b"ni1\0":
            ck.fail("magic", "'ni1' marks a .hdr/.img pair; vdtf reads single-file .nii")
        if magic != b"n+1\0":
            ck.fail("magic", f"is {magic!r}, not 'n+1': not a NIfTI-1 file")
        dim = struct.unpack(order + "8h", head[40:56])
        datatype, bitpix = struct.unpack(order + "2h", head[70:74])
        vox_offset = struct.unpack(order + "f", head[108:112])[0]
    else:
        if len(head) < 540:
            ck.fail("header", f"holds {len(head)} bytes, fewer than a NIfTI-2 header (540)",
                    claimed=540, available=len(head))
        magic = head[4:12]
        if magic[:3] != b"n+2":
            ck.fail("magic", f"is {magic!r}, not 'n+2': not a single-file NIfTI-2 file")
        datatype, bitpix = struct.unpack(order + "2h", head[12:16])
        dim = struct.unpack(order + "8q", head[16:80])
        vox_offset = struct.unpack(order + "q", head[168:176])[0]
    ndim = dim[0]
    if not 1 <= ndim <= 7:
        ck.fail("dim[0]", f"is {ndim}, expected 1 to 7 dimensions", claimed=ndim)
    dims = list(dim[1:ndim + 1])
    for i, n in enumerate(dims):
        if not 1 <= n <= MAX_AXIS:
            ck.fail(f"dim[{i + 1}]", f"is {n}, expected a size in [1, {MAX_AXIS}]", claimed=n)
    if datatype not in _NIFTI_TYPES:
        name = _NIFTI_NAMES.get(datatype)
        ck.fail("datatype", f"{datatype} ({name}) is not a scalar type vdtf reads" if name else
                f"{datatype} is not a known NIfTI datatype")
    dtype = np.dtype(_NIFTI_TYPES[datatype])
    if bitpix != 8 * dtype.itemsize:
        ck.fail("bitpix", f"is {bitpix}, but datatype {datatype} ({dtype}) has "
                          f"{8 * dtype.itemsize} bits")
    minimum = sizeof_hdr + 4
    if not (math.isfinite(vox_offset) and vox_offset == int(vox_offset)) \
            or not minimum <= vox_offset <= 2 ** 62:
        ck.fail("vox_offset", f"is {vox_offset}, expected an integer >= {minimum} (the data "
                              "after the header)")
    vox_offset = int(vox_offset)
    nbytes = math.prod(dims) * dtype.itemsize
    what = f"{_times(dims)} voxels of {dtype}"
    ck.need("dim", nbytes, what)
    if not gz:
        ck.exact("dim", nbytes, size - vox_offset, what,
                 f"{ck.path.name} after vox_offset {vox_offset}")
        return
    with open(ck.path, "rb") as fh:
        if nbytes + vox_offset > _DEFLATE_RATIO * size + 64:
            ck.fail("dim", f"claims {what} ({nbytes} bytes), but the file is a {size}-byte "
                           f"gzip stream, which expands to at most {_DEFLATE_RATIO * size}: the "
                           "data is truncated", claimed=nbytes, available=_DEFLATE_RATIO * size)
        total = _decompressed_size(ck, "dim", fh, 0, size, vox_offset + nbytes + 1, "gzip",
                                   ck.path.name)
    where = f"the gzip stream of {ck.path.name} after vox_offset {vox_offset}"
    if total > vox_offset + nbytes:         # decompression stopped one byte past the claim
        ck.fail("dim", f"claims {what} ({nbytes} bytes), but {where} holds more: the data is "
                       "longer than the header says", claimed=nbytes, available=nbytes + 1)
    ck.exact("dim", nbytes, total - vox_offset, what, where)


# ------------------------------------------------------------------------------ DICOM
_DICOM_SYNTAXES = {"1.2.840.10008.1.2": ("<", False), "1.2.840.10008.1.2.1": ("<", True),
                   "1.2.840.10008.1.2.2": (">", True)}
_LONG_VRS = {b"OB", b"OD", b"OF", b"OL", b"OV", b"OW", b"SQ", b"SV", b"UC", b"UN", b"UR", b"UT",
             b"UV"}
_DICOM_TAGS = {(0x0028, 0x0002): "SamplesPerPixel", (0x0028, 0x0008): "NumberOfFrames",
               (0x0028, 0x0010): "Rows", (0x0028, 0x0011): "Columns",
               (0x0028, 0x0100): "BitsAllocated", (0x0002, 0x0010): "TransferSyntaxUID"}
_UNDEFINED = 0xFFFFFFFF


class _DicomWalk:
    """The elements of a DICOM file, walked with their lengths checked against the file."""

    def __init__(self, ck, fh, size):
        self.ck, self.fh, self.size = ck, fh, size
        self.found = {}
        self.pixels = None          # (offset, length)

    def read(self, n, what):
        data = self.fh.read(n)
        if len(data) < n:
            self.ck.fail(what, f"is cut off at byte {self.fh.tell()} (the file ends)",
                         claimed=n, available=len(data))
        return data

    def element(self, order, explicit):
        at = self.fh.tell()
        group, elem = struct.unpack(order + "2H", self.read(4, "element tag"))
        if group == 0xFFFE:                         # item / delimiters: no VR
            length = struct.unpack(order + "I", self.read(4, "item length"))[0]
            return at, (group, elem), b"", length
        if explicit and not (group == 0xFFFE):
            vr = self.read(2, f"({group:04X},{elem:04X}) VR")
            if vr in _LONG_VRS:
                self.read(2, "reserved bytes")
                length = struct.unpack(order + "I", self.read(4, "element length"))[0]
            else:
                length = struct.unpack(order + "H", self.read(2, "element length"))[0]
        else:
            vr = b""
            length = struct.unpack(order + "I", self.read(4, "element length"))[0]
        return at, (group, elem), vr, length

    def walk(self, order, explicit, end, depth=0, meta=False):
        """Elements up to offset ``end`` (None: to the end, or a delimiter)."""
        if depth > 16:
            self.ck.fail("sequence", "nesting is deeper than 16 levels")
        while end is None or self.fh.tell() < end:
            if self.fh.tell() >= self.size:
                return
            here = self.fh.tell()
            if meta:
                peek = self.fh.read(2)
                self.fh.seek(here)
                if len(peek) < 2 or struct.unpack("<H", peek)[0] != 0x0002:
                    return
            at, tag, vr, length = self.element(order, explicit)
            name = _DICOM_TAGS.get(tag, "PixelData" if tag == (0x7FE0, 0x0010)
                                   else f"({tag[0]:04X},{tag[1]:04X})")
            if tag in ((0xFFFE, 0xE00D), (0xFFFE, 0xE0DD)):     # item/sequence delimiter
                return
            if tag == (0x7FE0, 0x0010) and depth == 0:
                if length == _UNDEFINED:
                    self.ck.fail("PixelData", "is encapsulated (compressed); vdtf reads "
                                              "uncompressed DICOM only")
                self.pixels = (self.fh.tell(), length)
            if length == _UNDEFINED:
                if vr not in (b"SQ", b"", b"UN") and tag[0] != 0xFFFE:
                    self.ck.fail(name, f"has an undefined length at byte {at}, which only "
                                       "sequences may have")
                self.walk(order, explicit, None, depth + 1)
                continue
            if self.fh.tell() + length > self.size:
                self.ck.fail(name, f"at byte {at} claims {length} bytes, but the file has "
                                   f"{self.size - self.fh.tell()} left: the data is truncated",
                             claimed=length, available=self.size - self.fh.tell())
            if vr == b"SQ" or tag == (0xFFFE, 0xE000):
                self.walk(order, explicit, self.fh.tell() + length, depth + 1)
                continue
            if tag in _DICOM_TAGS and depth == 0:
                value = self.read(length, name)
                self.found[_DICOM_TAGS[tag]] = (value, vr)
                continue
            self.fh.seek(length, 1)
        if end is not None and self.fh.tell() != end:
            self.ck.fail("sequence", f"items run past their sequence's end at byte {end}")


def _dicom(ck):
    size = ck.path.stat().st_size
    with open(ck.path, "rb") as fh:
        walk = _DicomWalk(ck, fh, size)
        head = fh.read(132)
        if len(head) == 132 and head[128:132] == b"DICM":
            walk.walk("<", True, None, meta=True)
            start = fh.tell()
            syntax = walk.found.get("TransferSyntaxUID", (b"1.2.840.10008.1.2.1", b""))[0]
            uid = syntax.decode("latin-1").strip("\0 ")
            if uid not in _DICOM_SYNTAXES:
                ck.fail("TransferSyntaxUID", f"{uid!r} is a compressed (or unknown) transfer "
                                             "syntax; vdtf reads uncompressed DICOM only")
            order, explicit = _DICOM_SYNTAXES[uid]
        else:
            start, (order, explicit) = 0, ("<", False)
            fh.seek(0)
            first = fh.read(4)
            if len(first) < 4 or struct.unpack("<H", first[:2])[0] not in (0x0008, 0x0002):
                ck.fail("header", "has no 'DICM' marker at byte 128 and does not start with a "
                                  "DICOM element: not a DICOM file")
        fh.seek(start)
        walk.walk(order, explicit, None)

    def number(name, default=None):
        if name not in walk.found:
            if default is None:
                ck.fail(name, "is missing")
            return default
        value, vr = walk.found[name]
        if vr in (b"IS", b"") and name == "NumberOfFrames":
            return ck.integer(name, value.decode("latin-1").strip("\0 "), minimum=1,
                              maximum=MAX_AXIS)
        if len(value) != 2:
            ck.fail(name, f"holds {len(value)} bytes, expected one 2-byte integer")
        return struct.unpack(order + "H", value)[0]

    rows, cols = number("Rows"), number("Columns")
    frames = number("NumberOfFrames", 1)
    samples = number("SamplesPerPixel", 1)
    bits = number("BitsAllocated")
    for name, value in (("Rows", rows), ("Columns", cols), ("SamplesPerPixel", samples)):
        if value < 1:
            ck.fail(name, f"is {value}, expected a positive integer", claimed=value)
    if bits not in (8, 16, 32):
        ck.fail("BitsAllocated", f"is {bits}, expected 8, 16 or 32")
    if walk.pixels is None:
        ck.fail("PixelData", "is missing")
    dims = (cols, rows, frames)
    nbytes = rows * cols * frames * samples * bits // 8
    what = f"{_times(dims)} pixels of {bits} bits" + (f" × {samples} samples" if samples > 1
                                                       else "")
    ck.need("Rows", nbytes, what)
    length = walk.pixels[1]
    if length == nbytes + 1 and nbytes % 2:     # padded to an even length
        length = nbytes
    ck.exact("PixelData", nbytes, length, what, "its PixelData element")


# ------------------------------------------------------------------------------ numpy
def _npy_header(ck, fh, field):
    """``(shape, dtype, header length)`` of the .npy data at ``fh``'s position."""
    from numpy.lib import format as npformat

    start = fh.tell()
    try:
        version = npformat.read_magic(fh)
        if version == (1, 0):
            shape, fortran, dtype = npformat.read_array_header_1_0(fh)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = npformat.read_array_header_2_0(fh)
        else:
            raise ValueError(f"unknown .npy version {version}")
    except Exception as exc:  # noqa: BLE001 - ValueError, EOFError, SyntaxError, ...
        ck.fail(field, f"is not a valid .npy header: {exc}")
    if dtype.hasobject:
        ck.fail(field, f"holds Python objects (dtype {dtype}), which are not read (they would "
                       "need pickle)")
    if dtype.itemsize == 0 and dtype.kind in "SUV":
        ck.fail(field, f"has a dtype without size ({dtype})")
    for i, n in enumerate(shape):
        if not 0 <= n <= 2 ** 62:
            ck.fail(field, f"has shape {shape}: size {i} is out of range", claimed=n)
    return tuple(int(n) for n in shape), dtype, fh.tell() - start


def _npy(ck):
    size = ck.path.stat().st_size
    with open(ck.path, "rb") as fh:
        shape, dtype, header = _npy_header(ck, fh, "header")
    nbytes = math.prod(shape) * dtype.itemsize
    what = f"{_times(shape) or 'one'} value{'s' if len(shape) else ''} of {dtype}"
    ck.need("shape", nbytes, what)
    ck.exact("shape", nbytes, size - header, what, f"{ck.path.name} after its header")


def npz_members(path, *, max_bytes=None, source=None):
    """The arrays of a ``.npz`` file, each checked before anything is decompressed.

    Parameters
    ----------
    path : str or os.PathLike
        The archive.
    max_bytes : int, optional
        Each array's limit (the caller checks the one it reads).
    source : str, optional
        Where ``max_bytes`` came from (for the message).

    Returns
    -------
    dict
        ``{key: (shape, dtype, nbytes)}`` in the archive's order (keys without ``.npy``).

    Raises
    ------
    VolumeFileError
        If the archive is not a zip file, a member is not a ``.npy`` array, or a member's
        header disagrees with the sizes the archive records for it (a member that claims more
        than deflate can expand from its compressed bytes is refused unread).
    """
    ck = _Checker(path, max_bytes, source)
    size = ck.path.stat().st_size
    try:
        archive = zipfile.ZipFile(ck.path)
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        ck.fail("archive", f"is not a valid .npz (zip) file: {exc}")
    out = {}
    with archive:
        for info in archive.infolist():
            name = info.filename
            key = name[:-4] if name.endswith(".npy") else name
            field = f"member {name!r}"
            if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                ck.fail(field, f"uses compression method {info.compress_type}; .npz members are "
                               "stored or deflated")
            if info.header_offset + info.compress_size > size:
                ck.fail(field, f"claims {info.compress_size} compressed bytes at byte "
                               f"{info.header_offset}, past the end of the {size}-byte file: the "
                               "archive is truncated", claimed=info.compress_size,
                        available=max(size - info.header_offset, 0))
            limit = info.compress_size if info.compress_type == zipfile.ZIP_STORED else \
                _DEFLATE_RATIO * info.compress_size + 64
            if info.file_size > limit:
                ck.fail(field, f"claims {info.file_size} bytes from {info.compress_size} "
                               f"compressed bytes, more than they can hold ({limit})",
                        claimed=info.file_size, available=limit)
            try:
                with archive.open(info) as fh:
                    shape, dtype, header = _npy_header(ck, fh, field)
            except VolumeFileError:
                raise
            except (zipfile.BadZipFile, OSError, EOFError, zlib.error, ValueError) as exc:
                ck.fail(field, f"cannot be read: {exc}")
            nbytes = math.prod(shape) * dtype.itemsize
            if header + nbytes != info.file_size:
                short = header + nbytes > info.file_size
                ck.fail(field, f"has a .npy header for {_times(shape) or 'one'} values of {dtype} "
                               f"({header + nbytes} bytes with the header), but the archive "
                               f"records {info.file_size} bytes for it: "
                               + ("the data is truncated" if short else
                                  "the data is longer than the header says"),
                        claimed=header + nbytes, available=info.file_size)
            out[key] = (shape, dtype, nbytes)
    return out


# ------------------------------------------------------------------------------ VTK XML
_XML_TYPES = {"Int8": "i1", "UInt8": "u1", "Int16": "i2", "UInt16": "u2", "Int32": "i4",
              "UInt32": "u4", "Int64": "i8", "UInt64": "u8", "Float32": "f4", "Float64": "f8",
              "Char": "i1", "UnsignedChar": "u1", "Short": "i2", "UnsignedShort": "u2",
              "Int": "i4", "UnsignedInt": "u4", "Float": "f4", "Double": "f8",
              "IdType": "i8"}
_XML_COMPRESSORS = {None: None, "": None, "vtkZLibDataCompressor": "zlib",
                    "vtkLZ4DataCompressor": "lz4", "vtkLZMADataCompressor": "lzma"}
_ATTR = re.compile(rb"""([A-Za-z_][\w.:-]*)\s*=\s*(?:"([^"]*)"|'([^']*)')""")
_NAME = re.compile(rb"</?\s*([A-Za-z_][\w.:-]*)")
_MAX_ELEMENTS = 100_000


class _XmlArray:
    def __init__(self, attrs, context, piece, at):
        self.attrs, self.context, self.piece, self.at = attrs, context, piece, at
        self.segments = []          # (start, end) of its own text

    def text(self, start, end):
        """Its text continues over ``[start, end)`` (joined to the last range if adjacent: a
        token may span the chunks the file is scanned in)."""
        if self.segments and self.segments[-1][1] == start:
            self.segments[-1] = (self.segments[-1][0], end)
        elif end > start:
            self.segments.append((start, end))


def _xml_scan(ck, fh, size):
    """Scan the XML part of a VTK XML file in bounded chunks: ``(elements, appended)``,
    elements as ``(name, attrs, depth, offset)`` with every DataArray as an
    :class:`_XmlArray`; ``appended`` is the offset just past ``_`` of the AppendedData
    section (None without one) and its encoding."""
    elements = []
    arrays = []
    stack = []
    buf = b""
    base = 0                    # file offset of buf[0]
    pos = 0                     # index in buf
    context = None
    piece = -1
    fh.seek(0)

    def more():
        nonlocal buf, base, pos
        chunk = fh.read(_CHUNK)
        if not chunk:
            return False
        buf = buf[pos:] + chunk
        base += pos
        pos = 0
        return True

    while True:
        lt = buf.find(b"<", pos)
        if lt < 0:
            if stack and stack[-1][0] == "DataArray" and pos < len(buf):
                arrays[-1].text(base + pos, base + len(buf))
            pos = len(buf)
            if not more():
                break
            continue
        if lt > pos and stack and stack[-1][0] == "DataArray":
            arrays[-1].text(base + pos, base + lt)
        pos = lt
        if len(buf) - pos < 4 and more():
            continue                # see enough of the tag to tell a comment
        if buf.startswith(b"<!--", pos):
            end = buf.find(b"-->", pos)
            while end < 0:
                if len(buf) - pos > _TAG_LIMIT:
                    ck.fail("XML", f"has a comment longer than {_TAG_LIMIT} bytes at byte "
                                   f"{base + pos}")
                if not more():
                    ck.fail("XML", f"has an unterminated comment at byte {base + pos}")
                end = buf.find(b"-->", pos)
            pos = end + 3
            continue
        gt = buf.find(b">", pos)
        while gt < 0:
            if len(buf) - pos > _TAG_LIMIT:
                ck.fail("XML", f"has a tag longer than {_TAG_LIMIT} bytes at byte {base + pos}")
            if not more():
                ck.fail("XML", f"ends inside a tag at byte {base + pos}: the file is truncated")
            gt = buf.find(b">", pos)
        tag = buf[pos:gt + 1]
        at = base + pos
        pos = gt + 1
        if tag.startswith(b"<?"):
            continue
        if tag.startswith(b"<!"):
            ck.fail("XML", f"has a declaration {_short(tag, 30)!r} at byte {at}; VTK files have "
                           "none (DOCTYPE and ENTITY declarations are refused)")
        m = _NAME.match(tag)
        if m is None:
            ck.fail("XML", f"has a malformed tag {_short(tag, 40)!r} at byte {at}")
        name = m.group(1).decode("latin-1")
        if tag.startswith(b"</"):
            if not stack or stack[-1][0] != name:
                ck.fail("XML", f"closes <{name}> at byte {at}, which is not open")
            stack.pop()
            if name in ("PointData", "CellData", "Coordinates", "FieldData"):
                context = None
            continue
        body = tag[m.end():-1]
        closed = body.rstrip().endswith(b"/")
        attrs = {}
        for a in _ATTR.finditer(body):
            attrs[a.group(1).decode("latin-1")] = (a.group(2) if a.group(2) is not None
                                                   else a.group(3)).decode("latin-1")
        if name == "Piece":
            piece += 1
        if name in ("PointData", "CellData", "Coordinates", "FieldData") and not closed:
            context = name
        elements.append((name, attrs, len(stack), at))
        if len(elements) > _MAX_ELEMENTS:
            ck.fail("XML", f"has more than {_MAX_ELEMENTS} elements: not a VTK image file")
        if name == "DataArray":
            arrays.append(_XmlArray(attrs, context, piece, at))
        if name == "AppendedData":
            if closed:
                continue
            # the raw data may hold any byte: stop scanning at its '_'
            while True:
                rest = buf[pos:]
                stripped = rest.lstrip()
                if stripped:
                    break
                if not more():
                    ck.fail("AppendedData", "is empty: the data is missing")
            skip = len(buf[pos:]) - len(buf[pos:].lstrip())
            if buf[pos + skip:pos + skip + 1] != b"_":
                ck.fail("AppendedData", f"does not start with '_' at byte {base + pos + skip}")
            return elements, arrays, (base + pos + skip + 1, attrs.get("encoding", "raw"))
        if not closed:
            stack.append((name, at))
    if stack:
        ck.fail("XML", f"ends with <{stack[-1][0]}> (opened at byte {stack[-1][1]}) still open: "
                       "the file is truncated")
    return elements, arrays, None


def _extent(ck, field, text):
    values = text.split()
    if len(values) != 6:
        ck.fail(field, f"must hold 6 integers (x0 x1 y0 y1 z0 z1), got {_short(text)!r}")
    ext = [ck.integer(f"{field}[{i}]", v, minimum=-MAX_AXIS, maximum=MAX_AXIS)
           for i, v in enumerate(values)]
    return ext


def _extent_dims(ck, field, ext, allow_empty):
    dims = []
    for axis in range(3):
        n = ext[2 * axis + 1] - ext[2 * axis] + 1
        if n < (0 if allow_empty else 1) or n > MAX_AXIS:
            ck.fail(field, f"spans {n} points along {'xyz'[axis]} "
                           f"({ext[2 * axis]} to {ext[2 * axis + 1]}), expected 1 to {MAX_AXIS}",
                    claimed=n)
        dims.append(n)
    return dims


def _cells(dims):
    return math.prod(max(n - 1, 1) if n > 0 else 0 for n in dims)




_B64_ALPHABET = np.zeros(256, dtype=bool)
_B64_ALPHABET[np.frombuffer(b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/=",
                            dtype=np.uint8)] = True
_MAX_BLOCKS = 1 << 23       # a compression header longer than 64 MiB is not believed


class _Base64:
    """Base64 characters from ranges of a file, whitespace skipped, read a chunk at a time."""

    def __init__(self, ck, fh, segments, field, where):
        self.ck, self.fh, self.field, self.where = ck, fh, field, where
        self.segments = list(segments)
        self.pending = b""
        self.pads = 0               # '=' among the characters consumed

    def _next(self):
        while self.segments:
            start, end = self.segments[0]
            if start >= end:
                self.segments.pop(0)
                continue
            self.fh.seek(start)
            chunk = self.fh.read(min(_CHUNK, end - start))
            if not chunk:
                self.segments.pop(0)
                continue
            self.segments[0] = (start + len(chunk), end)
            a = np.frombuffer(chunk, dtype=np.uint8)
            text = a[~_WHITESPACE[a]].tobytes()
            if text:                    # (a chunk of whitespace only: read on)
                return text
        return b""

    def _valid(self, text):
        a = np.frombuffer(text, dtype=np.uint8)
        if not _B64_ALPHABET[a].all():
            bad = bytes([int(a[~_B64_ALPHABET[a]][0])])
            self.ck.fail(self.field, f"has {bad!r}, not a base64 character, in {self.where}")
        self.pads += int(np.count_nonzero(a == ord("=")))
        return text

    def chars(self, n):
        """The next ``n`` characters (fewer at the end)."""
        out, have = [], 0
        while have < n:
            if not self.pending:
                self.pending = self._next()
                if not self.pending:
                    break
            take = self.pending[:n - have]
            self.pending = self.pending[len(take):]
            out.append(take)
            have += len(take)
        return self._valid(b"".join(out))

    def skip(self, n):
        """Consume up to ``n`` characters; how many there were."""
        got = 0
        while got < n:
            text = self.chars(min(_CHUNK, n - got))
            if not text:
                break
            got += len(text)
        return got

    def rest(self):
        """Count (and check) every character left."""
        n = len(self._valid(self.pending))
        self.pending = b""
        while True:
            text = self._next()
            if not text:
                return n
            n += len(self._valid(text))

    def decode(self, text):
        try:
            return base64.b64decode(text, validate=True)
        except (binascii.Error, ValueError) as exc:
            self.ck.fail(self.field, f"has invalid base64 data in {self.where}: {exc}")

    def reader(self, nchars):
        """``read(n)``: the next decoded bytes of a run of ``nchars`` characters."""
        state = {"left": nchars, "buf": b""}

        def read(n):
            while len(state["buf"]) < n and state["left"] > 0:
                want = min(state["left"], max(_CHUNK // 4, 1) * 4)     # whole quanta
                text = self.chars(want)
                state["left"] = state["left"] - want if len(text) == want else 0
                state["buf"] += self.decode(text[:len(text) - len(text) % 4])
            out, state["buf"] = state["buf"][:n], state["buf"][n:]
            return out

        return read


def _xml_blocks(ck, field, header, nbytes, codec, what):
    """The block table of a compressed array, checked: ``(nb, bs, last, csizes)``."""
    nb, bs, last = (int(x) for x in header[:3])
    csizes = np.asarray(header[3:3 + nb])
    if nbytes == 0 and nb == 0:
        return 0, bs, last, csizes
    if nb < 1 or bs < 1 or last > bs:
        ck.fail(field, f"has a compression header of {nb} blocks of {bs} bytes (the last "
                       f"{last}), which is not valid", claimed=nb * bs, available=nbytes)
    total = (nb - 1) * bs + (last if last else bs)
    if total != nbytes:
        ck.fail(field, f"has compressed blocks of {total} bytes in all, but {what} need "
                       f"{nbytes}", claimed=nbytes, available=total)
    ratio = {"zlib": _DEFLATE_RATIO, "lz4": _LZ4_RATIO}.get(codec)
    if ratio is not None:
        sizes = np.full(nb, bs, dtype=np.float64)
        sizes[-1] = last if last else bs
        bad = np.flatnonzero(sizes > ratio * csizes.astype(np.float64) + 64)
        if bad.size:
            i = int(bad[0])
            ck.fail(field, f"block {i} claims {int(sizes[i])} bytes from {int(csizes[i])} "
                           f"compressed bytes, more than {codec} expands them to: the data is "
                           "truncated", claimed=int(sizes[i]),
                    available=ratio * int(csizes[i]))
    return nb, bs, last, csizes


def _xml_compressed(ck, field, read, blocks, codec, where):
    """Decompress each block (``read(n)`` gives the next compressed bytes), bounded."""
    nb, bs, last, csizes = blocks
    for i in range(nb):
        u = bs if i < nb - 1 else (last if last else bs)
        c = int(csizes[i])
        inflater = None if codec == "lz4" else _Inflater(codec)
        left = c
        try:
            while left > 0:
                data = read(min(left, max(_CHUNK // 4, 1)))
                if not data:
                    ck.fail(field, f"block {i} has {c - left} of its {c} compressed bytes in "
                                   f"{where}: the data is truncated", claimed=c,
                            available=c - left)
                left -= len(data)
                if inflater is not None:
                    inflater.feed(data, u + 1)
        except (zlib.error, lzma.LZMAError, EOFError) as exc:
            ck.fail(field, f"block {i} in {where} is corrupt ({exc})")
        if inflater is None:    # LZ4: no decoder here; its bound was checked, the bytes are there
            continue
        if inflater.produced != u:
            more = inflater.produced > u
            ck.fail(field, f"block {i} in {where} expands to "
                           f"{'more than ' + str(u) if more else inflater.produced} bytes, but its "
                           f"header says {u}" + ("" if more else ": the data is truncated"),
                    claimed=u, available=inflater.produced)


def _xml_encoded(ck, label, source, order, word, nbytes, codec, what, *, exact):
    """A base64 array: ``header + data`` in one run, or for compressed data the header and the
    blocks in two runs."""
    wchars = 4 * -(-word // 3)
    dtype = np.dtype(order + ("u4" if word == 4 else "u8"))
    if codec is None:
        run = 4 * -(-(word + nbytes) // 3)
        text = source.chars(min(wchars, run))
        first = source.decode(text[:len(text) - len(text) % 4])
        if len(first) < word:
            ck.fail(label, f"has no data in {source.where}: the data is missing",
                    claimed=nbytes, available=0)
        claimed = int(np.frombuffer(first[:word], dtype=dtype)[0])
        if claimed != nbytes:
            ck.fail(label, f"holds a {claimed}-byte block, but {what} need {nbytes} bytes",
                    claimed=nbytes, available=claimed)
        have = len(text) + (source.rest() if exact else source.skip(run - len(text)))
        if have % 4:
            ck.fail(label, f"has {have} base64 characters in {source.where}, not a multiple of "
                           "4: the data is cut off")
        decoded = have // 4 * 3 - source.pads - word       # the bytes after the header word
        ck.exact(label, nbytes, decoded, what, source.where, at_least=not exact)
        return
    text = source.chars(wchars)
    first = source.decode(text[:len(text) - len(text) % 4])
    if len(first) < word:
        ck.fail(label, f"has no compression header in {source.where}: the data is missing",
                claimed=nbytes, available=0)
    nb = int(np.frombuffer(first[:word], dtype=dtype)[0])
    if nb > nbytes + 1 or nb > _MAX_BLOCKS:
        ck.fail(label, f"claims {nb} compressed blocks for {what} ({nbytes} bytes)", claimed=nb,
                available=nbytes)
    hbytes = word * (3 + nb)
    text += source.chars(4 * -(-hbytes // 3) - len(text))
    header = source.decode(text[:len(text) - len(text) % 4])
    if len(header) < hbytes:
        ck.fail(label, f"has a compression header cut off in {source.where}: the data is "
                       "truncated", claimed=hbytes, available=len(header))
    blocks = _xml_blocks(ck, label, np.frombuffer(header[:hbytes], dtype=dtype), nbytes, codec,
                         what)
    ctotal = int(blocks[3].sum()) if blocks[0] else 0
    _xml_compressed(ck, label, source.reader(4 * -(-ctotal // 3)), blocks, codec,
                    source.where)
    if exact:
        extra = source.rest()
        if extra:
            ck.fail(label, f"has {extra} base64 characters after its compressed blocks in "
                           f"{source.where}: the data is longer than the header says",
                    claimed=ctotal, available=ctotal + extra * 3 // 4)


def _xml_raw(ck, label, fh, size, at, order, word, nbytes, codec, what):
    """An array in raw appended data at file offset ``at`` (the data ends at ``size``); returns
    the offset just past it."""
    where = "the appended data"
    dtype = np.dtype(order + ("u4" if word == 4 else "u8"))
    state = [at]

    def read(n):
        fh.seek(state[0])
        data = fh.read(min(n, max(size - state[0], 0)))
        state[0] += len(data)
        return data

    first = read(word)
    if len(first) < word:
        ck.fail(label, f"starts past the end of {where} (byte {at} of {size}): the data is "
                       "missing", claimed=nbytes, available=0)
    if codec is None:
        claimed = int(np.frombuffer(first, dtype=dtype)[0])
        if claimed != nbytes:
            ck.fail(label, f"holds a {claimed}-byte block, but {what} need {nbytes} bytes",
                    claimed=nbytes, available=claimed)
        ck.exact(label, nbytes, min(size - at - word, nbytes), what, where)
        return at + word + nbytes
    nb = int(np.frombuffer(first, dtype=dtype)[0])
    if nb > nbytes + 1 or nb > _MAX_BLOCKS or word * (2 + nb) > size:
        ck.fail(label, f"claims {nb} compressed blocks for {what} ({nbytes} bytes)", claimed=nb,
                available=nbytes)
    rest = read(word * (2 + nb))
    if len(rest) < word * (2 + nb):
        ck.fail(label, f"has a compression header cut off in {where}: the data is truncated",
                claimed=word * (2 + nb), available=len(rest))
    header = np.concatenate(([nb], np.frombuffer(rest, dtype=dtype))).astype(np.uint64)
    blocks = _xml_blocks(ck, label, header, nbytes, codec, what)
    _xml_compressed(ck, label, read, blocks, codec, where)
    return state[0]


def _appended_end(ck, fh, size, start):
    """Where the appended data ends: at the file's last ``</AppendedData>``."""
    tail = min(size - start, max(_CHUNK, 1 << 16))
    fh.seek(size - tail)
    at = fh.read(tail).rfind(b"</AppendedData>")
    if at < 0:
        ck.fail("AppendedData", "has no end (no </AppendedData> near the end of the file): the "
                                "file is truncated")
    return size - tail + at


def _vtk_xml(ck, kind):
    size = ck.path.stat().st_size
    with open(ck.path, "rb") as fh:
        elements, arrays, appended = _xml_scan(ck, fh, size)
        if not elements or elements[0][0] != "VTKFile":
            ck.fail("VTKFile", "element is missing: not a VTK XML file")
        root = elements[0][1]
        ftype = root.get("type")
        if ftype != kind:
            ck.fail("VTKFile type", f"is {ftype!r}, expected {kind!r} for a {ck.path.suffix} "
                                    "file (vdtf reads image data)")
        order = {"LittleEndian": "<", "BigEndian": ">"}.get(root.get("byte_order",
                                                                      "LittleEndian"))
        if order is None:
            ck.fail("byte_order", f"is {root.get('byte_order')!r}, expected LittleEndian or "
                                  "BigEndian")
        htype = root.get("header_type", "UInt32")
        if htype not in ("UInt32", "UInt64"):
            ck.fail("header_type", f"is {htype!r}, expected UInt32 or UInt64")
        word = 4 if htype == "UInt32" else 8
        comp_name = root.get("compressor")
        if comp_name not in _XML_COMPRESSORS:
            ck.fail("compressor", f"{comp_name!r} is not a VTK compressor (expected "
                                  "vtkZLibDataCompressor, vtkLZ4DataCompressor or "
                                  "vtkLZMADataCompressor)")
        codec = _XML_COMPRESSORS[comp_name]
        grid = [e for e in elements if e[0] == kind]
        if len(grid) != 1:
            ck.fail(kind, f"element appears {len(grid)} times, expected once")
        if "WholeExtent" not in grid[0][1]:
            ck.fail("WholeExtent", "is missing")
        whole = _extent(ck, "WholeExtent", grid[0][1]["WholeExtent"])
        wdims = _extent_dims(ck, "WholeExtent", whole, allow_empty=False)
        pieces = []
        for name, attrs, _, at in elements:
            if name != "Piece":
                continue
            if "Extent" not in attrs:
                ck.fail("Piece Extent", f"is missing (the piece at byte {at})")
            ext = _extent(ck, "Piece Extent", attrs["Extent"])
            pdims = _extent_dims(ck, "Piece Extent", ext, allow_empty=True)
            if min(pdims) > 0 and any(ext[2 * a] < whole[2 * a] or ext[2 * a + 1] > whole[2 * a + 1]
                                      for a in range(3)):
                ck.fail("Piece Extent", f"{attrs['Extent']!r} lies outside the WholeExtent "
                                        f"{grid[0][1]['WholeExtent']!r}")
            pieces.append(pdims)
        if not pieces:
            ck.fail("Piece", "is missing: the file holds no data")

        # what each array holds, and what the reader allocates (the whole extent per array)
        plan, need = [], {}
        for arr in arrays:
            a = arr.attrs
            label = f"DataArray {a.get('Name', '(unnamed)')!r}"
            tname = a.get("type")
            if tname not in _XML_TYPES:
                ck.fail(f"{label} type", f"{tname!r} is not a numeric VTK type (expected one of "
                                         "Int8, UInt8, ..., Float32, Float64)")
            dtype = np.dtype(_XML_TYPES[tname])
            ncomp = ck.integer(f"{label} NumberOfComponents", a.get("NumberOfComponents", "1"),
                               minimum=1, maximum=4096)
            if arr.context == "FieldData" or arr.piece < 0:
                ntup = whole_tup = ck.integer(f"{label} NumberOfTuples",
                                              a.get("NumberOfTuples", ""), minimum=0,
                                              maximum=MAX_COUNT)
            elif arr.context == "Coordinates":
                axis = sum(1 for b in arrays if b.piece == arr.piece
                           and b.context == "Coordinates" and b.at < arr.at)
                if axis > 2:
                    ck.fail(label, "is a fourth Coordinates array; a grid has three")
                ntup, whole_tup = pieces[arr.piece][axis], wdims[axis]
            elif arr.context == "CellData":
                ntup, whole_tup = _cells(pieces[arr.piece]), _cells(wdims)
            elif arr.context == "PointData":
                ntup, whole_tup = math.prod(pieces[arr.piece]), math.prod(wdims)
            else:
                ck.fail(label, f"lies outside PointData, CellData, Coordinates and FieldData "
                               f"(at byte {arr.at})")
            key = (arr.context, a.get("Name"), arr.piece if arr.context == "FieldData" else -2,
                   arr.at if arr.context == "Coordinates" else -2)
            if arr.context == "Coordinates":
                key = (arr.context, axis)
            need[key] = max(need.get(key, 0), whole_tup * ncomp * dtype.itemsize)
            plan.append((arr, label, dtype, ntup * ncomp))
        ck.need("WholeExtent", sum(need.values()),
                f"{_times(wdims)} points with {len(need)} array{'s' if len(need) != 1 else ''}")

        # each array's data against what it must hold
        app_start, app_enc = appended if appended else (None, None)
        app_end, data_end = None, app_start
        if appended:
            app_end = _appended_end(ck, fh, size, app_start)
        for arr, label, dtype, count in plan:
            nbytes = count * dtype.itemsize
            what = f"{count} values of {arr.attrs['type']}"
            fmt = arr.attrs.get("format", "ascii")
            if fmt == "ascii":
                found = 0
                for start, end in arr.segments:
                    n, _ = _count_tokens(fh, start, end, count + 1 - found)
                    found += n
                    if found > count:
                        break
                ck.exact(label, count, found, what, "its text", unit="values")
            elif fmt == "binary":
                source = _Base64(ck, fh, arr.segments, label, "its base64 text")
                _xml_encoded(ck, label, source, order, word, nbytes, codec, what, exact=True)
            elif fmt == "appended":
                if app_start is None:
                    ck.fail(f"{label} format", "is appended, but the file has no AppendedData "
                                               "section")
                offset = ck.integer(f"{label} offset", arr.attrs.get("offset", ""), minimum=0,
                                    maximum=2 ** 62)
                if app_enc == "base64":
                    source = _Base64(ck, fh, [(app_start + offset, app_end)], label,
                                     "the appended base64 data")
                    _xml_encoded(ck, label, source, order, word, nbytes, codec, what,
                                 exact=False)
                elif app_enc == "raw":
                    end = _xml_raw(ck, label, fh, app_end, app_start + offset, order, word,
                                   nbytes, codec, what)
                    data_end = max(data_end, end)
                else:
                    ck.fail("AppendedData encoding", f"is {app_enc!r}, expected raw or base64")
            else:
                ck.fail(f"{label} format", f"is {fmt!r}, expected ascii, binary or appended")
        if app_enc == "raw" and data_end is not None:
            gap = app_end - data_end
            fh.seek(data_end)
            extra = fh.read(min(gap, 4096))
            if gap > 4096 or extra.strip():
                ck.fail("AppendedData", f"holds {gap} bytes after the end of its last array: the "
                                        "data is longer than the header says", claimed=data_end -
                        app_start, available=app_end - app_start)


# ------------------------------------------------------------------------------ legacy VTK
_LEGACY_TYPES = {"unsigned_char": "u1", "char": "i1", "signed_char": "i1",
                 "unsigned_short": "u2", "short": "i2", "unsigned_int": "u4", "int": "i4",
                 "unsigned_long": f"u{ctypes.sizeof(ctypes.c_ulong)}",
                 "long": f"i{ctypes.sizeof(ctypes.c_long)}", "float": "f4", "double": "f8",
                 "vtktypeint64": "i8", "vtktypeuint64": "u8", "vtkidtype": "i8", "bit": "bit"}
_LEGACY_DATASETS = {"POLYDATA": "PolyData", "UNSTRUCTURED_GRID": "UnstructuredGrid",
                    "STRUCTURED_GRID": "StructuredGrid"}


def _tuples(n, ncomp, tname):
    return f"{n} values of {tname}" if ncomp == 1 else f"{n} × {ncomp} values of {tname}"


class _Legacy:
    """A walk over a legacy VTK file: each keyword line, each array's data checked and
    skipped."""

    def __init__(self, ck, fh, size, binary):
        self.ck, self.fh, self.size, self.binary = ck, fh, size, binary
        self.total = 0
        self.dims = None
        self.owner = None       # (keyword, count) of the attributes being read

    def line(self):
        """The tokens of the next non-blank line (None at the end of the file)."""
        while True:
            at = self.fh.tell()
            raw = self.fh.readline(_LINE_LIMIT)
            if not raw:
                return None, at
            if len(raw) >= _LINE_LIMIT and not raw.endswith(b"\n"):
                self.ck.fail("header", f"has a line longer than {_LINE_LIMIT} bytes at byte {at}")
            tokens = raw.decode("latin-1").split()
            if tokens:
                return tokens, at

    def data(self, field, count, tname, what):
        """Skip ``count`` values of type ``tname``, checking they are all there."""
        code = _LEGACY_TYPES.get(tname.lower())
        if code is None:
            self.ck.fail(field, f"has type {tname!r}, not a numeric VTK type")
        itemsize = 1 if code == "bit" else np.dtype(code).itemsize
        nbytes = -(-count // 8) if code == "bit" else count * itemsize
        self.total += count * (1 if code == "bit" else itemsize)
        self.ck.need(field, self.total, f"{what} (with the arrays before it)")
        here = self.fh.tell()
        if self.binary:
            self.ck.exact(field, nbytes, min(self.size - here, nbytes), what,
                          "the rest of the file")
            # VTK writes a newline after binary data: without one the block is cut short (its
            # last bytes would be the newline) or longer than the header says
            self.fh.seek(here + nbytes)
            after = self.fh.read(1)
            if after not in (b"\n", b"\r"):
                self.ck.fail(field, f"claims {what} ({nbytes} bytes), but the data is not "
                                    f"followed by the newline that ends a binary block (byte "
                                    f"{here + nbytes} is {after!r}): the data is truncated or "
                                    "longer than the header says", claimed=nbytes)
            return
        found, end = _count_tokens(self.fh, here, None, count)
        self.ck.exact(field, count, found, what, "the rest of the file", unit="values")
        self.fh.seek(end)

    def count(self, field, token, maximum=MAX_COUNT):
        return self.ck.integer(field, token, minimum=0, maximum=maximum)

    def attribute_count(self, field):
        if self.owner is None:
            self.ck.fail(field, "comes before POINT_DATA or CELL_DATA")
        return self.owner[1]

    def run(self):
        ck = self.ck
        dataset = None
        while True:
            tokens, at = self.line()
            if tokens is None:
                break
            kw = tokens[0].upper()
            args = tokens[1:]

            def want(n, usage, most=None):
                if not n <= len(args) <= (n if most is None else most):
                    ck.fail(kw, f"at byte {at} must be '{usage}', got "
                                f"{_short(' '.join(tokens))!r}")

            if kw == "DATASET":
                want(1, "DATASET type")
                dataset = args[0].upper()
                if dataset in _LEGACY_DATASETS:
                    ck.fail("DATASET", f"is {args[0]}: the file holds a "
                                       f"{_LEGACY_DATASETS[dataset]}, not image data")
                if dataset not in ("STRUCTURED_POINTS", "RECTILINEAR_GRID"):
                    ck.fail("DATASET", f"is {args[0]!r}, expected STRUCTURED_POINTS or "
                                       "RECTILINEAR_GRID (image data)")
            elif kw == "DIMENSIONS":
                want(3, "DIMENSIONS nx ny nz")
                self.dims = ck.sizes("DIMENSIONS", " ".join(args), 3)
            elif kw in ("SPACING", "ASPECT_RATIO", "ORIGIN"):
                want(3, f"{kw} x y z")
            elif kw in ("X_COORDINATES", "Y_COORDINATES", "Z_COORDINATES"):
                want(2, f"{kw} n type")
                n = self.count(kw, args[0], MAX_AXIS)
                if self.dims is not None and n != self.dims["XYZ".index(kw[0])]:
                    ck.fail(kw, f"holds {n} values, but DIMENSIONS has "
                                f"{self.dims['XYZ'.index(kw[0])]} along {kw[0].lower()}")
                self.data(kw, n, args[1], f"{n} {kw[0].lower()} coordinates")
            elif kw in ("POINT_DATA", "CELL_DATA"):
                want(1, f"{kw} n")
                if self.dims is None:
                    ck.fail(kw, "comes before DIMENSIONS")
                n = self.count(kw, args[0])
                expected = math.prod(self.dims) if kw == "POINT_DATA" else _cells(self.dims)
                if n != expected:
                    ck.fail(kw, f"is {n}, but DIMENSIONS {_times(self.dims)} has {expected} "
                                f"{'points' if kw == 'POINT_DATA' else 'cells'}", claimed=n,
                            available=expected)
                self.owner = (kw, n)
            elif kw == "SCALARS":
                want(2, "SCALARS name type [components]", 3)
                ncomp = ck.integer("SCALARS components", args[2], minimum=1, maximum=4) \
                    if len(args) > 2 else 1
                n = self.attribute_count(kw)
                nxt = self.fh.tell()
                peek, _ = self.line()
                if not (peek and peek[0].upper() == "LOOKUP_TABLE" and len(peek) == 2):
                    self.fh.seek(nxt)
                self.data(f"SCALARS {args[0]!r}", n * ncomp, args[1],
                          _tuples(n, ncomp, args[1]))
            elif kw == "COLOR_SCALARS":
                want(2, "COLOR_SCALARS name components")
                ncomp = ck.integer("COLOR_SCALARS components", args[1], minimum=1, maximum=4)
                n = self.attribute_count(kw)
                self.data(f"COLOR_SCALARS {args[0]!r}", n * ncomp,
                          "unsigned_char" if self.binary else "float", f"{n} × {ncomp} colours")
            elif kw == "LOOKUP_TABLE":
                want(2, "LOOKUP_TABLE name size")
                n = self.count("LOOKUP_TABLE size", args[1])
                self.data(f"LOOKUP_TABLE {args[0]!r}", 4 * n,
                          "unsigned_char" if self.binary else "float", f"{n} RGBA entries")
            elif kw in ("VECTORS", "NORMALS", "TENSORS", "TENSORS6", "GLOBAL_IDS",
                        "PEDIGREE_IDS"):
                want(2, f"{kw} name type")
                ncomp = {"VECTORS": 3, "NORMALS": 3, "TENSORS": 9, "TENSORS6": 6}.get(kw, 1)
                n = self.attribute_count(kw)
                self.data(f"{kw} {args[0]!r}", n * ncomp, args[1],
                          _tuples(n, ncomp, args[1]))
            elif kw == "TEXTURE_COORDINATES":
                want(3, "TEXTURE_COORDINATES name dim type")
                ncomp = ck.integer("TEXTURE_COORDINATES dim", args[1], minimum=1, maximum=3)
                n = self.attribute_count(kw)
                self.data(f"{kw} {args[0]!r}", n * ncomp, args[2],
                          _tuples(n, ncomp, args[2]))
            elif kw == "FIELD":
                want(2, "FIELD name arrays")
                narrays = self.count("FIELD arrays", args[1], maximum=1 << 16)
                for i in range(narrays):
                    spec, sat = self.line()
                    if spec is None:
                        ck.fail("FIELD", f"{args[0]!r} promises {narrays} arrays, the file ends "
                                         f"after {i}", claimed=narrays, available=i)
                    if spec[0].upper() == "NULL_ARRAY":
                        continue
                    if spec[0].upper() == "METADATA":
                        self.metadata()
                        spec, sat = self.line()
                        if spec is None:
                            ck.fail("FIELD", "ends inside its arrays")
                    if len(spec) < 4:
                        ck.fail("FIELD", f"array line {' '.join(spec)!r} at byte {sat} must be "
                                         "'name components tuples type'")
                    ncomp = ck.integer(f"FIELD array {spec[0]!r} components", spec[1], minimum=1,
                                       maximum=4096)
                    ntup = self.count(f"FIELD array {spec[0]!r} tuples", spec[2])
                    self.data(f"FIELD array {spec[0]!r}", ncomp * ntup, spec[3],
                              _tuples(ntup, ncomp, spec[3]))
            elif kw == "METADATA":
                self.metadata()
            else:
                ck.fail("keyword", f"{tokens[0]!r} at byte {at} is not a legacy VTK keyword of "
                                   "image data")
        if dataset is None:
            ck.fail("DATASET", "is missing: the file holds no data set")

    def metadata(self):
        """Skip a METADATA block (its lines up to a blank line)."""
        for _ in range(1 << 16):
            raw = self.fh.readline(_LINE_LIMIT)
            if not raw or not raw.strip():
                return
        self.ck.fail("METADATA", "has more than 65536 lines")


def _vtk_legacy(ck):
    size = ck.path.stat().st_size
    with open(ck.path, "rb") as fh:
        first = fh.readline(256)
        if not first.startswith(b"# vtk DataFile"):
            ck.fail("header", "does not start with '# vtk DataFile Version': not a legacy VTK "
                              "file")
        fh.readline(_LINE_LIMIT)                          # the title
        mode = fh.readline(256).strip().upper()
        if mode not in (b"ASCII", b"BINARY"):
            ck.fail("header", f"says {_short(mode)!r} on its third line, expected ASCII or "
                              "BINARY")
        _Legacy(ck, fh, size, mode == b"BINARY").run()


# ------------------------------------------------------------------------------ dispatch
_FORMATS = {".mha": _metaimage, ".mhd": _metaimage, ".nrrd": _nrrd, ".nhdr": _nrrd,
            ".vti": lambda ck: _vtk_xml(ck, "ImageData"),
            ".vtr": lambda ck: _vtk_xml(ck, "RectilinearGrid"),
            ".vtk": _vtk_legacy, ".nii": lambda ck: _nifti(ck, False),
            ".nii.gz": lambda ck: _nifti(ck, True), ".dcm": _dicom, ".npy": _npy}
SUFFIXES = tuple(_FORMATS)


def verify(path, suffix, *, max_bytes=None, source=None):
    """Check a volume file's header against its data and ``max_bytes``, reading nothing big.

    Parameters
    ----------
    path : str or os.PathLike
        The file (it exists and is a regular file).
    suffix : str
        Its format: one of ``.mha .mhd .nrrd .nhdr .vti .vtr .vtk .nii .nii.gz .dcm .npy``
        (``.npz`` is checked by :func:`npz_members`, ``.raw`` by :func:`require_memory`).
    max_bytes : int, optional
        The most bytes the reader may allocate for the data (None: no limit).
    source : str, optional
        Where ``max_bytes`` came from, for the message.

    Raises
    ------
    VolumeFileError
        If a size is not a positive integer of at most :data:`MAX_AXIS`, the element type is
        unknown or not read correctly by the reader, the header implies more than
        ``max_bytes``, the data present is shorter or longer than the header implies (for a
        compressed stream: what it decompresses to, found without decompressing past the
        claimed size), or a data file it names is missing. The message names the file, the
        field, and the claimed and available sizes.

    Examples
    --------
    >>> import os, tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = os.path.join(d, "lie.mha")
    ...     with open(p, "wb") as fh:
    ...         _ = fh.write(b"NDims = 3\\nDimSize = 64 64 64\\nElementType = MET_FLOAT\\n"
    ...                      b"ElementDataFile = LOCAL\\n" + bytes(1000))
    ...     try:
    ...         verify(p, ".mha")
    ...     except VolumeFileError as exc:
    ...         print(exc.field, exc.claimed, exc.available)
    DimSize 1048576 1000
    """
    ck = _Checker(path, max_bytes, source)
    try:
        _FORMATS[suffix](ck)
    except OSError as exc:
        ck.fail("file", f"cannot be read: {exc.strerror or exc}")
