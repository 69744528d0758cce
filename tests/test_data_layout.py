"""The data texture's layouts (``Renderer(data_layout=...)``).

The cell layout holds a cell's corners in a texel (all eight of a uint8 cell, else the four of a
face), so that the shader's trilinear interpolation takes one or two fetches instead of eight.
The gather layout keeps one value a texel, in a 2-D array texture whose ``textureGather``
returns a face's four corners; the pair layout a voxel and its z neighbour a texel (8- and
16-bit integers), so that one ``textureGather`` returns a cell's eight. Every layout interpolates the same corners with the same
arithmetic, so every pass must give bit-identical results in all of them: that is what these
tests state.
"""

import numpy as np
import pytest

import vdtf
from vdtf.gl.textures import DATA_LAYOUTS, PAIR_FORMATS, cell_corners, z_pairs

TF = vdtf.GaussianMixture([0.3, 0.6, 0.85], [0.05, 0.04, 0.06], [0.3, 0.6, 0.9])


def test_cell_corners_are_the_face_corners_with_the_edge_repeated():
    rng = np.random.default_rng(3)
    data = rng.integers(0, 255, size=(3, 4, 5), dtype=np.uint8)   # (nz, ny, nx)
    out = cell_corners(data)
    assert out.shape == (3, 4, 5, 4) and out.dtype == np.uint8
    nz, ny, nx = data.shape
    for k in range(nz):
        for j in range(ny):
            for i in range(nx):
                i1, j1 = min(i + 1, nx - 1), min(j + 1, ny - 1)
                expect = [data[k, j, i], data[k, j, i1], data[k, j1, i], data[k, j1, i1]]
                assert out[k, j, i].tolist() == expect, (k, j, i)


@pytest.mark.parametrize("dtype", [np.uint8, np.int8, np.uint16, np.int16])
def test_z_pairs_hold_a_voxel_and_its_z_neighbour(dtype):
    info = np.iinfo(dtype)
    rng = np.random.default_rng(5)
    data = rng.integers(info.min, info.max, size=(4, 3, 2), dtype=dtype, endpoint=True)
    data[0, 0, 0], data[1, 0, 0] = info.min, info.max          # both ends of the range
    out = z_pairs(data)
    wide, _, bits = PAIR_FORMATS[np.dtype(dtype)]
    assert out.shape == data.shape and out.dtype == wide and bits == 8 * data.itemsize
    lo = (out & ((1 << bits) - 1)).astype(np.int64)
    hi = (out >> bits).astype(np.int64)
    if info.min < 0:                                           # two's complement halves
        lo = np.where(lo >= 1 << (bits - 1), lo - (1 << bits), lo)
        hi = np.where(hi >= 1 << (bits - 1), hi - (1 << bits), hi)
    nxt = np.concatenate([data[1:], data[-1:]]).astype(np.int64)  # the last slice repeats
    np.testing.assert_array_equal(lo, data.astype(np.int64))
    np.testing.assert_array_equal(hi, nxt)


def test_z_pairs_refuse_data_without_a_pair_format():
    with pytest.raises(TypeError, match="float32"):
        z_pairs(np.zeros((2, 2, 2), np.float32))


def _volumes():
    rng = np.random.default_rng(7)
    smooth = vdtf.datasets.noise((14, 12, 10), seed=2, smoothness=1.5)
    lo, hi = smooth.value_range
    u8 = np.round(255 * (smooth.data - lo) / (hi - lo)).astype(np.uint8)
    f32 = smooth.data.copy()
    f32[3, 4, 5] = np.nan
    f32[6, 2, 1] = np.inf
    f32[9, 7, 3] = -np.inf
    yield "uint8", vdtf.Volume(u8, spacing=(1.0, 0.8, 1.3))
    yield "uint16", vdtf.Volume((u8.astype(np.uint16) * 200 + 7))
    yield "int16", vdtf.Volume((u8.astype(np.int16) * 100 - 12000))
    yield "float32 with NaN and inf", vdtf.Volume(f32, value_range=(float(lo), float(hi)))
    yield "float64 (rebased)", vdtf.Volume(smooth.data.astype(np.float64) * 1e6 + 3e9)
    yield "uint8 constant", vdtf.Volume(np.full((6, 5, 4), 9, np.uint8), value_range=(0, 20))
    yield "int8", vdtf.Volume((u8.astype(np.int16) - 128).astype(np.int8))
    yield "uint32", vdtf.Volume(u8.astype(np.uint32) * 40000 + 5)
    yield "int32", vdtf.Volume(u8.astype(np.int32) * -3000 + 11)
    # two voxels on an axis: a single cell, whose neighbours past the edge repeat it
    yield "uint8, 2 voxels deep", vdtf.Volume(u8[:2].copy())
    yield "float32, 2x2x2", vdtf.Volume(smooth.data[:2, :2, :2].copy())
    del rng


