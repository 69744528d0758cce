"""Tests for vdtf.optimize and vdtf.explore (paper §4.2–4.3), on the float64 reference.

The phantom is a skin/flesh/bone onion (:func:`vdtf.datasets.shells`): an outer shell of value
0.3 ("skin") around 0.6 ("flesh") around a core of 1.0 ("bone"), so the outer layers occlude the
core as in the paper's Fig. 7. Volumes 24³, images 24×24, 24 slices, 64 bins: each energy
evaluation takes a few milliseconds.
"""

import warnings

import numpy as np
import pytest
import scipy.optimize
from scipy.optimize import OptimizeWarning

import vdtf
from vdtf.energy import OPEN_BOUND_MARGIN, evaluate
from vdtf.optimization import ExploreResult, OptimizeResult

N = 24
KW = dict(bins=64, slices=N)
# the energy and the optimizer run on the float64 reference unless a test names the GPU
REF = dict(KW, renderer="reference")
BONE = (0.8, 1.0)           # the bone interval in data units (value_range is (0, 1))


@pytest.fixture(scope="module")
def vol():
    return vdtf.datasets.shells(N, radii=(0.4, 0.75, 0.9), values=(1.0, 0.6, 0.3), smooth=1.0)


@pytest.fixture(scope="module")
def cam():
    return vdtf.Camera.orbit(30, 20, size=(N, N))


@pytest.fixture(scope="module")
def tf():
    # skin, flesh, bone
    return vdtf.GaussianMixture([0.3, 0.6, 0.95], [0.05, 0.05, 0.08], [0.2, 0.3, 0.9])


def context_bounds(tf, dm=0.03, sf=1.5, amin=(0.01, 0.02, 0.2)):
    """E_C bounds that keep context (paper §4.1): means ±dm, widths within a factor sf, and a
    minimum opacity for every tissue."""
    s = tf.sigmas
    lo = np.column_stack([tf.means - dm, s / sf, amin]).ravel()
    hi = np.column_stack([tf.means + dm, s * sf, np.ones(tf.n_components)]).ravel()
    return lo, hi


def iterations_to(history, best, frac=0.01):
    """First iteration whose energy is within frac of the decrease from the start to best."""
    e = np.array([h["energy"] for h in history])
    ok = np.flatnonzero(e - best <= frac * (e[0] - best))
    return int(ok[0]) if ok.size else None


class Recording:
    """A backend that delegates to the reference and keeps every transfer function it sees."""

    def __init__(self):
        self.seen = []

    def visibility_histogram(self, volume, tf, *a, **k):
        self.seen.append(tf.params)
        return vdtf.reference.visibility_histogram(volume, tf, *a, **k)

    def visibility_gradient(self, volume, tf, *a, **k):
        self.seen.append(tf.params)
        return vdtf.reference.visibility_gradient(volume, tf, *a, **k)


# ---------------------------------------------------------------------------------------------
# the result and the descent
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("method", ["sd", "cg"])
def test_energy_decreases(vol, cam, tf, method):
    res = vdtf.optimize(vol, tf, cam, method=method, options={"maxiter": 8}, context=None, **REF)
    assert isinstance(res, OptimizeResult) and isinstance(res, scipy.optimize.OptimizeResult)
    energies = [h["energy"] for h in res.history]
    assert len(res.history) == res.nit + 1 and res.history[0]["iteration"] == 0
    # every accepted step lowers the energy (Armijo)
    assert all(b < a for a, b in zip(energies, energies[1:]))
    assert res.fun == energies[-1] < energies[0]
    # the result is self-consistent and matches a fresh evaluation
    np.testing.assert_array_equal(res.x, res.tf.params)
    e = evaluate(vol, res.tf, cam, target=tf, bounds=vdtf.energy.start_bounds(tf), context=None,
                 **REF)
    assert res.fun == pytest.approx(e.total, rel=1e-12)
    assert res.terms == pytest.approx(e.terms, rel=1e-12)
    np.testing.assert_allclose(res.histogram.values, e.histogram.values, rtol=1e-12)
    assert res.nfev >= res.njev >= res.nit + 1
    for h in res.history:
        assert set(h) >= {"energy", "terms", "grad_norm", "time", "nfev", "step"}
    assert res.message


