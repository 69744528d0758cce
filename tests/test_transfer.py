"""Tests for vdtf.transfer: values, Jacobians, parameters, JSON, colour tables, bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vdtf.transfer import (
    Box,
    GaussianMixture,
    PiecewiseLinear,
    Sum,
    TransferFunction,
    Triangle,
    bin_centers,
    colormap_table,
    opacity_table,
)


def central_differences(tf, x, steps):
    """∂A/∂θ_j ≈ (A(θ + h_j e_j) - A(θ - h_j e_j)) / (2 h_j), at positions x."""
    theta = tf.params
    out = np.empty((x.size, theta.size))
    for j, h in enumerate(steps):
        tp, tm = theta.copy(), theta.copy()
        tp[j] += h
        tm[j] -= h
        out[:, j] = (tf.with_params(tp).opacity(x) - tf.with_params(tm).opacity(x)) / (2 * h)
    return out


def gm_steps(tf, rel=1e-6):
    """FD steps scaled to each parameter: σ_i·rel for μ_i and σ_i, rel for a_i."""
    s = np.repeat(tf.sigmas, 3)
    steps = s * rel
    steps[2::3] = rel
    return steps


# ---------------------------------------------------------------------------------------------
# values
# ---------------------------------------------------------------------------------------------

def test_bin_centres_are_the_default_positions():
    # docs/design.md §2: bin b of N is evaluated at (b + 0.5)/N
    tf = GaussianMixture([0.3, 0.7], [0.1, 0.05], [0.4, 0.6])
    np.testing.assert_array_equal(bin_centers(8), (np.arange(8) + 0.5) / 8)
    np.testing.assert_array_equal(tf.opacity(8), tf.opacity(bin_centers(8)))
    np.testing.assert_array_equal(tf.jacobian(8), tf.jacobian(bin_centers(8)))
    assert tf.opacity(256).dtype == np.float64 and tf.opacity(256).shape == (256,)


def test_single_gaussian_known_values():
    # A(μ) = a; A(μ ± σ) = a·e^{-1/2}; A(μ ± 2σ) = a·e^{-2}
    mu, sigma, a = 0.4, 0.07, 0.8
    tf = GaussianMixture([mu], [sigma], [a])
    x = np.array([mu, mu - sigma, mu + sigma, mu + 2 * sigma])
    expected = a * np.exp([0.0, -0.5, -0.5, -2.0])
    np.testing.assert_allclose(tf.opacity(x), expected, rtol=1e-14)
    assert tf.opacity(np.array([mu]))[0] == a


def test_mean_outside_unit_interval_is_allowed():
    # a bell centred at -0.2 only shows its right flank on [0, 1]
    tf = GaussianMixture([-0.2], [0.1], [1.0])
    np.testing.assert_allclose(tf.opacity(np.array([0.0])), [np.exp(-2.0)], rtol=1e-14)


def test_overlapping_gaussians_clip_to_one():
    # two bells of amplitude 0.8 at the same place add up to 1.6 there: clipped to 1
    tf = GaussianMixture([0.5, 0.5], [0.1, 0.1], [0.8, 0.8])
    x = np.array([0.5, 0.5 + 0.3])
    A = tf.opacity(x)
    assert A[0] == 1.0
    np.testing.assert_allclose(A[1], 1.6 * np.exp(-4.5), rtol=1e-14)  # far flank: unclipped
    J = tf.jacobian(x)
    # the clip is active at 0.5: the row is zero (A is locally constant)
    np.testing.assert_array_equal(J[0], 0.0)
    assert np.all(J[1, 2::3] > 0)
    A = tf.opacity(512)
    assert A.max() == 1.0 and A.min() >= 0.0


def test_amplitude_one_at_mean_keeps_the_inside_derivative():
    # Â = 1 exactly is the clip's kink: the derivative from inside [0, 1] is kept (∂A/∂a = 1)
    tf = GaussianMixture([0.5], [0.1], [1.0])
    J = tf.jacobian(np.array([0.5]))
    np.testing.assert_array_equal(J, [[0.0, 0.0, 1.0]])


def test_piecewise_linear_values_and_weights():
    tf = PiecewiseLinear([-0.5, 0.25, 0.5, 1.5], [0.2, 0.0, 1.0, 0.6])
    x = np.array([-1.0, -0.5, 0.25, 0.375, 0.5, 1.0, 2.0])
    # constant extrapolation, nodes exact, midpoint 0.5 between 0 and 1, 1.0 is halfway to 1.5
    np.testing.assert_allclose(tf.opacity(x), [0.2, 0.2, 0.0, 0.5, 1.0, 0.8, 0.6], rtol=1e-15)
    J = tf.jacobian(x)
    # the Jacobian is the interpolation matrix: rows sum to 1 and A = J·y exactly (linear in y)
    np.testing.assert_allclose(J.sum(axis=1), 1.0, rtol=1e-15)
    np.testing.assert_allclose(J @ tf.y, tf.opacity(x), rtol=1e-15, atol=1e-16)
    np.testing.assert_array_equal(J[3], [0.0, 0.5, 0.5, 0.0])
    inner = tf.with_params([0.2, 0.1, 0.9, 0.6])  # node values away from the bounds 0 and 1
    xs = np.array([-0.7, 0.1, 0.375, 0.9, 1.7])
    fd = central_differences(inner, xs, [1e-6] * 4)
    np.testing.assert_allclose(inner.jacobian(xs), fd, atol=1e-9)


def test_box_is_half_open_and_only_amplitude_is_a_parameter():
    tf = Box(0.25, 0.5, 0.8)
    x = np.array([0.2499, 0.25, 0.4999, 0.5])
    np.testing.assert_array_equal(tf.opacity(x), [0.0, 0.8, 0.8, 0.0])
    np.testing.assert_array_equal(tf.jacobian(x), [[0.0], [1.0], [1.0], [0.0]])
    assert tf.param_names == ["amplitude"] and tf.n_params == 1
    np.testing.assert_array_equal(tf.opacity(4), [0.0, 0.8, 0.0, 0.0])  # centre 0.375 inside


def test_triangle_values_and_jacobian():
    tf = Triangle(0.5, 0.25, 0.9)
    x = np.array([0.5, 0.375, 0.625, 0.6875, 0.25, 0.75, 0.9])  # exact binary fractions
    # a·(1 - |x - c|/w): 1, 0.5, 0.5, 0.25, feet 0, outside 0
    np.testing.assert_array_equal(tf.opacity(x), 0.9 * np.array([1, 0.5, 0.5, 0.25, 0, 0, 0]))
    J = tf.jacobian(x)
    # at 0.375: ∂c = a·sign(x - c)/w = -3.6, ∂w = a·|x - c|/w² = 1.8, ∂a = 1 - r = 0.5
    np.testing.assert_allclose(J[1], [-3.6, 1.8, 0.5], rtol=1e-15)
    np.testing.assert_array_equal(J[0], [0.0, 0.0, 1.0])  # peak: subgradient 0 for the centre
    np.testing.assert_array_equal(J[4:], 0.0)  # feet and outside
    xs = np.array([0.35, 0.45, 0.55, 0.62])  # away from the kinks
    fd = central_differences(tf, xs, [1e-7, 1e-7, 1e-7])
    np.testing.assert_allclose(tf.jacobian(xs), fd, rtol=1e-6, atol=1e-7)


def test_sum_adds_and_clips():
    g = GaussianMixture([0.5], [0.1], [0.7])
    b = Box(0.4, 0.6, 0.5)
    tf = g + b
    assert isinstance(tf, Sum) and tf.terms == (g, b)
    x = np.array([0.3, 0.45, 0.5])
    raw = g.opacity(x) + b.opacity(x)
    np.testing.assert_allclose(tf.opacity(x), np.minimum(raw, 1.0), rtol=1e-15)
    J = tf.jacobian(x)
    assert J.shape == (3, 4)
    np.testing.assert_array_equal(J[0], np.concatenate([g.jacobian(x[:1])[0], [0.0]]))
    np.testing.assert_array_equal(J[1:], 0.0)  # 0.7·g + 0.5 > 1 at 0.45 and 0.5: clipped
    assert tf.param_names == ["0.mean[0]", "0.sigma[0]", "0.amplitude[0]", "1.amplitude"]
    # a + b + c is flat; sum() starts from 0
    t3 = g + b + Triangle(0.2, 0.1)
    assert len(t3.terms) == 3
    assert sum([g, b]) == tf


def test_sum_jacobian_matches_central_differences():
    tf = Sum(GaussianMixture([0.2, 0.6], [0.05, 0.1], [0.3, 0.2]),
             PiecewiseLinear([0.0, 1.0], [0.1, 0.3]),
             Triangle(0.8, 0.15, 0.2))
    x = np.array([0.1, 0.25, 0.52, 0.7, 0.77, 0.9])  # no kink of the triangle, no clip
    steps = [1e-7] * tf.n_params
    np.testing.assert_allclose(tf.jacobian(x), central_differences(tf, x, steps),
                               rtol=1e-5, atol=1e-6)


# ---------------------------------------------------------------------------------------------
# Gaussian Jacobian against central differences
# ---------------------------------------------------------------------------------------------

@st.composite
def mixtures(draw):
    k = draw(st.integers(1, 5))
    unit = st.floats(0.0, 1.0)
    means = draw(st.lists(st.floats(-0.2, 1.2), min_size=k, max_size=k))
    sigmas = draw(st.lists(st.floats(0.02, 0.5), min_size=k, max_size=k))
    # amplitudes <= 0.19 each: the sum of at most 5 stays below 1, away from the clip
    amps = [0.01 + 0.18 * u for u in draw(st.lists(unit, min_size=k, max_size=k))]
    return GaussianMixture(means, sigmas, amps)


@settings(max_examples=30, deadline=None)
@given(mixtures())
def test_gaussian_jacobian_matches_central_differences(tf):
    x = bin_centers(64)
    J = tf.jacobian(x)
    fd = central_differences(tf, x, gm_steps(tf))
    # derivatives scale like a/σ; the FD error is O(h²·a/σ³) + O(ε·a/h)
    scale = np.repeat(tf.amplitudes / tf.sigmas, 3)
    scale[2::3] = 1.0
    np.testing.assert_allclose(J, fd, rtol=1e-5, atol=1e-6 * scale.max())
    A = tf.opacity(x)
    assert np.all((A >= 0) & (A <= 1))


@pytest.mark.parametrize("sigma", [1e-4, 1e3])
def test_extreme_sigmas_are_finite_and_match_fd(sigma):
    tf = GaussianMixture([0.5], [sigma], [0.7])
    # bins: finite, in [0, 1]
    for n in (2, 256, 4096):
        A, J = tf.opacity(n), tf.jacobian(n)
        assert np.all(np.isfinite(A)) and np.all(np.isfinite(J))
        assert np.all((A >= 0) & (A <= 1))
    # positions where the bell is neither 0 nor flat at the mean
    x = 0.5 + sigma * np.array([-2.5, -1.0, -0.3, 0.4, 1.2, 3.0])
    J = tf.jacobian(x)
    fd = central_differences(tf, x, gm_steps(tf, rel=1e-5))
    np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-9 * 0.7 / sigma)


def test_bell_narrower_than_a_bin():
    # σ = 1e-4 with 256 bins: a mean on a bin centre lights exactly that bin (the neighbours are
    # 39σ away, where exp(-39²/2) underflows to 0)
    n = 256
    mu = (128 + 0.5) / n
    tf = GaussianMixture([mu], [1e-4], [0.6])
    A = tf.opacity(n)
    expected = np.zeros(n)
    expected[128] = 0.6
    np.testing.assert_array_equal(A, expected)
    J = tf.jacobian(n)
    assert np.all(np.isfinite(J))
    np.testing.assert_array_equal(J[128], [0.0, 0.0, 1.0])


def test_wide_bell_is_nearly_constant():
    # σ = 1e3: A(x) = a·exp(-(x-μ)²/2e6), within a·1.25e-7 of a on [0, 1] (|x - μ| <= 0.5)
    tf = GaussianMixture([0.5], [1e3], [0.4])
    x = bin_centers(128)
    A = tf.opacity(x)
    np.testing.assert_allclose(A, 0.4 * np.exp(-((x - 0.5) ** 2) / 2e6), rtol=1e-15)
    assert np.all(np.abs(A - 0.4) <= 0.4 * 1.25e-7)


def test_tiny_and_huge_parameters_raise_no_warnings():
    # pytest turns warnings into errors: overflow in (x - μ)/σ must be handled silently
    tf = GaussianMixture([1e300, -1e300, 0.5], [1e-300, 1e-300, 1e-300], [1.0, 1.0, 1.0])
    A, J = tf.opacity(64), tf.jacobian(64)
    assert np.all(np.isfinite(A)) and np.all(np.isfinite(J))
    np.testing.assert_array_equal(A, 0.0)  # no bin centre sits at 0.5 exactly for N = 64


def test_three_hundred_components_finite_and_match_fd():
    rng = np.random.default_rng(7)
    k = 300
    # amplitudes <= 0.003: the sum of 300 stays below 0.9, so no clip
    tf = GaussianMixture(rng.uniform(0, 1, k), rng.uniform(0.01, 0.1, k),
                         rng.uniform(0, 0.003, k))
    x = bin_centers(48)
    A, J = tf.opacity(x), tf.jacobian(x)
    assert J.shape == (48, 900) and np.all(np.isfinite(J))
    assert A.max() < 1.0
    # A is the plain sum of the bells
    ref = sum(a * np.exp(-((x - m) ** 2) / (2 * s * s))
              for m, s, a in zip(tf.means, tf.sigmas, tf.amplitudes))
    np.testing.assert_allclose(A, ref, rtol=1e-12, atol=1e-15)
    fd = central_differences(tf, x, gm_steps(tf))
    np.testing.assert_allclose(J, fd, rtol=1e-5, atol=1e-6 * 0.003 / 0.01)


# ---------------------------------------------------------------------------------------------
# parameters
# ---------------------------------------------------------------------------------------------

ALL_TFS = [
    GaussianMixture([0.1, 1 / 3, 0.9], [0.05, 0.2, 1e-4], [0.25, 1.0, 0.0]),
    GaussianMixture([0.5], [0.1], [0.8], colormap="viridis"),
    PiecewiseLinear([-0.1, 0.3, 0.7, 1.2], [0.0, 0.123456789, 1.0, 0.5],
                    colormap=[[0.0, 0.0, 0.0], [0.1, 0.2, 0.3], [1.0, 1.0, 1.0]]),
    Box(0.2, 0.4, 0.7),
    Triangle(0.6, 0.15, 0.3, colormap="bone"),
    Sum(GaussianMixture([0.3], [0.1], [0.5]), Box(0.0, 0.2, 0.1),
        Sum(Triangle(0.5, 0.1), PiecewiseLinear([0, 1], [0, 0.2])),
        colormap=np.array([[0.0, 0.5, 1.0, 1.0], [1.0, 0.5, 0.0, 0.5]])),
]
IDS = ["gm", "gm-cmap", "pl", "box", "triangle", "sum"]


@pytest.mark.parametrize("tf", ALL_TFS, ids=IDS)
def test_with_params_round_trip(tf):
    theta = tf.params
    assert theta.dtype == np.float64 and theta.shape == (tf.n_params,)
    assert len(tf.param_names) == tf.n_params
    same = tf.with_params(theta)
    assert type(same) is type(tf) and same == tf and hash(same) == hash(tf)
    np.testing.assert_array_equal(same.params, theta)
    np.testing.assert_array_equal(same.opacity(64), tf.opacity(64))
    lo, hi = tf.default_bounds()
    assert lo.shape == hi.shape == theta.shape and np.all(lo <= hi)
    # params is a copy
    theta[:] = 0.123
    assert not np.array_equal(tf.params, theta) or tf.n_params == 0


def test_with_params_keeps_colormap_and_structure():
    tf = PiecewiseLinear([0.0, 0.5, 1.0], [0.1, 0.2, 0.3], colormap="gray")
    new = tf.with_params([0.4, 0.5, 0.6])
    np.testing.assert_array_equal(new.x, tf.x)
    np.testing.assert_array_equal(new.y, [0.4, 0.5, 0.6])
    assert new.colormap == "gray" and new != tf


def test_gaussian_params_are_interleaved():
    tf = GaussianMixture([0.1, 0.2], [0.3, 0.4], [0.5, 0.6])
    np.testing.assert_array_equal(tf.params, [0.1, 0.3, 0.5, 0.2, 0.4, 0.6])
    assert tf.param_names == ["mean[0]", "sigma[0]", "amplitude[0]",
                              "mean[1]", "sigma[1]", "amplitude[1]"]
    lo, hi = tf.default_bounds()
    np.testing.assert_array_equal(lo, [0, 1e-3, 0, 0, 1e-3, 0])
    np.testing.assert_array_equal(hi, [1, 1, 1, 1, 1, 1])
    with pytest.raises(ValueError):
        tf.means[0] = 0.9  # read-only


def test_add_and_remove_component():
    tf = GaussianMixture([0.2], [0.1], [0.5], colormap="bone")
    two = tf.add_component(0.8, 0.05, 1.0)
    assert two.n_components == 2 and two.colormap == "bone"
    np.testing.assert_array_equal(two.params, [0.2, 0.1, 0.5, 0.8, 0.05, 1.0])
    assert two.remove_component(1) == tf
    assert two.remove_component(-1) == tf
    np.testing.assert_array_equal(two.remove_component(0).means, [0.8])
    with pytest.raises(IndexError, match="i must"):
        two.remove_component(2)
    with pytest.raises(ValueError, match="only component"):
        tf.remove_component(0)
    with pytest.raises(TypeError, match="i must"):
        two.remove_component(0.5)
    with pytest.raises(ValueError, match="sigma"):
        tf.add_component(0.5, 0.0, 0.5)
    with pytest.raises(ValueError, match="amplitude"):
        tf.add_component(0.5, 0.1, 1.5)


# ---------------------------------------------------------------------------------------------
# JSON
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("tf", ALL_TFS, ids=IDS)
def test_json_round_trip_is_exact(tf, tmp_path):
    back = TransferFunction.from_json(tf.to_json())
    assert type(back) is type(tf) and back == tf
    np.testing.assert_array_equal(back.params, tf.params)
    if isinstance(tf.colormap, np.ndarray):
        np.testing.assert_array_equal(back.colormap, tf.colormap)
    else:
        assert back.colormap == tf.colormap
    np.testing.assert_array_equal(back.opacity(100), tf.opacity(100))
    path = tmp_path / "tf.json"
    tf.save(path)
    assert TransferFunction.load(path) == tf
    assert type(tf).load(str(path)) == tf
    assert json.loads(path.read_text())["type"] == type(tf).__name__


def test_json_floats_survive_exactly():
    rng = np.random.default_rng(3)
    tf = GaussianMixture(rng.uniform(-1, 2, 20), rng.uniform(1e-4, 10, 20), rng.uniform(0, 1, 20))
    np.testing.assert_array_equal(TransferFunction.from_json(tf.to_json()).params, tf.params)


def test_from_dict_errors_name_the_key():
    with pytest.raises(ValueError, match="'type'"):
        TransferFunction.from_dict({"means": [0.5]})
    with pytest.raises(ValueError, match="Spline"):
        TransferFunction.from_dict({"type": "Spline"})
    with pytest.raises(ValueError, match="sigmas"):
        TransferFunction.from_dict({"type": "GaussianMixture", "means": [0.5],
                                    "amplitudes": [1.0]})
    with pytest.raises(ValueError, match="'widht'"):
        TransferFunction.from_dict({"type": "Triangle", "center": 0.5, "half_width": 0.1,
                                    "widht": 2})
    with pytest.raises(ValueError, match="sigmas"):
        TransferFunction.from_dict({"type": "GaussianMixture", "means": [0.5],
                                    "sigmas": [-1.0], "amplitudes": [1.0]})
    with pytest.raises(ValueError, match=r"terms\[1\]"):
        TransferFunction.from_dict({"type": "Sum", "terms": [Box(0, 1).to_dict(),
                                                             {"type": "Nope"}]})
    with pytest.raises(ValueError, match="'type'"):
        GaussianMixture.from_dict(Box(0, 1).to_dict())
    with pytest.raises(TypeError, match="d must"):
        TransferFunction.from_dict([1, 2])


def test_bad_json_text_and_files(tmp_path):
    with pytest.raises(ValueError, match="not valid JSON"):
        TransferFunction.from_json("{not json")
    with pytest.raises(ValueError, match="JSON object"):
        TransferFunction.from_json("[1, 2]")
    with pytest.raises(TypeError, match="s must"):
        TransferFunction.from_json(3)
    bad = tmp_path / "bad.json"
    bad.write_text("{oops")
    with pytest.raises(ValueError, match="bad.json"):
        TransferFunction.load(bad)
    unknown = tmp_path / "unknown.json"
    unknown.write_text('{"type": "Spline"}')
    with pytest.raises(ValueError, match="unknown.json.*Spline"):
        TransferFunction.load(unknown)


# ---------------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------------

GM = GaussianMixture([0.5], [0.1], [0.5])


@pytest.mark.parametrize("bins, exc", [
    (1, ValueError), (0, ValueError), (-5, ValueError),
    (256.0, TypeError), (True, TypeError), ("256", TypeError), (None, TypeError),
    (np.array([0.1, np.nan]), ValueError), (np.array([np.inf]), ValueError),
    (np.zeros((2, 2)), ValueError), (np.array([]), ValueError), (["a", "b"], TypeError),
    # too many: 65536 bins at most (as vdtf.sampling.check_bins), 2**20 positions at most
    (65537, ValueError), (2 ** 63, ValueError), (np.zeros(2 ** 20 + 1), ValueError),
])
@pytest.mark.parametrize("method", ["opacity", "jacobian"])
def test_bad_bins(bins, exc, method):
    with pytest.raises(exc, match="bins"):
        getattr(GM, method)(bins)


def test_bins_at_the_limit_are_accepted():
    assert GM.opacity(65536).shape == (65536,)


@pytest.mark.parametrize("bins, exc", [(1, ValueError), (2.5, TypeError),
                                       (np.array([np.nan]), ValueError)])
def test_bad_bins_in_tables(bins, exc):
    with pytest.raises(exc, match="bins"):
        colormap_table("gray", bins)
    with pytest.raises(exc, match="bins"):
        opacity_table(GM, bins)


@pytest.mark.parametrize("kwargs, exc, name", [
    (dict(means=[0.5], sigmas=[0.0], amplitudes=[1.0]), ValueError, r"sigmas\[0\].*0\.0"),
    (dict(means=[0.5, 0.6], sigmas=[0.1, -0.2], amplitudes=[1.0, 1.0]), ValueError,
     r"sigmas\[1\].*-0\.2"),
    (dict(means=[0.5], sigmas=[0.1], amplitudes=[1.5]), ValueError, r"amplitudes\[0\].*1\.5"),
    (dict(means=[0.5], sigmas=[0.1], amplitudes=[-0.1]), ValueError, "amplitudes"),
    (dict(means=[0.5, 0.6], sigmas=[0.1], amplitudes=[1.0]), ValueError, "same length"),
    (dict(means=[], sigmas=[], amplitudes=[]), ValueError, "at least 1"),
    (dict(means=[np.nan], sigmas=[0.1], amplitudes=[1.0]), ValueError, r"means\[0\]"),
    (dict(means=[0.5], sigmas=[np.inf], amplitudes=[1.0]), ValueError, "sigmas"),
    (dict(means=["a"], sigmas=[0.1], amplitudes=[1.0]), TypeError, "means"),
    (dict(means=[[0.5]], sigmas=[[0.1]], amplitudes=[[1.0]]), ValueError, "means"),
])
def test_bad_gaussian_mixture(kwargs, exc, name):
    with pytest.raises(exc, match=name):
        GaussianMixture(**kwargs)


@pytest.mark.parametrize("theta, exc, name", [
    ([0.5, 0.1], ValueError, "theta must"),
    ([0.5, 0.1, 0.5, 0.2], ValueError, "theta must"),
    ([np.nan, 0.1, 0.5], ValueError, r"theta\[0\] \(mean\[0\]\)"),
    ([0.5, np.inf, 0.5], ValueError, r"theta\[1\] \(sigma\[0\]\)"),
    ([0.5, 0.0, 0.5], ValueError, r"theta\[1\] \(sigma\[0\]\).*0\.0"),
    ([0.5, -0.1, 0.5], ValueError, r"sigma\[0\].*-0\.1"),
    ([0.5, 0.1, 1.01], ValueError, r"amplitude\[0\].*1\.01"),
    (["x", "y", "z"], TypeError, "theta"),
])
def test_bad_with_params(theta, exc, name):
    with pytest.raises(exc, match=name):
        GM.with_params(theta)


def test_bad_with_params_in_sum_names_the_term():
    tf = Box(0, 1, 0.5) + GaussianMixture([0.5], [0.1], [0.5])
    with pytest.raises(ValueError, match=r"theta\[2\] \(1\.sigma\[0\]\)"):
        tf.with_params([0.5, 0.5, -1.0, 0.5])


@pytest.mark.parametrize("make, exc, name", [
    (lambda: PiecewiseLinear([0.0, 0.5, 0.5], [0, 0, 0]), ValueError, "strictly increasing"),
    (lambda: PiecewiseLinear([0.0, 1.0, 0.5], [0, 0, 0]), ValueError, r"x\[1\]"),
    (lambda: PiecewiseLinear([0.0, 1.0], [0.0, 1.2]), ValueError, r"y\[1\].*1\.2"),
    (lambda: PiecewiseLinear([0.0, 1.0], [0.0]), ValueError, "same length"),
    (lambda: PiecewiseLinear([0.0], [0.0]), ValueError, "at least 2"),
    (lambda: PiecewiseLinear([0.0, np.nan], [0.0, 0.0]), ValueError, r"x\[1\]"),
    (lambda: Box(0.5, 0.5), ValueError, "lo must be < hi"),
    (lambda: Box(0.6, 0.5), ValueError, "lo"),
    (lambda: Box(0.0, 0.5, 2.0), ValueError, "amplitude"),
    (lambda: Box(0.0, np.nan), ValueError, "hi"),
    (lambda: Box("0", 0.5), TypeError, "lo"),
    (lambda: Triangle(0.5, 0.0), ValueError, "half_width.*0.0"),
    (lambda: Triangle(0.5, -1.0), ValueError, "half_width"),
    (lambda: Triangle(0.5, 0.1, -0.5), ValueError, "amplitude"),
    (lambda: Triangle(np.inf, 0.1), ValueError, "center"),
    (lambda: Sum(), ValueError, "tfs"),
    (lambda: Sum(GM, 3.0), TypeError, r"tfs\[1\]"),
    (lambda: GaussianMixture([0.5], [0.1], [1.0], colormap=[[0, 0], [1, 1]]), ValueError,
     "colormap"),
    (lambda: GaussianMixture([0.5], [0.1], [1.0], colormap=[[0, 0, 2.0]]), ValueError,
     "colormap"),
    (lambda: GaussianMixture([0.5], [0.1], [1.0], colormap=3), ValueError, "colormap"),
    (lambda: GaussianMixture([0.5], [0.1], [1.0], colormap=""), ValueError, "colormap"),
    (lambda: opacity_table("not a tf", 16), TypeError, "tf must"),
])
def test_bad_constructors(make, exc, name):
    with pytest.raises(exc, match=name):
        make()


def test_adding_a_non_tf_is_a_type_error():
    with pytest.raises(TypeError):
        GM + 1.0


# ---------------------------------------------------------------------------------------------
# colour tables
# ---------------------------------------------------------------------------------------------

def test_colormap_table_from_names():
    import matplotlib

    for name in ("viridis", "gray", "bone"):
        table = colormap_table(name, 64)
        assert table.shape == (64, 3) and table.dtype == np.float64
        assert np.all((table >= 0) & (table <= 1))
        # matplotlib's own colours at the bin centres
        expected = np.asarray(matplotlib.colormaps[name](bin_centers(64)))[:, :3]
        np.testing.assert_array_equal(table, expected)
    gray = colormap_table("gray", 256)
    np.testing.assert_allclose(gray[:, 0], gray[:, 1])  # gray: R = G = B, increasing
    assert np.all(np.diff(gray[:, 0]) >= 0)
    cmap = matplotlib.colormaps["viridis"]
    np.testing.assert_array_equal(colormap_table(cmap, 32), colormap_table("viridis", 32))


def test_colormap_table_from_arrays():
    # entry j sits at (j + 0.5)/M: an (N, 3) table is returned unchanged for N bins
    rng = np.random.default_rng(1)
    table = rng.uniform(0, 1, (16, 3))
    np.testing.assert_allclose(colormap_table(table, 16), table, rtol=1e-15)
    rgba = np.hstack([table, np.ones((16, 1))])
    np.testing.assert_allclose(colormap_table(rgba, 16), table, rtol=1e-15)  # alpha dropped
    # two entries black→white at 0.25 and 0.75; linear between, constant outside
    out = colormap_table([[0, 0, 0], [1, 1, 1]], 8)
    np.testing.assert_allclose(out[:, 0], [0, 0, 0.125, 0.375, 0.625, 0.875, 1, 1])
    np.testing.assert_array_equal(colormap_table([[0.2, 0.3, 0.4]], 5), [[0.2, 0.3, 0.4]] * 5)


@pytest.mark.parametrize("colormap, exc, name", [
    ("not_a_colormap", ValueError, "viridis"),
    ("virdis", ValueError, "did you mean 'viridis'"),
    (np.zeros((4, 2)), ValueError, "colormap"),
    (np.zeros((4, 3, 1)), ValueError, "colormap"),
    (np.zeros((0, 3)), ValueError, "colormap"),
    (np.full((4, 3), 1.5), ValueError, r"colormap\[0, 0\].*1\.5"),
    (np.array([[0.0, np.nan, 0.0]]), ValueError, "colormap"),
    (None, TypeError, "colormap"),
    (3, TypeError, "colormap"),
])
def test_bad_colormap_table(colormap, exc, name):
    with pytest.raises(exc, match=name):
        colormap_table(colormap, 16)


def test_colormap_object_stored_by_name():
    import matplotlib

    tf = GaussianMixture([0.5], [0.1], [1.0], colormap=matplotlib.colormaps["bone"])
    assert tf.colormap == "bone"
    assert TransferFunction.from_json(tf.to_json()) == tf
    # an unregistered Colormap is kept as its colours at 256 bin centres
    custom = matplotlib.colors.ListedColormap([[0, 0, 0], [0.5, 0.25, 1.0]], name="custom")
    tf = Box(0, 1, colormap=custom)
    assert tf.colormap.shape == (256, 3)
    np.testing.assert_array_equal(colormap_table(tf.colormap, 256), colormap_table(custom, 256))


def test_negative_zero_compares_and_hashes_like_zero():
    a, b = Box(-0.0, 0.5), Box(0.0, 0.5)
    assert a == b and hash(a) == hash(b) and a.to_json() == b.to_json()


def test_opacity_table():
    tf = Triangle(0.5, 0.25)
    np.testing.assert_array_equal(opacity_table(tf, 32), tf.opacity(32))


def test_import_does_not_load_matplotlib():
    # a fresh process: importing vdtf.transfer (and what it imports: vdtf.validation and the
    # package's numpy-only modules) and evaluating a TF with a colormap name loads no matplotlib
    code = ("import sys, vdtf.transfer as t\n"
            "t.GaussianMixture([0.5], [0.1], [1.0], colormap='viridis').opacity(16)\n"
            "print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_repr_is_helpful():
    assert repr(GaussianMixture([0.5], [0.1], [1.0], colormap="gray")) == (
        "GaussianMixture(means=[0.5], sigmas=[0.1], amplitudes=[1.0], colormap='gray')")
    assert "..." in repr(GaussianMixture(np.linspace(0, 1, 50), [0.1] * 50, [0.5] * 50))
    assert repr(Box(0.0, 0.5) + Triangle(0.5, 0.1)).startswith("Sum(Box(")


# ---------------------------------------------------------------------------------------------
# one contract for 1D and 2D: TransferFunctionBase, table, opacity_table
# ---------------------------------------------------------------------------------------------

def _tf2():
    from vdtf.transfer2d import GaussianMixture2D

    return GaussianMixture2D([[0.45, 0.3], [0.7, 0.7]], [[0.12, 0.2], [0.15, 0.15]], [0.5, 0.6],
                             colormap="bone")


ALL_1D = [GM, GaussianMixture([0.3], [0.1], [0.5], colormap=[[0, 0, 0], [1, 1, 1]]),
          PiecewiseLinear([0.0, 0.5, 1.0], [0.0, 1.0, 0.25]), Box(-0.0, 0.5, 0.25),
          Triangle(0.5, 0.25), Box(0.1, 0.2) + Triangle(0.3, 0.1, 0.5)]


def test_both_kinds_derive_from_the_one_base_and_stay_disjoint():
    from vdtf.transfer import TransferFunctionBase
    from vdtf.transfer2d import TransferFunction2D

    tf2 = _tf2()
    for tf in ALL_1D:
        assert isinstance(tf, TransferFunctionBase) and isinstance(tf, TransferFunction)
        assert not isinstance(tf, TransferFunction2D) and tf.ndim == 1
    assert isinstance(tf2, TransferFunctionBase) and isinstance(tf2, TransferFunction2D)
    assert not isinstance(tf2, TransferFunction) and tf2.ndim == 2
    assert issubclass(TransferFunction, TransferFunctionBase)
    assert issubclass(TransferFunction2D, TransferFunctionBase)
    assert not issubclass(TransferFunction2D, TransferFunction)
    # the shared contract, on both kinds
    for tf in ALL_1D + [tf2]:
        assert tf.n_params == len(tf.param_names) == tf.params.size
        assert tf.with_params(tf.params) == tf
        assert tf.jacobian(np.array([0.5]) if tf.ndim == 1 else np.array([[0.5, 0.5]])).shape \
            == (1, tf.n_params)
        lo, hi, lo_open = tf.param_domain()
        assert lo.shape == hi.shape == lo_open.shape == (tf.n_params,)
    with pytest.raises(TypeError):
        TransferFunctionBase()          # abstract


def test_the_registries_hold_the_concrete_types_of_each_kind():
    from vdtf.transfer2d import TransferFunction2D, types_2d

    assert types_2d() == ("GaussianMixture2D",)
    assert "TransferFunction2D" not in TransferFunction2D._registry
    assert {"Box", "GaussianMixture", "PiecewiseLinear", "Sum", "Triangle"} <= \
        set(TransferFunction._registry)
    assert not set(TransferFunction._registry) & set(TransferFunction2D._registry)


@pytest.mark.parametrize("bins", [2, 7, 64])
def test_table_on_int_bins_is_the_old_bin_table(bins):
    from vdtf.sampling import bin_table
    from vdtf.transfer import table

    for tf in ALL_1D:
        got = table(tf, bins, "tf")
        assert got.dtype == np.float64 and got.shape == (bins,)
        np.testing.assert_array_equal(got, tf.opacity(bins))
        np.testing.assert_array_equal(got, bin_table(tf, bins, "tf"))
        np.testing.assert_array_equal(tf.table(bins), got)
        np.testing.assert_array_equal(opacity_table(tf, bins), got)
    arr = np.linspace(0.0, 1.0, bins)
    np.testing.assert_array_equal(table(arr, bins, "importance"),
                                  bin_table(arr, bins, "importance"))
    np.testing.assert_array_equal(table(list(arr), bins, "importance"), arr)
    assert table(arr, bins, "importance") is not arr       # a fresh array


@pytest.mark.parametrize("bins", [(2, 2), (16, 8), (5, 3)])
def test_table_on_pair_bins_is_the_old_table_2d(bins):
    from vdtf.transfer import table
    from vdtf.transfer2d import opacity_table_2d, table_2d

    nv, ng = bins
    tf2 = _tf2()
    np.testing.assert_array_equal(table(tf2, bins, "tf"), tf2.opacity(bins))
    np.testing.assert_array_equal(tf2.table(bins), tf2.opacity(bins))
    for tf in ALL_1D:            # the old table_2d: the 1D table broadcast along the gradient
        want = np.repeat(tf.opacity(nv)[:, None], ng, axis=1)
        for got in (table(tf, bins, "tf"), tf.table(bins), table_2d(tf, bins, "tf"),
                    opacity_table_2d(tf, bins), opacity_table(tf, bins)):
            assert got.shape == bins and got.dtype == np.float64
            np.testing.assert_array_equal(got, want)
    arr = np.arange(nv * ng, dtype=np.float64).reshape(bins)
    np.testing.assert_array_equal(table(arr, bins, "importance"), arr)
    np.testing.assert_array_equal(table(np.arange(nv), list(bins), "importance"),
                                  np.repeat(np.arange(nv, dtype=np.float64)[:, None], ng, axis=1))


@pytest.mark.parametrize("call, exc, pattern", [
    (lambda t: t(_tf2(), 16, "tf"), TypeError, r"tf is a 2D transfer function \(Gaussian"),
    (lambda t: t("abc", 16, "importance"), TypeError,
     r"importance must be a TransferFunction or an array of 16 numbers, got 'abc' \(str\)"),
    (lambda t: t(None, (4, 2), "target"), TypeError,
     r"target must be a 2D transfer function, a 1D TransferFunction or an array of shape "
     r"\(4, 2\) \(or \(4,\)\), got None"),
    (lambda t: t(np.ones(4, complex), 4, "importance"), TypeError, "importance.*complex"),
    (lambda t: t(np.ones(3), 16, "importance"), ValueError,
     r"importance must have shape \(16,\) to match bins=16, got shape \(3,\)"),
    (lambda t: t(np.ones((3, 2)), (4, 2), "importance"), ValueError,
     r"importance must have shape \(4, 2\) \(or \(4,\)\) to match bins=\(4, 2\), got shape "
     r"\(3, 2\)"),
    (lambda t: t([0.0, np.nan, 1.0], 3, "importance"), ValueError,
     r"importance must hold finite numbers, got nan at \[1\]"),
    (lambda t: t([0.0, 1.5], 2, "tf", unit_interval=True), ValueError,
     r"tf given as an array of opacities must lie in \[0, 1\], got values in \[0.0, 1.5\]"),
    (lambda t: t(GM, 2.5, "tf"), TypeError, r"bins must be an integer N .* or a pair"),
    (lambda t: t(GM, 1, "tf"), ValueError, "bins"),
    (lambda t: t(GM, (4, 2, 1), "tf"), ValueError, "bins must be .* got 3 entries"),
    (lambda t: t(GM, (4, 1), "tf"), ValueError, r"bins\[1\] \(gradient bins Ng\)"),
    (lambda t: t(GM, "16", "tf"), TypeError, "bins"),
])
def test_table_errors_name_the_argument_the_value_and_what_is_expected(call, exc, pattern):
    from vdtf.transfer import table

    with pytest.raises(exc, match=pattern):
        call(table)


def test_table_keeps_an_array_in_the_unit_interval_only_when_asked():
    from vdtf.transfer import table

    np.testing.assert_array_equal(table([-1.0, 2.0], 2, "importance"), [-1.0, 2.0])
    with pytest.raises(ValueError, match="opacities"):
        opacity_table([-1.0, 0.5], 2)
    np.testing.assert_array_equal(opacity_table([0.0, 0.5], (2, 3)),
                                  [[0.0] * 3, [0.5] * 3])


def test_opacity_table_takes_pair_bins_and_2d_transfer_functions():
    tf2 = _tf2()
    np.testing.assert_array_equal(opacity_table(tf2, (16, 8)), tf2.opacity((16, 8)))
    with pytest.raises(TypeError, match="tf is a 2D transfer function"):
        opacity_table(tf2, 16)
    with pytest.raises(TypeError, match="tf must"):
        opacity_table(object(), (16, 8))


@pytest.mark.parametrize("tf", ALL_1D, ids=lambda tf: type(tf).__name__)
def test_json_round_trip_of_1d_through_the_shared_base(tf, tmp_path):
    from vdtf.transfer import TransferFunctionBase

    text = tf.to_json()
    for reader in (TransferFunctionBase, TransferFunction, type(tf)):
        back = reader.from_json(text)
        assert type(back) is type(tf) and back == tf and hash(back) == hash(tf)
        assert back.to_json() == text
        assert reader.from_dict(tf.to_dict()) == tf
    tf.save(tmp_path / "tf.json")
    assert TransferFunctionBase.load(tmp_path / "tf.json") == tf


def test_json_round_trip_of_2d_through_the_shared_base(tmp_path):
    from vdtf.transfer import TransferFunctionBase
    from vdtf.transfer2d import GaussianMixture2D, TransferFunction2D

    tf2 = _tf2()
    text = tf2.to_json()
    # the format is the one written before the base was shared
    assert json.loads(text) == {"type": "GaussianMixture2D", "means": [[0.45, 0.3], [0.7, 0.7]],
                                "sigmas": [[0.12, 0.2], [0.15, 0.15]],
                                "amplitudes": [0.5, 0.6], "colormap": "bone"}
    for reader in (TransferFunctionBase, TransferFunction2D, GaussianMixture2D):
        back = reader.from_json(text)
        assert back == tf2 and back.to_json() == text and hash(back) == hash(tf2)
    tf2.save(tmp_path / "tf2.json")
    assert TransferFunction2D.load(tmp_path / "tf2.json") == tf2
    assert TransferFunctionBase.load(tmp_path / "tf2.json") == tf2
    # each family reads only its own kind, and says which types it knows
    with pytest.raises(ValueError, match="unknown transfer function type 'GaussianMixture2D'"):
        TransferFunction.from_json(text)
    with pytest.raises(ValueError, match="unknown 2D transfer function type 'Box'.*"
                                         "GaussianMixture2D"):
        TransferFunction2D.from_json(Box(0.0, 0.5).to_json())
    with pytest.raises(ValueError, match="unknown 2D transfer function type 'Box'"):
        GaussianMixture2D.from_json(Box(0.0, 0.5).to_json())
    with pytest.raises(ValueError, match="key 'type' is 'Box', expected 'GaussianMixture'"):
        GaussianMixture.from_json(Box(0.0, 0.5).to_json())
    with pytest.raises(ValueError, match="GaussianMixture2D dict has unknown key 'extra'"):
        TransferFunction2D.from_dict(dict(tf2.to_dict(), extra=1))
    with pytest.raises(ValueError, match="2D transfer function dict is missing key 'type'"):
        TransferFunction2D.from_dict({"means": [[0.5, 0.5]]})
    bad = tmp_path / "bad.json"
    bad.write_text("[1, 2]")
    with pytest.raises(ValueError, match=r"bad.json: expected a JSON object describing a 2D "
                                         r"transfer function, got list"):
        TransferFunction2D.load(bad)


def test_json_files_written_before_the_shared_base_still_load():
    from vdtf.transfer2d import TransferFunction2D

    old_1d = ('{"type": "Sum", "terms": [{"type": "Box", "lo": 0.1, "hi": 0.2, "amplitude": 1.0,'
              ' "colormap": null}, {"type": "Triangle", "center": 0.3, "half_width": 0.1, '
              '"amplitude": 0.5, "colormap": null}], "colormap": null}')
    assert TransferFunction.from_json(old_1d) == Box(0.1, 0.2) + Triangle(0.3, 0.1, 0.5)
    assert TransferFunction.from_json(old_1d).to_json() == old_1d
    assert TransferFunction.from_dict({"type": "Box", "lo": 0.1, "hi": 0.2}) == Box(0.1, 0.2)
    old_2d = ('{"type": "GaussianMixture2D", "means": [[0.5, 0.8]], "sigmas": [[0.1, 0.2]], '
              '"amplitudes": [0.7], "colormap": null}')
    tf2 = TransferFunction2D.from_json(old_2d)
    assert tf2.to_json() == old_2d and tf2.n_params == 5


def test_colors_over_int_and_pair_bins_on_both_kinds():
    tf1 = GaussianMixture([0.3], [0.1], [0.5], colormap="gray")
    tf2 = _tf2()
    c1 = tf1.colors(8)
    np.testing.assert_array_equal(c1, colormap_table("gray", 8))
    c12 = tf1.colors((8, 3))
    assert c12.shape == (8, 3, 3) and np.array_equal(c12[:, 2], c1)
    np.testing.assert_array_equal(tf2.colors((8, 3))[:, 1], colormap_table("bone", 8))
    assert tf2.colors().shape == (256, 64, 3)
    np.testing.assert_array_equal(GM.colors(4, default="bone"), colormap_table("bone", 4))
    with pytest.raises(TypeError, match="bins"):
        GM.colors(2.5)