@pytest.mark.parametrize("name,vol", list(_volumes()), ids=[n for n, _ in _volumes()])
def test_cell_gather_and_voxel_layouts_agree_bit_for_bit(gl_context, name, vol):
    cam = vdtf.Camera.orbit(35, 25, size=(20, 18))
    out = {}
    for layout in ("cell", "voxel", "gather", "pair"):
        with vdtf.Renderer(context=gl_context, data_layout=layout) as r:
            res = {}
            for interp in ("linear", "nearest"):
                kw = dict(bins=32, slices=24, interpolation=interp)
                res[interp, "vh"] = r.visibility_histogram(vol, TF, cam, method="compute",
                                                           **kw).values
                res[interp, "scatter"] = r.visibility_histogram(vol, TF, cam, method="scatter",
                                                                **kw).values
                res[interp, "preint"] = r.visibility_histogram(
                    vol, TF, cam, method="compute", integration="preintegrated", substeps=2,
                    **kw).values
                res[interp, "grad"] = r.visibility_gradient(
                    vol, TF, cam, np.linspace(0, 1, 32), **kw).grad_opacity
                res[interp, "image"] = r.render(vol, TF, cam, **kw)
                res[interp, "shaded"] = r.render(vol, TF, cam, shading=True, **kw)
                res[interp, "slices"] = r.render(vol, TF, cam, method="slices", **kw)
            out[layout] = res
            assert r._textures.cell == (layout == "cell")
            # uint8 data packs all eight corners of a cell in one texel, other data a face's four
            # 8- and 16-bit integers go up in pairs, other data (as uploaded) in the gather layout
            paired = vol.data.dtype in PAIR_FORMATS
            expect = {"voxel": 0, "gather": 3, "pair": 4 if paired else 3,
                      "cell": 2 if vol.data.dtype == np.uint8 else 1}[layout]
            assert r._textures.cell_layout == expect
    for layout in ("cell", "gather", "pair"):
        for key, value in out[layout].items():
            np.testing.assert_array_equal(value, out["voxel"][key],
                                          err_msg=f"{name}: {layout} {key}")
    # and the layouts measure something: the scene is not empty
    assert out["cell"]["linear", "vh"].sum() > 0


def test_auto_takes_cells_only_where_they_take_a_quarter_of_the_budget(gl_context):
    # below that, the gather layout: one value a texel, the voxels' memory
    vol = vdtf.datasets.shells(16)                     # 16 KiB of float32
    cam = vdtf.Camera.orbit(size=(8, 8))
    with vdtf.Renderer(context=gl_context) as r:
        r.render(vol, TF, cam, bins=16, slices=8)
        assert r._textures.cell                        # the default budget holds 64 KiB
    # cells of 64 KiB need a budget of four times that
    with vdtf.Renderer(context=gl_context, memory_budget=16 * 16 * 2**10) as r:
        r.render(vol, TF, cam, bins=16, slices=8)
        assert r._textures.cell and r._textures.nbytes == 4 * 16 * 2**10
    with vdtf.Renderer(context=gl_context, memory_budget=16 * 16 * 2**10 - 1) as r:
        r.render(vol, TF, cam, bins=16, slices=8)
        assert not r._textures.cell and r._textures.nbytes == 16 * 2**10
        assert r._textures.cell_layout == 3


def test_uint8_cells_take_eight_times_the_voxels(gl_context):
    vol = vdtf.Volume(np.arange(6 * 5 * 4, dtype=np.uint8).reshape(6, 5, 4))
    cam = vdtf.Camera.orbit(size=(8, 8))
    with vdtf.Renderer(context=gl_context, memory_budget=4 * 8 * 120) as r:
        r.render(vol, TF, cam, bins=16, slices=8)
        assert r._textures.cell_layout == 2 and r._textures.nbytes == 8 * 120
    with vdtf.Renderer(context=gl_context, memory_budget=4 * 8 * 120 - 1) as r:
        r.render(vol, TF, cam, bins=16, slices=8)
        assert r._textures.cell_layout == 4 and r._textures.nbytes == 2 * 120   # pairs


