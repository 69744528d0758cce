"""pyvista beside vdtf in one process, lost contexts, and the memory budget.

VTK's off-screen render window terminates the EGL display it used when it is finalized;
vdtf's context lives on a display of its own (Mesa's surfaceless platform on llvmpipe), so
plotters come and go without vdtf losing anything. Where a context is lost anyway (the device
display VTK shares, forced here with ``VDTF_GL_BACKEND=device``), the renderer recovers once per
loss with one warning per renderer. The memory budget is decided from shape × dtype before
anything is uploaded.

The full 1000-cycle run is ``benchmarks/pyvista_coexist.py`` (docs/benchmarks.md); the test
below runs :data:`CYCLES` of them (about 0.2 s a cycle on llvmpipe, most of it VTK's).
"""

import gc
import types
import warnings
import weakref

import numpy as np
import pytest

import vdtf
from vdtf import reference as ref
from vdtf.gl.diagnostics import next_gl_names, resident_bytes
from vdtf.gl.context import context_platform, default_memory_budget, memory_info
from vdtf.gl.textures import (DownsampledWarning, downsample, plan_upload, texture_bytes)

pv = pytest.importorskip("pyvista")

#: pyvista/vdtf cycles of the interleaving test (the benchmark runs 1000).
CYCLES = 80

TF = vdtf.GaussianMixture([0.35, 0.8], [0.1, 0.08], [0.4, 0.7])


def _plotter_cycle(grid, size=32):
    """Create, render, screenshot and close a pyvista off-screen plotter; collect it."""
    pl = pv.Plotter(off_screen=True, window_size=(size, size))
    pl.add_volume(grid, mapper="smart", show_scalar_bar=False)
    shot = pl.screenshot(return_img=True)
    pl.close()
    del pl
    gc.collect()  # VTK finalizes the window (and terminates its EGL display) here
    return shot


def test_interleaved_pyvista_plotters_lose_nothing(gl_context):
    vol = vdtf.datasets.shells(40)   # 256 KiB of float32: a re-upload per cycle would show
    cam = vdtf.Camera.orbit(30, 20, size=(24, 24))
    grid = vol.to_pyvista()
    with vdtf.Renderer() as r, warnings.catch_warnings():
        warnings.simplefilter("error")  # any warning (a lost context, ...) fails the test
        assert r.platform == context_platform(r.ctx)

        def vdtf_calls():
            vh = r.visibility_histogram(vol, TF, cam, bins=32, slices=24, method="compute")
            img = r.render(vol, TF, cam, bins=32, slices=24)
            return vh.values, img

        vh0, img0 = vdtf_calls()
        ctx, tex = r.ctx, r.textures.data
        uploads = r.stats["uploads"]
        for _ in range(5):  # warm up VTK's and vdtf's caches
            _plotter_cycle(grid)
            vdtf_calls()
        gc.collect()
        names, rss = next_gl_names(ctx), resident_bytes()
        for _ in range(CYCLES):
            _plotter_cycle(grid)
            vh, img = vdtf_calls()
            # bit-identical to the first call: the compute VH is fixed point, the image the same
            # program on the same texture
            assert np.array_equal(vh, vh0) and np.array_equal(img, img0)
        gc.collect()
        assert r.ctx is ctx and r.textures.data is tex           # the same context and texture
        assert r.stats == {"uploads": uploads, "contexts": 1, "contexts_lost": 0}
        assert all(a - b <= 2 for a, b in zip(next_gl_names(ctx), names))
        assert resident_bytes() - rss < 12 * 2**20  # one leaked volume per cycle would be 20 MiB
        assert ctx.error == "GL_NO_ERROR"


def test_vdtf_between_two_screenshots_of_one_plotter(gl_context):
    # vdtf makes its own context current for a call and leaves it so; VTK makes its own current
    # again before it draws: its second screenshot is the first, and vdtf's results are too
    vol = vdtf.datasets.shells(16)
    cam = vdtf.Camera.orbit(size=(16, 16))
    with vdtf.Renderer() as r:
        before = r.visibility_histogram(vol, TF, cam, bins=16, slices=16)
        pl = pv.Plotter(off_screen=True, window_size=(32, 32))
        pl.add_volume(vol.to_pyvista(), mapper="smart", show_scalar_bar=False)
        first = pl.screenshot(return_img=True)
        during = r.visibility_histogram(vol, TF, cam, bins=16, slices=16)
        pl.render()
        second = pl.screenshot(return_img=True)
        pl.close()
        del pl
        gc.collect()
        after = r.visibility_histogram(vol, TF, cam, bins=16, slices=16)
        assert np.array_equal(first, second)
        assert np.array_equal(during.values, before.values)
        assert np.array_equal(after.values, before.values)


