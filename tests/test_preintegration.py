"""``integration="preintegrated"``: the exact integral of a piecewise-linear value through the
bin table (vdtf.reference.segments), its image, its adjoint gradient, and its checks; and
``integration="quadratic"``, the same for a value quadratic along each piece."""

import numpy as np
import pytest

import vdtf
from vdtf import reference as R

N = 16
NX = 9


def ramp_volume():
    """Value = x index (0 .. 8): linear along x, the view axis of ``Camera.orbit(0, 0)``."""
    data = np.broadcast_to(np.arange(NX, dtype=np.float64)[None, None, :], (5, 6, NX)).copy()
    return vdtf.Volume(data)


def ramp_camera():
    return vdtf.Camera.orbit(0, 0, projection="orthographic", size=(12, 12))


OPACITY = np.linspace(0.01, 0.3, N)


def analytic(pieces):
    """Per-ray VH of a ray that meets ``pieces`` = [(bin, length in opacity units), ...] front
    to back: c = T·(1 − exp(−ε·ℓ)) with T the transmittance in front (paper eq. 4 in the limit)."""
    eps = -np.log1p(-OPACITY)
    out = np.zeros(N)
    tau = 0.0
    for b, length in pieces:
        out[b] += np.exp(-tau) * -np.expm1(-eps[b] * length)
        tau += eps[b] * length
    return out


def pixels_hit(img):
    return int((img[..., 3] > 0).sum())


@pytest.mark.parametrize("integration", ["preintegrated", "quadratic"])
@pytest.mark.parametrize("slices", [1, 3, 7, 64, 200])
def test_linear_ramp_face_on_matches_the_analytic_integral(slices, integration):
    # The eye sits on +x, so each ray runs from x = 8 (v' = 1) to x = 0 (v' = 0): it crosses
    # the bins N-1 .. 0 in turn, spending (NX - 1)/N voxels (u = 1) in each, whatever the slices.
    # A linear value is its own quadratic, so "quadratic" is exact here too.
    vol, cam = ramp_volume(), ramp_camera()
    expected = analytic([(b, (NX - 1) / N) for b in range(N - 1, -1, -1)])
    vh = R.visibility_histogram(vol, OPACITY, cam, bins=N, slices=slices,
                                integration=integration)
    img = R.render(vol, OPACITY, cam, bins=N, slices=slices, integration=integration,
                   min_transmittance=0.0)
    npix = pixels_hit(img)
    assert npix > 0
    np.testing.assert_allclose(vh.values / npix, expected, rtol=1e-12, atol=1e-15)
    # the image's alpha is the VH's total (docs/design.md §2), every hit pixel the same
    assert img[..., 3].sum() == pytest.approx(vh.values.sum(), rel=1e-12)
    assert vh.info["integration"] == integration


def test_sampled_ramp_is_not_exact_at_few_slices():
    # the contrast that makes the test above meaningful: point samples miss bins at 7 slices
    vol, cam = ramp_volume(), ramp_camera()
    expected = analytic([(b, (NX - 1) / N) for b in range(N - 1, -1, -1)])
    vh = R.visibility_histogram(vol, OPACITY, cam, bins=N, slices=7)
    npix = pixels_hit(R.render(vol, OPACITY, cam, bins=N, slices=7, min_transmittance=0.0))
    assert np.abs(vh.values / npix - expected).max() > 0.05