def test_auto_takes_pairs_only_where_they_take_half_the_budget(gl_context):
    # beyond the cells (here: a budget too small for them), pairs of 8- and 16-bit integers
    # take twice the voxels' memory; below half the budget, the gather layout
    vol = next(v for n, v in _volumes() if n == "int16")         # 14x12x10, 3360 bytes
    cam = vdtf.Camera.orbit(35, 25, size=(8, 8))
    with vdtf.Renderer(context=gl_context, memory_budget=4 * 3360) as r:
        r.render(vol, TF, cam, bins=16, slices=8)
        assert r._textures.cell_layout == 4 and r._textures.nbytes == 2 * 3360
    with vdtf.Renderer(context=gl_context, memory_budget=4 * 3360 - 1) as r:
        r.render(vol, TF, cam, bins=16, slices=8)
        assert r._textures.cell_layout == 3 and r._textures.nbytes == 3360


def test_auto_takes_the_gather_layout_once_cells_outgrow_the_caches():
    # decided from the bytes alone: 32 MiB of cells is the most "auto" takes
    from vdtf.gl.textures import (CELL8_MAX_BYTES, CELL_AUTO_MAX_BYTES, cell_factor,
                                  takes_cells, takes_pairs, texel_layout)

    assert CELL_AUTO_MAX_BYTES == 32 * 2**20 and CELL8_MAX_BYTES == 64 * 2**20
    # the tooth (103x94x161 uint8) packs eight corners a texel, a 256³ CT four, float data four
    assert cell_factor(np.uint8, 103 * 94 * 161) == 8
    assert cell_factor(np.uint8, 256**3) == 4 and cell_factor(np.float32, 4 * 8**3) == 4
    assert 8 * 103 * 94 * 161 <= CELL_AUTO_MAX_BYTES   # the tooth's 12 MiB: cells
    assert 4 * 256**3 > CELL_AUTO_MAX_BYTES            # the foot's 64 MiB: pairs
    assert takes_cells("auto", np.uint8, 103 * 94 * 161)
    assert not takes_cells("auto", np.uint8, 256**3)
    assert takes_cells("auto", np.uint8, 128**3, budget=4 * 8 * 128**3)
    assert not takes_cells("auto", np.uint8, 128**3, budget=4 * 8 * 128**3 - 1)
    assert takes_cells("cell", np.uint8, 512**3) and not takes_cells("voxel", np.uint8, 8)
    assert not takes_cells("gather", np.uint8, 8)
    # the texel layout each data_layout gives
    assert texel_layout("auto", np.uint8, (161, 94, 103)) == "cell8"
    assert texel_layout("auto", np.uint8, (256, 256, 256)) == "pair"
    assert texel_layout("auto", np.int16, (256, 256, 256)) == "pair"
    assert texel_layout("auto", np.uint8, (256,) * 3, budget=4 * 256**3) == "pair"
    assert texel_layout("auto", np.uint8, (256,) * 3, budget=4 * 256**3 - 1) == "gather"
    assert texel_layout("pair", np.uint8, (256,) * 3, budget=256**3) == "pair"   # as asked
    assert texel_layout("pair", np.uint32, (8, 8, 8)) == "gather"       # no 64-bit pairs
    assert texel_layout("pair", np.uint8, (2049, 8, 8), max_layers=2048) == "voxel"
    assert takes_pairs("auto", np.int8, 8) and not takes_pairs("gather", np.int8, 8)
    assert not takes_pairs("cell", np.uint8, 8) and not takes_pairs("auto", np.float32, 32)
    assert texel_layout("auto", np.uint16, (64, 64, 64)) == "cell4"     # 4 MiB of cells
    assert texel_layout("auto", np.float32, (128, 128, 128)) == "cell4"   # 32 MiB of cells
    assert texel_layout("auto", np.float32, (160, 160, 160)) == "gather"  # 62.5 MiB, no pairs
    assert texel_layout("cell", np.uint8, (256, 256, 256)) == "cell4"
    assert texel_layout("voxel", np.uint8, (8, 8, 8)) == "voxel"
    assert texel_layout("gather", np.uint8, (8, 8, 8)) == "gather"
    # a layer a z slice: more slices than the driver's layers go up as voxels (same memory)
    assert texel_layout("gather", np.uint8, (2049, 8, 8), max_layers=2048) == "voxel"
    assert texel_layout("gather", np.uint8, (2048, 8, 8), max_layers=2048) == "gather"
    assert texel_layout("auto", np.uint8, (4096, 128, 128), max_layers=2048) == "voxel"


