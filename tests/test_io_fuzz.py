"""Files whose headers lie (issue 27): every crafted file is read in a child process.

Before the headers were checked, a file that claimed more than it held took the process down
(VTK's ``std::bad_alloc``: rc -6) or read silently wrong (zeros or stale memory past the end
of the data). Here every format :func:`vdtf.read` takes gets headers with huge, zero,
negative, non-integer and overflowing sizes, unknown element types, truncated and over-long
data and compression bombs, and each case must give

- a clear Python exception (``VolumeFileError``, ``ValueError`` or ``TypeError``) whose message
  names the file,
- no abort (the child process survives every case),
- a peak RSS at most 200 MiB above the child's after its imports,
- and, where the header tells the truth, exactly the data that was written.

One child process serves all cases (started once per module: the imports cost a second or
two): it reads a JSON request per line on stdin and answers with one JSON line; it runs this
file as its program (``python test_io_fuzz.py --serve WARM_DIR``). The same child loads
transfer functions and cameras from crafted JSON, runs the command line on bad files and opens
zarr stores whose metadata lies. Last, a batch on a local Dask cluster reads poisoned files
among good ones: error rows, and the same worker process before and after.

The named cases (``CASES``) are the issue's table and one of each kind per format; the
hypothesis properties draw headers of every format around them (``VDTF_FUZZ_EXAMPLES`` sets
how many examples each property draws, 60 by default).
"""

import bz2
import gzip
import hashlib
import json
import os
import select
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

RSS_LIMIT_MIB = 200
ALLOWED = ("VolumeFileError", "ValueError", "TypeError")


# ============================================================================ the child
def _serve():  # pragma: no cover - runs in the child process
    import contextlib
    import io
    import resource
    import traceback

    out = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)                       # anything else printed goes to stderr, not the answers
    import pyvista  # noqa: F401

    import vdtf
    import vdtf.cli
    from vdtf import Camera, TransferFunction

    def peak():
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss     # KiB on Linux

    def now():
        try:
            with open("/proc/self/statm") as fh:
                return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024
        except (OSError, ValueError, IndexError):
            return None

    def answer(**kw):
        out.write(json.dumps(kw) + "\n")

    # warm up: one valid file of each VTK format loads the readers' libraries
    warm = Path(sys.argv[2])
    for name in sorted(os.listdir(warm)):
        vdtf.read(warm / name)
    answer(ready=True, baseline_kib=peak())
    for line in sys.stdin:
        req = json.loads(line)
        op = req["op"]
        try:
            if op == "read":
                kwargs = dict(req.get("kwargs", {}))
                if "dtype" in kwargs:
                    kwargs["dtype"] = np.dtype(kwargs["dtype"])
                if "shape" in kwargs and isinstance(kwargs["shape"], list):
                    kwargs["shape"] = tuple(kwargs["shape"])
                vol = vdtf.read(req["path"], **kwargs)
                data = np.ascontiguousarray(np.asarray(vol.data))
                result = {"shape": list(data.shape), "dtype": data.dtype.str,
                          "sha": hashlib.sha1(data.tobytes()).hexdigest()}
            elif op == "tf":
                result = repr(TransferFunction.from_json(req["text"]))
            elif op == "tf_load":
                result = repr(TransferFunction.load(req["path"]))
            elif op == "camera":
                result = repr(Camera.from_dict(json.loads(req["text"])))
            elif op == "cli":
                err = io.StringIO()
                with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                    rc = vdtf.cli.main(req["argv"])
                result = {"rc": rc, "stderr": err.getvalue()}
            else:
                raise AssertionError(op)
        except BaseException as exc:  # noqa: BLE001 - reported to the parent
            answer(ok=False, error=type(exc).__name__,
                   mro=[k.__name__ for k in type(exc).__mro__], message=str(exc),
                   trace=traceback.format_exc()[-2000:], rss_kib=peak(), now_kib=now())
            continue
        answer(ok=True, result=result, rss_kib=peak(), now_kib=now())


