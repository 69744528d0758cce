"""The GPU renderer against the float64 reference (runs on Mesa llvmpipe in CI)."""

import gc
from pathlib import Path

import numpy as np
import pytest

import vdtf
from vdtf import reference as ref
from vdtf.gl.diagnostics import next_gl_names, resident_bytes

from conftest import rel_l1

METHODS = ("compute", "scatter", "gather")


def _smooth_noise(dtype):
    return vdtf.datasets.noise((20, 24, 28), seed=5, smoothness=2.5, dtype=dtype)


VOLUMES = {
    "tooth": lambda: vdtf.datasets.tooth(),
    "shells": lambda: vdtf.datasets.shells(32, smooth=1.0),
    "noise-u8": lambda: _smooth_noise(np.uint8),
    "noise-u16": lambda: _smooth_noise(np.uint16),
    "noise-i16": lambda: vdtf.Volume(_smooth_noise(np.uint16).data.astype(np.int32)
                                     .__sub__(32768).astype(np.int16)),
    "noise-f32": lambda: _smooth_noise(np.float32),
}
CAMERAS = {
    "ortho-face": dict(azimuth=0, elevation=0, projection="orthographic"),
    "ortho-oblique": dict(azimuth=37, elevation=23, projection="orthographic"),
    "persp-face": dict(azimuth=90, elevation=0, projection="perspective"),
    "persp-oblique": dict(azimuth=-52, elevation=31, projection="perspective"),
}
TF = vdtf.GaussianMixture([0.25, 0.55, 0.8], [0.08, 0.05, 0.1], [0.3, 0.6, 0.9])


@pytest.fixture(scope="module")
def volumes():
    return {k: f() for k, f in VOLUMES.items()}


@pytest.mark.parametrize("vol_name", list(VOLUMES))
@pytest.mark.parametrize("cam_name", list(CAMERAS))
@pytest.mark.parametrize("interpolation,tol", [("nearest", 1e-4), ("linear", 1e-3)])
def test_methods_agree_with_reference(renderer, volumes, vol_name, cam_name, interpolation, tol):
    vol = volumes[vol_name]
    cam = vdtf.Camera.orbit(size=(29, 23), **CAMERAS[cam_name])
    kw = dict(bins=64, slices=40, interpolation=interpolation)
    expected = ref.visibility_histogram(vol, TF, cam, **kw)
    assert expected.total > 1.0
    for method in METHODS:
        vh = renderer.visibility_histogram(vol, TF, cam, method=method, **kw)
        assert vh.method == method
        assert vh.values.dtype == np.float64
        assert rel_l1(vh, expected) <= tol, (method, rel_l1(vh, expected))


@pytest.mark.parametrize("method", ["compute", "slices"])
@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_render_matches_reference_and_histogram(renderer, method, projection):
    vol = vdtf.datasets.shells(32, smooth=1.0)
    cam = vdtf.Camera.orbit(30, 20, projection=projection, size=(31, 27))
    img = renderer.render(vol, TF, cam, slices=48, bins=64, method=method)
    assert img.dtype == np.float32 and img.shape == (27, 31, 4)
    expected = ref.render(vol, TF, cam, slices=48, bins=64)
    assert np.abs(img - expected).max() < 1e-4
    vh = renderer.visibility_histogram(vol, TF, cam, slices=48, bins=64)
    assert vh.total == pytest.approx(float(img[..., 3].astype(np.float64).sum()), rel=1e-4)


def test_image_orientation_matches_reference(renderer):
    # a block in one corner of the volume must appear in the same image corner
    data = np.zeros((16, 16, 16), np.float32)
    data[:, 10:, 12:] = 1.0
    vol = vdtf.Volume(data)
    cam = vdtf.Camera.look_at((7.5, 7.5, 60), (7.5, 7.5, 7.5), up=(0, 1, 0),
                              projection="orthographic", height=15.0, size=(12, 12))
    tf = vdtf.GaussianMixture([1.0], [0.1], [0.9])
    img = renderer.render(vol, tf, cam, slices=32, bins=16)
    expected = ref.render(vol, tf, cam, slices=32, bins=16)
    np.testing.assert_allclose(img, expected, atol=1e-5)
    # x to the right and y up: the block (high x, high y) is in the top-right corner
    assert img[:2, -2:, 3].min() > 0.5 and img[-3:, :3, 3].max() < 1e-12


