"""Tests for vdtf.read: every supported format, axis order, keyword overrides and bad files."""

import gzip
import os
import pickle
import re
import zlib
from pathlib import Path

import numpy as np
import pytest
import pyvista as pv

import vdtf
from vdtf import Volume
from vdtf.io import SUPPORTED_SUFFIXES, VolumeFileError

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason=f"shared data folder {SHARED} absent")

# nx = 10, ny = 6, nz = 7 (VTK's NRRD reader takes a fastest axis of <= 9 samples as vector
# components, so x has 10 here); every voxel different so any axis mix-up shows
DATA = np.arange(10 * 6 * 7, dtype=np.int16).reshape(7, 6, 10) - 100
SPACING = (0.5, 2.0, 3.0)
ORIGIN = (1.0, -2.0, 3.0)


def check(vol, data=DATA, spacing=SPACING, origin=ORIGIN):
    assert isinstance(vol, Volume)
    assert vol.shape == data.shape
    assert vol.dtype == data.dtype
    np.testing.assert_array_equal(vol.data, data)
    np.testing.assert_allclose(vol.spacing, spacing)
    np.testing.assert_allclose(vol.origin, origin)


def grid():
    return Volume(DATA, spacing=SPACING, origin=ORIGIN).to_pyvista(name="density")


# ---------------------------------------------------------------------- pyvista formats
@pytest.mark.parametrize("suffix", [".vti", ".vtk"])
def test_vtk_round_trip(tmp_path, suffix):
    path = tmp_path / f"vol{suffix}"
    grid().save(path)
    vol = vdtf.read(path)
    check(vol)
    assert vol.name == "vol"


def test_vtr_with_even_coordinates(tmp_path):
    x, y, z = (ORIGIN[0] + SPACING[0] * np.arange(10), ORIGIN[1] + SPACING[1] * np.arange(6),
               ORIGIN[2] + SPACING[2] * np.arange(7))
    g = pv.RectilinearGrid(x, y, z)
    g.point_data["v"] = DATA.ravel()
    g.save(tmp_path / "r.vtr")
    check(vdtf.read(tmp_path / "r.vtr"))


META_HEADER = (
    "ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n"
    "Offset = 1 -2 3\nElementSpacing = 0.5 2 3\nDimSize = 10 6 7\nElementType = MET_SHORT\n"
    "ElementDataFile = {}\n"
)


def test_mha_written_by_hand(tmp_path):
    # MetaImage: DimSize is x y z, data x fastest: the [z, y, x] C-order bytes
    path = tmp_path / "v.mha"
    path.write_bytes(META_HEADER.format("LOCAL").encode() + DATA.astype("<i2").tobytes())
    check(vdtf.read(path))


def test_mhd_with_separate_raw(tmp_path):
    (tmp_path / "v.mhd").write_text(META_HEADER.format("v_data.bin"))
    DATA.astype("<i2").tofile(tmp_path / "v_data.bin")
    check(vdtf.read(tmp_path / "v.mhd"))


def test_nrrd_written_by_hand_big_endian(tmp_path):
    header = ("NRRD0004\ntype: short\ndimension: 3\nsizes: 10 6 7\nspacings: 0.5 2 3\n"
              "endian: big\nencoding: raw\n\n")
    path = tmp_path / "v.nrrd"
    path.write_bytes(header.encode() + DATA.astype(">i2").tobytes())
    check(vdtf.read(path), origin=(0, 0, 0))  # no origin in this header


def test_nhdr_detached_with_space_origin(tmp_path):
    header = ("NRRD0004\ntype: short\ndimension: 3\nsizes: 10 6 7\nspace dimension: 3\n"
              "space directions: (0.5,0,0) (0,2,0) (0,0,3)\nspace origin: (1,-2,3)\n"
              "endian: little\nencoding: raw\ndata file: v.bin\n")
    (tmp_path / "v.nhdr").write_text(header)
    DATA.astype("<i2").tofile(tmp_path / "v.bin")
    check(vdtf.read(tmp_path / "v.nhdr"))


@pytest.mark.parametrize("suffix", [".nii", ".nii.gz"])
def test_nifti_through_pyvista(tmp_path, suffix):
    path = tmp_path / f"v{suffix}"
    grid().save(path)
    vol = vdtf.read(path)
    assert vol.name == "v"
    # VTK's NIfTI reader keeps the voxel grid and spacing; the origin lives in the file's
    # qform/sform, which it does not apply, so the volume starts at 0 unless origin= is given
    check(vol, origin=(0, 0, 0))
    check(vdtf.read(path, origin=ORIGIN))


