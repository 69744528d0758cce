"""Numerical stability on stiff, extreme and degenerate input (issue 6).

Every test states the value it expects and why: an analytic value (constant columns seen
face-on, where the samples are known exactly), an invariant, or the float64 reference
(:mod:`vdtf.reference`). GPU results must stay within the renderer's tolerances against the
reference (relative L1 <= 1e-4 with nearest-neighbour sampling, <= 1e-3 trilinear, issue 3).

The *exact camera* used below looks down -z orthographically with one pixel per voxel column,
its pixel centres a quarter voxel inside the grid (so no float32 rounding can move them across
a face or a nearest-neighbour boundary), and ``2·(nz − 1)`` slices, which puts the samples of a
column at ``z = nz − 1.25, nz − 1.75, …, 0.25`` voxels: voxel ``nz − 1`` and voxel 0 get one
sample each, every other voxel two, each with step ratio ``sz/(2u)``. :func:`column_vh` adds those
samples up in float64 (docs/design.md §2), independently of the reference.
"""

import math

import numpy as np
import pytest

import vdtf
from vdtf import reference as ref

from conftest import rel_l1

METHODS = ("compute", "scatter", "gather")
TOL = {"nearest": 1e-4, "linear": 1e-3}
TF = vdtf.GaussianMixture([0.25, 0.55, 0.8], [0.08, 0.05, 0.1], [0.3, 0.6, 0.9])


def smooth(shape=(14, 16, 18), seed=4, dtype=np.float32):
    return vdtf.datasets.noise(shape, seed=seed, smoothness=2.5, dtype=dtype)


def agree(renderer, vol, tf, cam, *, interpolation="nearest", bins=32, slices=32,
          methods=METHODS):
    """Every GPU method within the renderer's tolerance of the reference; returns the latter."""
    kw = dict(bins=bins, slices=slices, interpolation=interpolation)
    expected = ref.visibility_histogram(vol, tf, cam, **kw)
    assert np.all(np.isfinite(expected.values)) and np.all(expected.values >= 0)
    for method in methods:
        vh = renderer.visibility_histogram(vol, tf, cam, method=method, **kw)
        assert np.all(np.isfinite(vh.values)), method
        err = rel_l1(vh, expected)
        assert err <= TOL[interpolation], (method, err)
    return expected


def exact_camera(vol):
    nx, ny, nz = vol.dims
    sx, sy, sz = vol.spacing
    assert sx == sy
    ox, oy, oz = vol.origin
    cx, cy = ox + ((nx - 1) / 2 - 0.25) * sx, oy + ((ny - 1) / 2 - 0.25) * sy
    top = oz + (nz - 1) * sz
    return vdtf.Camera.look_at((cx, cy, top + 10.0), (cx, cy, oz), up=(0, 1, 0),
                               projection="orthographic", height=(ny - 1) * sy,
                               size=(nx - 1, ny - 1))


def exact_slices(vol):
    return 2 * (vol.dims[2] - 1)


def column_vh(bins_top_down, table, ratio):
    """Analytic VH of one column: ``bins_top_down`` are the bins of voxels z = nz-1 ... 0 (-1
    for an empty (NaN) voxel), sampled 1, 2, ..., 2, 1 times with step ratio ``ratio``."""
    n = len(bins_top_down)
    counts = [1] + [2] * (n - 2) + [1]
    vh = np.zeros(len(table))
    T = 1.0
    for b, k in zip(bins_top_down, counts):
        if b < 0:
            continue
        for _ in range(k):
            a = -math.expm1(ratio * math.log1p(-table[b])) if table[b] < 1 else 1.0
            vh[b] += T * a
            T *= 1.0 - a
    return vh


def opacity_table(bins, **levels):
    a = np.zeros(bins)
    for b, v in levels.items():
        a[int(b[1:])] = v
    return a


# ---------------------------------------------------------------------- stiff opacities
STIFF = {
    "one-minus-1e-7": lambda n: np.full(n, 1 - 1e-7),
    "exactly-one": lambda n: np.full(n, 1.0),
    "1e-9": lambda n: np.full(n, 1e-9),
    "mixed": lambda n: np.resize([1 - 1e-7, 1.0, 1e-9, 0.0, 0.5, 1e-16], n),
}