def test_cg_needs_no_more_iterations_than_sd(vol, cam, tf):
    # paper Fig. 6: conjugate gradients reach a good solution in fewer iterations than steepest
    # descent; here on a stiff problem (E_C with β3 = 300, context bounds)
    kw = dict(weights=(0.5, 0.5, 300.0), bounds=context_bounds(tf), options={"maxiter": 40},
              **REF)
    sd = vdtf.optimize(vol, tf, cam, method="sd", **kw)
    cg = vdtf.optimize(vol, tf, cam, method="cg", **kw)
    best = min(sd.fun, cg.fun)
    n_sd = iterations_to(sd.history, best)
    n_cg = iterations_to(cg.history, best)
    assert n_cg is not None
    assert n_sd is None or n_cg <= n_sd


def test_gradient_fd_also_descends(vol, cam, tf):
    res = vdtf.optimize(vol, tf, cam, gradient="fd", options={"maxiter": 3}, **REF)
    adj = vdtf.optimize(vol, tf, cam, gradient="adjoint", options={"maxiter": 3}, **REF)
    assert res.fun < res.history[0]["energy"]
    assert res.gradient == "fd"
    # every gradient costs 2P = 18 more histograms
    assert res.passes >= res.njev * 19
    # the same gradient at the start, to the finite-difference error
    assert res.history[0]["grad_norm"] == pytest.approx(adj.history[0]["grad_norm"], rel=1e-6)


def test_maxiter_is_respected(vol, cam, tf):
    for method in ("sd", "cg", "L-BFGS-B"):
        res = vdtf.optimize(vol, tf, cam, method=method, options={"maxiter": 3}, **REF)
        assert res.nit <= 3
    res = vdtf.optimize(vol, tf, cam, method="cg", options={"maxiter": 2}, **REF)
    assert res.nit == 2 and res.status == 1 and "maxiter" in res.message and not res.success
    res = vdtf.optimize(vol, tf, cam, method="cg", options={"maxiter": 0}, **REF)
    assert res.nit == 0 and res.nfev == 1
    np.testing.assert_array_equal(res.x, tf.params)


def test_callback_and_stop_iteration(vol, cam, tf):
    seen = []

    def cb(intermediate_result):
        seen.append((intermediate_result.x.copy(), intermediate_result.fun))
        if len(seen) == 3:
            raise StopIteration

    for method in ("cg", "sd", "L-BFGS-B"):
        seen.clear()
        res = vdtf.optimize(vol, tf, cam, method=method, callback=cb, **REF)
        assert res.status == 99 and not res.success
        assert "StopIteration" in res.message
        assert len(seen) == 3 and res.nit == 3
        # the result is the last iterate the callback saw
        np.testing.assert_array_equal(res.x, seen[-1][0])
        assert res.fun == seen[-1][1]
        assert [h["energy"] for h in res.history[1:]] == [f for _, f in seen]


def test_unknown_options_warn(vol, cam, tf):
    with pytest.warns(OptimizeWarning, match="bogus"):
        vdtf.optimize(vol, tf, cam, options={"maxiter": 1, "bogus": 3}, **REF)
    # for scipy methods the keys go to scipy, which warns too
    with pytest.warns(OptimizeWarning, match="bogus"):
        vdtf.optimize(vol, tf, cam, method="L-BFGS-B", options={"maxiter": 1, "bogus": 3}, **REF)
    # our own line-search options do not apply to scipy methods
    with pytest.warns(OptimizeWarning, match="step"):
        vdtf.optimize(vol, tf, cam, method="L-BFGS-B", options={"maxiter": 1, "step": 0.1},
                      **REF)