@needs_shared
def test_hydrogen_vti():
    vol = vdtf.read(SHARED / "hydrogen.vti")
    assert vol.shape == (64, 64, 64) and vol.dtype == np.float32
    assert vol.name == "hydrogen"
    g = pv.read(SHARED / "hydrogen.vti")
    np.testing.assert_array_equal(vol.data.ravel(), np.asarray(g.point_data["probability_density"]))


@needs_shared
def test_carotid_vtk_picks_scalars_not_vectors():
    vol = vdtf.read(SHARED / "carotid.vtk")
    g = pv.read(SHARED / "carotid.vtk")
    nx, ny, nz = g.dimensions  # (76, 49, 45)
    assert vol.shape == (nz, ny, nx) == (45, 49, 76)
    np.testing.assert_array_equal(vol.origin, g.origin)
    flat = np.asarray(g.point_data["scalars"])
    i, j, k = 70, 3, 40
    assert vol.data[k, j, i] == flat[i + nx * (j + ny * k)]
    np.testing.assert_array_equal(vol.data.ravel(), flat)
    with pytest.raises(ValueError, match=r"carotid\.vtk.*scalars='vectors' has 3 components"):
        vdtf.read(SHARED / "carotid.vtk", scalars="vectors")


def test_pyvista_scalars_keyword(tmp_path):
    g = grid()
    g.point_data["other"] = np.arange(g.n_points, dtype=np.float64)
    g.save(tmp_path / "two.vti")
    vol = vdtf.read(tmp_path / "two.vti", scalars="other")
    assert vol.name == "two" and vol.dtype == np.float64
    assert vol.data[0, 0, 1] == 1.0
    with pytest.raises(ValueError, match=r"two\.vti.*scalars='missing'"):
        vdtf.read(tmp_path / "two.vti", scalars="missing")


def test_vtk_file_with_a_mesh_is_rejected(tmp_path):
    pv.Sphere().save(tmp_path / "sphere.vtk")
    # refused from its header, before VTK reads the mesh
    with pytest.raises(VolumeFileError, match=r"sphere\.vtk: DATASET is POLYDATA: the file holds "
                                              r"a PolyData, not image data"):
        vdtf.read(tmp_path / "sphere.vtk")


@pytest.mark.parametrize("name", ["bad.vti", "bad.vtk", "bad.nrrd", "bad.mha"])
def test_corrupt_pyvista_files(tmp_path, name):
    path = tmp_path / name
    path.write_text("this is not a volume file\n")
    with pytest.raises(ValueError, match=re.escape(str(path))):
        vdtf.read(path)


# ---------------------------------------------------------------------- numpy formats
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.int16, np.float32, np.float64])
def test_npy_keeps_dtype(tmp_path, dtype):
    arr = (DATA + 100).astype(dtype)
    np.save(tmp_path / "a.npy", arr)
    vol = vdtf.read(tmp_path / "a.npy")
    check(vol, data=arr, spacing=(1, 1, 1), origin=(0, 0, 0))
    assert vol.name == "a"


def test_npz_data_key_and_spacing(tmp_path):
    np.savez(tmp_path / "z.npz", other=np.zeros((2, 2, 2)), data=DATA, spacing=np.array(SPACING),
             origin=np.array(ORIGIN))
    check(vdtf.read(tmp_path / "z.npz"))


def test_npz_first_3d_array_without_data_key(tmp_path):
    np.savez(tmp_path / "z.npz", flat=np.zeros((3, 3)), vol=DATA, later=np.ones((2, 2, 2)))
    check(vdtf.read(tmp_path / "z.npz"), spacing=(1, 1, 1), origin=(0, 0, 0))
    later = vdtf.read(tmp_path / "z.npz", scalars="later")
    assert later.shape == (2, 2, 2)
    with pytest.raises(ValueError, match=r"scalars='nope' is not a key"):
        vdtf.read(tmp_path / "z.npz", scalars="nope")


def test_npz_without_3d_array(tmp_path):
    np.savez(tmp_path / "z.npz", a=np.zeros((3, 3)), spacing=np.ones(3))
    with pytest.raises(ValueError, match=r"z\.npz holds no 3-D array"):
        vdtf.read(tmp_path / "z.npz")


@needs_shared
def test_headsq_npz_spacing_from_file():
    vol = vdtf.read(SHARED / "headsq_64x64x93_int16.npz")
    assert vol.shape == (93, 64, 64) and vol.dtype == np.int16
    np.testing.assert_array_equal(vol.spacing, [3.2, 3.2, 1.5])