class Child:
    """The reading process: ``call(op=..., ...)`` sends a request, returns the answer."""

    def __init__(self, folder, warm):
        self.folder = folder
        self.log = open(folder / "child-stderr.txt", "w+b")
        env = dict(os.environ, MPLBACKEND="Agg", VDTF_DEBUG="0")
        self.proc = subprocess.Popen([sys.executable, __file__, "--serve", str(warm)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=self.log, cwd=folder, env=env)
        hello = self._receive(180, "start-up")
        self.baseline = hello["baseline_kib"]
        self.worst = (0, None)

    def _receive(self, timeout, request):
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
        if not ready:
            self.proc.kill()
            pytest.fail(f"the child hung for {timeout} s on {request}")
        line = self.proc.stdout.readline()
        if not line:
            rc = self.proc.wait(30)
            self.log.seek(0)
            tail = self.log.read()[-3000:].decode("utf-8", "replace")
            pytest.fail(f"the child died (return code {rc}) on {request}:\n{tail}")
        return json.loads(line)

    def call(self, timeout=60, **request):
        self.proc.stdin.write((json.dumps(request) + "\n").encode())
        self.proc.stdin.flush()
        got = self._receive(timeout, request)
        grown = (got["rss_kib"] - self.baseline) / 1024
        if grown > self.worst[0]:
            self.worst = (grown, request)
        assert grown <= RSS_LIMIT_MIB, \
            f"peak RSS {grown:.0f} MiB over the imports (limit {RSS_LIMIT_MIB}) after {request}"
        return got

    def close(self):
        self.proc.stdin.close()
        try:
            self.proc.wait(30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.proc.stdout.close()
        self.log.close()


@pytest.fixture(scope="module")
def child(tmp_path_factory):
    import pyvista as pv

    import vdtf

    warm = tmp_path_factory.mktemp("warm")
    g = vdtf.Volume(np.arange(4 * 5 * 10, dtype=np.int16).reshape(4, 5, 10)).to_pyvista("s")
    for suffix in (".vti", ".vtk", ".nii", ".nii.gz"):
        g.save(warm / f"w{suffix}")
    (warm / "w.mha").write_bytes(b"NDims = 3\nDimSize = 10 5 4\nElementType = MET_SHORT\n"
                                 b"ElementDataFile = LOCAL\n" + bytes(400))
    r = pv.RectilinearGrid(np.arange(3.0), np.arange(3.0), np.arange(3.0))
    r.point_data["s"] = np.arange(27.0)
    r.save(warm / "w.vtr")
    (warm / "w.nrrd").write_bytes(b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 10 2 2\n"
                                  b"encoding: raw\n\n" + bytes(40))
    np.save(warm / "w.npy", np.zeros((2, 2, 2)))
    c = Child(tmp_path_factory.mktemp("child"), warm)
    yield c
    c.close()
    # the largest growth seen, for the record
    print(f"\nchild peak RSS over its imports: {c.worst[0]:.1f} MiB, at {str(c.worst[1])[:300]}")


_counter = [0]


def fresh(folder, suffix, stem="f"):
    """A new file name in ``folder`` (hypothesis draws many examples into one folder)."""
    _counter[0] += 1
    return folder / f"{stem}{_counter[0]}{suffix}"


def expect_error(got, path, words=None, kinds=ALLOWED):
    """The answer is a clear exception naming ``path`` (and matching ``words``)."""
    import re

    assert not got["ok"], f"{path.name} was read without complaint: {got['result']}"
    assert got["error"] in kinds, f"{got['error']}: {got['message']}\n{got.get('trace')}"
    assert path.name in got["message"], f"the message does not name the file: {got['message']}"
    if words is not None:
        assert re.search(words, got["message"]), f"{words!r} not in: {got['message']}"


def expect_data(got, data):
    """The answer is exactly ``data`` (shape, dtype and every byte)."""
    assert got["ok"], f"{got['error']}: {got['message']}\n{got.get('trace')}"
    data = np.ascontiguousarray(data)
    assert got["result"]["shape"] == list(data.shape)
    assert np.dtype(got["result"]["dtype"]) == data.dtype
    assert got["result"]["sha"] == hashlib.sha1(data.tobytes()).hexdigest()


# ============================================================================ file writers
def mhd(folder, dims, etype="MET_UCHAR", data=b"", *, local=True, extra="", data_file=None):
    """A MetaImage file: ``.mha`` with the data after the header, or ``.mhd`` + data file."""
    path = fresh(folder, ".mha" if local else ".mhd")
    if not local and data_file is None:
        data_file = path.with_suffix(".raw").name
        (folder / data_file).write_bytes(data)
    header = (f"ObjectType = Image\nNDims = 3\nDimSize = {dims}\nElementType = {etype}\n{extra}"
              f"ElementDataFile = {'LOCAL' if local else data_file}\n")
    path.write_bytes(header.encode() + (data if local else b""))
    return path


def nrrd(folder, sizes, ntype="uchar", data=b"", *, encoding="raw", extra="", detached=False,
         endian="little"):
    path = fresh(folder, ".nhdr" if detached else ".nrrd")
    header = (f"NRRD0004\ntype: {ntype}\ndimension: 3\nsizes: {sizes}\nencoding: {encoding}\n"
              f"endian: {endian}\n{extra}")
    if detached:
        (folder / (path.stem + ".raw")).write_bytes(data)
        path.write_text(header + f"data file: {path.stem}.raw\n")
    else:
        path.write_bytes((header + "\n").encode() + data)
    return path


def nifti(folder, dims, datatype=4, bitpix=16, data=b"", *, vox_offset=352, gz=False,
          version=1, ndim=None):
    """A NIfTI-1 (348-byte header) or NIfTI-2 (540-byte) single file."""
    dim = [len(dims) if ndim is None else ndim] + list(dims)[:7] + [1] * (7 - len(dims))
    if version == 1:
        head = bytearray(352)
        head[0:4] = struct.pack("<i", 348)
        head[40:56] = struct.pack("<8h", *[max(min(d, 32767), -32768) for d in dim])
        head[70:74] = struct.pack("<2h", datatype, bitpix)
        head[76:108] = struct.pack("<8f", 1, 1, 1, 1, 1, 1, 1, 1)
        head[108:112] = struct.pack("<f", vox_offset)
        head[344:348] = b"n+1\0"
    else:
        head = bytearray(544)
        head[0:4] = struct.pack("<i", 540)
        head[4:12] = b"n+2\0\r\n\x1a\n"
        head[12:16] = struct.pack("<2h", datatype, bitpix)
        head[16:80] = struct.pack("<8q", *dim)
        head[104:168] = struct.pack("<8d", 1, 1, 1, 1, 1, 1, 1, 1)
        head[168:176] = struct.pack("<q", int(vox_offset) if np.isfinite(vox_offset) else -1)
    pad = int(vox_offset) - len(head) if np.isfinite(vox_offset) else 0
    body = bytes(head) + bytes(min(max(pad, 0), 4096)) + data
    path = fresh(folder, ".nii.gz" if gz else ".nii")
    path.write_bytes(gzip.compress(body) if gz else body)
    return path


def vti(folder, extent, vtype="UInt8", fmt="ascii", content="", *, appended=None,
        compressor=None, header_type="UInt32", piece=None, ncomp=1):
    """A VTK XML image data file written by hand (``appended``: raw bytes as a latin-1 str)."""
    comp = f' compressor="{compressor}"' if compressor else ""
    offset = ' offset="0"' if fmt == "appended" else ""
    tail = b""
    if appended is not None:
        tail = (b'<AppendedData encoding="raw">_' + appended.encode("latin-1")
                + b"</AppendedData>")
    head = (f'<?xml version="1.0"?>\n<VTKFile type="ImageData" version="1.0" '
            f'byte_order="LittleEndian" header_type="{header_type}"{comp}>\n'
            f'<ImageData WholeExtent="{extent}" Origin="0 0 0" Spacing="1 1 1">\n'
            f'<Piece Extent="{piece or extent}"><PointData Scalars="s">'
            f'<DataArray type="{vtype}" Name="s" NumberOfComponents="{ncomp}" format="{fmt}"'
            f'{offset}>{content}</DataArray></PointData></Piece></ImageData>')
    path = fresh(folder, ".vti")
    path.write_bytes(head.encode() + tail + b"</VTKFile>\n")
    return path


def legacy(folder, dims, vtype="unsigned_char", data=b"", *, binary=True, npoints=None,
           dataset="STRUCTURED_POINTS"):
    head = (f"# vtk DataFile Version 3.0\nfuzz\n{'BINARY' if binary else 'ASCII'}\n"
            f"DATASET {dataset}\nDIMENSIONS {dims}\nSPACING 1 1 1\nORIGIN 0 0 0\n"
            f"POINT_DATA {npoints if npoints is not None else '8'}\nSCALARS s {vtype}\n"
            "LOOKUP_TABLE default\n")
    path = fresh(folder, ".vtk")
    path.write_bytes(head.encode() + data)
    return path


def dicom(folder, rows, cols, bits=16, pixels=b"", *, frames=None,
          syntax=b"1.2.840.10008.1.2.1\0", pixel_length=None):
    def el(g, e, vr, val, length=None):
        n = len(val) if length is None else length
        if vr in (b"OB", b"OW", b"SQ", b"UN"):
            return struct.pack("<HH2s2xI", g, e, vr, n) + val
        return struct.pack("<HH2sH", g, e, vr, n) + val

    meta = el(2, 0x10, b"UI", syntax)
    meta = el(2, 0, b"UL", struct.pack("<I", len(meta))) + meta
    ds = el(0x28, 2, b"US", struct.pack("<H", 1))
    if frames is not None:
        ds += el(0x28, 8, b"IS", frames.encode().ljust(2 + len(frames) % 2))
    ds += el(0x28, 0x10, b"US", struct.pack("<H", rows)) + el(0x28, 0x11, b"US",
                                                               struct.pack("<H", cols))
    ds += el(0x28, 0x100, b"US", struct.pack("<H", bits))
    ds += el(0x7FE0, 0x10, b"OW", pixels, pixel_length)
    path = fresh(folder, ".dcm")
    path.write_bytes(b"\0" * 128 + b"DICM" + meta + ds)
    return path


def npy_bytes(shape, dtype="<u1", data=b"", *, header=None):
    text = header if header is not None else \
        f"{{'descr': '{dtype}', 'fortran_order': False, 'shape': {shape}, }}"
    text = text + " " * (63 - (len(text) + 10) % 64) + "\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(text)) + text.encode() + data


def npz(folder, members, *, compress=False):
    import zipfile

    path = fresh(folder, ".npz")
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED) \
            as z:
        for name, raw in members.items():
            z.writestr(name + ".npy", raw)
    return path


_BOMB = {}


def bomb(nbytes=256 * 2 ** 20, codec="gzip"):
    """``nbytes`` zero bytes compressed (made once: a few hundred KiB)."""
    if (nbytes, codec) not in _BOMB:
        zeros = bytes(nbytes)
        _BOMB[nbytes, codec] = {"gzip": gzip.compress, "zlib": zlib.compress,
                                "bz2": bz2.compress}[codec](zeros)
    return _BOMB[nbytes, codec]


# ============================================================================ crafted cases
# (id, what it is, build(folder) -> (path, read keywords), the words the error must hold)
U8_64 = bytes(64)


def _cases():
    c = []

    def case(cid, what, build, words):
        c.append(pytest.param(build, words, id=cid, marks=()))
        CASE_TABLE.append((cid, what))

    # ---- MetaImage
    case("mhd-huge", "DimSize 100000³ over a 1000-byte data file",
         lambda d: mhd(d, "100000 100000 100000", data=bytes(1000), local=False),
         r"DimSize claims .*more than max_bytes")
    case("mhd-zero", "DimSize 0 4 4", lambda d: mhd(d, "0 4 4", data=U8_64), r"DimSize\[0\]")
    case("mhd-negative", "DimSize -4 4 4", lambda d: mhd(d, "-4 4 4", data=U8_64), r"DimSize\[0\]")
    case("mhd-noninteger", "DimSize 4 4.5 4", lambda d: mhd(d, "4 4.5 4", data=U8_64),
         r"DimSize\[1\] must be a positive integer")
    case("mhd-overflow", "DimSize 2**64 2**64 2**64 (wraps to 0 in 64 bits)",
         lambda d: mhd(d, " ".join([str(2 ** 64)] * 3), data=U8_64), r"DimSize\[0\]")
    case("mhd-short-dims", "DimSize with 2 of NDims = 3 sizes", lambda d: mhd(d, "4 4", data=U8_64),
         r"DimSize must hold 3 sizes")
    case("mhd-unknown-type", "ElementType MET_FOO", lambda d: mhd(d, "4 4 4", "MET_FOO", U8_64),
         r"ElementType 'MET_FOO' is not a known")
    case("mhd-long-long", "ElementType MET_LONG_LONG (VTK overruns its buffer)",
         lambda d: mhd(d, "4 4 4", "MET_LONG_LONG", bytes(512)), r"MET_LONG_LONG is not read")
    case("mhd-truncated", "64³ MET_FLOAT over a 1000-byte data file",
         lambda d: mhd(d, "64 64 64", "MET_FLOAT", bytes(1000), local=False),
         r"\(1048576 bytes\), but the data file .* holds 1000: the data is truncated")
    case("mha-truncated", "4³ MET_SHORT, 100 of 128 bytes after the header",
         lambda d: mhd(d, "4 4 4", "MET_SHORT", bytes(100)), r"holds 100: the data is truncated")
    case("mha-over-long", "4³ MET_UCHAR with 65 bytes", lambda d: mhd(d, "4 4 4", data=bytes(65)),
         r"holds 65: the data is longer than the header says")
    case("mha-bomb", "4³ compressed, the stream expands to 256 MiB",
         lambda d: mhd(d, "4 4 4", data=bomb(codec="zlib"),
                       extra=f"CompressedData = True\nCompressedDataSize = "
                             f"{len(bomb(codec='zlib'))}\n"),
         r"expands to more: the data is longer")
    case("mha-compressed-short", "32³ compressed, the stream holds 1000 random bytes",
         lambda d: mhd(d, "32 32 32", data=zlib.compress(RANDOM[:1000]),
                       extra=f"CompressedData = True\nCompressedDataSize = "
                             f"{len(zlib.compress(RANDOM[:1000]))}\n"),
         r"expands to 1000: the data is truncated")
    case("mha-ascii-short", "4³ as text with 10 values",
         lambda d: mhd(d, "4 4 4", data=b"1 2 3 4 5 6 7 8 9 10", extra="BinaryData = False\n"),
         r"\(64 values\), but the text .* holds 10")
    case("mhd-missing-file", "ElementDataFile names a file that is not there",
         lambda d: mhd(d, "4 4 4", local=False, data_file="nowhere.raw"),
         r"names the data file 'nowhere.raw', which does not exist")
    case("mhd-list", "ElementDataFile = LIST", lambda d: mhd(d, "4 4 4", local=False,
                                                               data_file="LIST\na.raw"),
         r"LIST.* is not supported")
    case("mhd-no-datafile", "no ElementDataFile line", lambda d: _text(d, ".mha", "NDims = 3\n"),
         r"ElementDataFile is missing")
    case("mha-garbage", "a binary blob named .mha", lambda d: _blob(d, ".mha"), r"header")
    # ---- NRRD
    case("nhdr-huge", "sizes 5000³ over a 1000-byte data file",
         lambda d: nrrd(d, "5000 5000 5000", data=bytes(1000), detached=True),
         r"sizes claims .*more than max_bytes")
    case("nrrd-zero", "sizes 10 0 4", lambda d: nrrd(d, "10 0 4", data=U8_64), r"sizes\[1\]")
    case("nrrd-negative", "sizes 10 -2 4", lambda d: nrrd(d, "10 -2 4", data=U8_64), r"sizes\[1\]")
    case("nrrd-noninteger", "sizes 10 2 1e3", lambda d: nrrd(d, "10 2 1e3", data=U8_64),
         r"sizes\[2\] must be a positive integer")
    case("nrrd-overflow", "sizes 2**63 2 2", lambda d: nrrd(d, f"{2 ** 63} 2 2", data=U8_64),
         r"sizes\[0\]")
    case("nrrd-unknown-type", "type: quaternion", lambda d: nrrd(d, "10 2 2", "quaternion", U8_64),
         r"type 'quaternion' is not a known")
    case("nrrd-truncated", "10×4×4 short with 100 bytes",
         lambda d: nrrd(d, "10 4 4", "short", bytes(100)), r"holds 100: the data is truncated")
    case("nrrd-over-long", "10×2×2 uchar with 41 bytes",
         lambda d: nrrd(d, "10 2 2", data=bytes(41)), r"holds 41: the data is longer")
    case("nrrd-gzip-claims-2048³", "gzip claiming 2048³ uchar over a 256 MiB stream",
         lambda d: nrrd(d, "2048 2048 2048", data=bomb(), encoding="gzip"),
         r"sizes claims 2048 × 2048 × 2048 .*(truncated|more than max_bytes)")
    case("nrrd-gzip-bomb", "gzip claiming 10×10×10 over a 256 MiB stream",
         lambda d: nrrd(d, "10 10 10", data=bomb(), encoding="gzip"),
         r"expands to more: the data is longer")
    case("nrrd-gzip-corrupt", "gzip stream of random bytes",
         lambda d: nrrd(d, "10 2 2", data=b"\x1f\x8b\x08\x00" + RANDOM[:200], encoding="gzip"),
         r"corrupt")
    case("nrrd-ascii", "encoding: ascii (VTK reads it as bytes)",
         lambda d: nrrd(d, "10 2 2", data=b"1 " * 40, encoding="ascii"),
         r"encoding 'ascii' is not supported")
    case("nrrd-bz2", "encoding: bzip2", lambda d: nrrd(d, "10 2 2", data=bz2.compress(U8_64),
                                                      encoding="bzip2"),
         r"encoding 'bzip2' is not supported")
    case("nrrd-small-x", "sizes 3 4 4 (VTK takes x as vector components)",
         lambda d: nrrd(d, "3 4 4", data=bytes(48)), r"sizes starts with 3")
    case("nhdr-missing-file", "data file names a file that is not there",
         lambda d: _text(d, ".nhdr", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 10 2 2\n"
                                     "encoding: raw\ndata file: gone.raw\n"),
         r"data file names the data file 'gone.raw', which does not exist")
    case("nrrd-no-magic", "text without the NRRD magic", lambda d: _text(d, ".nrrd", "hello\n"),
         r"not a NRRD magic")
    # ---- NIfTI
    case("nii-huge", "dim 30000³ int16 over 840 bytes",
         lambda d: nifti(d, (30000, 30000, 30000), data=bytes(840)),
         r"dim claims 30000 × 30000 × 30000 .*more than max_bytes")
    case("nii-zero", "dim 4 0 4", lambda d: nifti(d, (4, 0, 4)), r"dim\[2\] is 0")
    case("nii-negative", "dim 4 -4 4", lambda d: nifti(d, (4, -4, 4)), r"dim\[2\] is -4")
    case("nii-ndim", "dim[0] = 9", lambda d: nifti(d, (2, 2, 2), ndim=9), r"dim\[0\] is 9")
    case("nii-unknown-type", "datatype 999", lambda d: nifti(d, (4, 4, 4), 999, 16, bytes(128)),
         r"datatype 999 is not a known")
    case("nii-rgb", "datatype 128 (RGB24)", lambda d: nifti(d, (4, 4, 4), 128, 24, bytes(192)),
         r"datatype 128 \(RGB24\)")
    case("nii-bitpix", "datatype int16 with bitpix 8",
         lambda d: nifti(d, (4, 4, 4), 4, 8, bytes(128)), r"bitpix is 8")
    case("nii-vox-offset", "vox_offset NaN", lambda d: nifti(d, (4, 4, 4), data=bytes(128),
                                                            vox_offset=float("nan")),
         r"vox_offset is nan")
    case("nii-truncated", "4³ int16, 100 of 128 bytes",
         lambda d: nifti(d, (4, 4, 4), data=bytes(100)), r"holds 100: the data is truncated")
    case("nii-over-long", "4³ int16 with 200 bytes", lambda d: nifti(d, (4, 4, 4),
                                                                    data=bytes(200)),
         r"holds 200: the data is longer")
    case("nii2-huge", "NIfTI-2 dim 2**40 per axis",
         lambda d: nifti(d, (2 ** 40,) * 3, data=bytes(8), version=2), r"dim\[1\] is 1099511627776")
    case("nii-gz-bomb", "nii.gz claiming 4³ over a 256 MiB stream",
         lambda d: _nii_bomb(d), r"the data is longer")
    case("nii-gz-truncated", "nii.gz 32³ int16 with 1000 bytes",
         lambda d: nifti(d, (32, 32, 32), data=RANDOM[:1000], gz=True),
         r"holds 1000: the data is truncated")
    case("nii-short-header", "a 100-byte .nii", lambda d: _blob(d, ".nii", 100),
         r"fewer than a NIfTI header")
    # ---- VTK XML
    case("vti-huge", "WholeExtent 100000³", lambda d: vti(d, "0 99999 0 99999 0 99999",
                                                          content="1 2 3"),
         r"WholeExtent claims .*more than max_bytes")
    case("vti-negative", "WholeExtent 0 -5 ...", lambda d: vti(d, "0 -5 0 3 0 3", content="1"),
         r"WholeExtent spans -4 points")
    case("vti-noninteger", "WholeExtent with 3.5", lambda d: vti(d, "0 3.5 0 3 0 3", content="1"),
         r"WholeExtent\[1\] must be an integer")
    case("vti-overflow", "WholeExtent up to 2**40", lambda d: vti(d, f"0 {2 ** 40} 0 1 0 1"),
         r"WholeExtent\[1\] must be in")
    case("vti-unknown-type", "DataArray type Float128",
         lambda d: vti(d, "0 1 0 1 0 1", "Float128", content="1 2 3 4 5 6 7 8"),
         r"type 'Float128' is not a numeric VTK type")
    case("vti-ascii-short", "2³ ascii with 5 values", lambda d: vti(d, "0 1 0 1 0 1",
                                                                    content="1 2 3 4 5"),
         r"claims 8 values of UInt8, but its text holds 5")
    case("vti-ascii-long", "2³ ascii with 9 values",
         lambda d: vti(d, "0 1 0 1 0 1", content="1 2 3 4 5 6 7 8 9"), r"the data is longer")
    case("vti-binary-short", "2³ UInt8 base64 with 4 bytes",
         lambda d: vti(d, "0 1 0 1 0 1", fmt="binary", content=_b64(struct.pack("<I", 4)
                                                                     + bytes(4))),
         r"holds a 4-byte block, but 8 values of UInt8 need 8 bytes")
    case("vti-binary-lie", "2³ UInt8 base64 block header 8, 3 bytes follow",
         lambda d: vti(d, "0 1 0 1 0 1", fmt="binary", content=_b64(struct.pack("<I", 8)
                                                                     + bytes(3))),
         r"truncated")
    case("vti-appended-short", "raw appended 64³ float32 with 10 bytes",
         lambda d: vti(d, "0 63 0 63 0 63", "Float32", fmt="appended",
                       appended=(struct.pack("<I", 64 ** 3 * 4) + bytes(10)).decode("latin-1")),
         r"truncated")
    case("vti-zlib-bomb", "zlib block header claiming 2**31 bytes from 20 compressed bytes",
         lambda d: vti(d, "0 1 0 1 0 1", fmt="appended", compressor="vtkZLibDataCompressor",
                       appended=(struct.pack("<4I", 1, 2 ** 31, 2 ** 31, 20) + bytes(20))
                       .decode("latin-1")),
         r"compressed blocks of 2147483648 bytes in all, but 8 values")
    case("vti-zlib-blocks", "zlib block count 2**31",
         lambda d: vti(d, "0 1 0 1 0 1", fmt="appended", compressor="vtkZLibDataCompressor",
                       appended=struct.pack("<4I", 2 ** 31, 8, 8, 1).decode("latin-1")),
         r"claims 2147483648 compressed blocks")
    case("vti-zlib-expands", "a zlib block that expands past its header's size",
         lambda d: vti(d, "0 1 0 1 0 1", fmt="appended", compressor="vtkZLibDataCompressor",
                       appended=(struct.pack("<4I", 1, 8, 8, len(zlib.compress(bytes(4096))))
                                 + zlib.compress(bytes(4096))).decode("latin-1")),
         r"expands to more than 8 bytes")
    case("vti-compressor", "compressor vtkFooCompressor",
         lambda d: vti(d, "0 1 0 1 0 1", compressor="vtkFooCompressor", content="1"),
         r"compressor 'vtkFooCompressor' is not a VTK compressor")
    case("vti-piece-outside", "a piece outside the whole extent",
         lambda d: vti(d, "0 1 0 1 0 1", piece="0 9 0 1 0 1", content="1"),
         r"lies outside the WholeExtent")
    case("vti-entity", "an XML entity declaration (billion laughs)",
         lambda d: _text(d, ".vti", '<?xml version="1.0"?><!DOCTYPE x [<!ENTITY a "aaaa">]>'
                                    '<VTKFile type="ImageData"/>'),
         r"declaration")
    case("vti-truncated-xml", "the XML cut in the middle of a tag",
         lambda d: _text(d, ".vti", '<VTKFile type="ImageData"><ImageData WholeExt'),
         r"ends inside a tag")
    case("vti-polydata", "a .vti holding PolyData",
         lambda d: _text(d, ".vti", '<VTKFile type="PolyData"><PolyData/></VTKFile>'),
         r"VTKFile type is 'PolyData'")
    case("vtr-huge", "a .vtr with WholeExtent 100000³",
         lambda d: _text(d, ".vtr", '<VTKFile type="RectilinearGrid"><RectilinearGrid '
                                    'WholeExtent="0 99999 0 99999 0 99999"><Piece Extent="0 99999'
                                    ' 0 99999 0 99999"><PointData><DataArray type="UInt8" '
                                    'Name="s" format="ascii">1</DataArray></PointData>'
                                    '</Piece></RectilinearGrid></VTKFile>'),
         r"WholeExtent claims .*more than max_bytes")
    # ---- legacy VTK
    case("vtk-huge", "DIMENSIONS 90000³", lambda d: legacy(d, "90000 90000 90000",
                                                           npoints=90000 ** 3, data=bytes(8)),
         r"SCALARS 's' claims .*more than max_bytes")
    case("vtk-zero", "DIMENSIONS 2 0 2", lambda d: legacy(d, "2 0 2"), r"DIMENSIONS\[1\]")
    case("vtk-noninteger", "DIMENSIONS 2 2 2.5", lambda d: legacy(d, "2 2 2.5"),
         r"DIMENSIONS\[2\] must be a positive integer")
    case("vtk-point-count", "POINT_DATA 9 for 2³ points", lambda d: legacy(d, "2 2 2", npoints=9),
         r"POINT_DATA is 9, but DIMENSIONS 2 × 2 × 2 has 8 points")
    case("vtk-unknown-type", "SCALARS of type quad", lambda d: legacy(d, "2 2 2", "quad", bytes(8)),
         r"type 'quad', not a numeric VTK type")
    case("vtk-truncated", "2³ float, 10 of 32 bytes",
         lambda d: legacy(d, "2 2 2", "float", bytes(10)), r"holds 10: the data is truncated")
    case("vtk-ascii-short", "2³ ascii with 5 values",
         lambda d: legacy(d, "2 2 2", data=b"1 2 3 4 5\n", binary=False),
         r"claims 8 values of unsigned_char, but the rest of the file holds 5")
    case("vtk-polydata", "a POLYDATA file", lambda d: _text(d, ".vtk", "# vtk DataFile Version 3.0"
                                                                       "\nx\nASCII\nDATASET "
                                                                       "POLYDATA\nPOINTS 1e12 "
                                                                       "float\n"),
         r"holds a PolyData, not image data")
    case("vtk-garbage-keyword", "an unknown keyword after the header",
         lambda d: legacy(d, "2 2 2", data=bytes(8) + b"\nBOGUS 1 2\n"),
         r"'BOGUS' .* is not a legacy VTK keyword")
    # ---- DICOM
    case("dcm-huge", "Rows = Columns = 65535, 16 bits, 1000 pixel bytes",
         lambda d: dicom(d, 65535, 65535, pixels=bytes(1000)),
         r"PixelData claims 65535 × 65535 × 1 pixels .*truncated|more than max_bytes")
    case("dcm-zero", "Rows = 0", lambda d: dicom(d, 0, 4, pixels=bytes(8)), r"Rows is 0")
    case("dcm-frames", "NumberOfFrames -3", lambda d: dicom(d, 4, 4, pixels=bytes(32),
                                                            frames="-3"),
         r"NumberOfFrames must be in")
    case("dcm-frames-text", "NumberOfFrames 'lots'", lambda d: dicom(d, 4, 4, pixels=bytes(32),
                                                                     frames="lots"),
         r"NumberOfFrames must be an integer")
    case("dcm-bits", "BitsAllocated 12", lambda d: dicom(d, 4, 4, bits=12, pixels=bytes(24)),
         r"BitsAllocated is 12")
    case("dcm-length", "a PixelData length past the end of the file",
         lambda d: dicom(d, 4, 4, pixels=bytes(32), pixel_length=2 ** 31),
         r"claims 2147483648 bytes, but the file has 32 left")
    case("dcm-compressed", "a JPEG transfer syntax",
         lambda d: dicom(d, 4, 4, pixels=bytes(32), syntax=b"1.2.840.10008.1.2.4.50\0"),
         r"compressed \(or unknown\) transfer syntax")
    case("dcm-over-long", "4×4 16-bit with 40 pixel bytes",
         lambda d: dicom(d, 4, 4, pixels=bytes(40)), r"holds 40: the data is longer")
    # ---- numpy
    case("npy-huge", "header shape 100000³", lambda d: _file(d, ".npy", npy_bytes((100000,) * 3)),
         r"shape claims .*more than max_bytes")
    case("npy-negative", "header shape (-1, 2, 2)",
         lambda d: _file(d, ".npy", npy_bytes((-1, 2, 2))), r"shape \(-1, 2, 2\): size 0 is out")
    case("npy-overflow", "header shape (2**62, 2**62, 4)",
         lambda d: _file(d, ".npy", npy_bytes((2 ** 62, 2 ** 62, 4))), r"more than max_bytes")
    case("npy-truncated", "4³ uint8, 10 bytes",
         lambda d: _file(d, ".npy", npy_bytes((4, 4, 4), data=bytes(10))),
         r"holds 10: the data is truncated")
    case("npy-over-long", "2³ uint8, 9 bytes",
         lambda d: _file(d, ".npy", npy_bytes((2, 2, 2), data=bytes(9))),
         r"holds 9: the data is longer")
    case("npy-unknown-type", "descr '<q9'", lambda d: _file(d, ".npy", npy_bytes((2, 2, 2), "<q9")),
         r"not a valid \.npy header")
    case("npy-object", "an object array (pickle)",
         lambda d: _file(d, ".npy", npy_bytes((2, 2, 2), "|O", bytes(64))), r"Python objects")
    case("npy-header-junk", "a header that is not a dict literal",
         lambda d: _file(d, ".npy", npy_bytes(None, header="__import__('os')")),
         r"not a valid \.npy header")
    case("npz-bomb", "a deflated member claiming 4³ that expands to 256 MiB",
         lambda d: _npz_bomb(d), r"the archive records 33554560 bytes for it: the data is longer")
    case("npz-huge", "a member whose header claims 100000³",
         lambda d: npz(d, {"data": npy_bytes((100000,) * 3)}),
         r"member 'data.npy' has a .npy header for 100000 × 100000 × 100000 values")
    case("npz-not-zip", "a .npz that is not a zip file", lambda d: _blob(d, ".npz"),
         r"not a valid \.npz \(zip\) file")
    # ---- raw
    case("raw-huge", "shape 100000³ over 1000 bytes",
         lambda d: (_file(d, ".raw", bytes(1000)), {"shape": [100000] * 3, "dtype": "uint8"}),
         r"shape claims .*more than max_bytes")
    case("raw-truncated", "shape 4³ float32 over 100 bytes",
         lambda d: (_file(d, ".raw", bytes(100)), {"shape": [4, 4, 4], "dtype": "float32"}),
         r"shape = \(4, 4, 4\) with dtype float32 needs 256 bytes, but the file holds 100")
    return c


CASE_TABLE = []
RANDOM = np.random.default_rng(27).bytes(1 << 16)


def _b64(raw):
    import base64

    return base64.b64encode(raw).decode()


def _text(folder, suffix, text):
    path = fresh(folder, suffix)
    path.write_text(text)
    return path


def _file(folder, suffix, raw):
    path = fresh(folder, suffix)
    path.write_bytes(raw)
    return path


def _blob(folder, suffix, n=4096):
    return _file(folder, suffix, RANDOM[:n])


def _nii_bomb(folder):
    path = fresh(folder, ".nii.gz")
    head = nifti(folder, (4, 4, 4), data=bytes(128)).read_bytes()[:352]
    # 352 header bytes, then 256 MiB of zeros, as one gzip stream (concatenated members)
    path.write_bytes(gzip.compress(head) + bomb())
    return path


def _npz_bomb(folder):
    import zipfile

    path = fresh(folder, ".npz")
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("data.npy", npy_bytes((4, 4, 4)) + bytes(32 * 2 ** 20))
    return path


CASES = _cases()


@pytest.mark.parametrize("build, words", CASES)
def test_a_crafted_file_gets_a_clear_error(child, tmp_path, build, words):
    made = build(tmp_path)
    path, kwargs = made if isinstance(made, tuple) else (made, {})
    got = child.call(op="read", path=str(path), kwargs=kwargs)
    expect_error(got, path, words)


def test_every_case_is_listed():
    assert len(CASE_TABLE) == len(CASES) and len({c for c, _ in CASE_TABLE}) == len(CASES)



# ============================================================================ properties
# For each format a header is drawn with sizes that may lie (zero, negative, non-integer,
# overflowing, huge), an element type that may be unknown, and data that may be a little
# short or long (or, compressed, a bomb). The property: a truthful header reads back exactly
# the data written; any lie is a clear exception naming the file. Never an abort, never
# silently wrong data.
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

# VDTF_FUZZ_EXAMPLES=1000 runs a longer search (the default keeps the file under ~15 s)
PROPERTY = settings(max_examples=int(os.environ.get("VDTF_FUZZ_EXAMPLES", "60")), deadline=None,
                    database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])
