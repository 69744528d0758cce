"""Tests for vdtf.Volume: storage, validation, geometry, normalization and binning, pyvista."""

import re

import numpy as np
import pytest
import pyvista as pv
from hypothesis import given, strategies as st

import vdtf
import vdtf.volume
from vdtf import Volume


def ramp(shape=(3, 4, 5), dtype=np.float32):
    return np.arange(np.prod(shape)).reshape(shape).astype(dtype)


# ---------------------------------------------------------------------- storage and dtype
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.int16, np.int32, np.float32, np.float64])
def test_keeps_dtype_and_does_not_copy(dtype):
    arr = ramp(dtype=dtype)
    vol = Volume(arr)
    assert vol.dtype == np.dtype(dtype)
    assert vol.data is arr  # C-contiguous native input is used as is
    assert np.shares_memory(vol.data, arr)
    assert vol.nbytes == arr.nbytes


def test_non_contiguous_input_becomes_c_contiguous_with_same_values():
    base = ramp((5, 4, 3), np.uint16)
    arr = base.transpose(2, 1, 0)  # shape (3, 4, 5), not C-contiguous
    vol = Volume(arr)
    assert vol.data.flags.c_contiguous
    assert vol.dtype == np.uint16
    np.testing.assert_array_equal(vol.data, arr)


def test_bool_becomes_uint8_view():
    arr = np.zeros((2, 3, 4), dtype=bool)
    arr[1, 2, 3] = True
    vol = Volume(arr)
    assert vol.dtype == np.uint8
    assert np.shares_memory(vol.data, arr)
    assert vol.data[1, 2, 3] == 1 and vol.data.sum() == 1


def test_float16_becomes_float32():
    vol = Volume(ramp(dtype=np.float16))
    assert vol.dtype == np.float32
    np.testing.assert_array_equal(vol.data, ramp(dtype=np.float32))


def test_big_endian_becomes_native_with_same_values():
    arr = ramp(dtype=">i2")
    vol = Volume(arr)
    assert vol.dtype.isnative and vol.dtype == np.int16
    np.testing.assert_array_equal(vol.data, ramp(dtype=np.int16))


def test_big_endian_float16_becomes_native_float32():
    # float16 of either byte order: no renderer holds half floats
    vol = Volume(ramp(dtype=">f2"))
    assert vol.dtype == np.float32 and vol.dtype.isnative
    np.testing.assert_array_equal(vol.data, ramp(dtype=np.float32))


@pytest.mark.parametrize("dtype, expected", [
    (bool, np.uint8), (np.float16, np.float32), (">f2", np.float32), (np.longdouble, np.float64),
    (">i2", np.int16), ("<u4", np.uint32), (np.float32, np.float32), (np.int8, np.int8)])
def test_volume_dtype_names_what_a_volume_holds(dtype, expected):
    out = vdtf.volume.volume_dtype(dtype)
    assert out == np.dtype(expected) and out.isnative
    # the same conversion as the constructor's
    assert Volume(np.ones((2, 2, 2), dtype=dtype)).dtype == out


@pytest.mark.parametrize("dtype, what", [(np.complex64, "complex"), ("U3", "string"),
                                         ("M8[s]", "datetime"),
                                         pytest.param("T", "string", marks=pytest.mark.skipif(
                                             np.lib.NumpyVersion(np.__version__) < "2.0.0",
                                             reason="StringDType is new in numpy 2"))])
def test_volume_dtype_refuses_non_real_dtypes(dtype, what):
    with pytest.raises(TypeError, match=f"data must hold real numbers.*\\({what}\\)"):
        vdtf.volume.volume_dtype(dtype)


def test_nested_lists_are_accepted():
    vol = Volume([[[0, 1], [2, 3]], [[4, 5], [6, 7]]])
    assert vol.shape == (2, 2, 2)
    assert vol.value_range == (0.0, 7.0)


@pytest.mark.parametrize("shape", [(4, 4), (2, 2, 2, 2), (8,)])
def test_rejects_wrong_ndim(shape):
    with pytest.raises(ValueError, match=r"data must be a 3-D array .*\[z, y, x\]"):
        Volume(np.zeros(shape))