def test_background_is_composited(renderer):
    vol = vdtf.datasets.shells(16)
    cam = vdtf.Camera.orbit(10, 10, size=(16, 16))
    img = renderer.render(vol, TF, cam, slices=16, bins=32, background=(1, 1, 1))
    plain = renderer.render(vol, TF, cam, slices=16, bins=32)
    np.testing.assert_allclose(img[..., :3], plain[..., :3] + (1 - plain[..., 3:4]), atol=1e-6)


def test_gradient_matches_reference(renderer):
    vol = _smooth_noise(np.uint8)
    cam = vdtf.Camera.orbit(30, 20, size=(24, 24))
    imp = np.linspace(0, 1, 32) ** 2
    for normalized in (True, False):
        g_ref = ref.visibility_gradient(vol, TF, cam, imp, normalized=normalized, bins=32,
                                        slices=32)
        g_gpu = renderer.visibility_gradient(vol, TF, cam, imp, normalized=normalized, bins=32,
                                             slices=32)
        assert g_gpu.value == pytest.approx(g_ref.value, rel=1e-5)
        scale = np.abs(g_ref.grad_opacity).max()
        assert np.abs(g_gpu.grad_opacity - g_ref.grad_opacity).max() <= 1e-3 * scale


def test_many_bins_use_global_accumulation(renderer):
    vol = _smooth_noise(np.float32)
    cam = vdtf.Camera.orbit(30, 20, size=(16, 16))
    tf = vdtf.GaussianMixture([0.5], [0.3], [0.4])
    expected = ref.visibility_histogram(vol, tf, cam, bins=4096, slices=24)
    vh = renderer.visibility_histogram(vol, tf, cam, bins=4096, slices=24)
    assert rel_l1(vh, expected) < 1e-3
    g = renderer.visibility_gradient(vol, tf, cam, tf, bins=8192, slices=16)
    g_ref = ref.visibility_gradient(vol, tf, cam, tf, bins=8192, slices=16)
    scale = np.abs(g_ref.grad_opacity).max()
    assert np.abs(g.grad_opacity - g_ref.grad_opacity).max() <= 2e-3 * scale


def test_compute_histogram_is_deterministic(renderer):
    vol = vdtf.datasets.tooth()
    cam = vdtf.Camera.orbit(40, 10, size=(48, 48))
    runs = [renderer.visibility_histogram(vol, TF, cam, bins=128, slices=64).values
            for _ in range(3)]
    assert all(np.array_equal(runs[0], r) for r in runs[1:])


def test_view_missing_the_volume(renderer):
    vol = vdtf.datasets.box((8, 8, 8))
    cam = vdtf.Camera.look_at((100, 0, 0), (200, 0, 0), projection="perspective", size=(8, 8))
    for method in METHODS:
        vh = renderer.visibility_histogram(vol, TF, cam, bins=16, method=method)
        assert vh.total == 0.0
    assert renderer.render(vol, TF, cam, bins=16)[..., 3].max() == 0.0


def test_renderer_size_overrides_camera(gl_context):
    with vdtf.Renderer(size=(12, 10), context=gl_context) as r:
        img = r.render(vdtf.datasets.shells(16), TF, vdtf.Camera.orbit(size=(64, 64)), slices=8)
    assert img.shape == (10, 12, 4)


def test_release_is_idempotent_and_final(gl_context):
    r = vdtf.Renderer(context=gl_context)
    r.visibility_histogram(vdtf.datasets.box((4, 4, 4)), TF, vdtf.Camera.orbit(size=(4, 4)),
                           bins=8, slices=4)
    r.release()
    r.release()
    with pytest.raises(RuntimeError, match="released"):
        r.render(vdtf.datasets.box((4, 4, 4)), TF, vdtf.Camera.orbit(size=(4, 4)))