LIES = ["0", "-1", "-4", "1", "2.5", "3.0", "1e3", "0x10", "abc", "+", "\u0663", str(2 ** 31),
        str(2 ** 32 + 3), str(2 ** 63), str(2 ** 64), "9" * 45, "100000", "65536"]


def size_tokens(good=st.integers(2, 5)):
    """Three size tokens (sometimes two or four), each a good size or a lie."""
    token = st.one_of(good.map(str), good.map(str), st.sampled_from(LIES))
    return st.lists(token, min_size=2, max_size=4)


DELTAS = st.sampled_from([0, 0, 0, 0, -1, 1, -7, 13])


def plan(tokens, delta):
    """``(dims, truthful)``: the sizes when every token is a size >= 2."""
    truthful = len(tokens) == 3 and delta == 0
    dims = []
    for t in tokens:
        if t.isascii() and t.isdigit() and 2 <= int(t) <= 64:
            dims.append(int(t))
        else:
            truthful = False
            dims.append(2)
    while len(dims) < 3:
        dims.append(2)
    return dims[:3], truthful


def values(dims, dtype):
    """Small distinct values of ``dtype``, x fastest: shape (nz, ny, nx) for dims (x, y, z)."""
    n = int(np.prod(dims))
    return (np.arange(n) % 97).astype(dtype).reshape(dims[2], dims[1], dims[0])