@pytest.mark.parametrize("shape", [(1, 4, 4), (4, 1, 4), (4, 4, 1)])
def test_rejects_axis_with_one_voxel(shape):
    with pytest.raises(ValueError, match="at least 2 voxels per axis"):
        Volume(np.zeros(shape))


def test_rejects_empty():
    with pytest.raises(ValueError, match="data is empty"):
        Volume(np.zeros((0, 4, 4)))


@pytest.mark.parametrize("arr, what", [
    (np.zeros((2, 2, 2), dtype=complex), "complex"),
    (np.full((2, 2, 2), None, dtype=object), "object"),
    (np.full((2, 2, 2), "a"), "string"),
])
def test_rejects_non_real_dtypes(arr, what):
    with pytest.raises(TypeError, match=f"data must hold real numbers.*{what}"):
        Volume(arr)


@pytest.mark.parametrize("fill", [np.nan, np.inf, -np.inf])
def test_rejects_volume_without_finite_value(fill):
    arr = np.full((2, 3, 4), fill, dtype=np.float32)
    with pytest.raises(ValueError, match="data has no finite value"):
        Volume(arr)


def test_rejects_mixed_nan_and_inf_without_finite_value():
    arr = np.full((2, 3, 4), np.nan)
    arr[0, 0, 0] = np.inf
    arr[1, 1, 1] = -np.inf
    with pytest.raises(ValueError, match="no finite value"):
        Volume(arr)


# ---------------------------------------------------------------------- spacing, origin
def test_spacing_and_origin_are_readonly_float64_xyz():
    vol = Volume(ramp(), spacing=(1, 2, 3), origin=(-1, 0, 5))
    for vec, expected in ((vol.spacing, [1, 2, 3]), (vol.origin, [-1, 0, 5])):
        assert vec.dtype == np.float64 and vec.shape == (3,)
        np.testing.assert_array_equal(vec, expected)
        with pytest.raises(ValueError):
            vec[0] = 9.0  # read-only


@pytest.mark.parametrize("spacing", [(1, 1), (1, 1, 1, 1), (0, 1, 1), (1, -2, 1), (1, 1, np.nan),
                                     (1, np.inf, 1)])
def test_rejects_bad_spacing(spacing):
    with pytest.raises(ValueError, match="spacing"):
        Volume(ramp(), spacing=spacing)


def test_rejects_non_numeric_spacing():
    with pytest.raises(TypeError, match="spacing"):
        Volume(ramp(), spacing=("a", "b", "c"))


@pytest.mark.parametrize("origin", [(0, 0), (0, 0, 0, 0), (np.nan, 0, 0), (0, 0, -np.inf)])
def test_rejects_bad_origin(origin):
    with pytest.raises(ValueError, match="origin"):
        Volume(ramp(), origin=origin)


def test_negative_origin_is_fine_and_spacing_is_settable():
    vol = Volume(ramp())
    vol.spacing = (0.5, 0.5, 2)
    vol.origin = (-3, -2, -1)
    np.testing.assert_array_equal(vol.spacing, [0.5, 0.5, 2])
    with pytest.raises(ValueError, match="spacing"):
        vol.spacing = (0.5, 0, 1)


# ---------------------------------------------------------------------- geometry
def test_geometry_of_anisotropic_volume():
    # shape (nz, ny, nx) = (3, 4, 5): dims (5, 4, 3); box = origin + (dims - 1) * spacing
    vol = Volume(ramp((3, 4, 5)), spacing=(0.5, 2.0, 3.0), origin=(1.0, -1.0, 10.0))
    assert vol.shape == (3, 4, 5)
    assert vol.dims == (5, 4, 3)
    assert all(isinstance(n, int) for n in vol.dims + vol.shape)
    lo, hi = vol.bounds
    np.testing.assert_array_equal(lo, [1.0, -1.0, 10.0])
    np.testing.assert_array_equal(hi, [1.0 + 4 * 0.5, -1.0 + 3 * 2.0, 10.0 + 2 * 3.0])
    np.testing.assert_array_equal(vol.extent, [2.0, 6.0, 6.0])
    np.testing.assert_array_equal(vol.center, [2.0, 2.0, 13.0])
    assert vol.diagonal == pytest.approx(np.sqrt(4 + 36 + 36))
    assert vol.opacity_unit == 0.5


