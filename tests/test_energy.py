"""Tests for vdtf.energy: the terms of paper eqs. 5–8, the exact gradient, validation.

Everything runs on the float64 reference on small phantoms (24³ voxels, 24×24 pixels); the
tests marked ``gl`` (through the ``renderer`` fixture) repeat the gradient check on the GPU.
"""

import numpy as np
import pytest
import scipy.optimize

import vdtf
from vdtf import energy
from vdtf.energy import Objective, evaluate

SIZE = (24, 24)
KW = dict(bins=64, slices=32)
# the energy and the optimizer run on the float64 reference unless a test names the GPU
REF = dict(KW, renderer="reference")


@pytest.fixture(scope="module")
def vol():
    # smooth random values spread over the whole range: every bin gets samples
    return vdtf.datasets.noise((24, 24, 24), smoothness=3.0, seed=1)


@pytest.fixture(scope="module")
def cam():
    return vdtf.Camera.orbit(30, 20, size=SIZE)


@pytest.fixture(scope="module")
def tf():
    return vdtf.GaussianMixture([0.3, 0.5, 0.7], [0.05, 0.08, 0.1], [0.4, 0.6, 0.8])


def gaussians(tf, bins):
    """A[b] computed by hand from the mixture's definition (paper eq. 9, clipped to [0, 1])."""
    x = (np.arange(bins) + 0.5) / bins
    a = sum(tf.amplitudes[i] * np.exp(-(x - tf.means[i]) ** 2 / (2 * tf.sigmas[i] ** 2))
            for i in range(tf.n_components))
    return np.clip(a, 0, 1)


def random_mixture(rng, k=3, amax=0.99, sigma_range=(1e-3, 1.0), sigmas=None, amps=None):
    means = rng.uniform(0.15, 0.85, k)
    sigmas = np.exp(rng.uniform(*np.log(sigma_range), k)) if sigmas is None else sigmas
    amps = rng.uniform(0.05, 0.99, k) if amps is None else np.asarray(amps, float)
    tf = vdtf.GaussianMixture(means, sigmas, amps)
    # keep the sum below amax (<= 0.99) so the clip at 1 never acts: E is smooth there
    x = np.concatenate([np.linspace(0, 1, 20001), (np.arange(4096) + 0.5) / 4096])
    peak = tf._raw(x).max()
    if peak > amax:
        tf = vdtf.GaussianMixture(means, sigmas, amps * amax / peak)
    return tf


def bins_for(tf):
    """Enough bins for the narrowest bell to cover >= 4 bin centres (σ = 1e-3 -> 4096)."""
    n = 64
    while n * tf.sigmas.min() < 4 and n < 4096:
        n *= 2
    return n