def test_own_context_renderer(gl_context):  # skipped (failed in CI) without GL
    with vdtf.Renderer() as r:
        assert "GL_NO_ERROR" == r.ctx.error
        vh = r.visibility_histogram(vdtf.datasets.box((4, 4, 4), value=1.0), TF,
                                    vdtf.Camera.orbit(size=(4, 4)), bins=8, slices=4)
    assert vh.total > 0


def test_volume_uploaded_once(renderer):
    vol = vdtf.datasets.shells(16)
    cam = vdtf.Camera.orbit(size=(8, 8))
    renderer.visibility_histogram(vol, TF, cam, bins=16, slices=8)
    tex = renderer.textures.data
    renderer.visibility_histogram(vol, TF.with_params(TF.params * 0.9), cam, bins=16, slices=8)
    assert renderer.textures.data is tex
    other = vdtf.datasets.shells(16)
    renderer.visibility_histogram(other, TF, cam, bins=16, slices=8)
    assert renderer.textures.data is not tex


def test_texture_dtype_follows_data(gl_context):
    cam = vdtf.Camera.orbit(size=(4, 4))
    # one value a texel in the data's own type; in the cell layout (the default where it fits)
    # four of them, or a uint8 cell's eight corners packed in two 32-bit words
    # in the pair layout a voxel and its z neighbour, twice the bits, unsigned (floats: gather)
    for layout in ("voxel", "cell", "gather", "pair"):
        with vdtf.Renderer(context=gl_context, data_layout=layout) as r:
            for dtype, nbytes in [(np.uint8, 1), (np.uint16, 2), (np.int16, 2), (np.float32, 4)]:
                vol = vdtf.Volume(np.arange(64, dtype=dtype).reshape(4, 4, 4))
                r.visibility_histogram(vol, TF, cam, bins=8, slices=4)
                tex = r.textures.data
                if layout == "pair" and dtype != np.float32:
                    assert tex.dtype == f"u{2 * nbytes}" and tex.components == 1
                    assert (tex.width, tex.height, tex.layers) == (4, 4, 4)
                elif layout in ("gather", "pair"):   # a 2-D array texture, a layer a z slice
                    assert tex.dtype[-1] == str(nbytes) and tex.components == 1
                    assert (tex.width, tex.height, tex.layers) == (4, 4, 4)
                elif layout == "voxel":
                    assert tex.dtype[-1] == str(nbytes) and tex.components == 1
                elif dtype == np.uint8:
                    assert tex.dtype == "u4" and tex.components == 2
                else:
                    assert tex.dtype[-1] == str(nbytes) and tex.components == 4


def test_thousand_calls_leave_nothing_behind(renderer):
    vol = vdtf.datasets.shells(12)
    cam = vdtf.Camera.orbit(size=(8, 8))
    ctx = renderer.ctx

    def run(i):
        tf = TF.with_params(TF.params * (1 - i / 2000))
        renderer.visibility_histogram(vol, tf, cam, bins=16, slices=4)
        if i % 20 == 0:  # the other passes too, less often
            renderer.visibility_histogram(vol, tf, cam, bins=16, slices=4, method="scatter")
            renderer.visibility_histogram(vol, tf, cam, bins=16, slices=4, method="gather")
            renderer.render(vol, tf, cam, slices=4, bins=16)
            renderer.render(vol, tf, cam, slices=4, bins=16, method="slices")
            renderer.visibility_gradient(vol, tf, cam, tf, bins=16, slices=4)

    for i in range(40):  # warm up: every program, buffer and target exists
        run(i)
    gc.collect()
    names, rss = next_gl_names(ctx), resident_bytes()
    caches = (len(renderer.resources.programs), len(renderer.resources.buffers), len(renderer.resources.tables))
    for i in range(1000):
        run(i)
    gc.collect()
    # a leak of one object per call would move the next names by >= 1000 (50 for the rarer
    # passes); a cache filling one more slot moves them by one
    assert all(after - before <= 2 for after, before in zip(next_gl_names(ctx), names))
    assert (len(renderer.resources.programs), len(renderer.resources.buffers), len(renderer.resources.tables)) == caches
    assert resident_bytes() - rss < 32 * 2**20