def test_index_world_round_trip():
    vol = Volume(ramp(), spacing=(0.5, 2, 3), origin=(1, 2, 3))
    ijk = np.array([[0, 0, 0], [4, 3, 2], [1.5, 0.25, 1]])
    xyz = vol.index_to_world(ijk)
    np.testing.assert_allclose(xyz[1], vol.bounds[1])
    np.testing.assert_allclose(vol.world_to_index(xyz), ijk)


# ---------------------------------------------------------------------- value range
def test_default_value_range_is_data_min_max():
    arr = ramp(dtype=np.int16) - 7
    vol = Volume(arr)
    assert vol.value_range == (-7.0, 52.0)
    assert all(type(v) is float for v in vol.value_range)


def test_default_value_range_ignores_nan_and_inf():
    arr = ramp(dtype=np.float32)
    arr[0, 0, 0] = np.nan
    arr[0, 0, 1] = np.inf
    arr[2, 3, 4] = -np.inf
    vol = Volume(arr)
    assert vol.value_range == (2.0, 58.0)
    assert vol.has_nonfinite and vol.has_nan and vol.has_inf


def test_scan_across_chunks(monkeypatch):
    # tiny chunks: the min, max and non-finite flags must combine across slabs
    monkeypatch.setattr(vdtf.volume, "_CHUNK_VOXELS", 7)
    arr = np.full((6, 3, 4), 5.0)
    arr[0] = np.nan  # first slab has no finite value at all
    arr[3, 1, 1] = -2.0
    arr[5, 2, 3] = 9.0
    arr[4, 0, 0] = np.inf
    vol = Volume(arr)
    assert vol.value_range == (-2.0, 9.0)
    assert vol.has_nan and vol.has_inf


def test_has_nonfinite_false_for_integer_and_finite_float():
    assert not Volume(ramp(dtype=np.uint8)).has_nonfinite
    assert not Volume(ramp(dtype=np.float64)).has_nonfinite


def test_explicit_and_settable_value_range():
    vol = Volume(ramp(), value_range=(10, 20))
    assert vol.value_range == (10.0, 20.0)
    vol.value_range = (-1, 1.5)
    assert vol.value_range == (-1.0, 1.5)
    vol.value_range = None  # back to the data range
    assert vol.value_range == (0.0, 59.0) == vol.data_range


@pytest.mark.parametrize("bad, error", [
    ((5, 5), ValueError), ((6, 5), ValueError), ((0, np.nan), ValueError),
    ((-np.inf, 1), ValueError), ((0, np.inf), ValueError), ((1,), ValueError),
    ((1, 2, 3), ValueError), (3.0, ValueError), ((-1e308, 1e308), ValueError),
    # not numbers at all: a wrong type (vdtf.validation's policy)
    ("ab", TypeError), ((0, np.complex64(1)), TypeError), (None, None), ((0, "1"), TypeError)])
def test_rejects_bad_value_range(bad, error):
    if error is None:                      # None means "the data range"
        assert Volume(ramp(), value_range=bad).value_range == (0.0, 59.0)
        return
    with pytest.raises(error, match="value_range"):
        Volume(ramp(), value_range=bad)
    vol = Volume(ramp())
    with pytest.raises(error, match="value_range"):
        vol.value_range = bad


@pytest.mark.parametrize("c, h", [(0.0, 1.0), (200.0, 1.0), (-3.0, 1.0), (5e7, 5e7 * 2.0**-20),
                                  (-5e7, 5e7 * 2.0**-20)])
def test_constant_volume_range_and_bins(c, h):
    # a constant volume gets (c, c + h), h = max(1, |c| 2**-20): everything in bin 0
    vol = Volume(np.full((3, 3, 3), c))
    assert vol.value_range == (c, c + h)
    assert np.all(vol.normalize(vol.data) == 0.0)
    assert np.all(vol.bin_index(vol.data, 256) == 0)
    hist = vol.data_histogram(16)
    assert hist[0] == 27 and hist[1:].sum() == 0