def rel_err(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# ---------------------------------------------------------------------------------------------
# the terms against hand computations
# ---------------------------------------------------------------------------------------------

def test_default_target_is_the_tf_itself(vol, cam, tf):
    # O defaults to tf, so A = O and E_S = 0; I defaults to O
    e = evaluate(vol, tf, cam, **REF)
    assert e.terms["S"] == 0.0
    np.testing.assert_array_equal(e.target, tf.opacity(64))
    np.testing.assert_array_equal(e.importance, e.target)
    np.testing.assert_allclose(e.opacity, gaussians(tf, 64), rtol=1e-12, atol=1e-15)


def test_similarity_term_is_the_mean_squared_difference(vol, cam, tf):
    # E_S = (1/N) Σ (A - O)² (eq. 5 averaged over the bins), with O = 0: the mean of A²
    e = evaluate(vol, tf, cam, target=np.zeros(64), weights=(1, 0, 0), **REF)
    a = gaussians(tf, 64)
    assert e.terms["S"] == pytest.approx(np.mean(a ** 2), rel=1e-12)
    # and with a target transfer function
    o = vdtf.GaussianMixture([0.35], [0.1], [0.5])
    e = evaluate(vol, tf, cam, target=o, **REF)
    assert e.terms["S"] == pytest.approx(np.mean((a - gaussians(o, 64)) ** 2), rel=1e-12)
    # the same target as a table gives the same number
    e2 = evaluate(vol, tf, cam, target=o.opacity(64), **REF)
    assert e2.terms["S"] == e.terms["S"]


def test_visibility_term_is_minus_the_weighted_normalized_histogram(vol, cam, tf):
    # the paper's eq. 6 by name: E_V = -Σ I·VHn
    vh = vdtf.reference.visibility_histogram(vol, tf, cam, **KW)
    paper = dict(REF, visibility_energy="paper")
    # importance 1 everywhere: Σ VHn = 1, so E_V = -1
    e = evaluate(vol, tf, cam, importance=np.ones(64), **paper)
    assert e.terms["V"] == pytest.approx(-1.0, abs=1e-12)
    assert e.visibility_energy == "paper"
    # importance = indicator of bin 20: E_V = -VHn[20]
    ind = np.zeros(64)
    ind[20] = 1.0
    e = evaluate(vol, tf, cam, importance=ind, **paper)
    assert e.terms["V"] == pytest.approx(-vh.normalized()[20], rel=1e-12)
    # default importance O = A: E_V = -Σ A·VHn, and "auto" is the paper's term there
    e = evaluate(vol, tf, cam, **REF)
    assert e.visibility_energy == "paper"
    assert e.terms["V"] == pytest.approx(-(gaussians(tf, 64) @ vh.normalized()), rel=1e-12)
    assert e.visibility == -e.terms["V"]
    np.testing.assert_allclose(e.histogram.values, vh.values, rtol=1e-13)


def test_log_visibility_term_is_minus_the_log_of_the_important_share(vol, cam, tf):
    # with importance= given the default E_V is -ln s, s = Σ Î·VHn, Î = I/max I
    vhn = vdtf.reference.visibility_histogram(vol, tf, cam, **KW).normalized()
    # importance 1 everywhere: s = 1, so E_V = -ln 1 = 0
    e = evaluate(vol, tf, cam, importance=np.ones(64), **REF)
    assert e.visibility_energy == "log"
    assert e.important_share == pytest.approx(1.0, abs=1e-12)
    assert e.terms["V"] == pytest.approx(0.0, abs=1e-12)
    # importance 5 on bins 20..29 and 0 elsewhere: Î is the indicator, E_V = -ln Σ VHn[20:30]
    imp = np.zeros(64)
    imp[20:30] = 5.0
    e = evaluate(vol, tf, cam, importance=imp, **REF)
    s = vhn[20:30].sum()
    assert e.important_share == pytest.approx(s, rel=1e-12)
    assert e.terms["V"] == pytest.approx(-np.log(s), rel=1e-12)
    # the importance's scale does not matter (Î = I/max I), unlike the paper's eq. 6
    e2 = evaluate(vol, tf, cam, importance=imp / 5.0, **REF)
    assert e2.terms["V"] == pytest.approx(e.terms["V"], rel=1e-13)
    np.testing.assert_allclose(e2.grad, e.grad, rtol=1e-10, atol=1e-15)
    # its gradient is the paper's of Î divided by the share, one sweep: the same passes
    p = evaluate(vol, tf, cam, importance=imp / 5.0, visibility_energy="paper", **REF)
    np.testing.assert_allclose(e.grad_terms["V"], p.grad_terms["V"] / s, rtol=1e-10,
                               atol=1e-15)
    assert e.info["passes"] == p.info["passes"] == 1


@pytest.mark.parametrize("mode", ["log", "kl"])
def test_revealing_terms_match_central_differences(vol, cam, tf, mode):
    imp = vdtf.GaussianMixture([0.7], [0.1], [1.0])
    obj = Objective(vol, tf, cam, importance=imp, visibility_energy=mode, context=None, **REF)
    theta = tf.params.copy()
    theta[2] = 0.2
    e = obj(theta)
    fd = np.zeros(theta.size)
    for i in range(theta.size):
        h = 1e-6
        d = np.zeros(theta.size)
        d[i] = h
        fd[i] = (obj._total(theta + d) - obj._total(theta - d)) / (2 * h)
    assert rel_err(e.grad, fd) < 1e-5
    if mode == "kl":
        # KL(t ‖ VHn) to t = Î/Σ Î over the bins: a histogram, then a sweep with its weights
        t = imp.opacity(64) / imp.opacity(64).sum()
        vhn = e.histogram.normalized()
        q = (vhn + 1e-6) / (1 + 64e-6)
        assert e.terms["V"] == pytest.approx(float(np.sum(t * np.log(t / q))), rel=1e-9)
        assert e.info["passes"] == 2


def test_constraint_term_by_hand(vol, cam):
    # θ = (μ, σ, a) = (-0.2, 1.5, 0.5) with bounds μ∈[0,1], σ∈[1e-3,1], a∈[0,1]:
    # E_C = 0.2² + 0.5² = 0.29, ∂E_C/∂θ = (-0.4, 1.0, 0)
    tf = vdtf.GaussianMixture([-0.2], [1.5], [0.5])
    e = evaluate(vol, tf, cam, weights=(0, 0, 1), bounds=tf.default_bounds(), **REF)
    assert e.terms["C"] == pytest.approx(0.29, rel=1e-14)
    assert e.total == pytest.approx(0.29, rel=1e-14)
    np.testing.assert_allclose(e.grad, [-0.4, 1.0, 0.0], rtol=1e-14, atol=1e-15)
    # inside the bounds it is 0
    assert evaluate(vol, vdtf.GaussianMixture([0.5], [0.1], [0.5]), cam, **REF).terms["C"] == 0


def test_total_is_the_weighted_sum(vol, cam, tf):
    o = vdtf.GaussianMixture([0.4], [0.2], [0.3])
    w = (0.3, 2.0, 5.0)
    bounds = (np.full(9, 0.2), np.full(9, 0.6))     # violated by several parameters
    e = evaluate(vol, tf, cam, target=o, weights=w, bounds=bounds, **REF)
    assert e.terms["C"] > 0
    t = e.terms
    assert e.total == pytest.approx(0.3 * t["S"] + 2.0 * t["V"] + 5.0 * t["C"], rel=1e-14)
    assert sum(e.weighted_terms.values()) == pytest.approx(e.total, rel=1e-14)
    # the per-term gradients combine with the same weights
    g = e.grad_terms
    np.testing.assert_allclose(e.grad, 0.3 * g["S"] + 2.0 * g["V"] + 5.0 * g["C"], rtol=1e-12)


def test_bounds_formats_agree(vol, cam, tf):
    lo, hi = np.full(9, 0.2), np.full(9, 0.6)
    ref = evaluate(vol, tf, cam, bounds=(lo, hi), gradient=None, **REF).terms["C"]
    pairs = [(0.2, 0.6)] * 9
    assert evaluate(vol, tf, cam, bounds=pairs, gradient=None, **REF).terms["C"] == ref
    assert evaluate(vol, tf, cam, bounds=scipy.optimize.Bounds(lo, hi), gradient=None,
                    **REF).terms["C"] == ref
    assert evaluate(vol, tf, cam, bounds=(0.2, 0.6), gradient=None, **REF).terms["C"] == ref
    # None means unbounded
    assert evaluate(vol, tf, cam, bounds=[(None, None)] * 9, gradient=None,
                    **REF).terms["C"] == 0.0


def test_gradient_none_and_info(vol, cam, tf):
    e = evaluate(vol, tf, cam, gradient=None, **REF)
    assert e.grad is None and e.gradient is None
    assert e.info["passes"] == 1
    e = evaluate(vol, tf, cam, gradient="fd", **REF)
    # central differences: one histogram at θ and two per parameter
    assert e.info["passes"] == 1 + 2 * 9
    assert e.info["fd_steps"].shape == (9,)


# ---------------------------------------------------------------------------------------------
# the exact gradient against central differences (docs/design.md §4)
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(6))
def test_adjoint_matches_central_differences(vol, cam, seed):
    # random mixtures, opacities up to 0.99, widths 1e-3..1 (seed 0 has both ends)
    rng = np.random.default_rng(seed)
    if seed == 0:
        tf = random_mixture(rng, sigmas=[1e-3, 0.05, 1.0], amps=[0.99, 0.5, 0.3])
    else:
        tf = random_mixture(rng)
    assert tf.opacity(bins_for(tf)).max() <= 0.99
    bins = bins_for(tf)
    target = random_mixture(rng, sigma_range=(0.02, 0.3))
    kw = dict(renderer="reference", bins=bins, slices=32, target=target, weights=(0.5, 0.5, 1.0))
    e = evaluate(vol, tf, cam, gradient="adjoint", **kw)
    f = evaluate(vol, tf, cam, gradient="fd", **kw)
    assert e.total == pytest.approx(f.total, rel=1e-13)   # same energy by either route
    assert rel_err(e.grad, f.grad) < 1e-5
    # the visibility part alone, where the adjoint does the work
    e = evaluate(vol, tf, cam, gradient="adjoint", **{**kw, "weights": (0, 1, 0)})
    f = evaluate(vol, tf, cam, gradient="fd", **{**kw, "weights": (0, 1, 0)})
    assert np.max(np.abs(e.grad)) > 0
    assert rel_err(e.grad, f.grad) < 1e-5