def test_lbfgsb_passthrough_uses_hard_bounds(vol, cam, tf):
    lo, hi = context_bounds(tf)
    res = vdtf.optimize(vol, tf, cam, method="L-BFGS-B", weights=(0.2, 0.8, 1.0),
                        bounds=(lo, hi), options={"maxiter": 15}, **REF)
    assert isinstance(res, OptimizeResult) and res.method == "L-BFGS-B"
    assert np.all(res.x >= lo) and np.all(res.x <= hi)
    assert res.terms["C"] == 0.0                      # hard bounds: never violated
    assert res.fun < res.history[0]["energy"]
    assert res.history[-1]["energy"] == pytest.approx(res.fun, rel=1e-12)
    # scipy's own CG through the prefix, and a gradient-free method
    res = vdtf.optimize(vol, tf, cam, method="scipy:CG", options={"maxiter": 2}, **REF)
    assert res.method == "scipy:CG" and res.nit <= 2
    res = vdtf.optimize(vol, tf, cam, method="Nelder-Mead", gradient=None,
                        options={"maxiter": 5}, **REF)
    assert res.njev == 0 and res.fun <= res.history[0]["energy"]


def test_projection_keeps_the_parameters_in_their_domain(vol, cam, tf):
    # visibility alone drives the outer amplitudes to 0, the core's to 1 and widths to 0:
    # no evaluated point may leave σ > 0, a ∈ [0, 1] (with_params would raise)
    rec = Recording()
    res = vdtf.optimize(vol, tf, cam, renderer=rec, weights=(0.0, 1.0, 0.0),
                        options={"maxiter": 15, "step": 0.5}, **KW)
    seen = np.array(rec.seen)
    assert len(seen) == res.passes > 15
    sig, amp = seen[:, 1::3], seen[:, 2::3]
    assert sig.min() >= OPEN_BOUND_MARGIN > 0
    assert amp.min() >= 0.0 and amp.max() <= 1.0
    # the edges were reached: the projection was needed (a peak's default bound is
    # MAX_PEAK = 0.999: an opacity of 1 is an infinite extinction)
    assert amp.max() <= vdtf.energy.MAX_PEAK
    assert amp.min() == 0.0 or amp.max() == vdtf.energy.MAX_PEAK \
        or sig.min() == OPEN_BOUND_MARGIN