def test_gather_falls_back_to_voxels_beyond_the_layer_limit(gl_context):
    vol = next(v for n, v in _volumes() if n == "uint8")          # 14 z slices
    cam = vdtf.Camera.orbit(35, 25, size=(20, 18))
    with vdtf.Renderer(context=gl_context, data_layout="voxel") as r:
        expect = r.render(vol, TF, cam, bins=32, slices=24)
    with vdtf.Renderer(context=gl_context, data_layout="gather") as r:
        assert r.max_array_layers >= 256                         # GL 4.3's minimum
        r.max_array_layers = 13                                  # as a driver with 13 layers
        img = r.render(vol, TF, cam, bins=32, slices=24)
        assert r._textures.cell_layout == 0 and r._textures.nbytes == vol.data.nbytes
        r.max_array_layers = 14                                  # exactly enough: gather
        r.render(vdtf.Volume(vol.data.copy()), TF, cam, bins=32, slices=24)  # a new upload
        assert r._textures.cell_layout == 3
    np.testing.assert_array_equal(img, expect)


def test_a_reupload_keeps_the_layout_and_the_layer_limit(gl_context):
    # after a lost context the volume goes up again from the host copy (reupload): in the
    # same layout, decided with the same driver limit
    vol = next(v for n, v in _volumes() if n == "uint8")          # 14 z slices
    cam = vdtf.Camera.orbit(35, 25, size=(20, 18))
    for limit, expect in ((2048, 3), (13, 0)):
        with vdtf.Renderer(context=gl_context, data_layout="gather") as r:
            r.max_array_layers = limit
            r.render(vol, TF, cam, bins=32, slices=24)
            old = r._textures
            new = old.reupload(r.ctx)
            try:
                assert old.cell_layout == new.cell_layout == expect
                assert new.max_layers == limit and new.nbytes == old.nbytes == vol.data.nbytes
            finally:
                new.release()


def test_data_layout_is_checked(gl_context):
    assert DATA_LAYOUTS == ("auto", "cell", "voxel", "gather", "pair")
    for bad, exc in (("cells", ValueError), (None, TypeError), (4, TypeError)):
        with pytest.raises(exc, match="data_layout"):
            vdtf.Renderer(context=gl_context, data_layout=bad)


def test_uint8_beyond_the_eight_corner_limit_takes_four_and_agrees(gl_context, monkeypatch):
    from vdtf.gl import textures

    monkeypatch.setattr(textures, "CELL8_MAX_BYTES", 0)   # as a volume over 64 MiB of cells
    vol = next(v for n, v in _volumes() if n == "uint8")
    cam = vdtf.Camera.orbit(35, 25, size=(20, 18))
    out = {}
    for layout in ("cell", "voxel"):
        with vdtf.Renderer(context=gl_context, data_layout=layout) as r:
            out[layout] = (r.visibility_histogram(vol, TF, cam, bins=32, slices=24,
                                                  method="compute").values,
                           r.render(vol, TF, cam, bins=32, slices=24))
            assert r._textures.cell_layout == (1 if layout == "cell" else 0)
    for a, b in zip(out["cell"], out["voxel"]):
        np.testing.assert_array_equal(a, b)