@pytest.mark.parametrize("weights", [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0), (1, 0, 1),
                                     (0, 1, 1), (0.5, 0.5, 1.0), (1e-6, 1.0, 1e6),
                                     (1e6, 1e-6, 1.0), (1.0, 1e6, 1e-6)])
def test_adjoint_matches_central_differences_for_all_weights(vol, cam, weights):
    rng = np.random.default_rng(42)
    tf = random_mixture(rng, sigma_range=(0.01, 0.5))
    target = random_mixture(rng, sigma_range=(0.02, 0.3))
    bounds = (tf.params - 0.02, tf.params - 0.01)          # every parameter violates by 0.01
    kw = dict(target=target, weights=weights, bounds=bounds, **REF)
    e = evaluate(vol, tf, cam, gradient="adjoint", **kw)
    f = evaluate(vol, tf, cam, gradient="fd", **kw)
    assert np.isfinite(e.total) and e.total == pytest.approx(f.total, rel=1e-13)
    assert rel_err(e.grad, f.grad) < 1e-5


def test_fd_is_one_sided_at_the_edge_of_the_domain(vol, cam):
    # amplitude 0 and 1 lie on the edge of [0, 1]: with_params would reject a - h or a + h
    tf = vdtf.GaussianMixture([0.3, 0.7], [0.05, 0.1], [0.0, 1.0])
    o = vdtf.GaussianMixture([0.3, 0.7], [0.05, 0.1], [0.5, 0.5])
    kw = dict(target=o, weights=(1, 0, 0), **REF)      # E_S only: smooth up to the edges
    e = evaluate(vol, tf, cam, gradient="adjoint", **kw)
    f = evaluate(vol, tf, cam, gradient="fd", **kw)
    assert rel_err(e.grad, f.grad) < 1e-6


