"""Lazy chunked volumes (Dask, zarr, OME-Zarr) against the in-core Volume of the same data.

Every property of a lazy volume is computed block by block; the tests hold it to the in-core
result bit for bit (ranges, histograms, blocks, gradient blocks), since both run the same
formulas on the same voxels and min/max/counts do not depend on the order of the blocks.
"""

import json
import pickle
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

import vdtf
from vdtf import Volume, reference as ref

zarr = pytest.importorskip("zarr")
da = pytest.importorskip("dask.array")

from vdtf.chunked import (  # noqa: E402 - after the skips
    DEFAULT_MEMORY_BUDGET,
    LevelWarning,
    StoreChangedError,
    ZarrSource,
    open_zarr,
)

SHAPE = (23, 17, 19)          # no axis a multiple of the chunks: partial chunks on every face
CHUNKS = (5, 6, 7)
SPACING = (0.5, 1.5, 2.0)


def values(dtype, *, nonfinite=True, seed=0):
    rng = np.random.default_rng(seed)
    if np.dtype(dtype).kind == "f":
        a = rng.normal(10.0, 3.0, SHAPE).astype(dtype)
        if nonfinite:
            a[3, 4, 5] = np.nan
            a[7, 1, 2] = np.inf
            a[0, 16, 18] = -np.inf   # on a corner of the volume
        return a
    if np.dtype(dtype).kind == "b":
        return rng.random(SHAPE) < 0.3
    info = np.iinfo(dtype)
    return rng.integers(max(info.min, -3000), min(info.max, 3000), SHAPE, endpoint=True
                        ).astype(dtype)


def zarr_array(tmp_path, data, *, chunks=CHUNKS, zarr_format=3, name="v.zarr", **kwargs):
    z = zarr.create_array(str(tmp_path / name), shape=data.shape, chunks=chunks,
                          dtype=data.dtype, zarr_format=zarr_format, **kwargs)
    z[:] = data
    return z


def random_blocks(shape, n, seed=1):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        idx = []
        for size in shape:
            a, b = sorted(rng.choice(size + 1, 2, replace=False))
            idx.append(slice(int(a), int(b)))
        out.append(tuple(idx))
    # faces, edges and corners: one-voxel blocks at both ends of every axis, and the whole
    out += [(slice(0, 1), slice(0, 1), slice(0, 1)),
            (slice(shape[0] - 1, shape[0]), slice(shape[1] - 1, shape[1]),
             slice(shape[2] - 1, shape[2])),
            (slice(0, shape[0]), slice(0, shape[1]), slice(0, shape[2])),
            (slice(None), slice(3, 4), slice(None))]
    return out


def assert_same_volume(lazy, core):
    """Every chunk-wise property of ``lazy`` equals the in-core one, bit for bit."""
    assert lazy.is_lazy and not core.is_lazy
    assert core.chunks is None
    assert (lazy.shape, lazy.dims, lazy.dtype, lazy.nbytes) == \
        (core.shape, core.dims, core.dtype, core.nbytes)
    assert lazy.data_range == core.data_range
    assert lazy.value_range == core.value_range
    assert (lazy.has_nan, lazy.has_inf) == (core.has_nan, core.has_inf)
    np.testing.assert_array_equal(lazy.data_histogram(64), core.data_histogram(64))
    assert lazy.gradient_range == core.gradient_range
    np.testing.assert_array_equal(lazy.data_histogram_2d((32, 16)),
                                  core.data_histogram_2d((32, 16)))
    sampling = core.sampling_data()
    for idx in random_blocks(core.shape, 12) + lazy.block_indices(max_bytes=1500):
        block = lazy.read_block(idx)
        assert block.flags.c_contiguous and block.dtype == core.dtype
        np.testing.assert_array_equal(block, core.data[idx])
        np.testing.assert_array_equal(lazy.sampling_block(idx), sampling[idx])
        np.testing.assert_array_equal(lazy.sampling_block(idx, np.float32),
                                      core.sampling_data(np.float32)[idx])
        g = lazy.gradient_magnitude_block(idx)
        assert g.dtype == np.float64
        np.testing.assert_array_equal(g, core.gradient_magnitude[idx])


# ------------------------------------------------------------------------------ Dask arrays
@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.uint8, np.int16, np.uint16,
                                   np.int32, bool, np.float16])