def test_constant_uint8_volume_bins_to_zero():
    vol = Volume(np.full((2, 2, 2), 255, dtype=np.uint8))
    assert vol.value_range == (255.0, 256.0)
    assert vol.data_histogram(4).tolist() == [8.0, 0.0, 0.0, 0.0]


# ---------------------------------------------------------------------- normalize, bins
def test_normalize_formula_clip_and_nonfinite():
    vol = Volume(ramp(), value_range=(10, 30))
    v = np.array([10, 15, 30, -100, 100, np.nan, np.inf, -np.inf])
    out = vol.normalize(v)
    assert out.dtype == np.float64
    np.testing.assert_array_equal(out[:5], [0.0, 0.25, 1.0, 0.0, 1.0])
    assert np.isnan(out[5])
    assert out[6] == 1.0 and out[7] == 0.0


def test_normalize_scalar_and_shape():
    vol = Volume(ramp(), value_range=(0, 4))
    assert vol.normalize(1) == 0.25
    assert vol.normalize(np.zeros((2, 3))).shape == (2, 3)


def test_bin_index_formula_edges_and_nonfinite():
    # b = min(floor(v' N), N - 1); v' = (v - lo)/(hi - lo); NaN -> -1
    vol = Volume(ramp(), value_range=(0, 8))
    v = np.array([0, 0.999, 1, 2, 7.99, 8, 9, -1, np.nan, np.inf, -np.inf])
    b = vol.bin_index(v, bins=8)
    assert b.dtype == np.int64
    assert b.tolist() == [0, 0, 1, 2, 7, 7, 7, 0, -1, 7, 0]
    assert vol.bin_index(4.5, 8) == 4


def test_bin_index_matches_formula_on_random_values():
    rng = np.random.default_rng(3)
    vol = Volume(ramp(), value_range=(-2.5, 7.25))
    v = rng.uniform(-5, 10, 1000)
    n = 37
    expected = np.minimum(np.floor(np.clip((v + 2.5) * n / 9.75, 0, n)), n - 1).astype(int)
    np.testing.assert_array_equal(vol.bin_index(v, n), expected)


def test_bin_index_matches_the_reference_binning_on_integer_data():
    # uint8 data 0..200 with value_range (0, 200) and 100 bins: every even value lies exactly on
    # a bin edge. The reference bins a sample as min(floor(clip((v - lo)·N/(hi - lo), 0, N)),
    # N - 1), multiplying first so that an edge value stays on the edge and goes to the bin
    # above (v / 2 here); bin_index must agree bin for bin.
    data = np.arange(201, dtype=np.uint8)
    vol = Volume(np.zeros((2, 2, 2), np.uint8), value_range=(0, 200))
    v = data.astype(np.float64)
    lo, hi, n = 0.0, 200.0, 100
    expected = np.minimum(np.floor(np.clip((v - lo) * n / (hi - lo), 0, n)), n - 1)
    b = vol.bin_index(data, n)
    np.testing.assert_array_equal(b, expected.astype(np.int64))
    np.testing.assert_array_equal(b[:200:2], np.arange(100))   # edge values: the upper bin
    assert b[200] == n - 1


@pytest.mark.parametrize("bins, error", [
    (1, ValueError), (0, ValueError), (-4, ValueError), (65537, ValueError),
    (70000, ValueError),                    # one limit for every bin count: [2, 65536]
    (2.5, TypeError), ("8", TypeError), (True, TypeError), (None, TypeError)])
def test_bin_index_rejects_bad_bins(bins, error):
    vol = Volume(ramp())
    with pytest.raises(error, match="bins"):
        vol.bin_index([1.0], bins)
    with pytest.raises(error, match="bins"):
        vol.data_histogram(bins)


def test_bin_index_accepts_numpy_integer_bins():
    assert Volume(ramp()).bin_index([59.0], np.int32(4)).tolist() == [3]


