"""``integration="quadratic"``: pre-integration with the value quadratic along each piece
between voxel planes, through its ends and its middle (vdtf.reference.segments). Exact where
the interpolant is quadratic along the ray; the GPU walk against the reference."""

import numpy as np
import pytest

import vdtf
from vdtf import reference as R

N = 16
OPACITY = np.linspace(0.02, 0.25, N)


def bilinear_volume():
    """Value x·y (voxel indices): trilinear interpolation reproduces it exactly, and along any
    ray in a z plane it is one quadratic of the depth."""
    x = np.arange(10, dtype=np.float64)
    data = np.broadcast_to((x[None, :] * x[:, None])[None], (3, 10, 10)).copy()
    return vdtf.Volume(data)


def diagonal_camera(azimuth):
    # rays along -(cos az, sin az, 0): at 45° the value rises along them, at -45° it turns
    return vdtf.Camera.orbit(azimuth, 0, projection="orthographic", size=(14, 14))


def rel_l1(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).sum() / np.abs(b).sum())


@pytest.mark.parametrize("azimuth", [45, -45, 30])
def test_quadratic_value_is_integrated_exactly(azimuth):
    # The value along each ray is quadratic, so cutting the pieces finer cannot change the
    # integral: substeps 1, 2 and 5 and more slices agree to rounding. The linear value of
    # "preintegrated" is not exact here, and converges to the same integral from afar.
    vol, cam = bilinear_volume(), diagonal_camera(azimuth)
    kw = dict(bins=N, interpolation="linear")
    one = R.visibility_histogram(vol, OPACITY, cam, slices=1, integration="quadratic", **kw)
    assert one.total > 1.0
    for slices, substeps in ((1, 2), (1, 5), (9, 1), (9, 3)):
        other = R.visibility_histogram(vol, OPACITY, cam, slices=slices, substeps=substeps,
                                       integration="quadratic", **kw)
        np.testing.assert_allclose(other.values, one.values, rtol=1e-10, atol=1e-12)
    lin1 = R.visibility_histogram(vol, OPACITY, cam, slices=1, integration="preintegrated",
                                  **kw)
    lin64 = R.visibility_histogram(vol, OPACITY, cam, slices=1, substeps=64,
                                   integration="preintegrated", **kw)
    assert rel_l1(lin1.values, one.values) > 1e-3
    assert rel_l1(lin64.values, one.values) < 2e-5
    # the image is the histogram's total, pixel by pixel summed (docs/design.md §2)
    img = R.render(vol, OPACITY, cam, slices=1, integration="quadratic",
                   min_transmittance=0.0, **kw)
    assert img[..., 3].sum() == pytest.approx(one.total, rel=1e-12)


def test_turning_points_split_the_pieces():
    # at -45° the value along a ray (x0 - s)(y0 + s) peaks inside one piece: its two halves
    # each cross the bins between the ends and the peak. Every piece's length is positive and
    # the pieces of a ray add up to its chord through the box, as a sample's steps would.
    vol, cam = bilinear_volume(), diagonal_camera(-45)
    from vdtf.sampling import prepare

    prep = prepare(vol, OPACITY, cam, bins=N, slices=1, integration="quadratic")
    lengths, bins_seen = {}, {}
    for pix, b, r in R.segments(vol, prep.plan, N, "linear", 1, quadratic=True):
        assert np.all(r >= 0.0)
        for p, bb, rr in zip(pix, b, r):
            lengths[p] = lengths.get(p, 0.0) + rr
            bins_seen.setdefault(p, []).append(bb)
    lin = {}
    for pix, b, r in R.segments(vol, prep.plan, N, "linear", 1):
        for p, rr in zip(pix, r):
            lin[p] = lin.get(p, 0.0) + rr
    assert lengths.keys() == lin.keys() and len(lengths) > 20
    for p in lengths:
        assert lengths[p] == pytest.approx(lin[p], rel=1e-12)
    # some ray goes up through the bins and back down: a bin seen, left and seen again
    turned = [p for p, seq in bins_seen.items()
              if any(seq[i] < seq[i + 1] for i in range(len(seq) - 1))
              and any(seq[i] > seq[i + 1] for i in range(len(seq) - 1))]
    assert turned


def test_more_accurate_than_linear_pieces_on_smooth_data():
    # one quadratic piece per segment errs less than two linear ones, against the linear
    # pieces' own limit at 64 substeps (here 1.1e-3 against 1.0e-2, and 2.8e-2 for one linear
    # piece; on the tooth 1.1e-3 against 5.2e-3 and 1.5e-2, docs/benchmarks.md)
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(7)
    vol = vdtf.Volume(gaussian_filter(rng.random((14, 14, 14)), 1.5))
    tf = vdtf.GaussianMixture([0.45, 0.55], [0.03, 0.02], [0.4, 0.7])
    cam = vdtf.Camera.orbit(30, 20, size=(16, 16))
    kw = dict(bins=128, slices=1)
    conv = R.visibility_histogram(vol, tf, cam, integration="preintegrated", substeps=64,
                                  **kw).values
    err = {}
    for integ, m in (("preintegrated", 1), ("preintegrated", 2), ("quadratic", 1)):
        err[integ, m] = rel_l1(R.visibility_histogram(vol, tf, cam, integration=integ,
                                                      substeps=m, **kw).values, conv)
    assert err["quadratic", 1] < 0.25 * err["preintegrated", 2]
    assert err["quadratic", 1] < 0.1 * err["preintegrated", 1]