def test_dask_volume_equals_the_in_core_volume(dtype):
    data = values(dtype)
    lazy = Volume(da.from_array(data, chunks=CHUNKS), spacing=SPACING)
    core = Volume(data, spacing=SPACING)
    assert lazy.chunks == CHUNKS
    assert_same_volume(lazy, core)
    # the whole volume, loaded on request, once
    np.testing.assert_array_equal(lazy.data, core.data)
    assert lazy.data is lazy.data
    np.testing.assert_array_equal(lazy.gradient_magnitude, core.gradient_magnitude)


def test_dask_volume_with_uneven_chunks():
    data = values(np.float32)
    lazy = Volume(da.from_array(data, chunks=((10, 3, 10), (17,), (4, 15))), spacing=SPACING)
    # the first chunk along each axis; the blocks follow the exact boundaries
    assert lazy.chunks == (10, 17, 4)
    starts = {s.start for s, _, _ in lazy.block_indices(max_bytes=1)}
    assert starts == {0, 10, 13}
    assert_same_volume(lazy, Volume(data, spacing=SPACING))


def test_dask_array_with_unknown_chunk_sizes_is_refused():
    x = da.from_array(np.arange(8.0 * 27).reshape(8, 3, 9), chunks=4)
    unknown = x[x[:, 0, 0] > 20]   # how many planes are kept is unknown until computed
    assert np.isnan(unknown.shape[0])
    with pytest.raises(ValueError, match="compute_chunk_sizes"):
        Volume(unknown)


def test_lazy_gradient_follows_spacing_and_value_range():
    data = values(np.float32)
    lazy = Volume(da.from_array(data, chunks=CHUNKS), spacing=SPACING)
    core = Volume(data, spacing=SPACING)
    for vol in (lazy, core):
        vol.gradient_range  # noqa: B018 - cached, then invalidated below
        vol.spacing = (1.0, 1.0, 3.0)
        vol.value_range = (0.0, 30.0)   # moves the ±inf voxels, so their gradients
    assert lazy.gradient_range == core.gradient_range
    idx = (slice(0, 9), slice(0, 5), slice(0, 4))
    np.testing.assert_array_equal(lazy.gradient_magnitude_block(idx), core.gradient_magnitude[idx])
    np.testing.assert_array_equal(lazy.data_histogram_2d((8, 8)), core.data_histogram_2d((8, 8)))


def test_volume_of_a_lazy_volume_shares_its_source_without_a_second_scan():
    reads = []

    class Counting:
        def __init__(self, data):
            self._data, self.shape, self.dtype, self.chunks = data, data.shape, data.dtype, CHUNKS

        def __getitem__(self, index):
            reads.append(index)
            return self._data[index]

    data = values(np.uint16)
    first = Volume(Counting(data))
    scanned = len(reads)
    assert scanned > 0
    second = Volume(first, value_range=(0, 100))
    assert len(reads) == scanned           # nothing read again
    assert second.is_lazy and second.data_range == first.data_range
    assert second.value_range == (0.0, 100.0)


# --------------------------------------------------------------- how the source is read
class Recording:
    """A chunked array-like that records each read (any such object makes a lazy volume)."""

    def __init__(self, data, chunks):
        self._data = data
        self.shape, self.dtype, self.chunks = data.shape, data.dtype, chunks
        self.reads = []

    def __getitem__(self, index):
        assert isinstance(index, tuple) and all(isinstance(s, slice) for s in index)
        self.reads.append(index)
        return self._data[index]


def test_scan_reads_whole_chunks_a_few_at_a_time(monkeypatch):
    monkeypatch.setattr(vdtf.volume, "_READ_BYTES", 4 * 5 * 6 * 7 * 4)  # 4 chunks of float32
    data = values(np.float32)
    src = Recording(data, CHUNKS)
    vol = Volume(src)
    # every read is chunk-aligned, holds at most 4 chunks' bytes, and each voxel is read once
    seen = np.zeros(SHAPE, dtype=np.int64)
    for idx in src.reads:
        for s, c, n in zip(idx, CHUNKS, SHAPE):
            assert s.start % c == 0 and (s.stop % c == 0 or s.stop == n)
        assert seen[idx].size * 4 <= 4 * 5 * 6 * 7 * 4
        seen[idx] += 1
    assert (seen == 1).all()
    # float data: a histogram is a second pass, of the same blocks
    src.reads.clear()
    vol.data_histogram(16)
    assert len(src.reads) == len(vol.block_indices())