def test_a_lost_context_recovers_with_one_warning(gl_context, monkeypatch):
    # on the device display (the one VTK terminates) the context really is lost after every
    # plotter: each loss costs one new context and one upload; the renderer warns once
    monkeypatch.setenv("VDTF_GL_BACKEND", "device")
    vol = vdtf.datasets.noise((12, 12, 12), seed=3, smoothness=2.0, dtype=np.uint8)
    cam = vdtf.Camera.orbit(30, 20, size=(16, 16))
    grid = vol.to_pyvista()
    with vdtf.Renderer() as r:
        assert r.platform == "device"
        first = r.visibility_histogram(vol, TF, cam, bins=16, slices=16, method="compute")
        img0 = r.render(vol, TF, cam, bins=16, slices=16, shading=True)
        uploads = r.stats["uploads"]
        dead = []
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for i in range(3):
                dead.append((weakref.ref(r.ctx), weakref.ref(r.textures)))
                _plotter_cycle(grid)
                vh = r.visibility_histogram(vol, TF, cam, bins=16, slices=16, method="compute")
                img = r.render(vol, TF, cam, bins=16, slices=16, shading=True)
                assert np.array_equal(vh.values, first.values) and np.array_equal(img, img0)
                assert r.textures.data.ctx is r.ctx and r.textures.gradient.ctx is r.ctx
        lost = [w for w in caught if "context was lost" in str(w.message)]
        assert len(lost) == 1 and len(caught) == 1
        assert r.stats["contexts_lost"] == 3 and r.stats["contexts"] == 4
        assert r.stats["uploads"] == uploads + 3     # the volume went up again once per loss
        gc.collect()
        # nothing of a dead context is kept: not the moderngl context, not the textures
        assert all(c() is None and t() is None for c, t in dead)


# ------------------------------------------------------------------ memory budget
def test_over_budget_raises_before_anything_is_uploaded(gl_context):
    vol = vdtf.datasets.shells(24)            # 24³ float32: 55,296 bytes
    need = texture_bytes(vol.shape, vol.data.dtype)
    assert need == 24 ** 3 * 4
    cam = vdtf.Camera.orbit(size=(8, 8))
    with vdtf.Renderer(memory_budget=50_000, on_large="error") as r:
        with pytest.raises(ValueError) as err:
            r.visibility_histogram(vol, TF, cam, bins=16, slices=8, method="compute")
        msg = str(err.value)
        for part in ("24x24x24", "55,296 bytes", "50,000 bytes", "memory_budget",
                     "on_large='downsample'"):
            assert part in msg, (part, msg)
        assert r.textures is None and r.stats["uploads"] == 0
        # exactly at the budget it goes up whole
        r.memory_budget = need
        vh = r.visibility_histogram(vol, TF, cam, bins=16, slices=8, method="compute")
        assert vh.info["downsampled"] is None and r.stats["uploads"] == 1


def test_over_budget_downsamples_and_says_so(gl_context):
    vol = vdtf.datasets.noise((30, 21, 25), seed=1, smoothness=2.0)   # (nz, ny, nx) float32
    cam = vdtf.Camera.orbit(30, 20, size=(16, 16))
    budget = 3000                       # f = 3 fits: ceil((30, 21, 25) / 3) = (10, 7, 9)
    assert texture_bytes((15, 11, 13), np.float32) > budget >= texture_bytes((10, 7, 9), np.float32)
    with vdtf.Renderer(memory_budget=budget, on_large="downsample") as r:
        with pytest.warns(DownsampledWarning, match=r"f = 3: 9x7x10"):
            vh = r.visibility_histogram(vol, TF, cam, bins=16, slices=16, method="compute")
        assert vh.info["downsampled"] == (9, 7, 10)
        assert r.textures.data.size == (9, 7, 10) and r.stats["uploads"] == 1
        img = r.render(vol, TF, cam, bins=16, slices=16)      # no second warning, no upload
        assert r.stats["uploads"] == 1
        # what was drawn is exactly the downsampled volume, seen by the original's camera with
        # the original's opacity unit: the same program on the same texture, bit for bit
        sub = downsample(vol, 3)
        assert sub.dims == (9, 7, 10) and sub.value_range == vol.value_range
        # every 3rd voxel, centred: the (n - 1) % 3 left-over voxels split between both ends
        np.testing.assert_array_equal(sub.data, vol.data[1::3, 1::3, 0::3])
        view = cam.resolve(vol)
        unit = float(np.min(vol.spacing))
        with vdtf.Renderer() as plain:
            expect = plain.visibility_histogram(sub, TF, view, bins=16, slices=16,
                                                opacity_unit=unit, method="compute")
            expect_img = plain.render(sub, TF, view, bins=16, slices=16, opacity_unit=unit)
        np.testing.assert_array_equal(vh.values, expect.values)
        np.testing.assert_array_equal(img, expect_img)
        # and the reference agrees on the downsampled scene (float32 vs float64)
        oracle = ref.visibility_histogram(sub, TF, view, bins=16, slices=16, opacity_unit=unit)
        assert np.abs(vh.values - oracle.values).sum() <= 1e-3 * oracle.total