@pytest.mark.parametrize("dtype", [np.uint8, np.int8, np.uint16, np.int16, np.int32, np.float32])
def test_data_histogram_counts_match_bin_index(dtype, monkeypatch):
    monkeypatch.setattr(vdtf.volume, "_CHUNK_VOXELS", 50)  # several slabs
    rng = np.random.default_rng(0)
    info = np.iinfo(dtype) if np.dtype(dtype).kind in "ui" else None
    lo, hi = (int(info.min), int(info.max)) if info else (-100, 100)
    arr = rng.integers(lo, hi, size=(7, 6, 5), endpoint=True).astype(dtype)
    vol = Volume(arr, value_range=(lo / 2, hi / 2))  # values beyond the range land in the end bins
    hist = vol.data_histogram(10)
    expected = np.bincount(vol.bin_index(arr.ravel(), 10), minlength=10)
    assert hist.dtype == np.float64 and hist.shape == (10,)
    np.testing.assert_array_equal(hist, expected)
    assert hist.sum() == arr.size


def test_data_histogram_skips_nan_and_puts_inf_at_the_ends():
    arr = np.array([0.0, 0.5, 1.0, np.nan, np.inf, -np.inf, 0.25, 0.75]).reshape(2, 2, 2)
    vol = Volume(arr)
    # bins of 4 over [0, 1]: 0 -> 0, 0.25 -> 1, 0.5 -> 2, 0.75 -> 3, 1 -> 3; +inf -> 3, -inf -> 0
    assert vol.data_histogram(4).tolist() == [2.0, 1.0, 1.0, 3.0]


def test_sampling_data_replaces_inf_and_keeps_nan():
    arr = np.array([0.0, 2.0, np.inf, -np.inf, np.nan, 1.0, 1.0, 1.0], dtype=np.float32).reshape(2, 2, 2)
    vol = Volume(arr, value_range=(-1.0, 5.0))
    s = vol.sampling_data()
    assert s.dtype == np.float32
    flat = s.ravel()
    assert flat[2] == 5.0 and flat[3] == -1.0 and np.isnan(flat[4])
    assert flat[1] == 2.0
    assert np.isinf(arr).sum() == 2  # the volume's own data is untouched
    finite = Volume(ramp())
    assert finite.sampling_data() is finite.data
    assert finite.sampling_data(np.float64).dtype == np.float64


# ---------------------------------------------------------------------- misc
def test_repr_and_name_and_metadata():
    meta = {"a": 1}
    vol = Volume(ramp(dtype=np.uint8), spacing=(1, 2, 0.5), name="ramp", metadata=meta)
    r = repr(vol)
    for part in ("shape=(3, 4, 5)", "dtype=uint8", "spacing=(1, 2, 0.5)", "value_range=(0, 59)",
                 "name='ramp'"):
        assert part in r
    assert vol.metadata == meta and vol.metadata is not meta
    assert Volume(ramp()).metadata == {}
    with pytest.raises(TypeError, match="metadata"):
        Volume(ramp(), metadata=[1])
    with pytest.raises(TypeError, match="name"):
        Volume(ramp(), name=3)


def test_volume_is_exposed_at_top_level():
    assert vdtf.Volume is vdtf.volume.Volume


# ---------------------------------------------------------------------- pyvista
def distinct_20x30x40():
    # nx = 20, ny = 30, nz = 40: data.shape == (40, 30, 20), all voxels different
    return np.arange(20 * 30 * 40, dtype=np.float32).reshape(40, 30, 20) * 0.5 + 1.0


def test_to_pyvista_axis_order():
    data = distinct_20x30x40()
    spacing, origin = (0.5, 2.0, 3.0), (1.0, -2.0, 4.0)
    vol = Volume(data, spacing=spacing, origin=origin)
    grid = vol.to_pyvista()
    assert isinstance(grid, pv.ImageData)
    assert grid.dimensions == (20, 30, 40)
    np.testing.assert_allclose(grid.spacing, spacing)
    np.testing.assert_allclose(grid.origin, origin)
    values = np.asarray(grid.point_data["values"])
    points = np.asarray(grid.points)
    nx, ny = 20, 30
    for i, j, k in [(0, 0, 0), (19, 0, 0), (0, 29, 0), (0, 0, 39), (3, 7, 11), (19, 29, 39)]:
        flat = i + nx * (j + ny * k)  # VTK point order, x fastest
        assert values[flat] == data[k, j, i]
        np.testing.assert_allclose(points[flat], np.array(origin) + np.array([i, j, k]) * spacing)
        np.testing.assert_allclose(vol.index_to_world([i, j, k]), points[flat])
    np.testing.assert_allclose(grid.bounds, [b for pair in zip(*vol.bounds) for b in pair])