def test_integer_histograms_come_from_the_scan_without_a_second_read():
    data = values(np.uint16)
    src = Recording(data, CHUNKS)
    vol = Volume(src)
    src.reads.clear()
    for bins in (7, 256, 4096):
        np.testing.assert_array_equal(vol.data_histogram(bins), Volume(data).data_histogram(bins))
    assert src.reads == []


def test_block_indices_tile_the_volume_along_the_chunks():
    vol = Volume(da.from_array(values(np.uint8), chunks=CHUNKS))
    for max_bytes in (1, 5 * 6 * 7 * 3, 10**9):
        blocks = vol.block_indices(max_bytes=max_bytes)
        seen = np.zeros(SHAPE, dtype=np.int64)
        for idx in blocks:
            seen[idx] += 1
        assert (seen == 1).all()
        if max_bytes == 1:       # a chunk alone per block: 5 x 3 x 3 chunks
            assert len(blocks) == 5 * 3 * 3
        if max_bytes == 10**9:   # the whole volume in one block
            assert blocks == [(slice(0, 23), slice(0, 17), slice(0, 19))]
    with pytest.raises(ValueError, match="max_bytes"):
        vol.block_indices(max_bytes=0)


def test_a_long_scan_shows_a_progress_bar(monkeypatch, capsys):
    monkeypatch.setattr(vdtf.volume, "_PROGRESS_BLOCKS", 0)   # one block is long
    Volume(da.from_array(values(np.uint8), chunks=CHUNKS))
    assert "scanning the volume" in capsys.readouterr().err
    monkeypatch.setattr(vdtf.volume, "_PROGRESS_BLOCKS", 10**6)
    Volume(da.from_array(values(np.uint8), chunks=CHUNKS))
    assert "scanning" not in capsys.readouterr().err   # a short scan shows none


@pytest.mark.parametrize("index, words", [
    ([slice(0, 2)] * 3, "tuple of 3 slices"),
    ((slice(0, 2), slice(0, 2)), "tuple of 3 slices"),
    ((slice(0, 2), slice(0, 2), 3), "tuple of 3 slices"),
    ((slice(0, 2), slice(0, 2), slice(0, 8, 2)), "along x"),
    ((slice(-1, 2), slice(0, 2), slice(0, 2)), "along z"),
    ((slice(0, 24), slice(0, 2), slice(0, 2)), r"along z \(size 23\)"),
    ((slice(0, 2), slice(5, 5), slice(0, 2)), "along y"),
    ((slice(0, 2), slice(0, 2.0), slice(0, 2)), "along y"),
])
def test_bad_block_index_is_refused(index, words):
    for vol in (Volume(values(np.uint8)), Volume(da.from_array(values(np.uint8), chunks=CHUNKS))):
        for method in (vol.read_block, vol.sampling_block, vol.gradient_magnitude_block):
            with pytest.raises(ValueError, match=words):
                method(index)


def test_lazy_repr_says_so():
    data = (np.arange(np.prod(SHAPE)) % 200).astype(np.uint8).reshape(SHAPE)
    vol = Volume(da.from_array(data, chunks=CHUNKS), name="ct")
    assert repr(vol) == ("Volume(shape=(23, 17, 19), dtype=uint8, spacing=(1, 1, 1), "
                         "value_range=(0, 199), chunks=(5, 6, 7), lazy, name='ct')")


def test_import_vdtf_imports_neither_zarr_nor_chunked():
    code = ("import sys, vdtf, numpy as np; vdtf.Volume(np.zeros((2, 2, 2))); "
            "print('zarr' in sys.modules, 'vdtf.chunked' in sys.modules, 'dask' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False", "False"]


# ------------------------------------------------------------------------------ zarr stores
@pytest.mark.parametrize("zarr_format, dtype", [
    (3, np.float32), (3, np.uint8), (3, "<i2"), (3, bool),
    # zarr v2 keeps a big-endian dtype as such (v3 keeps the byte order in its codecs: below)
    (2, np.float32), (2, ">f4"), (2, np.uint8), (2, ">u2"), (2, bool)])