@pytest.mark.parametrize("slices", [2, 13])
def test_nearest_ramp_is_piecewise_constant_and_exact(slices):
    # nearest: value j on x in [j - 1/2, j + 1/2] clipped to [0, 8]; v' = j/8, bin floor(2j)
    # (j = 8 lands in bin N - 1): the end voxels hold half a voxel each
    vol, cam = ramp_volume(), ramp_camera()
    pieces = []
    for j in range(NX - 1, -1, -1):
        length = 0.5 if j in (0, NX - 1) else 1.0
        pieces.append((min(int(j * N / (NX - 1)), N - 1), length))
    expected = analytic(pieces)
    vh = R.visibility_histogram(vol, OPACITY, cam, bins=N, slices=slices,
                                interpolation="nearest", integration="preintegrated", substeps=2)
    npix = pixels_hit(R.render(vol, OPACITY, cam, bins=N, slices=slices,
                               interpolation="nearest", integration="preintegrated",
                               min_transmittance=0.0))
    np.testing.assert_allclose(vh.values / npix, expected, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("interpolation,substeps,integration", [
    ("linear", 1, "preintegrated"), ("linear", 3, "preintegrated"),
    ("nearest", 1, "preintegrated"), ("linear", 1, "quadratic"), ("linear", 2, "quadratic")])
def test_adjoint_gradient_matches_central_differences(interpolation, substeps, integration):
    rng = np.random.default_rng(1)
    vol = vdtf.Volume(rng.random((5, 6, 7)))
    a = rng.uniform(0.05, 0.5, 12)
    imp = rng.random(12)
    cam = vdtf.Camera.orbit(35, 25, size=(8, 8))
    kw = dict(bins=12, slices=9, interpolation=interpolation, integration=integration,
              substeps=substeps)
    g = R.visibility_gradient(vol, a, cam, imp, **kw)

    def value(x):
        v = R.visibility_histogram(vol, x, cam, **kw).values
        return imp @ v / v.sum()

    h = 1e-6
    fd = np.array([(value(a + h * e) - value(a - h * e)) / (2 * h) for e in np.eye(12)])
    assert g.value == pytest.approx(value(a), rel=1e-12)
    assert np.abs(g.grad_opacity - fd).max() <= 1e-6 * np.abs(fd).max()


def test_converges_to_the_same_integral_as_fine_sampling():
    # both integrations approximate the same line integral: pre-integration with few slices is
    # as close to it as point sampling with 64x as many
    rng = np.random.default_rng(2)
    from scipy.ndimage import gaussian_filter

    vol = vdtf.Volume(gaussian_filter(rng.random((12, 12, 12)), 2.0))
    tf = vdtf.GaussianMixture([0.5], [0.08], [0.4])
    cam = vdtf.Camera.orbit(30, 20, size=(12, 12))
    fine = R.visibility_histogram(vol, tf, cam, bins=64, slices=4096).values
    pre = R.visibility_histogram(vol, tf, cam, bins=64, slices=16, substeps=4,
                                 integration="preintegrated").values
    coarse = R.visibility_histogram(vol, tf, cam, bins=64, slices=64).values
    err_pre = np.abs(pre - fine).sum() / fine.sum()
    err_coarse = np.abs(coarse - fine).sum() / fine.sum()
    assert err_pre < 2e-2
    assert err_pre < err_coarse


def test_transmittance_and_shaded_render_agree_with_the_histogram():
    rng = np.random.default_rng(3)
    vol = vdtf.Volume(rng.random((6, 6, 6)))
    tf = vdtf.GaussianMixture([0.5], [0.2], [0.5])
    cam = vdtf.Camera.orbit(20, 10, size=(8, 8))
    kw = dict(slices=10, integration="preintegrated")
    t = R.transmittance(vol, tf, cam, **kw)
    img = R.render(vol, tf, cam, min_transmittance=0.0, shading=True, **kw)
    np.testing.assert_allclose(1.0 - t, img[..., 3], atol=1e-12)
    vh = R.visibility_histogram(vol, tf, cam, **kw)
    assert vh.values.sum() == pytest.approx(img[..., 3].sum(), rel=1e-12)


def test_energy_and_reference_renderer_pass_it_through():
    rng = np.random.default_rng(4)
    vol = vdtf.Volume(rng.random((6, 6, 6)))
    tf = vdtf.GaussianMixture([0.3, 0.7], [0.1, 0.1], [0.4, 0.5])
    cam = vdtf.Camera.orbit(20, 10, size=(8, 8))
    kw = dict(bins=32, slices=8)
    ref = dict(kw, renderer="reference")
    e = vdtf.energy.evaluate(vol, tf, cam, integration="preintegrated", **ref)
    fd = vdtf.energy.evaluate(vol, tf, cam, integration="preintegrated", gradient="fd", **ref)
    np.testing.assert_allclose(e.grad, fd.grad, rtol=1e-4, atol=1e-7)
    sampled = vdtf.energy.evaluate(vol, tf, cam, **ref)
    assert e.total != sampled.total
    with vdtf.ReferenceRenderer() as rr:
        a = rr.visibility_histogram(vol, tf, cam, integration="preintegrated", **kw).values
    b = R.visibility_histogram(vol, tf, cam, integration="preintegrated", **kw).values
    assert np.array_equal(a, b)


@pytest.mark.parametrize("kw,exc,word", [
    (dict(integration="exact"), ValueError, "integration"),
    (dict(integration=1), TypeError, "integration"),
    (dict(substeps=0), ValueError, "substeps"),
    (dict(substeps=1.5), TypeError, "substeps"),
])
def test_bad_input_names_the_argument(kw, exc, word):
    vol, cam = ramp_volume(), ramp_camera()
    with pytest.raises(exc, match=word):
        R.visibility_histogram(vol, OPACITY, cam, bins=N, slices=4, **kw)
    with pytest.raises(exc, match=word):
        vdtf.ReferenceRenderer().render(vol, OPACITY, cam, bins=N, slices=4, **kw)


@pytest.mark.parametrize("value,exc", [(-0.1, ValueError), (float("nan"), ValueError),
                                       (1.0, ValueError), ("0", TypeError)])
def test_bad_skip_threshold(value, exc):
    vol, cam = ramp_volume(), ramp_camera()
    with pytest.raises(exc, match="skip_threshold"):
        vdtf.ReferenceRenderer().visibility_histogram(vol, OPACITY, cam, bins=N, slices=4,
                                                      skip_threshold=value)


# ---- the GPU compute pass against the reference ------------------------------------------

def smooth_volume(seed=1, shape=(12, 13, 14)):
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(seed)
    return vdtf.Volume(gaussian_filter(rng.random(shape), 1.5).astype(np.float32))


def rel_l1(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).sum() / np.abs(b).sum())