def test_leak_check_can_fail(renderer):
    # the probe of the test above does see objects that are left alive
    ctx = renderer.ctx
    before = next_gl_names(ctx)
    kept = [ctx.buffer(reserve=4) for _ in range(5)]
    after = next_gl_names(ctx)
    assert after[0] >= before[0] + 5
    for b in kept:
        b.release()


def test_volume_beyond_the_texture_limit(gl_context):
    # on_large="error" refuses it naming the limit; the default runs it in bricks, and the VH
    # is the reference's (a constant volume: every sample in bin 0)
    with vdtf.Renderer(context=gl_context) as renderer:
        limit = renderer.max_3d_texture_size
    data = np.broadcast_to(np.zeros(1, np.uint8), (2, 2, limit + 1))
    vol = vdtf.Volume(np.ascontiguousarray(data))
    cam = vdtf.Camera.orbit(size=(4, 4))
    with vdtf.Renderer(context=gl_context, on_large="error") as r:
        with pytest.raises(ValueError, match=str(limit)):
            r.visibility_histogram(vol, TF, cam, bins=8, slices=2)
    with vdtf.Renderer(context=gl_context) as r:
        vh = r.visibility_histogram(vol, TF, cam, bins=8, slices=2)
    want = ref.visibility_histogram(vol, TF, cam, bins=8, slices=2)
    assert vh.info["bricks"] > 1
    assert np.abs(vh.values - want.values).sum() <= 1e-6 * want.total


def test_bad_method_names(renderer):
    vol = vdtf.datasets.box((4, 4, 4))
    cam = vdtf.Camera.orbit(size=(4, 4))
    with pytest.raises(ValueError, match="method"):
        renderer.visibility_histogram(vol, TF, cam, method="magic")
    with pytest.raises(ValueError, match="method"):
        renderer.render(vol, TF, cam, method="raytrace")
    with pytest.raises(ValueError, match="bins"):
        renderer.visibility_histogram(vol, TF, cam, bins=1)


@pytest.mark.parametrize("method", ["compute", "slices"])
@pytest.mark.parametrize("interpolation", ["linear", "nearest"])
def test_shading_matches_reference(renderer, method, interpolation):
    vol = vdtf.datasets.shells(24, smooth=1.5)
    cam = vdtf.Camera.orbit(30, 20, projection="perspective", size=(21, 19))
    kw = dict(slices=32, bins=64, interpolation=interpolation)
    img = renderer.render(vol, TF, cam, shading=True, method=method, **kw)
    expected = ref.render(vol, TF, cam, shading=True, **kw)
    plain = ref.render(vol, TF, cam, **kw)
    assert np.abs(img - expected).max() < 1e-4
    # shading darkens the colour (factor in [0.3, 1]) and leaves the opacity alone
    np.testing.assert_array_equal(expected[..., 3], plain[..., 3])
    assert expected[..., :3].sum() < 0.95 * plain[..., :3].sum()
    assert np.all(expected[..., :3] >= 0.3 * plain[..., :3] - 1e-12)


def test_no_gradient_texture_without_shading(gl_context):
    with vdtf.Renderer(context=gl_context) as r:
        vol = vdtf.datasets.shells(16)
        r.render(vol, TF, vdtf.Camera.orbit(size=(8, 8)), slices=8)
        assert r.textures.gradient is None
        r.render(vol, TF, vdtf.Camera.orbit(size=(8, 8)), slices=8, shading=True)
        assert r.textures.gradient is not None


