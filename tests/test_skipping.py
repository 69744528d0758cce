"""Empty-space skipping: the min/max brick grid (vdtf.gl.bricks), which bricks a transfer
function lets the compute pass skip, threshold 0 changing nothing, and the proven error bound."""

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

import vdtf
from vdtf import reference as R
from vdtf.gl.bricks import (BRICK, QUADRATIC_WIDEN, brick_grid, skipped_fraction,
                             visible_bricks)


def brute_ranges(d, lo_v, hi_v):
    nz, ny, nx = d.shape
    nb = [(n - 1) // BRICK + 1 for n in d.shape]
    v = np.where(np.isposinf(d), hi_v, np.where(np.isneginf(d), lo_v, d))
    vmin = np.full(nb, np.inf)
    vmax = np.full(nb, -np.inf)
    for k in range(nb[0]):
        for j in range(nb[1]):
            for i in range(nb[2]):
                blk = v[max(8 * k - 1, 0):min(8 * k + 10, nz),
                        max(8 * j - 1, 0):min(8 * j + 10, ny),
                        max(8 * i - 1, 0):min(8 * i + 10, nx)]
                blk = blk[~np.isnan(blk)]
                if blk.size:
                    vmin[k, j, i], vmax[k, j, i] = blk.min(), blk.max()
    return vmin, vmax


@pytest.mark.parametrize("shape", [(2, 2, 18), (17, 9, 33), (9, 9, 9)])
def test_brick_ranges_match_a_brute_force_count(shape):
    rng = np.random.default_rng(0)
    d = rng.random(shape)
    d[rng.random(shape) < 0.05] = np.nan
    d.flat[3] = np.inf
    vol = vdtf.Volume(d)
    g = brick_grid(vol)
    vmin, vmax = brute_ranges(d, *vol.value_range)
    assert g.dims == tuple(vmin.shape[::-1])
    np.testing.assert_array_equal(g.vmin, vmin)
    np.testing.assert_array_equal(g.vmax, vmax)


def test_visible_bricks_follow_the_opacity_of_the_range():
    # two bricks along x: values 0 .. 9 and 7 .. 17 of 0 .. 17 (see the doctest); 18 bins
    d = np.arange(18.0)[None, None, :].repeat(2, 0).repeat(2, 1)
    vol = vdtf.Volume(d)
    g = brick_grid(vol)
    a = np.zeros(18)
    a[16] = 0.5                   # only the last brick range (15 .. 17) and the middle reach it
    flags = visible_bricks(g, vol, a, 0.1)
    assert flags.ravel().tolist() == [0, 1, 1]
    assert skipped_fraction(flags) == pytest.approx(1 / 3)
    a[10] = 0.5                   # one bin beyond brick 0's range (widened by one bin): kept
    assert visible_bricks(g, vol, a, 0.1).ravel().tolist() == [1, 1, 1]
    assert visible_bricks(g, vol, np.zeros(18), 0.0).all()  # threshold 0 keeps everything


def scene():
    d = np.zeros((32, 32, 32), np.float32)
    d[10:22, 8:24, 12:20] = 1.0
    vol = vdtf.Volume(gaussian_filter(d, 1.0))
    cam = vdtf.Camera.orbit(35, 25, size=(32, 32))
    return vol, cam


def test_a_quadratic_piece_overshoots_its_range_by_an_eighth_at_most():
    # the bound behind widen=1/8 (bricks.py): the quadratic through values in [m, M] at
    # t = 0, 1/2, 1 stays within an eighth of M - m of that range, and (0, 1, 1) reaches it
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 2001)
    v = rng.random((5000, 3))
    v[:4] = [[0, 1, 1], [1, 1, 0], [1, 0, 0], [0.5, 0.5, 0.5]]
    q = (v[:, :1] * (1 - t) * (1 - 2 * t) + v[:, 1:2] * 4 * t * (1 - t)
         + v[:, 2:] * t * (2 * t - 1))
    m, big = v.min(axis=1), v.max(axis=1)
    out = np.maximum(q.max(axis=1) - big, m - q.min(axis=1))
    flat = big == m
    assert np.all(np.abs(out[flat]) <= 1e-15)   # a constant stays itself
    over = out[~flat] / (big - m)[~flat]
    assert QUADRATIC_WIDEN == 0.125
    assert over.max() <= QUADRATIC_WIDEN + 1e-12
    assert over[0] == pytest.approx(0.125) and over[2] == pytest.approx(0.125)


def test_widened_ranges_keep_the_bricks_a_quadratic_can_reach():
    d = np.arange(18.0)[None, None, :].repeat(2, 0).repeat(2, 1)
    vol = vdtf.Volume(d)
    g = brick_grid(vol)
    a = np.zeros(18)
    a[11] = 0.5   # brick 0 holds 0 .. 9: bins up to 10 with the rounding bin, 11 only widened
    assert visible_bricks(g, vol, a, 0.1).ravel().tolist()[0] == 0
    assert visible_bricks(g, vol, a, 0.1, widen=QUADRATIC_WIDEN).ravel().tolist()[0] == 1