def test_from_pyvista_axis_order_and_round_trip():
    data = distinct_20x30x40()
    grid = pv.ImageData(dimensions=(20, 30, 40), spacing=(0.5, 2.0, 3.0), origin=(1.0, -2.0, 4.0))
    grid.point_data["f"] = data.ravel()  # C ravel of [z, y, x] is x fastest
    vol = Volume.from_pyvista(grid)
    assert vol.shape == (40, 30, 20) and vol.dims == (20, 30, 40)
    assert vol.name == "f"
    flat = np.asarray(grid.point_data["f"])
    i, j, k = 5, 17, 33
    assert vol.data[k, j, i] == flat[i + 20 * (j + 30 * k)]
    np.testing.assert_array_equal(vol.data, data)
    np.testing.assert_array_equal(vol.spacing, [0.5, 2.0, 3.0])
    np.testing.assert_array_equal(vol.origin, [1.0, -2.0, 4.0])
    back = Volume.from_pyvista(vol.to_pyvista(name="g"))
    np.testing.assert_array_equal(back.data, data)
    assert back.dtype == np.float32 and back.name == "g"
    np.testing.assert_array_equal(back.spacing, vol.spacing)
    np.testing.assert_array_equal(back.origin, vol.origin)


@pytest.mark.parametrize("dtype", [np.uint8, np.int16, np.float64])
def test_pyvista_round_trip_keeps_dtype(dtype):
    vol = Volume(ramp((3, 4, 5), dtype))
    back = Volume.from_pyvista(vol.to_pyvista())
    assert back.dtype == np.dtype(dtype)
    np.testing.assert_array_equal(back.data, vol.data)


def test_from_pyvista_picks_scalars_not_vectors():
    grid = pv.ImageData(dimensions=(3, 4, 5))
    grid.point_data["vectors"] = np.ones((60, 3))
    grid.point_data["speed"] = np.arange(60.0)
    grid.point_data.active_scalars_name = "vectors"
    vol = Volume.from_pyvista(grid)
    assert vol.name == "speed"
    assert vol.data[4, 3, 2] == 59.0


def test_from_pyvista_prefers_active_one_component_scalars():
    grid = pv.ImageData(dimensions=(3, 4, 5))
    grid.point_data["a"] = np.zeros(60)
    grid.point_data["b"] = np.arange(60.0)
    grid.point_data.active_scalars_name = "b"
    assert Volume.from_pyvista(grid).name == "b"
    assert Volume.from_pyvista(grid, scalars="a").name == "a"


def test_from_pyvista_multicomponent_errors():
    grid = pv.ImageData(dimensions=(3, 4, 5))
    grid.point_data["vectors"] = np.ones((60, 3))
    with pytest.raises(ValueError, match=r"multi-component.*scalars="):
        Volume.from_pyvista(grid)
    with pytest.raises(ValueError, match=r"scalars='vectors' has 3 components"):
        Volume.from_pyvista(grid, scalars="vectors")
    with pytest.raises(ValueError, match=r"scalars='nope' is not a point array"):
        Volume.from_pyvista(grid, scalars="nope")


def test_from_pyvista_cell_data_fallback():
    # cell values sit at cell centres: dims - 1 voxels, origin shifted by half a spacing
    grid = pv.ImageData(dimensions=(4, 5, 6), spacing=(1.0, 2.0, 4.0), origin=(0.0, 0.0, 0.0))
    grid.cell_data["c"] = np.arange(3 * 4 * 5, dtype=np.int32)
    vol = Volume.from_pyvista(grid)
    assert vol.shape == (5, 4, 3)
    np.testing.assert_array_equal(vol.origin, [0.5, 1.0, 2.0])
    assert vol.data[4, 3, 2] == 59 and vol.data[0, 0, 1] == 1