def test_auto_runs_the_fastest_measured_method(renderer):
    vol = vdtf.datasets.shells(16)
    vh = renderer.visibility_histogram(vol, TF, vdtf.Camera.orbit(size=(8, 8)), bins=16,
                                       slices=8)
    timings = renderer.calibration
    assert set(timings) == {"compute", "scatter"}
    assert vh.method == min(timings, key=timings.get) == renderer.auto_method()


def test_survives_a_pyvista_plotter_in_the_same_process(gl_context):
    # VTK's off-screen EGL window tears down the EGL display it used; vdtf's context lives on a
    # display of its own (Mesa's surfaceless platform here), so nothing is lost: no warning,
    # no second upload, the same histogram (tests/test_pyvista_coexist.py has the long run)
    import warnings

    import pyvista as pv

    vol = vdtf.datasets.shells(16)
    cam = vdtf.Camera.orbit(size=(16, 16))
    with vdtf.Renderer() as r:
        before = r.visibility_histogram(vol, TF, cam, bins=16, slices=16)
        uploads = r.stats["uploads"]
        pl = pv.Plotter(off_screen=True, window_size=(32, 32))
        pl.add_mesh(pv.Sphere())
        pl.screenshot()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            during = r.visibility_histogram(vol, TF, cam, bins=16, slices=16)
            pl.close()
            del pl
            gc.collect()  # VTK finalizes its window (and the EGL display) here, not later
            after = r.visibility_histogram(vol, TF, cam, bins=16, slices=16)
        np.testing.assert_array_equal(during.values, before.values)
        np.testing.assert_array_equal(after.values, before.values)
        if r.platform == "surfaceless":
            assert not caught and r.stats["uploads"] == uploads


def test_texture_filtering_after_a_lost_context_draws_from_the_live_one(gl_context, monkeypatch):
    # the volume's data, gradient and filtered textures are one object, dropped as one piece
    # when the context is lost: render(filtering="texture") must not reuse a filtered texture
    # of the dead context (it used to: the volume was re-uploaded, the filtered copy was not)
    import warnings

    import pyvista as pv

    vol = vdtf.datasets.noise((12, 12, 12), seed=2, smoothness=2.0, dtype=np.uint8)
    tf = vdtf.GaussianMixture([0.4], [0.2], [0.5])
    cam = vdtf.Camera.orbit(30, 20, size=(16, 16))
    kw = dict(slices=16, bins=16, filtering="texture", shading=True)
    # the device display is the one VTK terminates: there the context is really lost
    monkeypatch.setenv("VDTF_GL_BACKEND", "device")
    with vdtf.Renderer() as r:
        before = r.render(vol, tf, cam, **kw)
        dead = r.textures.filtered
        assert dead is not None and dead.ctx is r.ctx
        pl = pv.Plotter(off_screen=True, window_size=(32, 32))
        pl.add_mesh(pv.Sphere())
        pl.screenshot()
        pl.close()
        del pl
        gc.collect()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            after = r.render(vol, tf, cam, **kw)
        assert any("context was lost" in str(w.message) for w in caught)
        for tex in (r.textures.data, r.textures.gradient, r.textures.filtered):
            assert tex is not None and tex.ctx is r.ctx  # all made on the live context
        assert r.textures.filtered is not dead
        np.testing.assert_array_equal(after, before)


def test_early_ray_termination_bounds_the_alpha_error(renderer):
    # an almost opaque scene: rays stop once T <= 1e-3, so alpha falls short by at most 1e-3;
    # GPU and reference stop at the same samples
    vol = vdtf.datasets.shells(24, smooth=1.0)
    tf = vdtf.GaussianMixture([0.33, 0.66, 1.0], [0.1, 0.1, 0.1], [1.0, 1.0, 1.0])
    cam = vdtf.Camera.orbit(20, 10, size=(24, 24))
    full = ref.render(vol, tf, cam, slices=48, bins=64, min_transmittance=0.0)
    cut = ref.render(vol, tf, cam, slices=48, bins=64, min_transmittance=1e-3)
    gpu = renderer.render(vol, tf, cam, slices=48, bins=64, min_transmittance=1e-3)
    diff = full[..., 3] - cut[..., 3]
    assert diff.min() >= 0 and diff.max() <= 1e-3 and diff.max() > 0
    assert np.abs(gpu - cut).max() < 1e-4
    vh = renderer.visibility_histogram(vol, tf, cam, slices=48, bins=64)
    assert vh.total == pytest.approx(full[..., 3].sum(), rel=1e-6)
    with pytest.raises(ValueError, match="min_transmittance"):
        renderer.render(vol, tf, cam, min_transmittance=1.0)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.int16, np.float32])