def stretch(raw, delta, itemsize=1):
    """``raw`` with ``delta`` items cut off or added."""
    if delta < 0:
        return raw[:max(len(raw) + delta * itemsize, 0)]
    return raw + bytes(delta * itemsize)


def judge(child, path, kwargs, expected):
    got = child.call(op="read", path=str(path), kwargs=kwargs)
    if expected is None:
        expect_error(got, path)
    else:
        expect_data(got, expected)


MET = {"MET_UCHAR": "u1", "MET_SHORT": "<i2", "MET_USHORT": "<u2", "MET_INT": "<i4",
       "MET_FLOAT": "<f4", "MET_DOUBLE": "<f8"}


@PROPERTY
@given(tokens=size_tokens(), etype=st.sampled_from(list(MET) + ["MET_FOO", "MET_LONG_LONG", ""]),
       mode=st.sampled_from(["local", "file", "compressed", "text", "bomb"]), delta=DELTAS)
def test_metaimage_headers(child, tmp_path_factory, tokens, etype, mode, delta):
    folder = tmp_path_factory.getbasetemp() / "mhd"
    folder.mkdir(exist_ok=True)
    dims, truthful = plan(tokens, delta)
    truthful &= etype in MET and mode != "bomb"
    dtype = np.dtype(MET.get(etype, "u1"))
    arr = values(dims, dtype)
    extra, data = "", arr.tobytes()
    if mode == "text":
        extra = "BinaryData = False\n"
        items = [str(v) for v in arr.ravel()]
        items = items[:len(items) + delta] if delta < 0 else items + ["0"] * delta
        data = " ".join(items).encode()
    elif mode in ("compressed", "bomb"):
        data = zlib.compress(stretch(data, delta, dtype.itemsize)) if mode == "compressed" \
            else bomb(codec="zlib")
        extra = f"CompressedData = True\nCompressedDataSize = {len(data)}\n"
    else:
        data = stretch(data, delta, dtype.itemsize)
    path = mhd(folder, " ".join(tokens), etype, data, local=mode != "file", extra=extra)
    judge(child, path, {}, arr if truthful else None)