def test_progress_bar(vol, cam, tf, capsys):
    res = vdtf.optimize(vol, tf, cam, options={"maxiter": 2, "disp": True}, **REF)
    assert res.nit <= 2


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(method="cg", gradient=None), ValueError, "needs a gradient"),
    (dict(method="newton"), ValueError, "method must be"),
    (dict(method=3), TypeError, "method must be a string"),
    (dict(options=[("maxiter", 3)]), TypeError, "options must be a dict"),
    (dict(options={"maxiter": -1}), ValueError, "maxiter"),
    (dict(options={"step": 0}), ValueError, "step"),
    (dict(options={"restart": 2}), ValueError, "restart"),
    (dict(callback=5), TypeError, "callback must be callable"),
    (dict(gradient="exact"), ValueError, "gradient must be one of"),
    (dict(weights=(0, 0, 0)), ValueError, "weights"),
])
def test_bad_arguments(vol, cam, tf, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        vdtf.optimize(vol, tf, cam, **{**REF, **kwargs})


# ---------------------------------------------------------------------------------------------
# stiff and extreme cases: finite results, clear messages
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("weights", [(1e-6, 1, 1), (1, 1e-6, 1), (1e6, 1, 1), (1, 1e6, 1),
                                     (1, 1, 1e6), (1e-6, 1e-6, 1e-6), (1e6, 1e-6, 1)])
def test_stiff_weights(vol, cam, tf, weights):
    target = vdtf.GaussianMixture([0.32, 0.6, 0.92], [0.06, 0.05, 0.1], [0.3, 0.3, 0.7])
    res = vdtf.optimize(vol, tf, cam, weights=weights, target=target, options={"maxiter": 10},
                        **REF)
    assert np.isfinite(res.fun) and np.all(np.isfinite(res.x)) and np.all(np.isfinite(res.jac))
    assert res.fun <= res.history[0]["energy"]
    assert res.message


def test_weight_scale_does_not_matter(vol, cam, tf):
    # E scales with the weights; the tolerances scale with max(β1, β2): same path
    target = vdtf.GaussianMixture([0.32, 0.6, 0.92], [0.06, 0.05, 0.1], [0.3, 0.3, 0.7])
    a = vdtf.optimize(vol, tf, cam, weights=(0.5, 0.5, 1.0), target=target,
                      options={"maxiter": 6}, **REF)
    b = vdtf.optimize(vol, tf, cam, weights=(0.5e-6, 0.5e-6, 1e-6), target=target,
                      options={"maxiter": 6}, **REF)
    assert b.nit == a.nit
    np.testing.assert_allclose(b.x, a.x, rtol=1e-6, atol=1e-9)


def test_start_with_every_amplitude_zero(vol, cam):
    tf0 = vdtf.GaussianMixture([0.3, 0.6, 0.95], [0.05, 0.05, 0.08], [0.0, 0.0, 0.0])
    # O = tf0 = 0: nothing visible, nothing to gain: stops at once and says why
    res = vdtf.optimize(vol, tf0, cam, **REF)
    assert res.status == 4 and not res.success and res.nit == 0
    assert "nothing is visible" in res.message
    # with a target, E_S pulls the amplitudes up and the search goes on
    target = vdtf.GaussianMixture([0.3, 0.6, 0.95], [0.05, 0.05, 0.08], [0.2, 0.3, 0.9])
    res = vdtf.optimize(vol, tf0, cam, target=target, options={"maxiter": 10}, **REF)
    assert np.isfinite(res.fun) and res.fun < res.history[0]["energy"]
    assert res.histogram.total > 0


def test_start_with_every_amplitude_one(vol, cam):
    tf0 = vdtf.GaussianMixture([0.3, 0.6, 0.95], [0.05, 0.05, 0.08], [1.0, 1.0, 1.0])
    res = vdtf.optimize(vol, tf0, cam, options={"maxiter": 10}, **REF)
    assert np.isfinite(res.fun) and np.all(np.isfinite(res.jac))
    assert res.fun < res.history[0]["energy"]
    assert np.all(res.x[2::3] <= 1.0)


def test_parameters_outside_their_bounds_are_pulled_back(vol, cam):
    # σ = 2 > 1 and mean = 1.3 > 1 violate the default bounds: E_C > 0 at the start
    tf0 = vdtf.GaussianMixture([0.3, 0.6, 1.3], [0.05, 2.0, 0.08], [0.2, 0.3, 0.9])
    # (the paper's soft E_C: hard_bounds=False, the bounds of tf.default_bounds())
    res = vdtf.optimize(vol, tf0, cam, options={"maxiter": 20}, bounds=tf0.default_bounds(),
                        hard_bounds=False, **REF)
    c0 = res.history[0]["terms"]["C"]
    assert c0 == pytest.approx(1.0 + 0.3 ** 2)
    assert res.terms["C"] < 0.01 * c0
    assert res.x[4] < 1.05 and res.x[6] < 1.05
    # hard bounds (the default): the start is projected into them, and E_C's bound part is 0
    res = vdtf.optimize(vol, tf0, cam, options={"maxiter": 3}, bounds=tf0.default_bounds(),
                        context=None, **REF)
    assert res.history[0]["terms"]["C"] == 0.0 and res.x[4] <= 1.0 and res.x[6] <= 1.0


def test_constant_volume(cam, tf):
    vol = vdtf.Volume(np.full((N, N, N), 7.0, np.float32))
    res = vdtf.optimize(vol, tf, cam, options={"maxiter": 5}, **REF)
    assert np.isfinite(res.fun) and res.success
    # nothing but one bin is ever visible: E_V is constant, E_S = 0 at the start
    assert res.nit == 0 and "gtol" in res.message


def test_view_that_misses_the_volume(vol, tf):
    cam = vdtf.Camera.look_at((100, 100, 100), (200, 200, 200), size=(N, N))
    for method in ("cg", "L-BFGS-B"):
        res = vdtf.optimize(vol, tf, cam, method=method, **REF)
        assert res.status == 4 and not res.success
        assert "sees none of the volume" in res.message
        assert res.terms["V"] == 0.0 and np.all(res.jac == 0)
        assert res.fun == 0.0


# ---------------------------------------------------------------------------------------------
# exploration (paper §4.3)
# ---------------------------------------------------------------------------------------------

def first_local_minimum(vol, tf, cam, i, values):
    """Brute force: the energy on a grid along parameter i, and its first local minimum."""
    from vdtf.energy import Objective

    obj = Objective(vol, tf, cam, **REF)
    energies = []
    for v in values:
        th = tf.params
        th[i] = v
        energies.append(obj(th, gradient=None).total)
    k = 0
    while k + 1 < len(values) and energies[k + 1] < energies[k]:
        k += 1
    return k, np.array(energies)


@pytest.mark.parametrize("parameter, direction, stop", [("amplitude[0]", -1, 0.0),
                                                        ("amplitude[1]", -1, 0.0),
                                                        ("mean[1]", +1, 0.9)])
def test_explore_finds_the_first_minimum_along_the_line(vol, cam, tf, parameter, direction,
                                                        stop):
    r = vdtf.explore(vol, tf, cam, parameter=parameter, direction=direction, **REF)
    assert isinstance(r, ExploreResult)
    i = tf.param_names.index(parameter)
    assert r.parameter == i and r.name == parameter
    grid = np.linspace(r.start, stop, 121)
    k, energies = first_local_minimum(vol, tf, cam, i, grid)
    h = abs(grid[1] - grid[0])
    assert abs(r.value - grid[k]) <= h
    assert r.fun <= energies[k] + 1e-12                 # at least as good as the scan's point
    assert r.fun < r.energies[0]
    # bookkeeping: the energies along the way, the growing steps, the other parameters fixed
    assert len(r.parameter_values) == len(r.energies) == r.nfev
    assert r.parameter_values[0] == r.start and r.energies[0] == pytest.approx(
        evaluate(vol, tf, cam, gradient=None, **REF).total, rel=1e-13)
    assert all(s * direction > 0 for s in r.steps)
    steps = np.abs(r.steps[:-1])
    np.testing.assert_allclose(steps[1:] / steps[:-1], 2.0)
    rest = np.delete(r.x, i)
    np.testing.assert_array_equal(rest, np.delete(tf.params, i))
    assert r.tf.params[i] == r.value


def test_explore_when_the_start_is_the_minimum(vol, cam, tf):
    # E_S = 0 at the start and moving σ of the bone up only loses (checked by the scan)
    r = vdtf.explore(vol, tf, cam, parameter=7, direction=+1, weights=(1, 0, 0), **REF)
    assert r.value == r.start and r.fun == r.energies[0]
    assert "local minimum" in r.message


def test_explore_at_the_edge_and_bad_input(vol, cam):
    tf = vdtf.GaussianMixture([0.3, 0.6, 0.95], [0.05, 0.05, 0.08], [0.2, 0.3, 1.0])
    # the peak at 1.0 starts beyond its default bound MAX_PEAK = 0.999 and is projected there:
    # the edge of its domain in this direction
    r = vdtf.explore(vol, tf, cam, parameter="amplitude[2]", direction=+1, **REF)
    assert r.value == vdtf.energy.MAX_PEAK and "edge" in r.message and r.nfev == 1
    r = vdtf.explore(vol, tf, cam, parameter="amplitude[2]", direction=+1,
                     bounds=tf.default_bounds(), **REF)
    assert r.value == 1.0 and "edge" in r.message and r.nfev == 1
    with pytest.raises(ValueError, match="not one of"):
        vdtf.explore(vol, tf, cam, parameter="width[0]", **REF)
    with pytest.raises(ValueError, match="out of range"):
        vdtf.explore(vol, tf, cam, parameter=9, **REF)
    with pytest.raises(ValueError, match="direction"):
        vdtf.explore(vol, tf, cam, parameter=0, direction=0, **REF)
    with pytest.raises(ValueError, match="step"):
        vdtf.explore(vol, tf, cam, parameter=0, step=-1.0, **REF)


# ---------------------------------------------------------------------------------------------
# paper Fig. 7: shifting the weight from user satisfaction to visibility
# ---------------------------------------------------------------------------------------------

def fig7_sweep(vol, cam, tf, renderer=None, **kw):
    out = []
    for beta2 in (0.05, 0.5, 0.95):
        res = vdtf.optimize(vol, tf, cam, renderer=renderer, weights=(1 - beta2, beta2, 300.0),
                            bounds=context_bounds(tf), options={"maxiter": 30}, context=None,
                            hard_bounds=False, **kw)
        out.append((res.histogram.interval(*BONE), res.terms["S"], res))
    return out


def test_fig7_bone_visibility_and_mismatch_grow_with_beta2(vol, cam, tf):
    # as β2 goes 0.05 -> 0.5 -> 0.95 (β1 = 1 - β2) the bone gets more of the image's
    # visibility and the fitted opacity departs further from the user's
    start = vdtf.reference.visibility_histogram(vol, tf, cam, **KW).interval(*BONE)
    out = fig7_sweep(vol, cam, tf, **KW)
    bone = [b for b, _, _ in out]
    e_s = [s for _, s, _ in out]
    assert start < bone[0] < bone[1] < bone[2]
    assert 0 < e_s[0] < e_s[1] < e_s[2]


@pytest.mark.slow
def test_fig7_on_the_foot(shared_data):
    from scipy.ndimage import zoom

    foot = vdtf.datasets.load_shared("foot", root=shared_data)
    vol = vdtf.Volume(zoom(foot.data.astype(np.float32), 0.25, order=1),
                      value_range=foot.value_range)
    cam = vdtf.Camera.orbit(0, 90, size=(64, 64))
    tf = vdtf.GaussianMixture([0.1, 0.25, 0.6], [0.03, 0.05, 0.1], [0.15, 0.3, 0.9])
    bone = []
    e_s = []
    for beta2 in (0.05, 0.5, 0.95):
        res = vdtf.optimize(vol, tf, cam, weights=(1 - beta2, beta2, 300.0),
                            bounds=context_bounds(tf), options={"maxiter": 30}, bins=64,
                            slices=64, context=None, hard_bounds=False)
        bone.append(res.histogram.interval(0.45 * 255, 255))
        e_s.append(res.terms["S"])
    assert bone[0] < bone[1] < bone[2]
    assert e_s[0] < e_s[1] < e_s[2]


# ---------------------------------------------------------------------------------------------
# on the GPU
# ---------------------------------------------------------------------------------------------

def test_gpu_optimize_follows_the_reference(renderer, vol, cam, tf):
    kw = dict(weights=(0.5, 0.5, 1.0), options={"maxiter": 3}, **KW)
    gpu = vdtf.optimize(vol, tf, cam, renderer=renderer, **kw)
    ref = vdtf.optimize(vol, tf, cam, renderer="reference", **kw)
    assert gpu.fun < gpu.history[0]["energy"]
    assert gpu.fun == pytest.approx(ref.fun, rel=1e-3)
    np.testing.assert_allclose(gpu.x, ref.x, atol=1e-3)


def test_gpu_fig7_sweep(renderer, vol, cam, tf):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = fig7_sweep(vol, cam, tf, renderer=renderer, **KW)
    bone = [b for b, _, _ in out]
    assert bone[0] < bone[1] < bone[2]


def test_gpu_view_that_misses_the_volume(renderer, vol, tf):
    cam = vdtf.Camera.look_at((100, 100, 100), (200, 200, 200), size=(N, N))
    res = vdtf.optimize(vol, tf, cam, renderer=renderer, **KW)
    assert res.status == 4 and "nothing is visible" in res.message and res.fun == 0.0


def test_optimize_stays_a_function_after_importing_the_module():
    import importlib

    import vdtf.optimization  # noqa: F401

    importlib.import_module("vdtf.optimization")
    assert callable(vdtf.optimize) and vdtf.optimize is vdtf.optimization.optimize
    assert vdtf.explore is vdtf.optimization.explore