def test_texture_filtering_is_close_to_the_exact_image(renderer, dtype):
    # the texture unit's trilinear filter (render only): the same picture up to its weight
    # precision; the exact shader path is untouched
    vol = vdtf.datasets.noise((24, 24, 24), seed=4, smoothness=3.0, dtype=dtype)
    tf = vdtf.GaussianMixture([0.3, 0.6], [0.15, 0.1], [0.3, 0.5])
    cam = vdtf.Camera.orbit(30, 20, size=(24, 24))
    exact = renderer.render(vol, tf, cam, slices=48, bins=64, colormap="viridis")
    fast = renderer.render(vol, tf, cam, slices=48, bins=64, filtering="texture",
                           colormap="viridis")
    assert renderer.textures.filtered is not None
    assert np.abs(fast - exact).max() < 0.02
    assert np.abs(fast[..., 3] - exact[..., 3]).mean() < 2e-3
    np.testing.assert_allclose(renderer.render(vol, tf, cam, slices=48, bins=64,
                                               colormap="viridis"), exact)
    with pytest.raises(ValueError, match="filtering"):
        renderer.render(vol, tf, cam, filtering="bilinear")


@pytest.mark.parametrize("method", ["compute", "slices"])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.int16, np.float32])
def test_texture_filtering_in_z_pairs_takes_the_shaders_z_weight(renderer, dtype, method):
    # the filtered copy holds z pairs: the texture unit filters x and y, the shader z with the
    # exact path's weight. On a volume constant in x and y the bilinear weights only ever meet
    # equal texels, so the image is the exact one up to float rounding (a 3-D copy's trilinear
    # filter may weight z with 8 fractional bits: 3e-2 on llvmpipe's uint8 path)
    profile = np.random.default_rng(3).integers(0, 256, 20).astype(np.float64)
    if dtype in (np.uint16, np.int16):
        profile = profile * 257 - (32768 if dtype == np.int16 else 0)
    data = np.broadcast_to(profile.astype(dtype)[:, None, None], (20, 18, 16)).copy()
    vol = vdtf.Volume(data)
    tf = vdtf.GaussianMixture([0.3, 0.6], [0.15, 0.1], [0.3, 0.5])
    cam = vdtf.Camera.orbit(30, 20, size=(24, 24))
    kw = dict(slices=48, bins=64, colormap="viridis", method=method)
    exact = renderer.render(vol, tf, cam, **kw)
    fast = renderer.render(vol, tf, cam, filtering="texture", **kw)
    assert renderer.textures.filter_pairs
    assert exact[..., 3].max() > 0.3
    np.testing.assert_allclose(fast, exact, rtol=0, atol=1e-5)