def test_a_1024_cubed_uint16_volume_is_decided_from_shape_and_dtype():
    # no 2 GiB allocation: the plan reads only shape, dtype and the value range
    data = np.broadcast_to(np.zeros((), np.uint16), (1024, 1024, 1024))
    big = types.SimpleNamespace(data=data, shape=data.shape, dtype=data.dtype, value_range=(0.0, 65535.0),
                                data_range=(0.0, 65535.0))
    assert texture_bytes(big.shape, np.uint16) == 2 * 2**30
    with pytest.raises(ValueError, match=r"texture of 2\.00 GiB, over the memory budget of "
                                         r"1\.00 GiB.*memory_budget"):
        plan_upload(big, max_size=2048, budget=2**30, on_large="error")
    plan = plan_upload(big, max_size=2048, budget=2**30, on_large="downsample")
    assert plan.factor == 2 and plan.shape == (512, 512, 512) and plan.nbytes == 2**28
    # the driver's 3-D texture limit is the other bound
    plan = plan_upload(big, max_size=300, budget=None, on_large="downsample")
    assert plan.factor == 4 and plan.shape == (256, 256, 256)
    with pytest.raises(ValueError, match="3-D texture limit of 300"):
        plan_upload(big, max_size=300, budget=None, on_large="error")
    assert plan_upload(big, max_size=2048, budget=2 * 2**30, on_large="error").factor == 1


def test_shading_beyond_the_budget_names_it(gl_context):
    vol = vdtf.datasets.shells(16)                  # 16 KiB of data, 48 KiB of gradient
    cam = vdtf.Camera.orbit(size=(8, 8))
    with vdtf.Renderer(memory_budget=32 * 2**10, on_large="error") as r:
        r.render(vol, TF, cam, bins=16, slices=8)
        with pytest.raises(ValueError, match="gradient texture of 49,152 bytes.*budget of "
                                             "32,768 bytes.*shading=False"):
            r.render(vol, TF, cam, bins=16, slices=8, shading=True)
        # a filtered copy that does not fit is not made: the shader interpolates, exactly
        exact = r.render(vol, TF, cam, bins=16, slices=8)
        r.memory_budget = 16 * 2**10 + 100   # the data fits, the copy beside it does not
        r.invalidate()
        assert np.array_equal(r.render(vol, TF, cam, bins=16, slices=8, filtering="texture"),
                              exact)
        assert r.textures.filtered is None


def test_budget_keywords_are_checked(gl_context):
    for bad, exc in (("1GB", TypeError), (True, TypeError), (0, ValueError), (-5, ValueError),
                     (float("inf"), ValueError)):
        with pytest.raises(exc, match="memory_budget"):
            vdtf.Renderer(context=gl_context, memory_budget=bad)
    for bad, exc in (("crop", ValueError), (None, TypeError), (1, TypeError)):
        with pytest.raises(exc, match="on_large"):
            vdtf.Renderer(context=gl_context, on_large=bad)


def test_default_budget_on_a_software_rasterizer(gl_context):
    info = memory_info(gl_context)
    budget, source = default_memory_budget(gl_context)
    if info["source"] == "system memory":          # llvmpipe: half the available memory
        with open("/proc/meminfo") as f:
            avail = next(int(line.split()[1]) * 1024 for line in f
                         if line.startswith("MemAvailable:"))
        assert abs(budget - avail / 2) < 0.1 * avail and "system memory" in source
    else:                                          # a GPU: what its driver reports, or 4 GiB
        assert budget > 0 and source