NRRD = {"uchar": "u1", "short": "<i2", "ushort": "<u2", "int": "<i4", "float": "<f4",
        "double": "<f8"}


@PROPERTY
@given(tokens=size_tokens(), x=st.integers(10, 12),
       ntype=st.sampled_from(list(NRRD) + ["quaternion", "block", "long double"]),
       encoding=st.sampled_from(["raw", "gzip", "gzip", "ascii", "bomb"]),
       detached=st.booleans(), delta=DELTAS)
def test_nrrd_headers(child, tmp_path_factory, tokens, x, ntype, encoding, detached, delta):
    folder = tmp_path_factory.getbasetemp() / "nrrd"
    folder.mkdir(exist_ok=True)
    tokens = [str(x)] + tokens[1:] if tokens and tokens[0].isdigit() and \
        2 <= int(tokens[0]) <= 9 else tokens            # VTK: a short x axis is components
    dims, truthful = plan(tokens, delta)
    truthful &= ntype in NRRD and encoding in ("raw", "gzip") and (dims[0] >= 10)
    dtype = np.dtype(NRRD.get(ntype, "u1"))
    arr = values(dims, dtype)
    raw = stretch(arr.tobytes(), delta, dtype.itemsize)
    data = {"raw": raw, "gzip": gzip.compress(raw), "ascii": b" ".join(
        str(v).encode() for v in arr.ravel()), "bomb": bomb()}[encoding]
    path = nrrd(folder, " ".join(tokens), ntype, data,
                encoding="gzip" if encoding == "bomb" else encoding, detached=detached)
    judge(child, path, {}, arr if truthful else None)