def test_from_pyvista_rejects_rotated_grid():
    grid = pv.ImageData(dimensions=(3, 4, 5))
    grid.point_data["v"] = np.arange(60.0)
    grid.direction_matrix = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    with pytest.raises(ValueError, match="direction matrix"):
        Volume.from_pyvista(grid)


def test_from_pyvista_rejects_grid_without_data_and_non_image():
    with pytest.raises(ValueError, match="no point or cell data"):
        Volume.from_pyvista(pv.ImageData(dimensions=(3, 3, 3)))
    with pytest.raises(TypeError, match="ImageData"):
        Volume.from_pyvista(pv.Sphere())
    with pytest.raises(TypeError, match="ImageData"):
        Volume.from_pyvista(np.zeros((3, 3, 3)))


def test_from_pyvista_rectilinear_grid():
    x, y, z = np.arange(3) * 0.5, np.arange(4) * 2.0 + 1.0, np.arange(5) * 1.0
    grid = pv.RectilinearGrid(x, y, z)
    grid.point_data["v"] = np.arange(60.0)
    vol = Volume.from_pyvista(grid)
    assert vol.shape == (5, 4, 3)
    np.testing.assert_allclose(vol.spacing, [0.5, 2.0, 1.0])
    np.testing.assert_allclose(vol.origin, [0.0, 1.0, 0.0])
    uneven = pv.RectilinearGrid(np.array([0.0, 1.0, 3.0]), y, z)
    uneven.point_data["v"] = np.arange(60.0)
    with pytest.raises(ValueError, match=re.escape("x coordinates are not evenly spaced")):
        Volume.from_pyvista(uneven)


def test_from_pyvista_accepts_plain_vtk_image_data():
    from vtkmodules.vtkCommonDataModel import vtkImageData

    g = Volume(ramp((3, 4, 5)), spacing=(1, 2, 3)).to_pyvista()
    raw = vtkImageData()
    raw.DeepCopy(g)
    vol = Volume.from_pyvista(raw)
    np.testing.assert_array_equal(vol.data, ramp((3, 4, 5)))
    np.testing.assert_array_equal(vol.spacing, [1, 2, 3])


def test_data_range_too_wide_for_float64_needs_a_value_range():
    data = np.zeros((2, 2, 2))
    data[0, 0, 0], data[1, 1, 1] = -1e308, 1e308
    with pytest.raises(ValueError, match="value_range"):
        vdtf.Volume(data)
    assert vdtf.Volume(data, value_range=(-1e300, 1e300)).value_range == (-1e300, 1e300)


def test_camera_sphere_spreads_views_evenly():
    """Fibonacci sphere: z_i = 1 − (2i+1)/n, so the unit view directions average to the origin
    (z's mean is 0 by construction, x/y by the golden-angle spiral) and no two views coincide."""
    import vdtf

    cams = vdtf.Camera.sphere(64, size=(8, 8))
    assert len(cams) == 64 and all(c.is_orbit for c in cams)
    el = np.radians([c.elevation for c in cams])
    az = np.radians([c.azimuth for c in cams])
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
    np.testing.assert_allclose(d[:, 2].mean(), 0.0, atol=1e-12)
    assert np.linalg.norm(d.mean(axis=0)) < 0.02
    gaps = np.linalg.norm(d[:, None] - d[None], axis=2) + np.eye(64) * 9
    assert gaps.min() > 0.2          # ~ sqrt(4π/64) = 0.44 for an even cover
    with pytest.raises(TypeError, match="n .the number of views. must be an integer"):
        vdtf.Camera.sphere(2.5)
    with pytest.raises(ValueError, match="4096"):
        vdtf.Camera.sphere(0)


# ---------------------------------------------------------------------- blocks (in core)
def test_in_core_volume_is_not_lazy_and_reads_blocks_as_views():
    arr = ramp((6, 5, 4), np.int16)
    vol = Volume(arr)
    assert not vol.is_lazy and vol.chunks is None
    whole_planes = (slice(1, 3), slice(None), slice(None))
    block = vol.read_block(whole_planes)
    assert np.shares_memory(block, arr) and block.flags.c_contiguous   # a view when it can be
    np.testing.assert_array_equal(block, arr[1:3])
    part = vol.read_block((slice(0, 6), slice(1, 4), slice(2, 3)))
    assert part.flags.c_contiguous and part.dtype == np.int16
    np.testing.assert_array_equal(part, arr[:, 1:4, 2:3])