def test_zarr_store_equals_the_in_core_volume(tmp_path, zarr_format, dtype):
    data = values(np.dtype(dtype))
    zarr_array(tmp_path, data, zarr_format=zarr_format)
    core = Volume(data)
    lazy = open_zarr(tmp_path / "v.zarr")
    assert isinstance(lazy.metadata["level"], int) and lazy.metadata["level"] == 0
    assert lazy.metadata["format"] == f"zarr v{zarr_format}" and lazy.name == "v"
    assert lazy.chunks == CHUNKS
    assert_same_volume(lazy, core)
    # a zarr array straight into Volume is lazy too
    direct = Volume(zarr.open_array(str(tmp_path / "v.zarr"), mode="r"))
    assert direct.is_lazy and direct.data_range == core.data_range


def test_big_endian_zarr_v3_store(tmp_path):
    from zarr.codecs import BytesCodec

    data = values(np.float32)
    zarr_array(tmp_path, data, serializer=BytesCodec(endian="big"))
    lazy = open_zarr(tmp_path / "v.zarr")
    assert lazy.dtype == np.float32 and lazy.dtype.isnative
    assert_same_volume(lazy, Volume(data))


def test_sharded_zarr_store_reads_by_inner_chunk(tmp_path):
    data = values(np.float32)
    zarr_array(tmp_path, data, chunks=(4, 4, 4), shards=(8, 8, 8))
    lazy = open_zarr(tmp_path / "v.zarr")
    assert lazy.chunks == (4, 4, 4)
    assert_same_volume(lazy, Volume(data))


def test_group_with_one_array_and_store_path_forms(tmp_path):
    data = values(np.uint8)
    g = zarr.open_group(str(tmp_path / "g.zarr"), mode="w")
    g.create_array("density", shape=SHAPE, chunks=CHUNKS, dtype=np.uint8)[:] = data
    vol = open_zarr(str(tmp_path / "g.zarr"))
    assert vol.metadata["array_path"] == "density" and vol.name == "g"
    np.testing.assert_array_equal(vol.data, data)
    g.create_array("labels", shape=SHAPE, chunks=CHUNKS, dtype=np.uint8)
    with pytest.raises(ValueError, match=r"2 arrays \('density', 'labels'\)"):
        open_zarr(tmp_path / "g.zarr")
    # one array of the group, by its path
    np.testing.assert_array_equal(open_zarr(tmp_path / "g.zarr" / "density").data, data)


def test_lazy_volume_renders_the_same_vh_as_in_core(tmp_path):
    # the distance from the centre: nested shells of values (the reference may load .data:
    # a small volume)
    zz, yy, xx = np.mgrid[:24, :24, :24]
    data = np.sqrt((zz - 11.5) ** 2 + (yy - 11.5) ** 2 + (xx - 11.5) ** 2).astype(np.float32)
    zarr_array(tmp_path, data, chunks=(8, 8, 8))
    lazy = open_zarr(tmp_path / "v.zarr")
    core = Volume(data)
    tf = vdtf.GaussianMixture([0.3, 0.7], [0.1, 0.1], [0.5, 0.8])
    cam = vdtf.Camera.orbit(30, 20, size=(16, 16))
    vh_lazy = ref.visibility_histogram(lazy, tf, cam, bins=32, slices=32)
    vh_core = ref.visibility_histogram(core, tf, cam, bins=32, slices=32)
    np.testing.assert_array_equal(vh_lazy.values, vh_core.values)
    assert vh_core.values.sum() > 0


# ------------------------------------------------------------------------------ pickling
def test_zarr_volume_pickles_by_reference(tmp_path):
    data = np.random.default_rng(0).random((64, 64, 64))   # 2 MiB of incompressible data
    zarr_array(tmp_path, data, chunks=(16, 16, 16))
    vol = open_zarr(tmp_path / "v.zarr", value_range=(0.0, 1.0))
    vol.data                # noqa: B018 - loaded data does not travel
    vol.gradient_range      # noqa: B018 - nor does a cached gradient
    blob = pickle.dumps(vol)
    assert len(blob) < 4096, len(blob)
    copy = pickle.loads(blob)
    assert copy.is_lazy and copy.value_range == (0.0, 1.0) and copy.shape == (64, 64, 64)
    assert copy.metadata == vol.metadata and copy.name == vol.name
    idx = (slice(10, 30), slice(0, 64), slice(5, 6))
    np.testing.assert_array_equal(copy.read_block(idx), data[idx])
    np.testing.assert_array_equal(copy.gradient_magnitude_block(idx), vol.gradient_magnitude[idx])