def test_npy_not_3d(tmp_path):
    np.save(tmp_path / "flat.npy", np.zeros((4, 4)))
    with pytest.raises(ValueError, match=r"flat\.npy does not hold a usable volume.*3-D"):
        vdtf.read(tmp_path / "flat.npy")


@pytest.mark.parametrize("name", ["bad.npy", "bad.npz"])
def test_corrupt_numpy_files(tmp_path, name):
    path = tmp_path / name
    path.write_bytes(b"\x00garbage" * 10)
    with pytest.raises(ValueError, match=re.escape(str(path))):
        vdtf.read(path)


def test_pickled_npy_is_refused(tmp_path):
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ValueError, match=r"obj\.npy"):
        vdtf.read(tmp_path / "obj.npy")


# ---------------------------------------------------------------------- raw
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.int16, np.float32])
def test_raw_round_trip(tmp_path, dtype):
    arr = (DATA + 100).astype(dtype)
    arr.astype(np.dtype(dtype).newbyteorder("<")).tofile(tmp_path / "v.raw")
    vol = vdtf.read(tmp_path / "v.raw", shape=arr.shape, dtype=dtype, spacing=SPACING, origin=ORIGIN)
    check(vol, data=arr)
    assert vol.dtype.isnative


def test_raw_big_endian_and_offset(tmp_path):
    path = tmp_path / "v.raw"
    path.write_bytes(b"HEADER!!" + DATA.astype(">i2").tobytes())
    vol = vdtf.read(path, shape=(7, 6, 10), dtype=np.int16, offset=8, byte_order="big")
    check(vol, spacing=(1, 1, 1), origin=(0, 0, 0))


@pytest.mark.parametrize("kwargs, missing", [({"dtype": np.uint8}, "shape"),
                                              ({"shape": (2, 2, 2)}, "dtype"),
                                              ({}, "shape and dtype")])
def test_raw_needs_shape_and_dtype(tmp_path, kwargs, missing):
    path = tmp_path / "v.raw"
    path.write_bytes(bytes(8))
    with pytest.raises(ValueError, match=rf"needs both shape=.*dtype=.*missing {missing}\)"):
        vdtf.read(path, **kwargs)


def test_raw_truncated_names_path_and_sizes(tmp_path):
    path = tmp_path / "short.raw"
    path.write_bytes(bytes(100))
    expected = 4 * 5 * 6 * 2
    msg = (re.escape(str(path)) + rf": shape = \(4, 5, 6\) with dtype int16 needs {expected} "
           r"bytes, but the file holds 100: the data is truncated")
    with pytest.raises(VolumeFileError, match=msg) as info:
        vdtf.read(path, shape=(4, 5, 6), dtype=np.int16)
    assert (info.value.claimed, info.value.available) == (expected, 100)


def test_raw_too_long_and_offset_past_end(tmp_path):
    path = tmp_path / "long.raw"
    path.write_bytes(bytes(9))
    with pytest.raises(VolumeFileError, match=re.escape(str(path)) + ": shape = .* needs 8 "
                                              "bytes, but the file holds 9: the data is longer"):
        vdtf.read(path, shape=(2, 2, 2), dtype=np.uint8)
    with pytest.raises(VolumeFileError, match="holds 0 after offset 20: the data is truncated"):
        vdtf.read(path, shape=(2, 2, 2), dtype=np.uint8, offset=20)


@pytest.mark.parametrize("kwargs, arg", [
    ({"shape": (2, 2), "dtype": np.uint8}, "shape"),
    ({"shape": (2, 2, 0), "dtype": np.uint8}, "shape"),
    ({"shape": (2, 2, 2), "dtype": np.uint8, "offset": -1}, "offset"),
    ({"shape": (2, 2, 2), "dtype": np.uint8, "byte_order": "middle"}, "byte_order"),
    ({"shape": (2, 2, 2), "dtype": np.complex64}, "dtype"),
])
def test_raw_bad_keywords(tmp_path, kwargs, arg):
    path = tmp_path / "v.raw"
    path.write_bytes(bytes(8))
    with pytest.raises(ValueError, match=arg):
        vdtf.read(path, **kwargs)


