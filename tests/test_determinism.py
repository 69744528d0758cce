"""Determinism: the same inputs give the same results (issue 6).

* ``"compute"`` histograms are sums of 96-bit fixed-point integers (integer atomics are
  associative), so they are identical to the last bit whatever the order in which workgroups
  run: across calls, renderers, contexts and whatever ran in between.
* ``"scatter"`` and ``"gather"`` add float32 values by blending; the order of blended fragments
  is fixed by GL's primitive order, and on Mesa llvmpipe the results are bit-identical from run
  to run (measured, see docs/accuracy.md). Other drivers promise only float32 rounding, so there
  the test allows 1e-6 relative L1.
* ``visibility_gradient`` adds float32 values with shared-memory float atomics inside each
  workgroup, in an order GL does not fix: reproducible to float32 rounding (1e-6 of the
  gradient's size). llvmpipe happens to give identical bits; the test does not rely on it.
* The float64 reference is plain numpy and bit-identical.
"""

import numpy as np
import pytest

import vdtf
from vdtf import reference as ref

TF = vdtf.GaussianMixture([0.25, 0.55, 0.8], [0.08, 0.05, 0.1], [0.3, 0.6, 0.9])


@pytest.fixture(scope="module")
def scene():
    vol = vdtf.datasets.noise((20, 22, 24), seed=8, smoothness=2.0)
    cam = vdtf.Camera.orbit(40, 25, size=(40, 36))
    return vol, cam


def _is_llvmpipe(renderer):
    return "llvmpipe" in renderer.renderer_string


def _vh(renderer, vol, cam, **kw):
    kw = dict(dict(bins=64, slices=48), **kw)
    return renderer.visibility_histogram(vol, TF, cam, **kw).values


@pytest.mark.parametrize("bins", [64, 4096])   # shared-memory and global accumulation
@pytest.mark.parametrize("interpolation", ["nearest", "linear"])
def test_compute_histogram_is_bit_identical(renderer, gl_context, scene, bins, interpolation):
    vol, cam = scene
    kw = dict(bins=bins, interpolation=interpolation, method="compute")
    first = _vh(renderer, vol, cam, **kw)
    assert first.sum() > 1.0
    again = _vh(renderer, vol, cam, **kw)
    # other work in between: another volume, other bins, the slice path, a gradient
    renderer.visibility_histogram(vdtf.datasets.shells(16), TF, cam, bins=32, slices=16)
    renderer.visibility_histogram(vol, TF, cam, bins=17, slices=9, method="gather")
    renderer.visibility_gradient(vol, TF, cam, TF, bins=32, slices=16)
    after = _vh(renderer, vol, cam, **kw)
    with vdtf.Renderer(context=gl_context) as other:
        other_renderer = _vh(other, vol, cam, **kw)
    for values in (again, after, other_renderer):
        np.testing.assert_array_equal(values, first)


def test_compute_histogram_is_bit_identical_on_a_new_context(renderer, scene):
    vol, cam = scene
    first = _vh(renderer, vol, cam, method="compute")
    with vdtf.Renderer() as own:
        np.testing.assert_array_equal(_vh(own, vol, cam, method="compute"), first)


def test_auto_is_deterministic(renderer, scene):
    # "auto" measures once per renderer which method is fastest; afterwards it always runs that
    # method, and gives what that method gives
    vol, cam = scene
    a = renderer.visibility_histogram(vol, TF, cam, bins=64, slices=48)
    b = renderer.visibility_histogram(vol, TF, cam, bins=64, slices=48)
    assert a.method == b.method
    np.testing.assert_array_equal(a.values, b.values)
    np.testing.assert_array_equal(a.values, _vh(renderer, vol, cam, method=a.method))


@pytest.mark.parametrize("method", ["scatter", "gather"])
def test_blending_methods_repeat(renderer, scene, method):
    vol, cam = scene
    runs = [_vh(renderer, vol, cam, method=method) for _ in range(3)]
    for values in runs[1:]:
        if _is_llvmpipe(renderer):
            np.testing.assert_array_equal(values, runs[0])   # measured: identical bits
        else:
            assert np.abs(values - runs[0]).sum() <= 1e-6 * runs[0].sum()


@pytest.mark.parametrize("method", ["compute", "slices"])
def test_render_is_bit_identical(renderer, scene, method):
    vol, cam = scene
    imgs = [renderer.render(vol, TF, cam, bins=64, slices=48, method=method) for _ in range(2)]
    np.testing.assert_array_equal(imgs[0], imgs[1])


@pytest.mark.parametrize("normalized", [True, False])
def test_gradient_repeats_to_float32_rounding(renderer, scene, normalized):
    vol, cam = scene
    runs = [renderer.visibility_gradient(vol, TF, cam, TF, normalized=normalized, bins=64,
                                         slices=48) for _ in range(3)]
    g0 = runs[0].grad_opacity
    scale = np.abs(g0).max()
    assert scale > 0
    for g in runs[1:]:
        assert g.value == runs[0].value          # the value comes from the exact histogram
        assert np.abs(g.grad_opacity - g0).max() <= 1e-6 * scale


def test_reference_is_bit_identical(scene):
    vol, cam = scene
    small = cam.with_size((12, 10))
    a = ref.visibility_histogram(vol, TF, small, bins=32, slices=16)
    b = ref.visibility_histogram(vol, TF, small, bins=32, slices=16)
    np.testing.assert_array_equal(a.values, b.values)
    ga = ref.visibility_gradient(vol, TF, small, TF, bins=32, slices=16)
    gb = ref.visibility_gradient(vol, TF, small, TF, bins=32, slices=16)
    np.testing.assert_array_equal(ga.grad_opacity, gb.grad_opacity)