@pytest.mark.parametrize("integration", ["preintegrated", "quadratic"])
@pytest.mark.parametrize("interpolation,tol", [("nearest", 1e-4), ("linear", 1e-3)])
@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_gpu_matches_the_reference(renderer, interpolation, tol, projection, integration):
    vol = smooth_volume()
    tf = vdtf.GaussianMixture([0.4, 0.6], [0.05, 0.02], [0.3, 0.8])
    cam = vdtf.Camera.orbit(35, 25, projection=projection, size=(24, 24))
    kw = dict(bins=96, slices=20, interpolation=interpolation, integration=integration,
              substeps=2)
    vh = renderer.visibility_histogram(vol, tf, cam, method="compute", **kw)
    ref = R.visibility_histogram(vol, tf, cam, **kw)
    assert rel_l1(vh.values, ref.values) <= tol
    assert vh.info["integration"] == integration
    img = renderer.render(vol, tf, cam, min_transmittance=0.0, **kw)
    np.testing.assert_allclose(img, R.render(vol, tf, cam, min_transmittance=0.0, **kw),
                               atol=tol)
    imp = np.linspace(0.0, 1.0, 96)
    g = renderer.visibility_gradient(vol, tf, cam, imp, **kw)
    gr = R.visibility_gradient(vol, tf, cam, imp, **kw)
    assert rel_l1(g.grad_opacity, gr.grad_opacity) <= 10 * tol
    assert g.value == pytest.approx(gr.value, rel=tol)
    t = renderer.transmittance(vol, tf, cam, **kw)
    np.testing.assert_allclose(t, R.transmittance(vol, tf, cam, **kw), atol=tol)


@pytest.mark.parametrize("integration", ["preintegrated", "quadratic"])
def test_gpu_ramp_is_exact_and_opaque_rays_stop(renderer, integration):
    vol, cam = ramp_volume(), ramp_camera()
    expected = analytic([(b, (NX - 1) / N) for b in range(N - 1, -1, -1)])
    for slices in (1, 7):
        vh = renderer.visibility_histogram(vol, OPACITY, cam, bins=N, slices=slices,
                                           integration=integration)
        npix = pixels_hit(R.render(vol, OPACITY, cam, bins=N, slices=2, min_transmittance=0.0))
        np.testing.assert_allclose(vh.values / npix, expected, rtol=1e-5, atol=1e-7)
    # an opaque bin half way: the histogram, the adjoint (which walks back from where the
    # forward walk stopped) and early termination stay finite and match the reference
    a = OPACITY.copy()
    a[8] = 1.0
    imp = np.linspace(1.0, 0.0, N)
    kw = dict(bins=N, slices=5, integration=integration)
    g = renderer.visibility_gradient(vol, a, cam, imp, **kw)
    gr = R.visibility_gradient(vol, a, cam, imp, **kw)
    assert rel_l1(g.histogram.values, gr.histogram.values) <= 1e-5
    assert rel_l1(g.grad_opacity, gr.grad_opacity) <= 1e-4


@pytest.mark.parametrize("integration", ["preintegrated", "quadratic"])
@pytest.mark.parametrize("method", ["scatter", "gather"])
def test_slice_methods_refuse_preintegration(renderer, method, integration):
    vol, cam = ramp_volume(), ramp_camera()
    with pytest.raises(ValueError, match="method='compute'"):
        renderer.visibility_histogram(vol, OPACITY, cam, bins=N, slices=4, method=method,
                                      integration=integration)
    with pytest.raises(ValueError, match="method='compute'"):
        renderer.render(vol, OPACITY, cam, bins=N, slices=4, method="slices",
                        integration=integration)