@pytest.mark.parametrize("name", list(STIFF))
@pytest.mark.parametrize("interpolation", ["nearest", "linear"])
def test_stiff_opacities_match_the_reference(renderer, name, interpolation):
    # log(1 - A) is -inf at A = 1 and alpha = 1 - (1 - A)^r loses everything to cancellation
    # at A = 1e-9 when written naively; the VH must stay finite, non-negative, at most one
    # pixel per pixel, and within the renderer's tolerance of the reference.
    vol = smooth()
    cam = vdtf.Camera.orbit(30, 20, size=(20, 18))
    table = STIFF[name](32)
    expected = agree(renderer, vol, table, cam, interpolation=interpolation)
    assert expected.total <= 20 * 18 * (1 + 1e-12)
    img = renderer.render(vol, table, cam, bins=32, slices=32, interpolation=interpolation)
    assert np.all(np.isfinite(img)) and img[..., 3].max() <= 1.0 + 1e-6


@pytest.mark.parametrize("a", [1 - 1e-7, 1.0, 1e-9, 1e-16])
def test_stiff_constant_column_is_analytic(renderer, a):
    # A constant volume seen by the exact camera: every pixel sees L/u = (nz - 1) opacity units
    # of A, so VH[0] = pixels·(1 - (1 - A)^(nz - 1)) exactly (= pixels at A = 1; ≈ pixels·8·A
    # at A = 1e-9 and 1e-16, where the fixed-point unit must shrink to keep the digits).
    vol = vdtf.Volume(np.full((9, 7, 7), 2.0, np.float32))
    cam = exact_camera(vol)
    table = np.zeros(4)
    table[0] = a
    npix = 6 * 6
    expected = npix * -math.expm1(8 * math.log1p(-a)) if a < 1 else float(npix)
    vh_ref = ref.visibility_histogram(vol, table, cam, bins=4, slices=exact_slices(vol),
                                      interpolation="nearest")
    assert vh_ref.values[0] == pytest.approx(expected, rel=1e-12, abs=0)
    for method in METHODS:
        vh = renderer.visibility_histogram(vol, table, cam, bins=4, slices=exact_slices(vol),
                                           interpolation="nearest", method=method)
        assert vh.values[0] == pytest.approx(expected, rel=1e-5, abs=0), method
        assert np.all(vh.values[1:] == 0.0)


@pytest.mark.parametrize("name", list(STIFF))
@pytest.mark.parametrize("normalized", [True, False])
def test_stiff_gradients_are_finite_and_match_the_reference(renderer, name, normalized):
    # The adjoint of docs/design.md §4 divides by 1 - A (clamped at 1 - 1e-6) and, written as
    # w·T - (L - P), subtracts nearly equal sums where T is tiny; the GPU walks back to front
    # to avoid that. Both must give finite gradients that agree to 1e-3 of their size, the
    # tolerance of the renderer's own gradient test.
    vol = smooth((12, 12, 12), seed=3)
    cam = vdtf.Camera.orbit(30, 20, size=(16, 16))
    table = STIFF[name](16)
    imp = np.linspace(0, 1, 16)
    kw = dict(normalized=normalized, bins=16, slices=24)
    g_ref = ref.visibility_gradient(vol, table, cam, imp, **kw)
    g_gpu = renderer.visibility_gradient(vol, table, cam, imp, **kw)
    assert np.all(np.isfinite(g_ref.grad_opacity)) and np.all(np.isfinite(g_gpu.grad_opacity))
    assert g_gpu.value == pytest.approx(g_ref.value, rel=1e-5)
    scale = np.abs(g_ref.grad_opacity).max()
    if name == "exactly-one":
        # everything is seen at the first sample and stays so for any small change of A
        assert scale == 0.0 and np.all(g_gpu.grad_opacity == 0.0)
    else:
        assert np.abs(g_gpu.grad_opacity - g_ref.grad_opacity).max() <= 1e-3 * scale


def test_gradient_near_one_matches_central_differences():
    # Just below the clamp (A = 1 - 1e-5 < 1 - 1e-6) the adjoint is the true derivative:
    # central differences with h = 1e-9 << 1 - A agree to 1e-4.
    vol = smooth((8, 8, 8), seed=5)
    cam = vdtf.Camera.orbit(25, 15, size=(8, 8))
    bins = 6
    a = np.array([1 - 1e-5, 0.3, 1 - 1e-5, 1e-9, 0.7, 1 - 1e-5])
    imp = np.linspace(1, 0, bins)
    kw = dict(bins=bins, slices=12)
    g = ref.visibility_gradient(vol, a, cam, imp, **kw).grad_opacity
    h = 1e-9
    fd = np.empty(bins)
    for b in range(bins):
        ap, am = a.copy(), a.copy()
        ap[b] += h
        am[b] -= h
        fd[b] = (ref.visibility_gradient(vol, ap, cam, imp, **kw).value
                 - ref.visibility_gradient(vol, am, cam, imp, **kw).value) / (2 * h)
    np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-6 * np.abs(fd).max())