@pytest.mark.parametrize("integration", ["sampled", "preintegrated", "quadratic"])
def test_threshold_zero_and_nothing_skippable_are_bit_identical(renderer, integration):
    vol, cam = scene()
    tf = vdtf.GaussianMixture([0.5, 0.9], [0.05, 0.05], [0.3, 0.8])
    kw = dict(bins=64, slices=48, integration=integration)
    base = renderer.visibility_histogram(vol, tf, cam, method="compute", **kw)
    zero = renderer.visibility_histogram(vol, tf, cam, method="compute", skip_threshold=0.0,
                                         **kw)
    assert np.array_equal(base.values, zero.values) and zero.info["skipped"] == 0.0
    # a floor of opacity 0.01 everywhere: the skipping pass runs, but keeps every brick
    a = np.maximum(tf.opacity(64), 0.01)
    plain = renderer.visibility_histogram(vol, a, cam, method="compute", **kw)
    kept = renderer.visibility_histogram(vol, a, cam, method="compute", skip_threshold=1e-3,
                                         **kw)
    assert kept.info["skipped"] == 0.0
    assert np.array_equal(plain.values, kept.values)
    img = renderer.render(vol, a, cam, **kw)
    assert np.array_equal(img, renderer.render(vol, a, cam, skip_threshold=1e-3, **kw))
    t = renderer.transmittance(vol, a, cam, **kw)
    assert np.array_equal(t, renderer.transmittance(vol, a, cam, skip_threshold=1e-3, **kw))


@pytest.mark.parametrize("integration", ["sampled", "preintegrated", "quadratic"])
def test_skipping_stays_within_its_proven_bound(renderer, integration):
    # the background bins get opacity 4e-3, below the threshold 5e-3: their bricks are
    # skipped and the result moves, but by no more than 1 - (1 - t)^(L/u) per pixel
    vol, cam = scene()
    t = 5e-3
    a = np.maximum(vdtf.GaussianMixture([0.7], [0.1], [0.6]).opacity(64), 4e-3)
    kw = dict(bins=64, slices=48, integration=integration)
    img0 = renderer.render(vol, a, cam, min_transmittance=0.0, **kw)
    img1 = renderer.render(vol, a, cam, min_transmittance=0.0, skip_threshold=t, **kw)
    vh0 = renderer.visibility_histogram(vol, a, cam, method="compute", **kw)
    vh1 = renderer.visibility_histogram(vol, a, cam, method="compute", skip_threshold=t, **kw)
    assert vh1.info["skipped"] > 0.3
    chord = float(np.linalg.norm(np.array(vol.dims) - 1.0))  # the longest path, u = 1 voxel
    bound = 1.0 - (1.0 - t) ** chord
    diff = np.abs(img1[..., 3].astype(np.float64) - img0[..., 3])
    assert 0.0 < diff.max() <= bound + 1e-6
    npix = 32 * 32
    assert np.abs(vh1.values - vh0.values).sum() <= 2 * bound * npix
    # early ray termination still applies with skipping: within the same bound of the reference
    ref = R.render(vol, a, cam, **kw)
    img2 = renderer.render(vol, a, cam, skip_threshold=t, **kw)
    assert np.abs(img2[..., 3] - ref[..., 3]).max() <= bound + 1e-5


def test_skipping_speeds_up_empty_space(renderer):
    # a small object in a large empty volume: most bricks skipped, the same image
    d = np.zeros((64, 64, 64), np.float32)
    d[28:36, 28:36, 28:36] = 1.0
    vol = vdtf.Volume(d)
    tf = vdtf.GaussianMixture([1.0], [0.1], [0.8])
    cam = vdtf.Camera.orbit(30, 20, size=(32, 32))
    vh = renderer.visibility_histogram(vol, tf, cam, bins=64, slices=128, method="compute",
                                       skip_threshold=1e-5)
    ref = renderer.visibility_histogram(vol, tf, cam, bins=64, slices=128, method="compute")
    assert vh.info["skipped"] > 0.9
    assert np.abs(vh.values - ref.values).sum() <= 1e-6 * ref.values.sum()


@pytest.mark.parametrize("value,exc", [(-1e-3, ValueError), (float("nan"), ValueError),
                                       (1.0, ValueError), ("1e-5", TypeError),
                                       (True, TypeError)])
def test_bad_threshold_names_the_argument(renderer, value, exc):
    vol, cam = scene()
    tf = vdtf.GaussianMixture([0.5], [0.1], [0.5])
    with pytest.raises(exc, match="skip_threshold"):
        renderer.render(vol, tf, cam, bins=16, slices=4, skip_threshold=value)
    with pytest.raises(exc, match="skip_threshold"):
        renderer.visibility_histogram(vol, tf, cam, bins=16, slices=4, skip_threshold=value)