def test_2d_passes_agree_in_every_layout(gl_context):
    # the 2D passes read the value x gradient texture, not the data texture, but they compile
    # with the layout's sampler: every layout must give them the same histogram and image
    from vdtf import GaussianMixture2D

    tf2 = GaussianMixture2D([[0.45, 0.3], [0.7, 0.7]], [[0.12, 0.2], [0.15, 0.15]], [0.5, 0.6])
    vol = next(v for n, v in _volumes() if n == "uint8")
    cam = vdtf.Camera.orbit(35, 25, size=(20, 18))
    out = {}
    for layout in ("cell", "voxel", "gather", "pair"):
        with vdtf.Renderer(context=gl_context, data_layout=layout) as r:
            out[layout] = (r.visibility_histogram_2d(vol, tf2, cam, bins=(16, 8), slices=24).values,
                           r.render_2d(vol, tf2, cam, bins=(16, 8), slices=24))
    for layout in ("cell", "gather", "pair"):
        for a, b in zip(out[layout], out["voxel"]):
            np.testing.assert_array_equal(a, b, err_msg=layout)
    assert out["voxel"][0].sum() > 0


@pytest.mark.parametrize("dtype", [np.uint8, np.int8, np.uint16, np.int16])
def test_pairs_decode_the_ends_of_the_integer_range(gl_context, dtype):
    # the shader takes a voxel's bits from the low half of a pair texel and its z neighbour's
    # from the high half, sign-extending signed data: the ends of the range (-128, 127, 0,
    # 65535, -32768 ...) next to each other in z must come out as the voxel layout's values,
    # in the passes that read the data texture (skipping and the texture filter included)
    info = np.iinfo(dtype)
    rng = np.random.default_rng(11)
    data = rng.integers(info.min, info.max, size=(12, 10, 9), dtype=dtype, endpoint=True)
    data[::2, 3:7, 2:6] = info.min                     # the ends, alternating along z
    data[1::2, 3:7, 2:6] = info.max
    vol = vdtf.Volume(data)
    tf = vdtf.GaussianMixture([0.02, 0.5, 0.98], [0.05, 0.2, 0.05], [0.6, 0.05, 0.8])
    cam = vdtf.Camera.orbit(25, 30, size=(18, 16))
    out = {}
    for layout in ("voxel", "pair"):
        with vdtf.Renderer(context=gl_context, data_layout=layout) as r:
            kw = dict(bins=64, slices=20)
            out[layout] = [
                r.visibility_histogram(vol, tf, cam, method="compute", **kw).values,
                r.visibility_histogram(vol, tf, cam, method="compute", skip_threshold=1e-3,
                                       **kw).values,
                r.render(vol, tf, cam, **kw),
                r.render(vol, tf, cam, filtering="texture", **kw),
                r.render(vol, tf, cam, interpolation="nearest", **kw),
                r.visibility_histogram(vol, tf, cam, method="compute", interpolation="nearest",
                                       **kw).values,
            ]
            assert r._textures.texels == layout
    for a, b in zip(out["pair"], out["voxel"]):
        np.testing.assert_array_equal(a, b)
    # both ends are seen: with nearest interpolation the lowest and highest bins, where only
    # values within 1/64 of the ends fall, hold visibility
    vh = out["voxel"][-1]
    assert vh[0] > 0 and vh[-1] > 0


@pytest.mark.parametrize("dtype", [np.uint8, np.float32])
def test_wide_volumes_gather_the_same_texels(gl_context, dtype):
    # gather4 and gather_pair aim at (i + 1) / n, taken as a product with 1 / n: within an ulp
    # of the quotient, half a texel inside the footprint even for thousands of texels a row,
    # so every sample reads the voxel layout's corners (pairs for uint8, gather for float32)
    rng = np.random.default_rng(13)
    data = rng.integers(0, 255, size=(4, 6, 2047)).astype(dtype)   # the 3-D limit: 2048
    vol = vdtf.Volume(data)
    c = vol.center
    # a slightly oblique orthographic view along y, a pixel a voxel across the 2047 of x
    cam = vdtf.Camera.look_at(c + np.array([40.0, -400.0, 30.0]), c, up=(0, 0, 1),
                              projection="orthographic", height=8.0, size=(2048, 8))
    out = {}
    for layout in ("voxel", "pair"):
        with vdtf.Renderer(context=gl_context, data_layout=layout) as r:
            kw = dict(bins=64, slices=16)
            out[layout] = (r.visibility_histogram(vol, TF, cam, method="compute", **kw).values,
                           r.render(vol, TF, cam, **kw))
            assert r._textures.cell_layout == {"voxel": 0, "pair": 4 if dtype == np.uint8
                                               else 3}[layout]
    for a, b in zip(out["pair"], out["voxel"]):
        np.testing.assert_array_equal(a, b)
    assert out["voxel"][0].sum() > 0