def test_adjoint_with_nearest_interpolation_and_a_shifted_importance(vol, cam, tf):
    imp = vdtf.GaussianMixture([0.6], [0.1], [1.0])     # paper Figs. 8c/9c shift I
    kw = dict(importance=imp, interpolation="nearest", **REF)
    e = evaluate(vol, tf, cam, gradient="adjoint", **kw)
    f = evaluate(vol, tf, cam, gradient="fd", **kw)
    assert rel_err(e.grad, f.grad) < 1e-5


# ---------------------------------------------------------------------------------------------
# extreme cases: finite numbers
# ---------------------------------------------------------------------------------------------

def test_view_that_misses_the_volume(vol, tf):
    cam = vdtf.Camera.look_at((100, 100, 100), (200, 200, 200), size=SIZE)
    e = evaluate(vol, tf, cam, **REF)
    assert e.histogram.total == 0 and not e.visible
    assert e.terms["V"] == 0.0
    np.testing.assert_array_equal(e.grad_terms["V"], 0.0)
    assert np.all(np.isfinite(e.grad))


def test_constant_volume(cam, tf):
    # every sample falls into one bin b0: VHn = δ_b0 whatever A, so E_V = -I[b0], ∇E_V = 0
    vol = vdtf.Volume(np.full((24, 24, 24), 3.0, np.float32))
    imp = np.linspace(0.5, 1, 64)
    e = evaluate(vol, tf, cam, importance=imp, visibility_energy="paper", **REF)
    b0 = int(np.flatnonzero(e.histogram.values)[0])
    assert np.count_nonzero(e.histogram.values) == 1
    assert e.terms["V"] == pytest.approx(-imp[b0], abs=1e-15)
    np.testing.assert_allclose(e.grad_terms["V"], 0.0, atol=1e-12)
    # the log term: s = Î[b0] = I[b0]/max I whatever A, so E_V = -ln Î[b0], ∇E_V = 0
    e = evaluate(vol, tf, cam, importance=imp, **REF)
    assert e.terms["V"] == pytest.approx(-np.log(imp[b0]), rel=1e-12)
    np.testing.assert_allclose(e.grad_terms["V"], 0.0, atol=1e-12)


@pytest.mark.parametrize("amp", [0.0, 1.0])
def test_all_amplitudes_zero_or_one(vol, cam, amp):
    tf = vdtf.GaussianMixture([0.3, 0.5, 0.7], [0.05, 0.08, 0.1], [amp] * 3)
    o = vdtf.GaussianMixture([0.3, 0.5, 0.7], [0.05, 0.08, 0.1], [0.5] * 3)
    for gradient in ("adjoint", "fd"):
        e = evaluate(vol, tf, cam, target=o, gradient=gradient, **REF)
        assert np.isfinite(e.total) and np.all(np.isfinite(e.grad))
    if amp == 0.0:
        assert not e.visible and e.terms["V"] == 0.0