def test_in_core_block_indices_are_z_slabs_under_the_byte_limit():
    vol = Volume(np.zeros((10, 3, 4), np.float32))        # 48 bytes a plane
    blocks = vol.block_indices(max_bytes=100)             # two planes a block
    assert [(b[0].start, b[0].stop) for b in blocks] == [(0, 2), (2, 4), (4, 6), (6, 8), (8, 10)]
    assert all(b[1] == slice(0, 3) and b[2] == slice(0, 4) for b in blocks)
    assert vol.block_indices() == [(slice(0, 10), slice(0, 3), slice(0, 4))]


def test_sampling_block_replaces_inf_like_sampling_data():
    arr = ramp((4, 4, 4), np.float32)
    arr[0, 0, 0], arr[3, 3, 3], arr[1, 2, 3] = np.inf, -np.inf, np.nan
    vol = Volume(arr, value_range=(5, 50))
    idx = (slice(0, 4), slice(0, 4), slice(0, 4))
    block = vol.sampling_block(idx)
    assert block[0, 0, 0] == 50 and block[3, 3, 3] == 5 and np.isnan(block[1, 2, 3])
    np.testing.assert_array_equal(block, vol.sampling_data())
    np.testing.assert_array_equal(vol.sampling_block(idx, np.float64),
                                  vol.sampling_data(np.float64))


@given(st.data())
def test_gradient_blocks_are_the_gradient_bit_for_bit(data):
    # a block computed from its own voxels and a one-voxel apron holds the same bits as the
    # gradient of the whole volume: central differences inside, one-sided ones at the faces
    shape = data.draw(st.tuples(*[st.integers(2, 7)] * 3), label="shape")
    seed = data.draw(st.integers(0, 2**16), label="seed")
    rng = np.random.default_rng(seed)
    arr = rng.normal(size=shape) * 10.0 ** rng.integers(-3, 4)
    if data.draw(st.booleans(), label="nonfinite"):
        flat = arr.reshape(-1)
        flat[rng.choice(flat.size, min(3, flat.size), replace=False)] = [np.nan, np.inf, -np.inf]
    spacing = tuple(float(s) for s in rng.uniform(0.3, 3.0, 3))
    vol = Volume(arr, spacing=spacing)
    idx = tuple(slice(a, b) for a, b in (sorted(data.draw(st.lists(
        st.integers(0, n), min_size=2, max_size=2, unique=True), label="bounds")) for n in shape))
    np.testing.assert_array_equal(vol.gradient_magnitude_block(idx), vol.gradient_magnitude[idx])


def test_gradient_block_in_slabs_is_the_gradient(monkeypatch):
    # a block larger than the slab size is computed a few planes at a time, each with its apron
    monkeypatch.setattr(vdtf.volume, "_CHUNK_VOXELS", 2 * 9 * 8)
    arr = np.random.default_rng(3).random((11, 9, 8))
    vol = Volume(arr, spacing=(1, 2, 3))
    for idx in [(slice(0, 11), slice(0, 9), slice(0, 8)), (slice(1, 10), slice(2, 7), slice(0, 8))]:
        np.testing.assert_array_equal(vol.gradient_magnitude_block(idx),
                                      vol.gradient_magnitude[idx])


def test_bad_block_index_names_the_value_and_the_shape():
    vol = Volume(np.zeros((4, 3, 2)))
    with pytest.raises(ValueError, match=r"tuple of 3 slices .* inside the shape \(4, 3, 2\), got "
                                         r"\(slice\(0, 1, None\),\) \(tuple\)"):
        vol.read_block((slice(0, 1),))
    with pytest.raises(ValueError, match=r"got slice\(0, 3, None\) along x \(size 2\)"):
        vol.read_block((slice(None), slice(None), slice(0, 3)))