def test_uint16_volume_pickles_small_and_counts_again(tmp_path):
    data = values(np.uint16)
    zarr_array(tmp_path, data)
    vol = open_zarr(tmp_path / "v.zarr")
    blob = pickle.dumps(vol)
    assert len(blob) < 4096, len(blob)    # the 65536 value counts stay behind
    np.testing.assert_array_equal(pickle.loads(blob).data_histogram(100),
                                  Volume(data).data_histogram(100))


def test_dask_volume_over_a_zarr_store_pickles_small(tmp_path):
    data = np.random.default_rng(0).random((64, 64, 64))
    zarr_array(tmp_path, data, chunks=(16, 16, 16))
    vol = Volume(da.from_zarr(str(tmp_path / "v.zarr")))
    assert len(pickle.dumps(vol)) < 64 * 1024     # the graph, not the 2 MiB of data
    assert pickle.loads(pickle.dumps(vol)).data_range == vol.data_range


# ------------------------------------------------------------------------------ store changes
def _later():
    # a write must fall after the open by more than the file system's timestamp resolution
    time.sleep(0.05)


def test_a_chunk_rewritten_after_opening_is_reported(tmp_path):
    data = values(np.float32)
    zarr_array(tmp_path, data)
    vol = open_zarr(tmp_path / "v.zarr")
    _later()
    zarr.open_array(str(tmp_path / "v.zarr"), mode="r+")[0:5, 0:6, 0:7] = 7.0   # chunk (0, 0, 0)
    with pytest.raises(StoreChangedError, match=r"v\.zarr.*chunk 'c/0/0/0' was written after"):
        vol.read_block((slice(2, 8), slice(0, 3), slice(0, 3)))
    # blocks of chunks that did not change still read
    far = (slice(10, 20), slice(6, 17), slice(7, 19))
    np.testing.assert_array_equal(vol.read_block(far), data[far])
    # an unpickled copy keeps the original opening time, so it reports the change too
    with pytest.raises(StoreChangedError):
        pickle.loads(pickle.dumps(vol)).read_block((slice(0, 1),) * 3)


def test_a_chunk_removed_after_opening_is_reported(tmp_path):
    # zarr removes a chunk that becomes all fill value: the file is gone, its folder changed
    zarr_array(tmp_path, values(np.float32))
    vol = open_zarr(tmp_path / "v.zarr")
    _later()
    zarr.open_array(str(tmp_path / "v.zarr"), mode="r+")[5:10, 6:12, 7:14] = 0.0  # chunk (1, 1, 1)
    assert not (tmp_path / "v.zarr" / "c" / "1" / "1" / "1").exists()
    with pytest.raises(StoreChangedError, match=r"chunk 'c/1/1/1' is absent and its folder "
                                                "changed"):
        vol.read_block((slice(5, 6), slice(6, 7), slice(7, 8)))


def test_changed_metadata_is_reported_on_every_read_and_on_unpickling(tmp_path):
    zarr_array(tmp_path, values(np.uint8), zarr_format=2)
    vol = open_zarr(tmp_path / "v.zarr")
    blob = pickle.dumps(vol)
    _later()
    zarr.open_array(str(tmp_path / "v.zarr"), mode="r+").resize((30, 17, 19))
    with pytest.raises(StoreChangedError, match=r"v\.zarr.*\.zarray.*differs"):
        vol.read_block((slice(10, 12), slice(6, 7), slice(7, 9)))
    with pytest.raises(StoreChangedError, match="changed since it was opened"):
        pickle.loads(blob)


def test_new_attributes_are_not_a_change(tmp_path):
    data = values(np.uint8)
    zarr_array(tmp_path, data)
    vol = open_zarr(tmp_path / "v.zarr")
    _later()
    zarr.open_array(str(tmp_path / "v.zarr"), mode="r+").attrs["note"] = "annotated"
    np.testing.assert_array_equal(vol.read_block((slice(0, 4),) * 3), data[:4, :4, :4])