@pytest.mark.parametrize("kwargs, arg", [
    ({"shape": (2, 2, 2.5), "dtype": np.uint8}, "shape"),   # not integers: a wrong type
    ({"shape": "222", "dtype": np.uint8}, "shape"),
    ({"shape": (2, 2, 2), "dtype": "no-such-dtype"}, "dtype"),
    ({"shape": (2, 2, 2), "dtype": np.uint8, "offset": 1.0}, "offset"),
    ({"shape": (2, 2, 2), "dtype": np.uint8, "byte_order": 0}, "byte_order"),
])
def test_raw_wrong_types(tmp_path, kwargs, arg):
    path = tmp_path / "v.raw"
    path.write_bytes(bytes(8))
    with pytest.raises(TypeError, match=arg):
        vdtf.read(path, **kwargs)


def test_raw_bad_dtype(tmp_path):
    path = tmp_path / "v.raw"
    path.write_bytes(bytes(8))
    with pytest.raises(TypeError, match="dtype"):
        vdtf.read(path, shape=(2, 2, 2), dtype="not-a-dtype")


# ---------------------------------------------------------------------- common behaviour
def test_keywords_override_file(tmp_path):
    np.savez(tmp_path / "z.npz", data=DATA, spacing=np.array([9.0, 9.0, 9.0]))
    vol = vdtf.read(tmp_path / "z.npz", spacing=SPACING, origin=ORIGIN, value_range=(-5, 5))
    check(vol)
    assert vol.value_range == (-5.0, 5.0)
    grid().save(tmp_path / "g.vti")
    vol = vdtf.read(tmp_path / "g.vti", spacing=(1, 1, 1), origin=(0, 0, 0), value_range=(0, 1))
    check(vol, spacing=(1, 1, 1), origin=(0, 0, 0))
    assert vol.value_range == (0.0, 1.0)


def test_bad_override_names_argument(tmp_path):
    np.save(tmp_path / "a.npy", DATA)
    with pytest.raises(ValueError, match="spacing"):
        vdtf.read(tmp_path / "a.npy", spacing=(1, 0, 1))
    with pytest.raises(ValueError, match="value_range"):
        vdtf.read(tmp_path / "a.npy", value_range=(3, 3))


def test_missing_file(tmp_path):
    path = tmp_path / "nothing.vti"
    with pytest.raises(FileNotFoundError, match=re.escape(str(path))):
        vdtf.read(path)


def test_unsupported_suffix_lists_supported(tmp_path):
    path = tmp_path / "v.xyz"
    path.write_text("x")
    with pytest.raises(ValueError, match=r"unsupported file type '\.xyz'.*\.vti.*\.npy.*\.raw"):
        vdtf.read(path)
    assert {".vti", ".vtk", ".nrrd", ".mhd", ".nii", ".npy", ".raw"} <= set(SUPPORTED_SUFFIXES)


def test_a_directory_that_is_not_a_zarr_store_is_rejected(tmp_path):
    # every directory goes to vdtf.chunked.open_zarr, which refuses one without zarr metadata
    folder = tmp_path / "series.dcm"
    folder.mkdir()
    with pytest.raises(ValueError, match=re.escape(str(folder)) + ".*not a zarr store"):
        vdtf.read(folder)


@pytest.mark.parametrize("kwargs, arg", [({"shape": (2, 2, 2)}, "shape"), ({"dtype": "u1"}, "dtype"),
                                         ({"offset": 4}, "offset"), ({"byte_order": "big"}, "byte_order")])
def test_raw_keywords_refused_for_other_formats(tmp_path, kwargs, arg):
    np.save(tmp_path / "a.npy", DATA)
    with pytest.raises(ValueError, match=rf"{arg}=.* applies only to \.raw files"):
        vdtf.read(tmp_path / "a.npy", **kwargs)


def test_scalars_refused_for_npy_and_raw(tmp_path):
    np.save(tmp_path / "a.npy", DATA)
    with pytest.raises(ValueError, match="scalars='x' does not apply"):
        vdtf.read(tmp_path / "a.npy", scalars="x")


def test_path_type_checked():
    with pytest.raises(TypeError, match="path"):
        vdtf.read(42)


def test_uppercase_suffix(tmp_path):
    np.save(tmp_path / "a.npy", DATA)
    (tmp_path / "a.npy").rename(tmp_path / "A.NPY")
    assert vdtf.read(tmp_path / "A.NPY").name == "A"


# ---------------------------------------------------------------------- headers that lie
# Each of these aborted the process (std::bad_alloc inside VTK) or read silently wrong data
# before the headers were checked in Python (issue 27); now each is a VolumeFileError that
# names the file, the field and the sizes, raised before any reader allocates.
def meta(tmp_path, dims, etype="MET_UCHAR", data_file="v.raw", extra=""):
    path = tmp_path / "v.mhd"
    path.write_text(f"ObjectType = Image\nNDims = 3\nDimSize = {dims}\nElementType = {etype}\n"
                    f"{extra}ElementDataFile = {data_file}\n")
    return path