NIFTI = {2: "u1", 4: "<i2", 8: "<i4", 16: "<f4", 64: "<f8", 256: "i1", 512: "<u2"}


@PROPERTY
@given(dims=st.lists(st.sampled_from([2, 3, 4, 5, 0, -1, 1, 30000, 32767, -32768]), min_size=3,
                     max_size=3),
       datatype=st.sampled_from(list(NIFTI) + [0, 128, 999, 1536]), bitpix_ok=st.booleans(),
       gz=st.booleans(), version=st.sampled_from([1, 2]), delta=DELTAS,
       vox=st.sampled_from([352, 352, 0, 100, 1e12, float("nan")]))
def test_nifti_headers(child, tmp_path_factory, dims, datatype, bitpix_ok, gz, version, delta,
                       vox):
    folder = tmp_path_factory.getbasetemp() / "nii"
    folder.mkdir(exist_ok=True)
    dtype = np.dtype(NIFTI.get(datatype, "u1"))
    good = all(2 <= d <= 5 for d in dims)
    vox_offset = 544 if (version == 2 and vox == 352) else vox
    truthful = good and datatype in NIFTI and bitpix_ok and delta == 0 and vox == 352
    arr = values([d if 2 <= d <= 5 else 2 for d in dims], dtype)
    bitpix = 8 * dtype.itemsize if bitpix_ok else 8 * dtype.itemsize + 8
    path = nifti(folder, dims, datatype, bitpix, stretch(arr.tobytes(), delta, dtype.itemsize),
                 vox_offset=vox_offset, gz=gz, version=version)
    judge(child, path, {}, arr if truthful else None)


@PROPERTY
@given(shape=st.lists(st.sampled_from([2, 3, 4, 0, 1, -1, 100000, 2 ** 40]), min_size=1,
                      max_size=4),
       descr=st.sampled_from(["|u1", "<i2", ">f8", "<f4", "<q9", "|O", "<c8", "|V4"]),
       delta=DELTAS, packed=st.sampled_from([None, "npz", "npz-deflated"]))
def test_numpy_headers(child, tmp_path_factory, shape, descr, delta, packed):
    folder = tmp_path_factory.getbasetemp() / "npy"
    folder.mkdir(exist_ok=True)
    good = len(shape) == 3 and all(2 <= n <= 4 for n in shape)
    known = descr in ("|u1", "<i2", ">f8", "<f4")
    dtype = np.dtype(descr if known else "u1")
    arr = values([n if 2 <= n <= 4 else 2 for n in (shape + [2, 2, 2])[:3]][::-1], dtype)
    raw = npy_bytes(tuple(shape), descr, stretch(arr.tobytes() if good else b"", delta,
                                                 dtype.itemsize))
    if packed:
        path = npz(folder, {"data": raw}, compress=packed == "npz-deflated")
    else:
        path = _file(folder, ".npy", raw)
    judge(child, path, {}, arr.astype(dtype.newbyteorder("=")) if good and known and delta == 0
          else None)


@PROPERTY
@given(tokens=size_tokens(), vtype=st.sampled_from(["UInt8", "Int16", "Float32", "Float64",
                                                    "Float128", "String"]),
       fmt=st.sampled_from(["ascii", "binary", "binary-zlib", "appended", "appended-zlib"]),
       delta=DELTAS, header_type=st.sampled_from(["UInt32", "UInt64"]))
def test_vti_headers(child, tmp_path_factory, tokens, vtype, fmt, delta, header_type):
    import base64

    folder = tmp_path_factory.getbasetemp() / "vti"
    folder.mkdir(exist_ok=True)
    tokens = (tokens + ["2", "2", "2"])[:3]         # an extent has three axes
    codes = {"UInt8": "u1", "Int16": "<i2", "Float32": "<f4", "Float64": "<f8"}
    dims, truthful = plan(tokens, delta)
    truthful &= vtype in codes
    dtype = np.dtype(codes.get(vtype, "u1"))
    arr = values(dims, dtype)
    extent = " ".join(f"0 {int(t) - 1}" if t.isascii() and t.isdigit() and len(t) < 30
                      else f"0 {t}" for t in tokens)
    raw = stretch(arr.tobytes(), delta, dtype.itemsize)
    word = "<I" if header_type == "UInt32" else "<Q"
    comp, content, appended = None, "", None
    if fmt == "ascii":
        items = [str(v) for v in arr.ravel()]
        content = " ".join(items[:len(items) + delta] if delta < 0 else items + ["0"] * delta)
    elif fmt.endswith("zlib"):
        comp = "vtkZLibDataCompressor"
        packed = zlib.compress(raw)
        head = struct.pack(word[0] + word[1] * 4, 1, max(len(raw), 1), len(raw), len(packed))
        if fmt == "binary-zlib":
            content = base64.b64encode(head).decode() + base64.b64encode(packed).decode()
        else:
            appended = (head + packed).decode("latin-1")
    elif fmt == "binary":
        content = base64.b64encode(struct.pack(word, len(arr.tobytes())) + raw).decode()
    else:
        appended = (struct.pack(word, len(arr.tobytes())) + raw).decode("latin-1")
    path = vti(folder, extent, vtype, "appended" if fmt.startswith("appended") else
               ("binary" if fmt.startswith("binary") else "ascii"), content, appended=appended,
               compressor=comp, header_type=header_type)
    judge(child, path, {}, arr if truthful else None)