@pytest.mark.parametrize("zarr_format", [2, 3])
def test_new_attributes_beside_unwritten_chunks_are_not_a_change(tmp_path, zarr_format):
    # a region never written holds the fill value and has no chunk file; rewriting the
    # attributes changes the array's folder, which must not count as a removed chunk
    z = zarr.create_array(str(tmp_path / "v.zarr"), shape=SHAPE, chunks=CHUNKS, dtype=np.uint8,
                          zarr_format=zarr_format, fill_value=0)
    z[0:5] = 9
    vol = open_zarr(tmp_path / "v.zarr")
    _later()
    zarr.open_array(str(tmp_path / "v.zarr"), mode="r+").attrs["note"] = "annotated"
    assert (vol.read_block((slice(10, 23), slice(None), slice(None))) == 0).all()


def test_a_removed_store_is_reported(tmp_path):
    import shutil

    zarr_array(tmp_path, values(np.uint8))
    vol = open_zarr(tmp_path / "v.zarr")
    shutil.rmtree(tmp_path / "v.zarr")
    with pytest.raises(StoreChangedError, match="was removed"):
        vol.read_block((slice(0, 4),) * 3)


# ------------------------------------------------------------------------------ OME-Zarr
def write_ome(path, image, *, fmt, axes, scale, scale_factors=(2, 4), chunks=None):
    """An OME-Zarr image written by ome-zarr's own writer."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # ome-zarr deprecations at import and write time
        from ome_zarr.format import FormatV04, FormatV05
        from ome_zarr.writer import write_image

        f = {"0.4": FormatV04, "0.5": FormatV05}[fmt]()
        g = zarr.open_group(str(path), mode="w", zarr_format=f.zarr_format)
        write_image(image, g, axes=axes, fmt=f, scale_factors=scale_factors, scale=scale,
                    storage_options=None if chunks is None else {"chunks": chunks})
    return path


@pytest.mark.parametrize("fmt", ["0.4", "0.5"])
def test_ome_zarr_levels_geometry_and_default_level(tmp_path, fmt):
    pytest.importorskip("ome_zarr")
    image = values(np.uint16, seed=2)[None]                 # (c, z, y, x) with one channel
    path = write_ome(tmp_path / "img.ome.zarr", image, fmt=fmt, axes="czyx",
                     scale={"c": 1.0, "z": 2.0, "y": 0.5, "x": 0.25}, chunks=(1, 8, 4, 4))
    vol = open_zarr(path)
    assert vol.metadata["format"] == f"OME-Zarr {fmt}" and vol.name == "img"
    assert vol.metadata["level"] == 0 and vol.metadata["axes"] == ["c", "z", "y", "x"]
    assert vol.metadata["channel"] == 0
    np.testing.assert_array_equal(vol.spacing, [0.25, 0.5, 2.0])   # (x, y, z) from (c, z, y, x)
    np.testing.assert_array_equal(vol.origin, [0.0, 0.0, 0.0])
    assert_same_volume(vol, Volume(image[0], spacing=(0.25, 0.5, 2.0)))
    levels = vol.metadata["levels"]
    assert len(levels) == 3
    assert [lv["nbytes"] for lv in levels] == [int(np.prod(lv["shape"])) * 2 for lv in levels]
    # ome-zarr halves y and x per level (17 // 2, 19 // 2) and writes the scale and translation
    # of each level; the volume takes them from (c, z, y, x) to (x, y, z)
    one = open_zarr(path, level=1)
    assert one.shape == levels[1]["shape"] == (23, 8, 9)
    meta = json.loads((path / (".zattrs" if fmt == "0.4" else "zarr.json")).read_text())
    ms = meta["multiscales"] if fmt == "0.4" else meta["attributes"]["ome"]["multiscales"]
    (scale,), (shift,) = ([t[k] for t in ms[0]["datasets"][1]["coordinateTransformations"]
                           if t["type"] == k] for k in ("scale", "translation"))
    assert scale[1] == 2.0 and shift[3] > 0.0     # a coarser level, shifted to its centres
    np.testing.assert_array_equal(one.spacing, scale[:0:-1])
    np.testing.assert_array_equal(one.origin, shift[:0:-1])
    assert one.metadata["levels"][1]["spacing"] == tuple(scale[:0:-1])
    # the finest level that fits the budget, said in a LevelWarning and in the metadata
    budget = levels[1]["nbytes"]
    with pytest.warns(LevelWarning, match=r"opened level 1 \(23, 8, 9\).*finest level that fits"):
        fit = open_zarr(path, memory_budget=budget)
    assert fit.metadata["level"] == 1 and "finest level that fits" in fit.metadata["level_reason"]
    assert fit.metadata["memory_budget"] == budget
    assert levels[2]["nbytes"] == 23 * 4 * 4 * 2 > 300 > 8 * 4 * 4 * 2     # a chunk fits
    with pytest.warns(LevelWarning, match="none fits"):
        assert open_zarr(path, memory_budget=300).metadata["level"] == 2
    # one level of an image, by its path: the image's geometry comes along
    sub = open_zarr(path / levels[1]["path"])
    assert sub.metadata["level"] == 1 and sub.name == "img"
    np.testing.assert_allclose(sub.origin, one.origin)


def test_missing_level_names_the_levels(tmp_path):
    pytest.importorskip("ome_zarr")
    path = write_ome(tmp_path / "img.zarr", values(np.uint8), fmt="0.4", axes="zyx",
                     scale={"z": 1.0, "y": 1.0, "x": 1.0})
    with pytest.raises(ValueError, match=r"level=5 is not a level .* 3 levels, 0\.\.2 \(0: "
                                         r"\(23, 17, 19\)"):
        open_zarr(path, level=5)
    with pytest.raises(TypeError, match="level must be an integer"):
        open_zarr(path, level="coarse")
    with pytest.raises(ValueError, match=r"level=0 contradicts"):
        open_zarr(path / "s1", level=0)


def ome_by_hand(path, data, axes, datasets, *, version="0.4", top=None, chunks=None):
    """An OME-Zarr image written by hand: one level per (array, coordinateTransformations)."""
    fmt = 3 if version == "0.5" else 2
    g = zarr.open_group(str(path), mode="w", zarr_format=fmt)
    entries = []
    for k, (arr, transforms) in enumerate(zip(data, datasets)):
        g.create_array(str(k), shape=arr.shape, chunks=chunks or arr.shape,
                       dtype=arr.dtype)[:] = arr
        entries.append({"path": str(k), "coordinateTransformations": transforms})
    ms = {"axes": axes, "datasets": entries, "version": version}
    if top is not None:
        ms["coordinateTransformations"] = top
    if version == "0.5":
        g.attrs["ome"] = {"version": "0.5", "multiscales": [ms]}
    else:
        g.attrs["multiscales"] = [ms]
    return path


SPACE = [{"name": "z", "type": "space"}, {"name": "y", "type": "space"},
         {"name": "x", "type": "space"}]


def test_multiscale_transformations_compose_and_axes_by_name(tmp_path):
    data = values(np.float32, nonfinite=False)
    # stored as (x, z, y): named axes in another order than z, y, x
    stored = np.ascontiguousarray(np.transpose(data, (2, 0, 1)))
    axes = [{"name": "x", "type": "space"}, {"name": "z", "type": "space"},
            {"name": "y", "type": "space"}]
    level = [{"type": "scale", "scale": [0.1, 2.0, 3.0]},
             {"type": "translation", "translation": [1.0, 2.0, 3.0]}]
    top = [{"type": "scale", "scale": [10.0, 1.0, 2.0]}]       # applied after the level's
    path = ome_by_hand(tmp_path / "p.zarr", [stored], axes, [level], top=top, chunks=(4, 5, 6))
    vol = open_zarr(path)
    # world = top_scale·(scale·i + translation): spacing x 0.1·10, y 3·2, z 2·1; origin the same
    np.testing.assert_allclose(vol.spacing, [1.0, 6.0, 2.0])
    np.testing.assert_allclose(vol.origin, [10.0, 6.0, 2.0])
    assert vol.shape == SHAPE and vol.chunks == (5, 6, 4)
    assert_same_volume(vol, Volume(data, spacing=(1.0, 6.0, 2.0)))


def test_channels_and_time_points(tmp_path):
    data = np.stack([values(np.uint8, seed=s) for s in range(3)])[None]   # (t=1, c=3, z, y, x)
    axes = [{"name": "t", "type": "time"}, {"name": "c", "type": "channel"}] + SPACE
    path = ome_by_hand(tmp_path / "c.zarr", [data], axes,
                       [[{"type": "scale", "scale": [1, 1, 1, 1, 1]}]], version="0.5",
                       chunks=(1, 1, 8, 8, 8))
    with pytest.raises(ValueError, match=r"axis 'c' \(channel\) has 3 entries.*channel=0\.\.2"):
        open_zarr(path)
    vol = open_zarr(path, channel=1)
    assert vol.metadata["channel"] == 1 and vol.metadata["time"] == 0
    assert_same_volume(vol, Volume(data[0, 1]))
    with pytest.raises(ValueError, match=r"channel=3 is outside axis 'c'.*0\.\.2"):
        open_zarr(path, channel=3)
    with pytest.raises(ValueError, match="time=2 is outside axis 't'"):
        open_zarr(path, channel=0, time=2)
    zarr_array(tmp_path, values(np.uint8))
    with pytest.raises(ValueError, match="channel=0 was given, but .* no channel axis"):
        open_zarr(tmp_path / "v.zarr", channel=0)


def test_only_two_space_axes_is_refused(tmp_path):
    path = ome_by_hand(tmp_path / "i.zarr", [np.zeros((3, 8, 8), np.uint8)],
                       [{"name": "c", "type": "channel"}] + SPACE[1:],
                       [[{"type": "scale", "scale": [1, 1, 1]}]])
    with pytest.raises(ValueError, match=r"2 space axes \(axes \['c', 'y', 'x'\]\).*needs 3"):
        open_zarr(path)


# ------------------------------------------------------------------------------ bad stores
def test_bad_paths(tmp_path):
    with pytest.raises(FileNotFoundError, match="nothere.zarr.*does not exist"):
        open_zarr(tmp_path / "nothere.zarr")
    (tmp_path / "f.zarr").write_text("not a store")
    with pytest.raises(ValueError, match="is a file, not a zarr store"):
        open_zarr(tmp_path / "f.zarr")
    (tmp_path / "empty.zarr").mkdir()
    with pytest.raises(ValueError, match=r"is not a zarr store: it has no zarr\.json"):
        open_zarr(tmp_path / "empty.zarr")
    with pytest.raises(TypeError, match="path must be a str or os.PathLike"):
        open_zarr(3)


@pytest.mark.parametrize("shape", [(8, 8), (2, 8, 8, 8)])
def test_store_that_is_not_3d_is_refused(tmp_path, shape):
    zarr.create_array(str(tmp_path / "a.zarr"), shape=shape, dtype=np.uint8)
    with pytest.raises(ValueError, match=rf"shape \({', '.join(map(str, shape))}\) "
                                         rf"\({len(shape)}-D\).*3-D"):
        open_zarr(tmp_path / "a.zarr")


@pytest.mark.parametrize("dtype, what", [(np.complex64, "complex"), (str, "string")])
def test_store_of_unusable_dtype_is_refused(tmp_path, dtype, what):
    zarr.create_array(str(tmp_path / "a.zarr"), shape=(4, 4, 4), chunks=(2, 2, 2), dtype=dtype)
    with pytest.raises(TypeError, match=rf"a\.zarr.*holds dtype.*real numbers.*\({what}\)"):
        open_zarr(tmp_path / "a.zarr")


def test_chunk_larger_than_the_budget_is_refused(tmp_path):
    zarr_array(tmp_path, values(np.float32), chunks=(10, 10, 10))
    with pytest.raises(ValueError, match=r"a chunk of level 0, of shape \(10, 10, 10\), holds 3.91 KiB, "
                                         r"more than memory_budget \(1000 bytes\)"):
        open_zarr(tmp_path / "v.zarr", memory_budget=1000)


def test_default_budget_is_the_renderers_default():
    from vdtf.gl.context import DEFAULT_MEMORY_BUDGET as GL_DEFAULT

    assert DEFAULT_MEMORY_BUDGET == GL_DEFAULT == 4 * 2**30


def test_zarr_source_checks_its_axes(tmp_path):
    zarr_array(tmp_path, np.zeros((2, 4, 5, 6), np.uint8), chunks=(1, 4, 5, 6))
    with pytest.raises(ValueError, match="'z', 'y' or 'x'"):
        ZarrSource(tmp_path / "v.zarr", axes=("z", "y", "x"))
    with pytest.raises(ValueError, match=r"axes\[0\] = 2 is outside axis 0"):
        ZarrSource(tmp_path / "v.zarr", axes=(2, "z", "y", "x"))
    src = ZarrSource(tmp_path / "v.zarr", axes=(1, "z", "y", "x"))
    assert (src.shape, src.chunks, src.dtype) == ((4, 5, 6), (4, 5, 6), np.uint8)
    with pytest.raises(FileNotFoundError, match="no zarr array"):
        ZarrSource(tmp_path / "v.zarr", "missing")