def test_the_issues_huge_mhd_is_refused_by_max_bytes(tmp_path):
    (tmp_path / "v.raw").write_bytes(bytes(1000))
    path = meta(tmp_path, "100000 100000 100000")
    with pytest.raises(VolumeFileError) as info:
        vdtf.read(path)
    err = info.value
    assert err.field == "DimSize" and err.claimed == 10 ** 15 and err.path == str(path)
    # the default limit is the memory this machine has free, and the message says so
    assert "the memory available on this machine" in str(err)
    assert err.available == pytest.approx(vdtf.headers.available_memory(), rel=0.5)


def test_the_issues_short_mhd_is_truncated_not_zeros(tmp_path):
    # 64³ float32 claims 1048576 bytes; the data file has 1000: VTK read it as (64, 64, 64)
    (tmp_path / "v.raw").write_bytes(bytes(1000))
    path = meta(tmp_path, "64 64 64", "MET_FLOAT")
    msg = (re.escape(str(path)) + r": DimSize claims 64 × 64 × 64 voxels of MET_FLOAT \(1048576 "
           r"bytes\), but the data file .*v\.raw holds 1000: the data is truncated")
    with pytest.raises(VolumeFileError, match=msg) as info:
        vdtf.read(path)
    assert (info.value.claimed, info.value.available) == (1048576, 1000)


@pytest.mark.parametrize("dims, words", [
    ("-10 10 10", r"DimSize\[0\] must be in \[1, 2147483647\], got -10"),
    ("0 10 10", r"DimSize\[0\] must be in \[1, 2147483647\], got 0"),
    ("10 10.5 10", r"DimSize\[1\] must be a positive integer size, got '10.5'"),
    ("10 10", r"DimSize must hold 3 sizes, got 2"),
    ("10 10 4294967296", r"DimSize\[2\] must be in .*got 4294967296"),   # wraps to 0 in 32 bits
])
def test_bad_mhd_sizes(tmp_path, dims, words):
    (tmp_path / "v.raw").write_bytes(bytes(1000))
    with pytest.raises(VolumeFileError, match=words):
        vdtf.read(meta(tmp_path, dims))


def test_the_issues_gzip_nrrd_stops_at_the_claim(tmp_path):
    # 2048³ uchar claims 8 GiB; the gzip stream holds 1 MiB: refused from the stream's size
    # (deflate expands a byte to at most 1032) without decompressing anything
    header = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2048 2048 2048\nencoding: gzip\n\n"
    path = tmp_path / "bomb.nrrd"
    path.write_bytes(header.encode() + gzip.compress(bytes(2 ** 20)))
    with pytest.raises(VolumeFileError, match=r"sizes claims 2048 × 2048 × 2048 voxels of uchar "
                                              r"\(8589934592 bytes\).*deflate stream.*truncated"):
        vdtf.read(path, max_bytes=2 ** 34)


def test_a_gzip_stream_is_decompressed_in_bounded_chunks(tmp_path):
    # 32³ claimed (32768 bytes), the stream expands to 64 MiB: the check stops after
    # 32769 bytes (the claim and one more), so it is quick and takes no memory
    header = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 32 32 32\nencoding: gzip\n\n"
    path = tmp_path / "bomb.nrrd"
    path.write_bytes(header.encode() + gzip.compress(bytes(64 * 2 ** 20)))
    with pytest.raises(VolumeFileError, match="expands to more: the data is longer"):
        vdtf.read(path)
    # and a stream shorter than its claim is truncated, not zero-padded
    # (incompressible bytes, so the stream is long enough to be decompressed)
    path.write_bytes(header.encode() + gzip.compress(np.random.default_rng(0).bytes(1000)))
    with pytest.raises(VolumeFileError, match=r"expands to 1000: the data is truncated"):
        vdtf.read(path)