@pytest.mark.parametrize("integration", ["preintegrated", "quadratic"])
def test_cli_integration_option(tmp_path, capsys, integration):
    import json

    from vdtf import cli
    from vdtf.presets import default_tf

    data = np.zeros((10, 12, 14), np.float32)
    data[2:8, 3:9, 2:12] = 0.5
    np.save(tmp_path / "vol.npy", data)
    out = tmp_path / "vh.json"
    status = cli.main(["histogram", str(tmp_path / "vol.npy"), "--output", str(out),
                       "--size", "16", "--slices", "8", "--bins", "32",
                       "--renderer", "reference", "--integration", integration])
    capsys.readouterr()
    assert status == 0
    got = np.array(json.loads(out.read_text())["values"])
    vol = vdtf.Volume(data)
    cam = vdtf.Camera.orbit(30, 20, size=(16, 16))
    want = R.visibility_histogram(vol, default_tf(vol), cam, bins=32, slices=8,
                                  integration=integration).values
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_gpu_histogram_of_many_pieces_keeps_every_piece(renderer):
    # the foot's noisy uint8 values cross many bins per voxel: with 16 substeps a ray has ~1e5
    # pieces; the histogram, accumulated in shared memory, must hold all of the image's alpha
    # (an earlier form of the walk lost 1 % of it there on llvmpipe)
    try:
        vol = vdtf.datasets.load_shared("foot")
    except FileNotFoundError:
        pytest.skip("the shared foot volume is not present")
    tf = vdtf.GaussianMixture([0.18, 0.35, 0.75], [0.05] * 3, [0.08, 0.2, 0.9])
    cam = vdtf.Camera.orbit(30, 20, size=(8, 8))
    kw = dict(bins=256, slices=1, integration="preintegrated", substeps=16)
    vh = renderer.visibility_histogram(vol, tf, cam, method="compute", **kw)
    alpha = renderer.render(vol, tf, cam, min_transmittance=0.0, **kw)[..., 3].sum()
    assert vh.total == pytest.approx(float(alpha), rel=1e-5)


def test_integral_tables_hold_the_prefix_sums_in_two_floats():
    from vdtf.gl.compute_pass import integral_tables

    rng = np.random.default_rng(5)
    eps = rng.random(64) ** 4 * 3.0          # extinctions from ~1e-8 to 3
    hi, lo = integral_tables(eps)
    assert hi.dtype == lo.dtype == np.float32 and hi.shape == lo.shape == (64,)
    want = np.concatenate([[0.0], np.cumsum(eps)[:-1]])
    got = hi.astype(np.float64) + lo.astype(np.float64)
    # a float pair keeps ~48 bits: a difference of neighbouring rows (one bin) keeps its digits
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(np.diff(got), eps[:-1], rtol=1e-9, atol=1e-13)
    # an opaque bin (A = 1: eps = 3e38) has no table: such passes split piece by piece
    eps[7] = 3e38
    assert integral_tables(eps) is None
    assert integral_tables(np.array([0.1, np.inf])) is None


@pytest.mark.parametrize("opaque", [False, True])
def test_gpu_transmittance_from_the_table_matches_the_split(renderer, opaque):
    # the pre-integrated transmittance composites each sub-piece from the integral table: it
    # is exactly what the histogram and the image (split piece by piece) leave, and matches
    # the reference (which splits); an opaque bin takes the split path instead
    vol = smooth_volume()
    a = vdtf.GaussianMixture([0.4, 0.6], [0.05, 0.02], [0.3, 0.8]).opacity(96)
    if opaque:
        a[50] = 1.0
    cam = vdtf.Camera.orbit(35, 25, size=(24, 24))
    kw = dict(bins=96, slices=6, integration="preintegrated", substeps=1)
    vh = renderer.visibility_histogram(vol, a, cam, method="compute", **kw)
    img = renderer.render(vol, a, cam, min_transmittance=0.0, **kw)
    assert vh.total == pytest.approx(float(img[..., 3].sum()), rel=1e-5)
    np.testing.assert_allclose(img, R.render(vol, a, cam, min_transmittance=0.0, **kw),
                               atol=1e-4)
    t = renderer.transmittance(vol, a, cam, **kw)
    np.testing.assert_allclose(t, R.transmittance(vol, a, cam, **kw), atol=1e-5)
    np.testing.assert_allclose(1.0 - t, img[..., 3], atol=1e-5)