LEGACY = {"unsigned_char": "u1", "short": ">i2", "float": ">f4", "double": ">f8"}


@PROPERTY
@given(tokens=size_tokens(), vtype=st.sampled_from(list(LEGACY) + ["quad", "string"]),
       binary=st.booleans(), delta=DELTAS, npoints_lie=st.sampled_from([0, 0, 0, 1, -1]))
def test_legacy_vtk_headers(child, tmp_path_factory, tokens, vtype, binary, delta, npoints_lie):
    folder = tmp_path_factory.getbasetemp() / "vtk"
    folder.mkdir(exist_ok=True)
    dims, truthful = plan(tokens, delta)
    truthful &= vtype in LEGACY and npoints_lie == 0
    dtype = np.dtype(LEGACY.get(vtype, "u1"))
    arr = values(dims, dtype)
    if binary:
        data = stretch(arr.tobytes(), delta, dtype.itemsize) + b"\n"
    else:
        items = [str(v) for v in arr.ravel()]
        data = (" ".join(items[:len(items) + delta] if delta < 0 else items + ["0"] * delta)
                + "\n").encode()
    path = legacy(folder, " ".join(tokens), vtype, data, binary=binary,
                  npoints=int(np.prod(dims)) + npoints_lie)
    judge(child, path, {}, arr.astype(dtype.newbyteorder("=")) if truthful else None)


@PROPERTY
@given(shape=st.lists(st.sampled_from([2, 3, 4, 0, -1, 100000, 2 ** 40]), min_size=3,
                      max_size=3),
       dtype=st.sampled_from(["uint8", "int16", "float32"]), delta=DELTAS,
       offset=st.sampled_from([0, 0, 4, -1]))
def test_raw_files(child, tmp_path_factory, shape, dtype, delta, offset):
    folder = tmp_path_factory.getbasetemp() / "raw"
    folder.mkdir(exist_ok=True)
    good = all(2 <= n <= 4 for n in shape)
    arr = values([n if 2 <= n <= 4 else 2 for n in shape][::-1], np.dtype(dtype))
    lead = bytes(max(offset, 0))
    path = _file(folder, ".raw", lead + stretch(arr.tobytes(), delta, arr.itemsize))
    judge(child, path, {"shape": shape, "dtype": dtype, "offset": offset},
          arr if good and delta == 0 and offset >= 0 else None)


# ============================================================================ JSON
TF_GOOD = {"type": "GaussianMixture", "means": [0.3], "sigmas": [0.1], "amplitudes": [0.5]}


def tf_text(**change):
    d = dict(TF_GOOD, **change)
    return json.dumps({k: v for k, v in d.items() if v is not ...})


TF_CASES = [
    ("NaN", tf_text(means=[float("nan")]), r"means\[0\] must be finite"),
    ("Infinity", tf_text(sigmas=[float("inf")]), r"sigmas\[0\] must be finite"),
    ("1e400", '{"type": "GaussianMixture", "means": [1e400], "sigmas": [0.1], '
              '"amplitudes": [1]}', r"means\[0\] must be finite"),
    ("string means", tf_text(means="0.3"), r"means must be an array of real numbers"),
    ("bool means", tf_text(means=[True]), r"means must be an array of real numbers"),
    ("nested means", tf_text(means=[[0.3]]), r"means must be an array of real numbers \(1-D\)"),
    ("ragged", tf_text(means=[0.3, 0.4]), r"must have the same length"),
    ("huge means", tf_text(means=[0.5] * 70000, sigmas=[0.1] * 70000,
                           amplitudes=[1.0] * 70000), r"key 'means' holds 70000 values, more"),
    ("huge colormap", tf_text(colormap=[[0.5, 0.5, 0.5, 1]] * 70000), r"key 'colormap' holds"),
    ("unknown type", tf_text(type="Quadric"), r"unknown transfer function type 'Quadric'"),
    ("type not a string", tf_text(type=[1]), r"unknown transfer function type \[1\]"),
    ("missing key", tf_text(sigmas=...), r"missing key 'sigmas'"),
    ("unknown key", tf_text(extra=1), r"unknown key 'extra'"),
    ("not an object", "[1, 2, 3]", r"s must hold a JSON object"),
    ("not JSON", "{'type': 'Box'}", r"s is not valid JSON"),
    ("deep nesting", "[" * 100000 + "]" * 100000, r"nested too deeply"),
    ("Sum of a bad term", json.dumps({"type": "Sum", "terms": [TF_GOOD, {"type": "Box"}]}),
     r"terms\[1\]: Box dict is missing key 'lo'"),
    ("Sum of nothing", json.dumps({"type": "Sum", "terms": []}), r"non-empty list"),
]


@pytest.mark.parametrize("text, words", [pytest.param(t, w, id=i) for i, t, w in TF_CASES])
def test_transfer_function_json_gets_a_clear_error(child, text, words):
    import re

    got = child.call(op="tf", text=text)
    assert not got["ok"], got
    assert got["error"] in ("ValueError", "TypeError"), got
    assert re.search(words, got["message"]), got["message"]


def test_transfer_function_files_too_big_or_not_text(child, tmp_path):
    big = tmp_path / "big.json"
    big.write_text('{"type": "Box", "lo": 0.1, "hi": 0.2, "pad": "' + "x" * (17 * 2 ** 20)
                   + '"}')
    got = child.call(op="tf_load", path=str(big))
    assert got["error"] == "ValueError" and "more than 16777216 characters" in got["message"]
    assert str(big) in got["message"]
    binary = tmp_path / "binary.json"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    got = child.call(op="tf_load", path=str(binary))
    assert got["error"] == "ValueError" and "not UTF-8" in got["message"]


def _json_containers(inner):
    return st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=3)


@PROPERTY
@given(value=st.recursive(st.one_of(st.none(), st.booleans(), st.integers(-10 ** 30, 10 ** 30),
                                    st.floats(allow_nan=True, allow_infinity=True),
                                    st.text(max_size=5)),
                          _json_containers, max_leaves=12),
       key=st.sampled_from(["means", "sigmas", "amplitudes", "colormap", "type"]))
def test_any_json_value_in_a_transfer_function_is_refused_clearly(child, value, key):
    got = child.call(op="tf", text=json.dumps(dict(TF_GOOD, **{key: value})))
    assert got["ok"] or got["error"] in ("ValueError", "TypeError"), got


CAMERA_CASES = [
    ("not a dict", "[1, 2]", "TypeError", r"d must be a dict"),
    ("unknown key", '{"zoom": 2}', "ValueError", r"unknown key 'zoom'"),
    ("eye without target", '{"eye": [1, 0, 0]}', "ValueError", r"no 'target'"),
    ("mixed", '{"eye": [1, 0, 0], "target": [0, 0, 0], "azimuth": 3}', "ValueError",
     r"mixes orbit keys"),
    ("NaN azimuth", '{"azimuth": NaN}', "ValueError", r"azimuth must be a finite number"),
    ("string azimuth", '{"azimuth": "north"}', "TypeError", r"azimuth must be a finite number"),
    ("huge size", '{"size": [1000000000, 1000000000]}', "ValueError", r"size must be"),
    ("size of a list", '{"size": [[1, 2]]}', "TypeError", r"size must be"),
    ("NaN eye", '{"eye": [0, 0, NaN], "target": [0, 0, 0]}', "ValueError", r"eye must be"),
    ("huge eye", '{"eye": [' + ", ".join(["1"] * 100000) + '], "target": [0, 0, 0]}',
     "ValueError", r"eye must be 3"),
    ("bad projection", '{"projection": "fisheye"}', "ValueError", r"projection must be one of"),
    ("negative height", '{"projection": "orthographic", "height": -1}', "ValueError",
     r"height must be"),
]


@pytest.mark.parametrize("text, kind, words",
                         [pytest.param(t, k, w, id=i) for i, t, k, w in CAMERA_CASES])
def test_camera_json_gets_a_clear_error(child, text, kind, words):
    import re

    got = child.call(op="camera", text=text)
    assert not got["ok"] and got["error"] == kind, got
    assert re.search(words, got["message"]), got["message"]