@pytest.mark.parametrize("suffix, body", [
    (".nhdr", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 5000 5000 5000\nencoding: raw\n"
              "data file: v.raw\n"),
    (".vti", '<VTKFile type="ImageData" version="0.1"><ImageData WholeExtent="0 99999 0 99999 '
             '0 99999" Origin="0 0 0" Spacing="1 1 1"><Piece Extent="0 99999 0 99999 0 99999">'
             '<PointData><DataArray type="UInt8" Name="s" format="ascii">1 2 3</DataArray>'
             '</PointData></Piece></ImageData></VTKFile>\n'),
])
def test_the_issues_huge_headers_are_refused(tmp_path, suffix, body):
    (tmp_path / "v.raw").write_bytes(bytes(1000))
    path = tmp_path / f"v{suffix}"
    path.write_text(body)
    with pytest.raises(VolumeFileError, match=re.escape(str(path)) + r": (sizes|WholeExtent) "
                                              r"claims .*more than max_bytes="):
        vdtf.read(path)


def test_the_issues_huge_nifti_is_refused(tmp_path):
    # a valid NIfTI-1 header (written by VTK) whose dim says 30000³
    path = tmp_path / "v.nii"
    grid().save(path)
    raw = bytearray(path.read_bytes())
    raw[40:48] = np.array([3, 30000, 30000, 30000], dtype="<i2").tobytes()
    path.write_bytes(bytes(raw))
    with pytest.raises(VolumeFileError, match=r"dim claims 30000 × 30000 × 30000 voxels of int16"):
        vdtf.read(path)
    # within max_bytes it is the data that is short
    with pytest.raises(VolumeFileError, match=r"dim claims .*54000000000000 bytes\), but v\.nii "
                                              r"after vox_offset 352 holds 840: the data is "
                                              r"truncated"):
        vdtf.read(path, max_bytes=2 ** 60)


def test_max_bytes_refuses_a_big_file_before_reading_it(tmp_path):
    np.save(tmp_path / "a.npy", DATA)                       # 840 bytes of int16
    with pytest.raises(VolumeFileError, match=r"shape claims 7 × 6 × 10 values of int16, 840 "
                                              r"bytes, more than max_bytes=839 \(839 bytes\)"):
        vdtf.read(tmp_path / "a.npy", max_bytes=839)
    check(vdtf.read(tmp_path / "a.npy", max_bytes=840), spacing=(1, 1, 1), origin=(0, 0, 0))
    DATA.astype("<i2").tofile(tmp_path / "v.raw")
    with pytest.raises(VolumeFileError, match="shape claims 7 × 6 × 10 voxels of int16, 840"):
        vdtf.read(tmp_path / "v.raw", shape=DATA.shape, dtype=np.int16, max_bytes=100)
    with pytest.raises(TypeError, match="max_bytes"):
        vdtf.read(tmp_path / "a.npy", max_bytes=1.5)
    with pytest.raises(ValueError, match="max_bytes"):
        vdtf.read(tmp_path / "a.npy", max_bytes=-1)


def test_volume_file_error_is_a_value_error_that_pickles():
    err = VolumeFileError("a.mhd", "DimSize", "claims 10 bytes, the file holds 5", claimed=10,
                          available=5)
    assert isinstance(err, ValueError)
    back = pickle.loads(pickle.dumps(err))
    assert (str(back), back.field, back.claimed, back.available) == \
        (str(err), "DimSize", 10, 5)