# ---------------------------------------------------------------------- extreme Gaussians
def _fd_column(tf, j, bins):
    """Central difference of the table in parameter j, with a step of 1e-4 of the component's
    width (means and widths) or 1e-4 (amplitudes)."""
    theta = tf.params
    h = 1e-4 * (tf.sigmas[j // 3] if j % 3 < 2 else 1.0)
    tp, tm = theta.copy(), theta.copy()
    tp[j] += h
    tm[j] -= h
    return (tf.with_params(tp).opacity(bins) - tf.with_params(tm).opacity(bins)) / (2 * h)


EXTREME = {
    # narrower than a bin (1/256 = 3.9e-3), centred a fifth of a sigma off a bin centre
    "sigma-1e-4": vdtf.GaussianMixture([100.5 / 256 + 2e-5], [1e-4], [0.8]),
    # far wider than the axis: nearly flat, derivatives of 1e-7 (mean) and 1e-10 (sigma)
    "sigma-1e3": vdtf.GaussianMixture([0.5], [1e3], [0.6]),
    # means outside [0, 1]: only the tails reach the axis
    "means-outside": vdtf.GaussianMixture([-0.5, 1.7, -3.0], [0.4, 0.5, 1.0], [0.9, 0.7, 0.95]),
    # hundreds of components, the sum staying below 1 so that no clip is active
    "300-components": vdtf.GaussianMixture(np.linspace(-0.2, 1.2, 300),
                                           np.geomspace(1e-3, 0.3, 300),
                                           np.full(300, 2e-3)),
}


@pytest.mark.parametrize("name", list(EXTREME))
def test_extreme_gaussians_tables_and_jacobians(name):
    # The table stays in [0, 1] and finite; the analytic Jacobian matches central differences
    # (step 1e-4 of the width) to 1e-5 of its largest entry, column by column.
    tf = EXTREME[name]
    bins = 256
    a = tf.opacity(bins)
    jac = tf.jacobian(bins)
    assert np.all(np.isfinite(a)) and a.min() >= 0.0 and a.max() <= 1.0
    assert np.all(np.isfinite(jac))
    cols = np.arange(tf.n_params)
    if tf.n_params > 60:
        cols = np.random.default_rng(0).choice(tf.n_params, 60, replace=False)
    for j in cols:
        # 1e-13 absolute: the rounding of A (~1e-16) over the step, which matters only for
        # the sigma = 1e3 width column (|dA/dsigma| ~ 1e-10)
        err = np.abs(jac[:, j] - _fd_column(tf, j, bins)).max()
        assert err <= 1e-5 * np.abs(jac[:, j]).max() + 1e-13, (name, tf.param_names[j], err)
    if name == "sigma-1e-4":
        # only the bin whose centre is 0.2 sigma away sees it: A = 0.8·exp(-0.02)
        assert np.count_nonzero(a > 1e-12) == 1
        assert a[100] == pytest.approx(0.8 * math.exp(-0.5 * 0.2 ** 2), rel=1e-12)
    if name == "sigma-1e3":
        np.testing.assert_allclose(a, 0.6, rtol=2e-7)


@pytest.mark.parametrize("name", list(EXTREME))
def test_extreme_gaussians_on_the_gpu(renderer, name):
    # the same tables through every GPU method, against the reference
    vol = smooth()
    cam = vdtf.Camera.orbit(40, 25, size=(18, 16))
    agree(renderer, vol, EXTREME[name], cam, bins=256, slices=24)


def test_extreme_gaussians_energy_gradient_is_finite(renderer):
    # the chain rule dE/dθ = dE/dA · dA/dθ with sigma 1e-4 (dA/dμ up to 8e3) and 300
    # components stays finite on both backends, and the two agree to 1e-3 of its size
    vol = smooth((10, 10, 10))
    cam = vdtf.Camera.orbit(30, 20, size=(12, 12))
    for name in ("sigma-1e-4", "300-components"):
        tf = EXTREME[name]
        kw = dict(weights=(0.5, 0.5, 1.0), gradient="adjoint", bins=256, slices=16)
        e_ref = vdtf.energy.evaluate(vol, tf, cam, renderer="reference", **kw)
        e_gpu = vdtf.energy.evaluate(vol, tf, cam, renderer=renderer, **kw)
        assert np.isfinite(e_ref.total) and np.all(np.isfinite(e_ref.grad))
        assert np.all(np.isfinite(e_gpu.grad))
        scale = np.abs(e_ref.grad).max()
        assert np.abs(e_gpu.grad - e_ref.grad).max() <= 1e-3 * scale, name


# ---------------------------------------------------------------------- accumulation
def _columns_volume():
    # constant along y: every pixel row of a face-on orthographic view sees the same samples
    d = np.full((96, 32, 32), 0.25, np.float32)
    d[40:44, :, 14:18] = 0.75         # a small dense block: few, large contributions
    return vdtf.Volume(d, value_range=(0.0, 1.0))


def _face_on(size, rows=None):
    h = 31.0
    if rows is None:
        return vdtf.Camera.look_at((15.5, 15.5, 200), (15.5, 15.5, 0), up=(0, 1, 0),
                                   projection="orthographic", height=h, size=(size, size))
    y = 15.5 + 0.5 * h / size     # the centre of one pixel row of the square view
    return vdtf.Camera.look_at((15.5, y, 200), (15.5, y, 0), up=(0, 1, 0),
                               projection="orthographic", height=h / size, size=(size, 1))


@pytest.mark.parametrize("size,slices,methods", [
    (128, 2048, ("compute",)),                  # 3.4e7 samples, 0.5-1 s on llvmpipe
    (64, 512, ("compute", "scatter", "gather")),  # 2.1e6 points for the point-scatter path
])
def test_millions_of_tiny_contributions(renderer, size, slices, methods):
    # Bin 2 (A = 1e-6) receives one tiny contribution (~5e-8) from every sample of every
    # pixel, 10^7 of them at 128² x 2048; bin 6 (A = 0.95) a few large ones (~0.13) from the
    # block. Every row of the square view is the same row, so the float64 reference of one
    # row times the number of rows is exact. A float32 running sum would lose bin 2 entirely.
    vol = _columns_volume()
    table = opacity_table(8, b2=1e-6, b6=0.95)
    kw = dict(bins=8, slices=slices, interpolation="nearest")
    expected = ref.visibility_histogram(vol, table, _face_on(size, rows=1), **kw).values * size
    assert expected[2] > 0 and expected[6] > 100 * expected[2]
    for method in methods:
        vh = renderer.visibility_histogram(vol, table, _face_on(size), method=method, **kw)
        assert rel_l1(vh, expected) <= 1e-4, method
        assert vh.values[2] == pytest.approx(expected[2], rel=1e-4), method


@pytest.mark.parametrize("a_background", [1e-4, 0.1])
def test_many_slices_through_a_uniform_medium(renderer, a_background):
    # 8192 slices through the same medium: the compute pass sums optical depths compensated,
    # so the VH stays within 1e-5 of the reference (multiplying T by exp(-e) in float32 drifts
    # by up to 3e-8 a slice, 2.5e-4 after 8192).
    vol = _columns_volume()
    table = opacity_table(8, b2=a_background, b6=0.95)
    kw = dict(bins=8, slices=8192, interpolation="nearest")
    expected = ref.visibility_histogram(vol, table, _face_on(32, rows=1), **kw).values * 32
    vh = renderer.visibility_histogram(vol, table, _face_on(32), method="compute", **kw)
    assert rel_l1(vh, expected) <= 1e-5


@pytest.mark.slow
@pytest.mark.parametrize("method", ["scatter", "gather"])
def test_many_slices_on_the_slice_path(renderer, method):
    # The same 8192 slices on the ping-pong path (about 3 s each on llvmpipe, the per-slice
    # passes dominate): it carries the optical depth compensated too, so it stays within 1e-5
    # (with T itself in the float32 texture it drifted to 4.2e-4).
    vol = _columns_volume()
    table = opacity_table(8, b2=1e-4, b6=0.95)
    kw = dict(bins=8, slices=8192, interpolation="nearest")
    expected = ref.visibility_histogram(vol, table, _face_on(8, rows=1), **kw).values * 8
    vh = renderer.visibility_histogram(vol, table, _face_on(8), method=method, **kw)
    assert rel_l1(vh, expected) <= 1e-5


# ---------------------------------------------------------------------- data
def test_constant_volume_falls_in_bin_zero(renderer):
    # All voxels equal: the default range is (c, c + 1), every sample normalizes to 0 and lands
    # in bin 0; seen by the exact camera VH[0] = pixels·(1 - (1 - A)^(nz - 1)).
    for dtype, c in ((np.float32, 3.5), (np.uint8, 7), (np.int16, -1024)):
        vol = vdtf.Volume(np.full((6, 5, 5), c, dtype))
        assert vol.value_range == (c, c + 1.0)
        table = opacity_table(16, b0=0.3, b15=0.9)
        cam = exact_camera(vol)
        expected = 16 * -math.expm1(5 * math.log1p(-0.3))
        for method in METHODS:
            vh = renderer.visibility_histogram(vol, table, cam, bins=16, slices=exact_slices(vol),
                                               interpolation="nearest", method=method)
            assert vh.values[0] == pytest.approx(expected, rel=1e-6)
            assert np.all(vh.values[1:] == 0.0)
        agree(renderer, vol, table, vdtf.Camera.orbit(30, 30, size=(12, 12)),
              interpolation="linear", bins=16)


def test_two_valued_volume_fills_two_bins(renderer):
    # uint8 voxels of 10 and 200 only: with nearest sampling the VH lives in bins 0 and N-1
    # (the range is (10, 200)); trilinear sampling fills the bins in between as well.
    rng = np.random.default_rng(1)
    data = np.where(rng.random((12, 12, 12)) < 0.5, 10, 200).astype(np.uint8)
    vol = vdtf.Volume(data)
    table = np.full(64, 0.2)
    cam = vdtf.Camera.orbit(20, 10, size=(16, 16))
    vh = renderer.visibility_histogram(vol, table, cam, bins=64, slices=24, interpolation="nearest")
    assert np.count_nonzero(vh.values) == 2 and vh.values[0] > 0 and vh.values[-1] > 0
    agree(renderer, vol, table, exact_camera(vol), bins=64, slices=exact_slices(vol))
    lin = renderer.visibility_histogram(vol, table, cam, bins=64, slices=24)
    assert np.count_nonzero(lin.values) > 2


@pytest.mark.parametrize("bins", [2, 4096])
def test_uint8_with_two_and_4096_bins(renderer, bins):
    # 2 bins: values below 127.5 go to bin 0; 4096 bins: 16 bins per grey level, most empty.
    vol = vdtf.datasets.tooth()
    cam = vdtf.Camera.orbit(35, 15, size=(20, 20))
    table = vdtf.GaussianMixture([0.3, 0.8], [0.2, 0.1], [0.2, 0.6])
    for interpolation in ("nearest", "linear"):
        agree(renderer, vol, table, cam, interpolation=interpolation, bins=bins, slices=48)


def test_integer_values_on_bin_edges_go_to_the_upper_bin(renderer):
    # uint8 0..200 with 100 bins: value v sits exactly on the lower edge of bin v/2 for even v
    # (v' = v/200, v'·100 = v/2). Dividing first, float64 put 3 of them and float32 2 others in
    # the bin below; both now multiply first. Seen by the exact camera each column is one value,
    # so the VH must be exactly the analytic one.
    vals = np.arange(0, 201, 2, dtype=np.uint8)          # 101 even values
    data = np.broadcast_to(vals.reshape(1, 1, -1)[:, :, :101], (3, 2, 101))
    vol = vdtf.Volume(np.ascontiguousarray(data))
    assert vol.value_range == (0.0, 200.0)
    table = (np.arange(100) % 7 + 1) / 10.0               # a different opacity in every bin
    cam = exact_camera(vol)
    expected = np.zeros(100)
    for v in vals[:-1]:                                   # the last column is not imaged
        b = min(int(v) // 2, 99)
        expected += column_vh([b, b, b], table, 0.5)
    vh_ref = ref.visibility_histogram(vol, table, cam, bins=100, slices=exact_slices(vol),
                                      interpolation="nearest")
    np.testing.assert_allclose(vh_ref.values, expected, rtol=1e-12, atol=1e-15)
    for method in METHODS:
        vh = renderer.visibility_histogram(vol, table, cam, bins=100, slices=exact_slices(vol),
                                           interpolation="nearest", method=method)
        np.testing.assert_allclose(vh.values, expected, rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("bins", [4096, 256])
def test_int16_ct_range(renderer, bins):
    # CT numbers -1024 ... 3071 stored as int16 (a signed integer texture on the GPU); the
    # default range is exactly (-1024, 3071).
    noise = smooth((16, 18, 20), dtype=np.float32).data
    data = np.round(-1024 + noise * 4095).astype(np.int16)
    vol = vdtf.Volume(data)
    assert vol.value_range == (-1024.0, 3071.0)
    cam = vdtf.Camera.orbit(50, -20, size=(20, 20))
    for interpolation in ("nearest", "linear"):
        agree(renderer, vol, TF, cam, interpolation=interpolation, bins=bins, slices=40)


@pytest.mark.parametrize("case", ["f32-1e-30..1e30", "f64-1e-300..1e300", "f64-beyond-f32",
                                  "f64-offset-1e7", "f32-offset-1e5", "f64-tiny-range"])
def test_float_data_over_extreme_ranges(renderer, case):
    # Values that float32 cannot hold (1e-300, 1e39), or holds without the digits that decide
    # the bin (1e7 + [0, 1]): the renderer uploads such data as (v - lo)·2^k computed in
    # float64, and interpolates v - lo, so every case agrees with the reference as ordinary
    # data does.
    base = smooth((12, 14, 16), seed=7).data.astype(np.float64)
    if case == "f32-1e-30..1e30":
        data = np.logspace(-30, 30, base.size).reshape(base.shape)
        np.random.default_rng(0).shuffle(data.reshape(-1))
        data = data.astype(np.float32)
    elif case == "f64-1e-300..1e300":
        data = 10.0 ** (600 * base - 300)
    elif case == "f64-beyond-f32":
        data = 1e39 * (1 + base)
    elif case == "f64-offset-1e7":
        data = 1e7 + base
    elif case == "f32-offset-1e5":
        data = (1e5 + 4 * base).astype(np.float32)
    else:
        data = 1e-40 * base
    vol = vdtf.Volume(data)
    cam = vdtf.Camera.orbit(30, 20, size=(18, 18))
    tf = vdtf.GaussianMixture([0.0, 0.4, 0.9], [0.05, 0.1, 0.1], [0.5, 0.4, 0.8])
    for interpolation in ("nearest", "linear"):
        agree(renderer, vol, tf, cam, interpolation=interpolation, bins=64, slices=32)


def test_nan_and_inf_voxels(renderer):
    # Policy (vdtf.Volume): NaN is empty space, +inf and -inf are the ends of the range.
    # Columns of the exact camera: NaN column -> nothing; +inf column -> bin N-1; -inf column
    # -> bin 0; a column with a NaN voxel loses that voxel's samples only (nearest).
    data = np.full((5, 5, 9), 0.5, np.float32)
    data[:, :, 0] = np.nan
    data[:, :, 1] = np.inf
    data[:, :, 2] = -np.inf
    data[2, :, 3] = np.nan
    data[0, 0, 8] = 0.0
    data[0, 1, 8] = 1.0
    vol = vdtf.Volume(data)
    assert vol.value_range == (0.0, 1.0)
    table = opacity_table(4, b0=0.2, b2=0.3, b3=0.6)
    cam = exact_camera(vol)
    rows = 4
    expected = rows * (column_vh([3] * 5, table, 0.5) + column_vh([0] * 5, table, 0.5)
                       + column_vh([2, 2, -1, 2, 2], table, 0.5)
                       + 4 * column_vh([2] * 5, table, 0.5))
    vh_ref = ref.visibility_histogram(vol, table, cam, bins=4, slices=exact_slices(vol),
                                      interpolation="nearest")
    np.testing.assert_allclose(vh_ref.values, expected, rtol=1e-12)
    for method in METHODS:
        vh = renderer.visibility_histogram(vol, table, cam, bins=4, slices=exact_slices(vol),
                                           interpolation="nearest", method=method)
        np.testing.assert_allclose(vh.values, expected, rtol=1e-5)
    # trilinear: a sample touching a NaN voxel is NaN (empty); ±inf are interpolated as ends
    agree(renderer, vol, table, vdtf.Camera.orbit(20, 30, size=(16, 16)),
          interpolation="linear", bins=4)
    g = renderer.visibility_gradient(vol, table, vdtf.Camera.orbit(20, 30, size=(16, 16)),
                                     np.linspace(0, 1, 4), bins=4, slices=16)
    assert np.all(np.isfinite(g.grad_opacity))


def test_anisotropic_spacing(renderer):
    # spacing (1, 1, 5), opacity unit 1: a column of nz voxels is (nz - 1)·5 units long, so the
    # exact camera sees T = (1 - A)^(5·(nz - 1)); oblique views agree with the reference.
    vol = vdtf.Volume(np.full((6, 5, 5), 1.0, np.float32), spacing=(1, 1, 5),
                      value_range=(0.0, 1.0))
    table = opacity_table(4, b3=0.05)
    expected = 16 * -math.expm1(25 * math.log1p(-0.05))
    for method in METHODS:
        vh = renderer.visibility_histogram(vol, table, exact_camera(vol), bins=4,
                                           slices=exact_slices(vol), interpolation="nearest",
                                           method=method)
        assert vh.values[3] == pytest.approx(expected, rel=1e-6)
    noise = smooth((10, 14, 14)).data
    aniso = vdtf.Volume(noise, spacing=(1, 1, 5))
    for az, el in ((0, 0), (30, 20), (90, 60)):
        for interpolation in ("nearest", "linear"):
            agree(renderer, aniso, TF, vdtf.Camera.orbit(az, el, size=(16, 16)),
                  interpolation=interpolation)


@pytest.mark.parametrize("shape", [(1, 8, 8), (8, 1, 8), (8, 8, 1), (1, 1, 1)])
def test_one_voxel_thick_volumes_are_refused(shape):
    # The box spans (n - 1)·spacing: one voxel has no extent, so Volume refuses it and says why.
    with pytest.raises(ValueError, match=r"at least 2 voxels per axis") as info:
        vdtf.Volume(np.zeros(shape, np.float32))
    assert str(shape) in str(info.value)


def test_two_voxel_thick_volume(renderer):
    # Two voxels thick: one spacing of depth. Face-on T = (1 - A)^1; edge-on (looking along x)
    # only the pixel rows between z = 0 and z = 1 see anything; oblique as the reference.
    vol = vdtf.Volume(np.full((2, 9, 9), 1.0, np.float32), value_range=(0.0, 1.0))
    table = opacity_table(4, b3=0.4)
    for method in METHODS:
        vh = renderer.visibility_histogram(vol, table, exact_camera(vol), bins=4,
                                           slices=exact_slices(vol), interpolation="nearest",
                                           method=method)
        assert vh.values[3] == pytest.approx(64 * 0.4, rel=1e-6)
    thin = vdtf.Volume(smooth((2, 24, 24)).data)
    for az, el in ((0, 0), (0, 90), (30, 5), (45, 45)):
        for interpolation in ("nearest", "linear"):
            agree(renderer, thin, TF, vdtf.Camera.orbit(az, el, size=(20, 20)),
                  interpolation=interpolation, slices=16)


def test_512_cubed_uint8(renderer):
    # 128 MiB of uint8 goes up in its own bytes, a voxel and its z neighbour a 16-bit texel
    # (the pair layout of "auto": 256 MiB, where that is within half the default budget; one
    # byte a texel, the gather layout, where it is not), and gives one
    # histogram (upload and all in about a second on llvmpipe); the reference on the same 48²
    # view agrees.
    n = 512
    i = np.arange(n, dtype=np.uint8)
    data = np.empty((n, n, n), np.uint8)
    for z in range(n):                       # (x + 2y + 3z) mod 256, built without int64
        np.add(i[None, :], (2 * i[:, None] + np.uint8(3 * z % 256)).astype(np.uint8),
               out=data[z])
    vol = vdtf.Volume(data)
    tf = vdtf.GaussianMixture([0.3, 0.7], [0.1, 0.1], [0.05, 0.1])
    cam = vdtf.Camera.orbit(30, 20, size=(48, 48))
    expected = agree(renderer, vol, tf, cam, bins=64, slices=128, methods=("compute",))
    paired = renderer.textures.budget >= 4 * data.nbytes       # pairs within half of it
    assert renderer.textures.texels == ("pair" if paired else "gather")
    assert renderer.textures.data.dtype == ("u2" if paired else "u1")
    assert expected.total > 100


# ---------------------------------------------------------------------- views
AXES = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0),
        "+z": (0, 0, 1), "-z": (0, 0, -1), "diagonal": (1, 1, 1), "anti-diagonal": (-1, 1, -1)}


@pytest.mark.parametrize("axis", list(AXES))
@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_views_along_axes_and_diagonals(renderer, axis, projection):
    # Slice planes parallel to two faces (or, diagonal, through the corners' depths): samples
    # on faces and voxel planes are where float32 and float64 differ most; all methods agree.
    vol = smooth((12, 14, 16))
    d = np.array(AXES[axis], float)
    c = vol.center
    up = (0, 1, 0) if abs(d[2]) == 1 and abs(d).sum() == 1 else (0, 0, 1)
    cam = vdtf.Camera.look_at(c + 40 * d / np.linalg.norm(d), c, up=up, projection=projection,
                              size=(18, 18))
    for interpolation in ("nearest", "linear"):
        agree(renderer, vol, TF, cam, interpolation=interpolation)


def test_camera_inside_the_volume(renderer):
    # Only samples in front of the eye count (depth > 0). The centre ray of a narrow view from
    # the centre of a uniform cube runs 5 voxels to the face: alpha = 1 - (1 - A)^5.
    vol = vdtf.Volume(np.ones((11, 11, 11), np.float32), value_range=(0.0, 1.0))
    c = vol.center
    cam = vdtf.Camera.look_at(c, c + (0, 0, 1), up=(0, 1, 0), projection="perspective", fov=10,
                              size=(3, 3))
    table = opacity_table(4, b3=0.1)
    img = renderer.render(vol, table, cam, bins=4, slices=500)
    assert img[1, 1, 3] == pytest.approx(1 - 0.9 ** 5, rel=2e-3)
    inside = vdtf.Camera.look_at(smooth().center, smooth().center + (0.3, 0.2, 1),
                                 projection="perspective", fov=60, size=(20, 20))
    for interpolation in ("nearest", "linear"):
        agree(renderer, smooth(), TF, inside, interpolation=interpolation, slices=64)


def test_view_beside_the_volume(renderer):
    # The box lies in front of the eye (the slice plan is not empty) but outside the frustum:
    # no sample, VH all zero, normalized VH zero (not NaN), gradient zero, image transparent.
    vol = smooth()
    c = vol.center
    cam = vdtf.Camera.look_at(c + (100, 0, 60), c + (100, 0, 0), up=(0, 1, 0),
                              projection="perspective", fov=5, size=(8, 8))
    for method in METHODS:
        vh = renderer.visibility_histogram(vol, TF, cam, bins=16, slices=16, method=method)
        assert vh.total == 0.0 and np.all(vh.normalized() == 0.0)
    g = renderer.visibility_gradient(vol, TF, cam, TF, bins=16, slices=16)
    assert g.value == 0.0 and np.all(g.grad_opacity == 0.0)
    assert np.all(renderer.render(vol, TF, cam, bins=16, slices=16) == 0.0)
    assert ref.visibility_histogram(vol, TF, cam, bins=16, slices=16).total == 0.0


@pytest.mark.parametrize("fov", [170.0, 120.0, 1.0, 0.01])
def test_huge_and_tiny_fields_of_view(renderer, fov):
    # Camera.orbit frames the volume: at 0.01° the eye is 1e4 radii away. The shaders step from
    # the first slice plane (computed in float64), not from the eye, so float32 keeps its digits
    # (before: 1.5 % off at 0.01°, 0.25 % at 1°).
    vol = smooth()
    cam = vdtf.Camera.orbit(30, 20, fov=fov, size=(20, 20))
    for interpolation in ("nearest", "linear"):
        agree(renderer, vol, TF, cam, interpolation=interpolation)


def test_far_orthographic_eye(renderer):
    # an orthographic eye 1e5 away sees the same image as one nearby
    vol = smooth()
    near = vdtf.Camera.orbit(30, 20, projection="orthographic", size=(20, 20))
    far = vdtf.Camera.orbit(30, 20, distance=1e5, projection="orthographic", size=(20, 20))
    e_near = agree(renderer, vol, TF, near, interpolation="linear")
    e_far = agree(renderer, vol, TF, far, interpolation="linear")
    assert rel_l1(e_far, e_near) < 1e-9


# ---------------------------------------------------------------------- optimizer
def test_optimizer_from_saturated_opacities_on_the_gpu(renderer):
    # Two overlapping bells of amplitude 1 sum above 1 and clip to A = 1 exactly over a range
    # of bins (extinction inf): the GPU adjoint stays finite and agrees with the reference's;
    # the optimizer stops within its budget, says why, and does not end above where it began.
    vol = smooth((12, 12, 12))
    cam = vdtf.Camera.orbit(30, 20, size=(12, 12))
    tf0 = vdtf.GaussianMixture([0.45, 0.55], [0.1, 0.1], [1.0, 1.0])
    assert np.count_nonzero(tf0.opacity(64) == 1.0) > 5
    kw = dict(target=vdtf.GaussianMixture([0.3, 0.7], [0.1, 0.1], [0.5, 0.5]),
              weights=(0.5, 0.5, 1.0), bins=64, slices=16)
    e_ref = vdtf.energy.evaluate(vol, tf0, cam, renderer="reference", gradient="adjoint", **kw)
    e_gpu = vdtf.energy.evaluate(vol, tf0, cam, renderer=renderer, gradient="adjoint", **kw)
    assert np.all(np.isfinite(e_gpu.grad))
    assert np.abs(e_gpu.grad - e_ref.grad).max() <= 1e-3 * np.abs(e_ref.grad).max()
    res = vdtf.optimize(vol, tf0, cam, renderer=renderer, options={"maxiter": 3}, **kw)
    assert res.nit <= 3 and isinstance(res.message, str) and res.message
    assert np.isfinite(res.fun) and res.fun <= e_gpu.total + 1e-12
    assert np.all(np.isfinite(res.x))