def test_texture_filtering_takes_a_3d_copy_where_the_pairs_do_not_fit(gl_context):
    # the pairs take twice the voxels' bytes; a budget one byte short of them gets the 3-D copy
    # (the voxels' bytes), one short of that none: the shader interpolates
    from vdtf.gl.textures import VolumeTextures

    # (the volume and tolerance of test_texture_filtering_is_close_to_the_exact_image)
    vol = vdtf.datasets.noise((24, 24, 24), seed=4, smoothness=3.0, dtype=np.uint8)
    tf = vdtf.GaussianMixture([0.3, 0.6], [0.15, 0.1], [0.3, 0.5])
    cam = vdtf.Camera.orbit(30, 20, size=(24, 24))
    kw = dict(slices=48, bins=64, colormap="viridis")
    n = 24**3
    for budget, pairs, nbytes in ((3 * n, True, 3 * n), (3 * n - 1, False, 2 * n),
                                  (2 * n - 1, None, n)):
        with vdtf.Renderer(context=gl_context, memory_budget=budget, data_layout="voxel") as r:
            exact = r.render(vol, tf, cam, **kw)
            fast = r.render(vol, tf, cam, filtering="texture", **kw)
            assert r.textures.nbytes == nbytes
            if pairs is None:
                assert r.textures.filtered is None
                np.testing.assert_array_equal(fast, exact)
            else:
                assert r.textures.filter_pairs == pairs
                assert np.abs(fast - exact).max() < 0.02
    # deeper than the driver's array layers: the 3-D copy too
    tex = VolumeTextures(gl_context, vol, 2048, max_layers=23, layout="voxel")
    try:
        assert tex.filtered_texture(vol) is not None and not tex.filter_pairs
        assert tex.filtered.depth == 24
    finally:
        tex.release()


def test_image_baseline_on_llvmpipe(renderer):
    # a 64x64 image and its VH stored once on Mesa llvmpipe: compared with a tolerance, and only
    # on that renderer (other drivers round differently; the reference tests cover them)
    base = np.load(Path(__file__).parent / "baselines" / "tooth_64.npz")
    if "llvmpipe" not in renderer.renderer_string:
        pytest.skip(f"baseline made on llvmpipe, this is {renderer.renderer_string}")
    vol = vdtf.datasets.tooth()
    tf = vdtf.GaussianMixture([0.45, 0.63, 0.9], [0.04, 0.04, 0.04], [0.3, 0.6, 0.9])
    cam = vdtf.Camera.orbit(30, 20, size=(64, 64))
    img = renderer.render(vol, tf, cam, slices=128, bins=128, colormap="viridis")  # as stored
    vh = renderer.visibility_histogram(vol, tf, cam, slices=128, bins=128)
    assert np.abs(img - base["image"].astype(np.float32)).max() < 2e-3
    assert rel_l1(vh, base["vh"]) < 1e-5


def test_slice_colour_path_composites_with_the_compensated_optical_depth(renderer):
    # a faint uniform box through 2048 slices: multiplying T by exp(-e) slice after slice
    # (the colour path did) drifted by 3.8e-4 of the alpha; the compensated optical depth of
    # common.glsl's composite(), now used by every pass, stays at float32 rounding
    vol = vdtf.datasets.box((16, 16, 16), value=1.0)
    tf = vdtf.GaussianMixture([1.0], [0.2], [0.02])
    cam = vdtf.Camera.orbit(0, 0, projection="orthographic", size=(8, 8))
    kw = dict(slices=2048, bins=16, min_transmittance=0.0)
    expected = ref.render(vol, tf, cam, **kw)
    inside = expected[..., 3] > 0
    assert inside.sum() >= 16
    for method in ("slices", "compute"):
        img = renderer.render(vol, tf, cam, method=method, **kw)
        rel = np.abs(img[..., 3] - expected[..., 3])[inside] / expected[..., 3][inside]
        assert rel.max() < 2e-6, method
        np.testing.assert_allclose(img[..., :3], expected[..., :3], rtol=2e-6, atol=1e-9)


def test_image_passes_leave_the_extinction_table_out(gl_context):
    # an image pass reads a bin's extinction from the colour table's fourth channel, so it
    # uploads no separate extinction table; a histogram pass does
    vol = vdtf.datasets.shells(12)
    cam = vdtf.Camera.orbit(size=(8, 8))
    with vdtf.Renderer(context=gl_context) as r:
        for method in ("compute", "slices"):
            r.render(vol, TF, cam, bins=16, slices=8, method=method)
        assert {key[0] for key in r._res.tables} == {"colors"}
        r.visibility_histogram(vol, TF, cam, bins=16, slices=8, method="compute")
        assert "ext" in {key[0] for key in r._res.tables}