# ---------------------------------------------------------------------- data files named by headers
def test_data_files_are_found_next_to_the_header_not_the_working_directory(tmp_path, monkeypatch):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "v.mhd").write_text(META_HEADER.format("data/v.bin"))
    (tmp_path / "sub" / "data").mkdir()
    DATA.astype("<i2").tofile(tmp_path / "sub" / "data" / "v.bin")
    (tmp_path / "sub" / "v.nhdr").write_text(
        "NRRD0004\ntype: short\ndimension: 3\nsizes: 10 6 7\nendian: little\nencoding: raw\n"
        "data file: data/v.bin\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    check(vdtf.read(tmp_path / "sub" / "v.mhd"))
    check(vdtf.read(tmp_path / "sub" / "v.nhdr"), spacing=(1, 1, 1), origin=(0, 0, 0))


@pytest.mark.parametrize("suffix, header, field", [
    (".mhd", META_HEADER.format("gone.raw"), "ElementDataFile"),
    (".nhdr", "NRRD0004\ntype: short\ndimension: 3\nsizes: 10 6 7\nendian: little\n"
              "encoding: raw\ndata file: gone.raw\n", "data file"),
])
def test_a_missing_data_file_is_named(tmp_path, suffix, header, field):
    path = tmp_path / f"v{suffix}"
    path.write_text(header)
    with pytest.raises(VolumeFileError, match=rf"{field} names the data file 'gone\.raw', which "
                                              rf"does not exist \(looked for .*gone\.raw\)"):
        vdtf.read(path)


@pytest.mark.parametrize("suffix, header", [
    (".mhd", META_HEADER.format("LIST\nslice0.raw\nslice1.raw")),
    (".mhd", META_HEADER.format("slice%03d.raw 0 6 1")),
    (".nhdr", "NRRD0004\ntype: short\ndimension: 3\nsizes: 10 6 7\nendian: little\n"
              "encoding: raw\ndata file: LIST\nslice0.raw\n"),
    (".nhdr", "NRRD0004\ntype: short\ndimension: 3\nsizes: 10 6 7\nendian: little\n"
              "encoding: raw\ndata file: slice%03d.raw 0 6 1 2\n"),
])
def test_lists_of_data_files_are_refused_clearly(tmp_path, suffix, header):
    path = tmp_path / f"v{suffix}"
    path.write_text(header)
    with pytest.raises(VolumeFileError, match=r"(ElementDataFile|data file) = .* is not "
                                              r"supported; join"):
        vdtf.read(path)


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs named pipes (os.mkfifo)")
def test_a_data_file_that_is_not_a_regular_file_is_refused(tmp_path):
    os.mkfifo(tmp_path / "pipe.raw")            # reading it would block for ever
    path = meta(tmp_path, "4 4 4", data_file="pipe.raw")
    with pytest.raises(VolumeFileError, match="pipe.raw, which is not a regular file"):
        vdtf.read(path)
    os.mkfifo(tmp_path / "pipe.npy")
    with pytest.raises(ValueError, match="is not a regular file"):
        vdtf.read(tmp_path / "pipe.npy")


# ---------------------------------------------------------------------- what VTK misreads
@pytest.mark.parametrize("suffix, body, words", [
    # VTK's MetaImage reader reads MET_LONG into int64 from 4-byte data and corrupts its heap
    # on MET_LONG_LONG
    (".mha", META_HEADER.replace("MET_SHORT", "MET_LONG_LONG").format("LOCAL"),
     "ElementType MET_LONG_LONG is not read correctly"),
    # VTK's NRRD reader takes text encodings as raw bytes and ignores the byte order of gzip data
    (".nrrd", "NRRD0004\ntype: short\ndimension: 3\nsizes: 10 6 7\nendian: little\n"
              "encoding: ascii\n\n1 2 3", "encoding 'ascii' is not supported"),
    (".nrrd", "NRRD0004\ntype: short\ndimension: 3\nsizes: 10 6 7\nendian: big\n"
              "encoding: gzip\n\n", "endian big with encoding gzip is not supported"),
    (".nrrd", "NRRD0004\ntype: short\ndimension: 3\nsizes: 10 6 7\nendian: little\n"
              "encoding: raw\nbyte skip: 4\n\n", "byte skip = 4 is not supported"),
    (".nrrd", "NRRD0004\ntype: short\ndimension: 3\nsizes: 10 6 7\nencoding: raw\n\n",
     "endian must be little or big for short data"),
])
def test_files_vtk_would_misread_are_refused(tmp_path, suffix, body, words):
    path = tmp_path / f"v{suffix}"
    path.write_bytes(body.encode() + DATA.astype("<i8").tobytes())
    with pytest.raises(VolumeFileError, match=words):
        vdtf.read(path)


def test_compressed_metaimage_is_checked_and_read(tmp_path):
    packed = zlib.compress(DATA.astype("<i2").tobytes())
    header = META_HEADER.replace("ElementDataFile", f"CompressedData = True\nCompressedDataSize = "
                                                    f"{len(packed)}\nElementDataFile")
    path = tmp_path / "v.mha"
    path.write_bytes(header.format("LOCAL").encode() + packed)
    check(vdtf.read(path))
    short = zlib.compress(DATA.astype("<i2").tobytes()[:500])
    path.write_bytes(header.replace(str(len(packed)), str(len(short))).format("LOCAL").encode()
                     + short)
    with pytest.raises(VolumeFileError, match=r"DimSize claims .*\(840 bytes\), but the "
                                              r"compressed data in .* expands to 500"):
        vdtf.read(path)


@pytest.mark.parametrize("mode, compressor", [("ascii", None)] + [
    (m, c) for m in ("binary", "appended-raw", "appended-base64") for c in (None, "ZLib", "LZMA")])
def test_vti_data_shorter_than_its_extent_is_refused(tmp_path, mode, compressor):
    # a valid file from VTK's writer, its extent then widened by one slice: the arrays are a
    # slice short, whatever their encoding
    from vtkmodules.vtkIOXML import vtkXMLImageDataWriter

    w = vtkXMLImageDataWriter()
    w.SetInputData(grid())
    path = tmp_path / "v.vti"
    w.SetFileName(str(path))
    {"ascii": w.SetDataModeToAscii, "binary": w.SetDataModeToBinary}.get(
        mode, w.SetDataModeToAppended)()
    w.SetEncodeAppendedData(mode == "appended-base64")
    w.SetCompressorTypeToNone() if compressor is None else \
        getattr(w, f"SetCompressorTypeTo{compressor}")()
    w.Write()
    check(vdtf.read(path))
    raw = path.read_bytes()
    assert raw.count(b'Extent="0 9 0 5 0 6"') == 2
    path.write_bytes(raw.replace(b'Extent="0 9 0 5 0 6"', b'Extent="0 9 0 5 0 7"'))
    with pytest.raises(VolumeFileError, match=r"DataArray 'density' (claims 480 values of Int16"
                                              r".*truncated|holds a 840-byte block, but 480 "
                                              r"values of Int16 need 960 bytes|has compressed "
                                              r"blocks of 840 bytes in all, but 480 values)"):
        vdtf.read(path)


# ---------------------------------------------------------------------- zarr stores
def test_zarr_stores_go_to_open_zarr(tmp_path):
    zarr = pytest.importorskip("zarr")
    pytest.importorskip("vdtf.chunked")
    store = tmp_path / "scan.ome.zarr"
    z = zarr.open_array(str(store), mode="w", shape=DATA.shape, chunks=(4, 6, 10),
                        dtype=DATA.dtype)
    z[:] = DATA
    vol = vdtf.read(store, value_range=(-100, 400))
    assert vol.name == "scan" and vol.shape == DATA.shape and vol.value_range == (-100, 400)
    np.testing.assert_array_equal(np.asarray(vol.data), DATA)
    with pytest.raises(ValueError, match=r"shape=\(2, 2, 2\) does not apply to a zarr store"):
        vdtf.read(store, shape=(2, 2, 2))
    np.save(tmp_path / "a.npy", DATA)
    with pytest.raises(ValueError, match="level=1 applies only to zarr stores"):
        vdtf.read(tmp_path / "a.npy", level=1)
    assert ".zarr" in SUPPORTED_SUFFIXES


@pytest.mark.parametrize("chunk", [1, 3, 7, 64])
def test_the_checks_do_not_depend_on_the_chunk_size(tmp_path, monkeypatch, chunk):
    # the checks read files a chunk at a time (1 MiB); a token, a base64 quantum, a compressed
    # block or a tag that spans two chunks must count once: with tiny chunks every boundary
    # falls inside one
    from vtkmodules.vtkIOXML import vtkXMLImageDataWriter

    files = []
    for mode, encode, compressor in (("Ascii", False, None), ("Binary", False, "ZLib"),
                                     ("Appended", True, "LZMA"), ("Appended", False, "ZLib"),
                                     ("Binary", False, None)):
        w = vtkXMLImageDataWriter()
        w.SetInputData(grid())
        path = tmp_path / f"{mode}{encode}{compressor}.vti"
        w.SetFileName(str(path))
        getattr(w, f"SetDataModeTo{mode}")()
        w.SetEncodeAppendedData(encode)
        w.SetCompressorTypeToNone() if compressor is None else \
            getattr(w, f"SetCompressorTypeTo{compressor}")()
        w.SetBlockSize(64)                               # several blocks per array
        w.Write()
        files.append((path, ORIGIN))
    grid().save(tmp_path / "ascii.vtk", binary=False)
    files.append((tmp_path / "ascii.vtk", ORIGIN))
    text = " ".join(map(str, DATA.ravel())).encode()
    (tmp_path / "text.mha").write_bytes(META_HEADER.replace("BinaryData = True", "BinaryData = "
                                                            "False").format("LOCAL").encode()
                                        + text)
    files.append((tmp_path / "text.mha", ORIGIN))
    (tmp_path / "gz.nrrd").write_bytes(b"NRRD0004\ntype: short\ndimension: 3\nsizes: 10 6 7\n"
                                       b"endian: little\nencoding: gzip\n\n"
                                       + gzip.compress(DATA.astype("<i2").tobytes()))
    files.append((tmp_path / "gz.nrrd", (0, 0, 0)))
    monkeypatch.setattr(vdtf.headers, "_CHUNK", chunk)
    for path, origin in files:
        spacing = (1, 1, 1) if path.suffix == ".nrrd" else SPACING
        check(vdtf.read(path), spacing=spacing, origin=origin)