# ============================================================================ the command line
def test_the_command_line_reports_bad_files_in_one_line(child, tmp_path):
    good = tmp_path / "good.npy"
    np.save(good, np.arange(4 * 4 * 4, dtype=np.uint8).reshape(4, 4, 4))
    lie = mhd(tmp_path, "100000 100000 100000", data=bytes(1000), local=False)
    short = nifti(tmp_path, (32, 32, 32), data=bytes(100))
    raw = _file(tmp_path, ".raw", bytes(100))
    bad_tf = _text(tmp_path, ".json", tf_text(means=[float("nan")]))
    out = str(tmp_path / "vh.csv")
    runs = [
        (["histogram", str(lie), "--output", out, "--renderer", "reference", "-q"], lie.name),
        (["render", str(short), "--output", str(tmp_path / "x.png"), "--renderer", "reference",
          "-q"], short.name),
        (["histogram", str(raw), "--shape", "4,4,4", "--dtype", "float32", "--output", out,
          "--renderer", "reference", "-q"], raw.name),
        (["histogram", str(good), "--tf", str(bad_tf), "--output", out, "--renderer",
          "reference", "-q"], bad_tf.name),
    ]
    for argv, name in runs:
        got = child.call(op="cli", argv=argv)
        assert got["ok"], got
        rc, err = got["result"]["rc"], got["result"]["stderr"]
        assert rc == 2, (argv, rc, err)
        assert err.startswith("vdtf: error: ") and err.count("\n") == 1, err
        assert name in err and "Traceback" not in err, err


def test_the_command_line_reports_deeply_nested_tf_json_in_one_line(child, tmp_path):
    good = tmp_path / "good.npy"
    np.save(good, np.arange(4 * 4 * 4, dtype=np.uint8).reshape(4, 4, 4))
    deep = _text(tmp_path, ".json", "[" * 100000 + "]" * 100000)
    got = child.call(op="cli", argv=["histogram", str(good), "--tf", str(deep), "--output",
                                     str(tmp_path / "vh.csv"), "--renderer", "reference", "-q"])
    assert got["ok"], got
    assert got["result"]["rc"] == 2, got["result"]
    assert deep.name in got["result"]["stderr"]


# ============================================================================ zarr stores
def _zarr_case(folder, patch):
    zarr = pytest.importorskip("zarr")
    store = fresh(folder, ".zarr")
    z = zarr.open_array(str(store), mode="w", shape=(4, 5, 6), chunks=(2, 5, 6), dtype="uint8")
    z[:] = 1
    if patch is None:
        (store / "zarr.json").write_text("{not json")
    else:
        meta = json.loads((store / "zarr.json").read_text())
        meta.update(patch)
        (store / "zarr.json").write_text(json.dumps(meta))
    return store


def _chunks(shape):
    return {"chunk_grid": {"name": "regular", "configuration": {"chunk_shape": shape}}}


ZARR_CASES = [
    pytest.param({"shape": [-4, 5, 6]}, r"non-negative", id="negative shape"),
    pytest.param({"shape": [4.5, 5, 6]}, r"integers", id="non-integer shape"),
    pytest.param({"shape": "big"}, r"integers", id="shape not a list"),
    pytest.param({"shape": [4, 5], **_chunks([2, 5])}, r"\(2-D\); a volume needs a 3-D array",
                 id="2-D"),
    pytest.param(_chunks([0, 5, 6]), r"chunks \(0, 5, 6\)", id="zero chunks"),
    pytest.param({"shape": [10 ** 5] * 3, **_chunks([10 ** 5] * 3)}, r"more than memory_budget",
                 id="huge chunks"),
    pytest.param({"data_type": "quaternion"}, r"quaternion", id="unknown dtype"),
    pytest.param(None, r"cannot open the zarr store", id="not JSON"),
    pytest.param({"shape": [2 ** 63] * 3}, r"shape", id="overflowing shape"),
    pytest.param({"shape": [10 ** 5] * 3}, r"voxels, more than vdtf reads", id="vast shape"),
]


@pytest.mark.parametrize("patch, words", ZARR_CASES)
def test_zarr_metadata_that_lies_gets_a_clear_error(child, tmp_path, patch, words):
    pytest.importorskip("vdtf.chunked")
    store = _zarr_case(tmp_path, patch)
    got = child.call(op="read", path=str(store))
    expect_error(got, store, words)


# ============================================================================ batch
def test_a_batch_with_poisoned_files_gives_error_rows_and_keeps_its_worker(tmp_path):
    """Before the checks, the worker that read one of these died (std::bad_alloc) and Dask gave
    up on it after its retries; now each is an error row at once and the worker lives on."""
    distributed = pytest.importorskip("distributed")
    import vdtf
    from vdtf import batch

    good = []
    for i, radii in enumerate([(0.3, 0.6, 0.9), (0.4, 0.7, 0.95)]):
        p = tmp_path / f"shells{i}.npy"
        np.save(p, vdtf.datasets.shells(12, radii=radii).data)
        good.append(str(p))
    poisoned = [
        mhd(tmp_path, "100000 100000 100000", data=bytes(1000), local=False),   # bad_alloc
        mhd(tmp_path, "64 64 64", "MET_FLOAT", bytes(1000), local=False),       # read as zeros
        nrrd(tmp_path, "5000 5000 5000", data=bytes(1000), detached=True),      # bad_alloc
        nifti(tmp_path, (30000, 30000, 30000), data=bytes(840)),                # bad_alloc
        vti(tmp_path, "0 99999 0 99999 0 99999", content="1 2 3"),              # bad_alloc
    ]
    # a volume the worker's memory limit cannot hold (a sparse file: nothing is written):
    # refused by the max_bytes the worker's limit leaves, not by a nanny killing the worker
    big = tmp_path / "big.npy"
    big.write_bytes(npy_bytes((1024, 1024, 1024)))
    with open(big, "r+b") as fh:
        fh.truncate(len(npy_bytes((1024, 1024, 1024))) + 1024 ** 3)
    files = [good[0], *map(str, poisoned), str(big), good[1]]
    cam = vdtf.Camera.orbit(30, 20, size=(12, 12))
    tf = vdtf.GaussianMixture([0.5], [0.2], [0.8])
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  memory_limit="600MiB", dashboard_address=":0",
                                  silence_logs=50) as lc, distributed.Client(lc) as client:
        before = client.run(os.getpid)
        out = batch.histograms_many(files, tf, [cam], client=client, renderer="reference",
                                    progress=False, bins=16, slices=8, retries=0)
        after = client.run(os.getpid)
    assert before == after, "a worker died and was replaced"
    rows = {r["volume"]: r for r in out.rows}
    for path in good:
        assert rows[path]["error"] is None, rows[path]["error"]
        vh = vdtf.reference.visibility_histogram(vdtf.read(path), tf, cam, bins=16, slices=8)
        np.testing.assert_allclose(rows[path]["vh"], vh.normalized(), atol=1e-12)
    for path in map(str, poisoned):
        error = rows[path]["error"]
        assert error.startswith("VolumeFileError: ") and Path(path).name in error, error
    assert "more than max_bytes=" in rows[str(big)]["error"] and \
        rows[str(big)]["error"].endswith("(what this Dask worker's memory limit leaves)")
    assert len(out.errors) == len(poisoned) + 1


# ============================================================================ the meter works
def test_the_rss_probe_sees_a_real_allocation(child, tmp_path):
    # a valid 48 MiB volume is read for real: the peak RSS the child reports rises to at least
    # 40 MiB above what it held just before, so the bound checked after every case above
    # measures something (this test runs last: it raises the high-water mark)
    path = tmp_path / "big.npy"
    np.save(path, np.ones((48, 1024, 1024), dtype=np.uint8))
    before = child.call(op="tf", text=json.dumps(TF_GOOD))
    if before["now_kib"] is None:
        pytest.skip("this platform does not tell the current RSS (/proc/self/statm)")
    got = child.call(op="read", path=str(path))
    assert got["ok"], got
    rise = (got["rss_kib"] - before["now_kib"]) / 1024
    assert rise >= 40, (f"reading 48 MiB raised the peak RSS to {rise:.1f} MiB above the "
                        f"{before['now_kib'] / 1024:.1f} MiB held before")


if __name__ == "__main__" and sys.argv[1:2] == ["--serve"]:
    _serve()