def test_nearest_is_the_same_as_preintegrated():
    # nearest values are constant on a segment: no quadratic to take, the same pieces
    rng = np.random.default_rng(8)
    vol = vdtf.Volume(rng.random((5, 6, 7)))
    cam = vdtf.Camera.orbit(35, 25, size=(8, 8))
    kw = dict(bins=N, slices=4, interpolation="nearest", substeps=2)
    a = R.visibility_histogram(vol, OPACITY, cam, integration="quadratic", **kw)
    b = R.visibility_histogram(vol, OPACITY, cam, integration="preintegrated", **kw)
    assert np.array_equal(a.values, b.values)


def test_nan_voxels_leave_their_pieces_out():
    # the pieces whose ends or middle meet a NaN voxel are left out: what they would have
    # absorbed is gone, so no pixel's alpha grows, the rays that pass the voxel's cells lose
    # some, every other ray is as before, and the histogram still sums to the image's alpha
    clean = bilinear_volume()
    data = clean.data.copy()
    data[1, 4, 5] = np.nan
    vol = vdtf.Volume(data)
    cam = diagonal_camera(30)
    kw = dict(bins=N, slices=3, integration="quadratic")
    vh = R.visibility_histogram(vol, OPACITY, cam, **kw)
    assert np.all(np.isfinite(vh.values))
    a_nan = R.render(vol, OPACITY, cam, min_transmittance=0.0, **kw)[..., 3]
    a_clean = R.render(clean, OPACITY, cam, min_transmittance=0.0, **kw)[..., 3]
    assert vh.total == pytest.approx(float(a_nan.sum()), rel=1e-12)
    assert np.all(a_nan <= a_clean + 1e-12)
    # the rays that miss the NaN's cells are the same to the bit: fewer than half of them change
    assert (a_clean - a_nan > 1e-6).sum() > 0
    assert (a_nan != a_clean).sum() < 0.5 * (a_clean > 0).sum()


@pytest.mark.parametrize("azimuth", [45, -45])
def test_gpu_is_exact_on_the_quadratic_value(renderer, azimuth):
    vol, cam = bilinear_volume(), diagonal_camera(azimuth)
    kw = dict(bins=N, slices=3, integration="quadratic", substeps=2)
    vh = renderer.visibility_histogram(vol, OPACITY, cam, method="compute", **kw)
    ref = R.visibility_histogram(vol, OPACITY, cam, **kw)
    assert rel_l1(vh.values, ref.values) <= 1e-5
    img = renderer.render(vol, OPACITY, cam, min_transmittance=0.0, **kw)
    np.testing.assert_allclose(img, R.render(vol, OPACITY, cam, min_transmittance=0.0, **kw),
                               atol=1e-5)
    imp = np.linspace(1.0, 0.0, N)
    g = renderer.visibility_gradient(vol, OPACITY, cam, imp, **kw)
    gr = R.visibility_gradient(vol, OPACITY, cam, imp, **kw)
    assert rel_l1(g.grad_opacity, gr.grad_opacity) <= 1e-4
    t = renderer.transmittance(vol, OPACITY, cam, **kw)
    np.testing.assert_allclose(t, R.transmittance(vol, OPACITY, cam, **kw), atol=1e-5)


def test_gpu_nan_voxels_match_the_reference(renderer):
    data = bilinear_volume().data.astype(np.float32)
    data[1, 4, 5] = np.nan
    vol = vdtf.Volume(data)
    cam = diagonal_camera(30)
    kw = dict(bins=N, slices=3, integration="quadratic")
    vh = renderer.visibility_histogram(vol, OPACITY, cam, method="compute", **kw)
    ref = R.visibility_histogram(vol, OPACITY, cam, **kw)
    assert rel_l1(vh.values, ref.values) <= 1e-5


def test_energy_takes_it():
    # (the CLI's --integration quadratic: tests/test_preintegration.py)
    vol = vdtf.Volume(bilinear_volume().data.astype(np.float32))
    cam = vdtf.Camera.orbit(30, 20, size=(16, 16))
    tf = vdtf.GaussianMixture([0.3, 0.7], [0.1, 0.1], [0.4, 0.5])
    kw = dict(bins=32, slices=4, integration="quadratic", renderer="reference")
    e = vdtf.energy.evaluate(vol, tf, cam, **kw)
    fd = vdtf.energy.evaluate(vol, tf, cam, gradient="fd", **kw)
    np.testing.assert_allclose(e.grad, fd.grad, rtol=1e-4, atol=1e-7)


def test_unknown_integration_lists_the_choices():
    vol, cam = bilinear_volume(), diagonal_camera(45)
    with pytest.raises(ValueError, match="quadratic"):
        R.visibility_histogram(vol, OPACITY, cam, bins=N, slices=2, integration="cubic")