def test_a_renderer_is_any_object_with_the_two_methods(vol, cam, tf):
    calls = []

    class Recording:
        def visibility_histogram(self, *a, **k):
            calls.append("h")
            return vdtf.reference.visibility_histogram(*a, **k)

        def visibility_gradient(self, *a, **k):
            calls.append("g")
            return vdtf.reference.visibility_gradient(*a, **k)

    e = evaluate(vol, tf, cam, renderer=Recording(), **KW)
    assert calls == ["g"]
    ref = evaluate(vol, tf, cam, **REF)
    assert e.total == ref.total
    np.testing.assert_array_equal(e.grad, ref.grad)
    evaluate(vol, tf, cam, renderer=Recording(), gradient=None, **KW)
    assert calls == ["g", "h"]


def test_objective_counts_and_projection(vol, cam, tf):
    obj = Objective(vol, tf, cam, **REF)
    obj(tf.params)
    obj(tf.params, gradient=None)
    assert obj.nfev == 2 and obj.passes == 2
    # projection: σ >= max(1e-4, half a bin) (open lower bound), amplitudes in [0, 1], means free
    floor = max(energy.OPEN_BOUND_MARGIN, 0.5 / obj.bins)
    p = obj.project([-5.0, -1.0, 2.0, 0.5, 0.0, -0.1, 9.0, 3.0, 0.5])
    np.testing.assert_array_equal(p, [-5.0, floor, 1.0, 0.5, floor, 0.0, 9.0, 3.0, 0.5])
    fine = Objective(vol, tf, cam, **dict(KW, bins=8192))
    assert fine.project([0.5, 0.0, 0.5] * 3)[1] == energy.OPEN_BOUND_MARGIN


# ---------------------------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("weights, match", [
    ((1, 1), "three numbers"),
    ((1, -1, 0), ">= 0"),
    ((1, np.nan, 0), "finite"),
    ((0, 0, 0), "not all be zero"),
    ("abc", "three numbers"),
])
def test_bad_weights(vol, cam, tf, weights, match):
    with pytest.raises((ValueError, TypeError), match=match):
        evaluate(vol, tf, cam, weights=weights, **REF)


def test_bad_arguments(vol, cam, tf):
    with pytest.raises(ValueError, match="gradient must be one of"):
        evaluate(vol, tf, cam, gradient="exact", **REF)
    with pytest.raises(TypeError, match="tf must be a vdtf TransferFunction"):
        evaluate(vol, tf.opacity(64), cam, **REF)
    with pytest.raises(ValueError, match=r"target must have shape \(64,\)"):
        evaluate(vol, tf, cam, target=np.zeros(10), **REF)
    with pytest.raises(ValueError, match=r"target must hold opacities in \[0, 1\]"):
        evaluate(vol, tf, cam, target=np.full(64, 2.0), **REF)
    with pytest.raises(ValueError, match="importance must hold finite"):
        evaluate(vol, tf, cam, importance=np.full(64, np.inf), **REF)
    with pytest.raises(TypeError, match="importance must be a TransferFunction"):
        evaluate(vol, tf, cam, importance="high", **REF)
    with pytest.raises(TypeError, match="renderer must be 'auto', 'gpu', 'reference', a backend"):
        evaluate(vol, tf, cam, renderer=object(), **KW)
    with pytest.raises(ValueError, match=r"lo > hi"):
        evaluate(vol, tf, cam, bounds=(np.ones(9), np.zeros(9)), **KW)
    with pytest.raises(ValueError, match="9 parameters"):
        evaluate(vol, tf, cam, bounds=[(0, 1)] * 4 + [(0, 1)], **REF)
    with pytest.raises(ValueError, match="fd_step"):
        evaluate(vol, tf, cam, gradient="fd", fd_step=0.0, **REF)
    with pytest.raises(ValueError, match="bins"):
        evaluate(vol, tf, cam, bins=1)


# ---------------------------------------------------------------------------------------------
# on the GPU
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(3))
def test_gpu_adjoint_matches_gpu_central_differences(renderer, vol, cam, seed):
    # the GPU bound: adjoint vs central differences through the renderer to 1e-3
    rng = np.random.default_rng(seed)
    tf = random_mixture(rng, sigma_range=(0.01, 1.0))
    target = random_mixture(rng, sigma_range=(0.02, 0.3))
    kw = dict(renderer=renderer, target=target, weights=(0.5, 0.5, 1.0), **KW)
    e = evaluate(vol, tf, cam, gradient="adjoint", **kw)
    f = evaluate(vol, tf, cam, gradient="fd", **kw)
    assert rel_err(e.grad, f.grad) < 1e-3
    ref = evaluate(vol, tf, cam, gradient="adjoint", target=target, **REF)
    assert e.total == pytest.approx(ref.total, rel=1e-5)
    assert rel_err(e.grad, ref.grad) < 1e-3
