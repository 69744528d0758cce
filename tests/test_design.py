"""Semi-automatic design on data it has never seen: visibility targets and component shares,
the context promise, fixed parameters and hard bounds in SD/CG, hidden features from a cold
start, several views. Every gradient is checked against central differences on the float64
reference; the expected shares come from the definition ``share_j = Σ_b VHn[b]·r_j[b]``."""

import numpy as np
import pytest

import vdtf
from vdtf import energy
from vdtf.shares import component_shares, responsibilities

KW = dict(bins=48, slices=32)
# the energy and the optimizer run on the float64 reference unless a test names the GPU
REF = dict(KW, renderer="reference")


@pytest.fixture(scope="module")
def shells():
    """Three nested shells (values 0.2, 0.5, 0.8 from outside in), smoothed."""
    return vdtf.datasets.shells(20, radii=(0.95, 0.65, 0.35), values=(0.2, 0.5, 0.8),
                                background=0.0, smooth=1.0)


@pytest.fixture(scope="module")
def cam():
    return vdtf.Camera.orbit(30, 20, size=(20, 20))


def three_bells(amplitudes=(0.6, 0.6, 0.6)):
    return vdtf.GaussianMixture([0.2, 0.5, 0.8], [0.05, 0.06, 0.05], list(amplitudes))


def central_differences(obj, theta, h=1e-6):
    g = np.zeros(theta.size)
    for i in range(theta.size):
        if obj.free[i]:
            e = np.zeros(theta.size)
            e[i] = h
            g[i] = (obj._total(theta + e) - obj._total(theta - e)) / (2 * h)
    return g


# ---- shares ----------------------------------------------------------------------------------

def test_component_shares_follow_the_definition(shells, cam):
    tf = three_bells()
    vh = vdtf.reference.visibility_histogram(shells, tf, cam, **KW)
    x = (np.arange(KW["bins"]) + 0.5) / KW["bins"]
    c = tf.amplitudes[None, :] * np.exp(-0.5 * ((x[:, None] - tf.means) / tf.sigmas) ** 2)
    expected = (c / c.sum(axis=1, keepdims=True)).T @ vh.normalized()
    np.testing.assert_allclose(vh.component_shares(tf), expected, rtol=1e-12)
    # every bin lies under some bell, so the shares divide all of the visibility
    assert vh.component_shares(tf).sum() == pytest.approx(1.0, abs=1e-12)
    # the outer shell hides the rest from outside
    s = vh.component_shares(tf)
    assert s[0] > s[1] > s[2]


def test_responsibilities_are_zero_where_every_bell_is_zero():
    tf = vdtf.GaussianMixture([0.1], [1e-3], [0.5])       # exp(-z²/2) = 0 exactly far away
    r = responsibilities(tf, 64)
    assert r.shape == (1, 64) and r[0, 6] == 1.0 and r[0, 0] == 0.0 and r[0, -1] == 0.0
    # the bell is non-zero (in float64) only at the 5 bin centres within 0.0376 = 37.6σ of
    # its mean, bins 4..8; a flat histogram gives it those bins' visibility alone
    assert np.flatnonzero(r[0]).tolist() == [4, 5, 6, 7, 8]
    assert component_shares(np.full(64, 1 / 64), tf) == pytest.approx([5 / 64], rel=1e-12)


# ---- exact gradients of the new terms ---------------------------------------------------------

@pytest.mark.parametrize("case", ["shares", "bins", "context", "views", "fit"])
def test_new_terms_match_central_differences(shells, cam, case):
    tf = three_bells()
    theta = tf.params.copy()
    theta[2], theta[5] = 0.05, 0.3                      # away from the start
    kw = dict(REF)
    camera = cam
    if case == "shares":
        kw["visibility_target"] = [0.2, 0.3, 0.5]
    elif case == "bins":
        kw["visibility_target"] = np.linspace(0.0, 1.0, KW["bins"])
    elif case == "context":
        kw["importance"] = vdtf.GaussianMixture([0.8], [0.05], [1.0])
        theta[2] = 5e-4                                 # the outer shell's share below 2 %
    elif case == "views":
        camera = [cam, vdtf.Camera.orbit(150, -40, size=(20, 20))]
        kw.update(visibility_target=[0.2, 0.3, 0.5], view_weights=[1.0, 3.0])
    else:
        kw.update(visibility_target=[0.2, 0.3, 0.5], fit="amplitudes")
    obj = energy.Objective(shells, tf, camera, **kw)
    e = obj(theta)
    if case == "context":
        assert e.info["context"]["penalty"] > 0          # the term is active here
    fd = central_differences(obj, theta)
    scale = np.max(np.abs(fd))
    assert scale > 1e-3
    np.testing.assert_allclose(e.grad, fd, atol=1e-5 * scale)
    if case == "fit":
        assert np.all(e.grad[0::3] == 0) and np.all(e.grad[1::3] == 0)
        assert np.any(e.grad[2::3] != 0)
    # the terms add up, and the unweighted term gradients too
    b1, b2, b3 = e.weights
    np.testing.assert_allclose(b1 * e.grad_terms["S"] + b2 * e.grad_terms["V"]
                               + b3 * e.grad_terms["C"], e.grad, rtol=1e-12, atol=1e-15)


def test_divergence_is_zero_at_the_target(shells, cam):
    tf = three_bells()
    s = vdtf.reference.visibility_histogram(shells, tf, cam, **KW).component_shares(tf)
    e = energy.evaluate(shells, tf, cam, visibility_target=s, **REF)
    assert abs(e.terms["V"]) < 1e-9
    np.testing.assert_allclose(e.shares, s, rtol=1e-12)
    # a target that differs costs KL > 0
    e2 = energy.evaluate(shells, tf, cam, visibility_target=[1, 1, 1], **REF)
    t = np.full(3, 1 / 3)
    assert e2.terms["V"] == pytest.approx(float(np.sum(t * np.log(t / s))), rel=1e-9)


# ---- several views ---------------------------------------------------------------------------

def test_two_copies_of_a_view_equal_that_view(shells, cam):
    tf = three_bells((0.4, 0.5, 0.6))
    for extra in ({}, {"visibility_target": [0.2, 0.3, 0.5]}):
        one = energy.evaluate(shells, tf, cam, **REF, **extra)
        two = energy.evaluate(shells, tf, [cam, cam], **REF, **extra)
        assert two.total == pytest.approx(one.total, rel=1e-14)
        np.testing.assert_allclose(two.grad, one.grad, rtol=1e-12, atol=1e-15)
        assert isinstance(two.histogram, list) and len(two.histogram) == 2


def test_view_weights_weigh_the_views(shells, cam):
    tf = three_bells((0.4, 0.5, 0.6))
    other = vdtf.Camera.orbit(200, -60, size=(20, 20))
    a = energy.evaluate(shells, tf, cam, **REF)
    b = energy.evaluate(shells, tf, other, **REF)
    ab = energy.evaluate(shells, tf, [cam, other], view_weights=[1, 3], **REF)
    assert ab.terms["V"] == pytest.approx(0.25 * a.terms["V"] + 0.75 * b.terms["V"], rel=1e-12)
    np.testing.assert_allclose(ab.shares, 0.25 * a.shares + 0.75 * b.shares, rtol=1e-12)


def test_optimize_for_a_sphere_of_views(shells):
    tf = three_bells()
    cams = vdtf.Camera.sphere(3, size=(16, 16))
    res = vdtf.optimize(shells, tf, cams, visibility_target=[0.3, 0.3, 0.4], fit="amplitudes",
                        options={"maxiter": 15}, **REF)
    assert len(res.histogram) == 3
    assert np.max(np.abs(res.shares - [0.3, 0.3, 0.4])) < 0.05
    per_view = [h.component_shares(res.tf) for h in res.histogram]
    np.testing.assert_allclose(np.mean(per_view, axis=0), res.shares, rtol=1e-12)


# ---- fit masks and hard bounds ----------------------------------------------------------------

@pytest.mark.parametrize("method", ["cg", "sd", "L-BFGS-B", "BFGS"])
def test_fit_masks_hold_exactly(shells, cam, method):
    tf = three_bells((0.3, 0.4, 0.5))
    for fit in ("amplitudes", "means", "sigmas", np.array([True, False, False] * 3)):
        res = vdtf.optimize(shells, tf, cam, method=method, fit=fit, options={"maxiter": 4},
                            importance=vdtf.GaussianMixture([0.8], [0.05], [1.0]), **REF)
        mask = vdtf.energy.check_fit(fit, tf)
        np.testing.assert_array_equal(res.x[~mask], tf.params[~mask])
        if method != "BFGS":            # (BFGS takes no bounds; it may stop at the start)
            assert np.any(res.x[mask] != tf.params[mask]), (method, fit)
        np.testing.assert_array_equal(res.fit, mask)


@pytest.mark.parametrize("method", ["cg", "sd"])
def test_hard_bounds_hold_exactly(shells, cam, method):
    tf = three_bells((0.3, 0.4, 0.5))
    lo, hi = vdtf.energy.start_bounds(tf)
    lo[2::3] = 0.25                               # no peak below 0.25
    res = vdtf.optimize(shells, tf, cam, method=method, bounds=(lo, hi), context=None,
                        importance=vdtf.GaussianMixture([0.8], [0.05], [1.0]),
                        options={"maxiter": 10}, **REF)
    assert np.all(res.x >= lo) and np.all(res.x <= hi)
    assert res.x[2] == 0.25                       # E_V pushes the outer peak onto its bound
    for h in res.history:
        assert h["terms"]["C"] == 0.0


# ---- the context promise ---------------------------------------------------------------------

def _volumes():
    from scipy.ndimage import zoom

    t = vdtf.datasets.tooth()
    tooth = vdtf.Volume(zoom(t.data.astype(np.float32), 0.3, order=1), value_range=t.value_range)
    yield "tooth", tooth, vdtf.GaussianMixture([0.3, 0.5, 0.8], [0.05, 0.06, 0.05],
                                               [0.05, 0.3, 0.6])
    n = vdtf.datasets.neghip()
    neghip = vdtf.Volume(zoom(n.data.astype(np.float32), 0.5, order=1), value_range=n.value_range)
    yield "neghip", neghip, vdtf.GaussianMixture([0.25, 0.45, 0.7], [0.05, 0.06, 0.05],
                                                 [0.3, 0.3, 0.6])
    yield "shells", vdtf.datasets.shells(20, radii=(0.95, 0.65, 0.35), values=(0.2, 0.5, 0.8),
                                         background=0.0, smooth=1.0), three_bells((0.3, 0.3, 0.6))


@pytest.mark.parametrize("name, vol, tf", list(_volumes()), ids=lambda v: v if
                         isinstance(v, str) else "")
def test_context_promise(name, vol, tf):
    """The issue's MRI-head set-up on three volumes: three bells, the importance on the
    brightest. A bell that held >= 5 % of the visibility ends >= 1 %; without the context
    term (the paper's plain E_V) the same run erases it."""
    cam = vdtf.Camera.orbit(30, 20, size=(24, 24))
    imp = vdtf.GaussianMixture([tf.means[2]], [tf.sigmas[2]], [1.0])
    res = vdtf.optimize(vol, tf, cam, importance=imp, method="cg", options={"maxiter": 20},
                        **REF)
    start, end = res.start_shares, res.shares
    kept = start >= 0.05
    assert kept.sum() >= 2
    assert np.all(end[kept] >= 0.01), (start, end)
    # a default run also keeps every bell's place and width within the start bounds
    lo, hi = vdtf.energy.start_bounds(tf)
    assert np.all(res.x >= lo) and np.all(res.x <= hi)
    bare = vdtf.optimize(vol, tf, cam, importance=imp, method="cg", context=None,
                         options={"maxiter": 20}, **REF)
    assert np.any(bare.shares[kept] < 0.01)


# ---- hidden features from a cold start --------------------------------------------------------

def test_target_reached_from_a_cold_start():
    """The core holds ~1e-5 of the visibility at the start; the target asks for half.
    The answer needs the outer peaks about 100x smaller (log peaks reach it)."""
    vol = vdtf.datasets.shells(24, radii=(0.95, 0.65, 0.35), values=(0.2, 0.5, 0.8),
                               background=0.0)
    tf = vdtf.GaussianMixture([0.2, 0.5, 0.8], [0.04, 0.04, 0.04], [0.6, 0.6, 0.6])
    cam = vdtf.Camera.orbit(30, 20, size=(24, 24))
    kw = dict(bins=64, slices=48, opacity_unit=0.12)
    start = vdtf.reference.visibility_histogram(vol, tf, cam, **kw).component_shares(tf)
    assert start[2] < 1e-4
    target = np.array([0.2, 0.3, 0.5])
    res = vdtf.optimize(vol, tf, cam, visibility_target=target, fit="amplitudes", method="cg",
                        options={"maxiter": 40}, renderer="reference", **kw)
    assert np.max(np.abs(res.shares - target)) < 0.05, res.shares
    assert res.x[2] < 0.01 * tf.amplitudes[0]                 # the outer peak 100x fainter
    np.testing.assert_allclose(res.start_shares, start, rtol=1e-12)


def test_gpu_targets_agree_with_the_reference(renderer, shells, cam):
    tf = three_bells()
    kw = dict(KW, visibility_target=[0.2, 0.3, 0.5], fit="amplitudes", options={"maxiter": 6})
    gpu = vdtf.optimize(shells, tf, cam, renderer=renderer, **kw)
    ref = vdtf.optimize(shells, tf, cam, renderer="reference", **kw)
    np.testing.assert_allclose(gpu.shares, ref.shares, atol=1e-3)
    e_gpu = energy.evaluate(shells, tf, cam, renderer=renderer, visibility_target=[0.2, 0.3, 0.5],
                            **KW)
    e_ref = energy.evaluate(shells, tf, cam, visibility_target=[0.2, 0.3, 0.5], **REF)
    np.testing.assert_allclose(e_gpu.grad, e_ref.grad, rtol=1e-3, atol=1e-4)


# ---- bad input -------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs, exc, words", [
    (dict(visibility_target=[0.5, 0.5]), ValueError, "3 shares"),
    (dict(visibility_target=[0.5, -0.1, 0.6]), ValueError, ">= 0"),
    (dict(visibility_target=[0, 0, 0]), ValueError, "all zero"),
    (dict(visibility_target=[np.nan, 1, 1]), ValueError, "finite"),
    (dict(visibility_target=np.ones(47)), ValueError, "48 bins"),
    (dict(visibility_target="abc"), TypeError, "visibility_target"),
    (dict(visibility_target=[1, 1, 1], importance=np.ones(48)), ValueError, "not both"),
    (dict(fit="peaks"), ValueError, "fit must be one of"),
    (dict(fit=np.ones(8, bool)), ValueError, "one entry per parameter"),
    (dict(fit=np.zeros(9, bool)), ValueError, "at least one"),
    (dict(fit=[1, 0, 1]), TypeError, "boolean mask"),
    (dict(context="yes"), ValueError, "context"),
    (dict(context=0.5), ValueError, "context"),
    (dict(view_weights=[1, 2]), ValueError, "one weight per view"),
    (dict(importance=np.zeros(48)), ValueError, "importance is zero in every one of the 48"),
    (dict(visibility_energy="linear"), ValueError, "visibility_energy must be one of"),
    (dict(importance=np.linspace(-1, 1, 48)), ValueError, "importance >= 0"),
    (dict(importance=np.linspace(-1, 1, 48), visibility_energy="kl"), ValueError, ">= 0"),
    (dict(visibility_target=[1, 1, 1], visibility_energy="log"), ValueError,
     "cannot be combined with a visibility_target"),
])
def test_bad_design_input(shells, cam, kwargs, exc, words):
    with pytest.raises(exc, match=words):
        energy.evaluate(shells, three_bells(), cam, **REF, **kwargs)
    with pytest.raises(exc, match=words):
        vdtf.optimize(shells, three_bells(), cam, **REF, **kwargs)


def test_bad_cameras(shells, cam):
    with pytest.raises(ValueError, match="empty"):
        energy.evaluate(shells, three_bells(), [], **REF)
    with pytest.raises(TypeError, match=r"camera\[1\]"):
        energy.evaluate(shells, three_bells(), [cam, "front"], **REF)
    with pytest.raises(TypeError, match="sequence"):
        vdtf.optimize(shells, three_bells(), 42, **REF)
    with pytest.raises(ValueError, match="held fixed"):
        vdtf.explore(shells, three_bells(), cam, parameter="mean[0]", fit="amplitudes", **REF)


# ---- importance that reveals (the log visibility term) ------------------------------------------

def _hidden_core():
    """Three nested shells seen from outside: the core holds 3e-5 of the visibility."""
    vol = vdtf.datasets.shells(24, radii=(0.95, 0.65, 0.35), values=(0.2, 0.5, 0.8),
                               background=0.0)
    tf = vdtf.GaussianMixture([0.2, 0.5, 0.8], [0.04, 0.04, 0.04], [0.6, 0.6, 0.6])
    return vol, tf, vdtf.Camera.orbit(30, 20, size=(24, 24))


def test_importance_alone_reveals_a_hidden_core():
    """The issue's case: importance on the core's bins, the paper's weights, no target. The
    paper's linear E_V = -Σ I·VHn stops at once (lowering the shells costs E_S before the core
    gains anything); -ln of the important share pulls as hard at 3e-5 as at 0.1."""
    vol, tf, cam = _hidden_core()
    kw = dict(bins=64, slices=48, opacity_unit=0.15, renderer="reference")
    imp = vdtf.GaussianMixture([0.8], [0.04], [1.0])
    res = vdtf.optimize(vol, tf, cam, importance=imp, **kw)
    assert res.energy.visibility_energy == "log"
    assert res.start_shares[2] < 1e-4
    assert res.shares[2] >= 0.2, res.shares                   # the target
    # the context promise holds: the outer shell held ~100 % at the start
    assert res.start_shares[0] >= 0.05 and res.shares[0] >= 0.01
    paper = vdtf.optimize(vol, tf, cam, importance=imp, visibility_energy="paper", **kw)
    assert paper.energy.visibility_energy == "paper"
    assert paper.shares[2] < 1e-3 and paper.nit <= 10          # the local minimum


# ---- the context floor as a constraint ---------------------------------------------------------

def test_share_gradients_match_central_differences(shells, cam):
    tf = three_bells((0.3, 0.4, 0.5))
    box = (3, 4, 17, 15)
    obj = energy.Objective(shells, tf, [cam, vdtf.Camera.orbit(150, -40, size=(20, 20))],
                           region=[box, None], **REF)
    theta = tf.params.copy()
    theta[2] = 0.1
    pairs = [(0, 0), (1, 2), (0, 1)]
    got = obj.share_gradients(theta, pairs)

    def share(t, v, j):
        kw = dict(KW, region=box) if v == 0 else KW
        return vdtf.reference.visibility_histogram(shells, tf.with_params(t), obj.cameras[v],
                                                   **kw).component_shares(tf.with_params(t))[j]

    for row, (v, j) in enumerate(pairs):
        fd = np.zeros(theta.size)
        for i in range(theta.size):
            d = np.zeros(theta.size)
            d[i] = 1e-6
            fd[i] = (share(theta + d, v, j) - share(theta - d, v, j)) / 2e-6
        np.testing.assert_allclose(got[row], fd, atol=1e-6 * np.max(np.abs(fd)))


def test_the_floor_is_held_as_a_constraint(shells):
    """Importance on the brightest bell: the two others come down to the floor (2 %) and are
    held there by the projection on their tangent, instead of zig-zagging across the
    penalty's kink (measured: 6 iterations against 50 with the penalty alone)."""
    tf = three_bells((0.3, 0.3, 0.6))
    cam = vdtf.Camera.orbit(30, 20, size=(24, 24))
    imp = vdtf.GaussianMixture([0.8], [0.05], [1.0])
    res = vdtf.optimize(shells, tf, cam, importance=imp, **REF)
    kept = res.start_shares >= 0.05
    assert kept.sum() == 3
    assert res.nit <= 15 and res.passes <= 120, (res.nit, res.passes)
    assert np.all(res.shares[:2] >= 0.02 * 0.9) and np.all(res.shares[:2] <= 0.025)
    assert res.shares[2] >= 1.5 * res.start_shares[2]
    assert res.history[-1]["active"] == [(0, 0), (0, 1)]      # the two held bells
    bare = vdtf.optimize(shells, tf, cam, importance=imp, options={"active_set": False}, **REF)
    assert "active" not in bare.history[-1] or bare.history[-1]["active"] == []
    assert bare.nit > res.nit and bare.passes > res.passes
    # with β3 = 0 the floor is off, as its penalty is
    off = vdtf.optimize(shells, tf, cam, importance=imp, weights=(0.5, 0.5, 0.0),
                        options={"maxiter": 5}, **REF)
    assert all(not h.get("active") for h in off.history)


# ---- design for a region ----------------------------------------------------------------------

def test_the_energy_of_a_region_is_measured_on_its_rays(shells, cam):
    tf = three_bells((0.4, 0.5, 0.6))
    box = (2, 3, 12, 17)
    mask = np.zeros((20, 20), bool)
    mask[5:15, 8:20] = True
    mask[0, 0] = True
    imp = np.linspace(0.0, 1.0, KW["bins"])
    for region in (box, mask):
        vh = vdtf.reference.visibility_histogram(shells, tf, cam, region=region, **KW)
        e = energy.evaluate(shells, tf, cam, region=region, importance=imp,
                            visibility_energy="paper", **REF)
        assert e.terms["V"] == pytest.approx(-(imp @ vh.normalized()), rel=1e-12)
        np.testing.assert_allclose(e.shares, vh.component_shares(tf), rtol=1e-12)
        assert e.histogram.info["region"] == vh.info["region"]
        # the same through sampling=
        e2 = energy.evaluate(shells, tf, cam, sampling=vdtf.Sampling(region=region),
                             importance=imp, visibility_energy="paper", **REF)
        assert e2.total == e.total
    whole = energy.evaluate(shells, tf, cam, importance=imp, visibility_energy="paper", **REF)
    assert abs(whole.terms["V"] - e.terms["V"]) > 1e-3


@pytest.mark.parametrize("kind", ["log", "target", "context"])
def test_region_gradients_are_exact(shells, cam, kind):
    tf = three_bells()
    theta = tf.params.copy()
    theta[2], theta[5] = 0.05, 0.3
    kw = dict(REF, region=(4, 2, 18, 16))
    if kind == "target":
        kw["visibility_target"] = [0.2, 0.3, 0.5]
    else:
        kw["importance"] = vdtf.GaussianMixture([0.8], [0.05], [1.0])
    if kind == "context":
        theta[2] = 5e-4
    obj = energy.Objective(shells, tf, cam, **kw)
    e = obj(theta)
    if kind == "context":
        assert e.info["context"]["penalty"] > 0
    fd = central_differences(obj, theta)
    np.testing.assert_allclose(e.grad, fd, atol=1e-5 * np.max(np.abs(fd)))


def test_regions_per_view(shells, cam):
    tf = three_bells((0.4, 0.5, 0.6))
    other = vdtf.Camera.orbit(200, -60, size=(20, 20))
    box = (0, 0, 10, 20)
    kw = dict(REF, visibility_target=[0.2, 0.3, 0.5])
    a = energy.evaluate(shells, tf, cam, region=box, **kw)
    b = energy.evaluate(shells, tf, other, **kw)
    ab = energy.evaluate(shells, tf, [cam, other], region=[box, None], view_weights=[1, 3],
                         **kw)
    assert ab.terms["V"] == pytest.approx(0.25 * a.terms["V"] + 0.75 * b.terms["V"],
                                          rel=1e-12)
    np.testing.assert_allclose(ab.grad, 0.25 * a.grad + 0.75 * b.grad, rtol=1e-10, atol=1e-14)
    assert [h.info["region"] for h in ab.histogram] == [box, None]
    masks = np.zeros((2, 20, 20), bool)
    masks[0, :, :10] = True
    masks[1] = True
    ab2 = energy.evaluate(shells, tf, [cam, other], region=masks, view_weights=[1, 3], **kw)
    assert ab2.terms["V"] == pytest.approx(ab.terms["V"], rel=1e-12)
    assert ab2.info["regions"][0].shape == (20, 20)


def test_a_regions_target_is_met(shells):
    """The target is what another design of the same bells shows in the region; the run
    measures the region's rays only, and the whole image ends elsewhere."""
    tf = three_bells((0.6, 0.6, 0.6))
    cam = vdtf.Camera.orbit(30, 20, size=(24, 24))
    box = (8, 8, 16, 16)                                # the middle: rays through every shell
    design = three_bells((0.05, 0.2, 0.9))
    target = vdtf.reference.visibility_histogram(shells, design, cam, region=box,
                                                 **KW).component_shares(design)
    res = vdtf.optimize(shells, tf, cam, region=box, visibility_target=target,
                        fit="amplitudes", options={"maxiter": 30}, **REF)
    got = vdtf.reference.visibility_histogram(shells, res.tf, cam, region=box,
                                              **KW).component_shares(res.tf)
    np.testing.assert_allclose(res.shares, got, rtol=1e-10)
    assert np.max(np.abs(got - target)) < 0.05, (got, target)
    whole = vdtf.reference.visibility_histogram(shells, res.tf, cam, **KW).component_shares(res.tf)
    assert np.max(np.abs(whole - got)) > 0.01
    ex = vdtf.explore(shells, tf, cam, region=box, visibility_target=target,
                      parameter="amplitude[0]", direction=-1, **REF)
    assert ex.histogram.info["region"] == box and ex.fun < ex.energies[0]


@pytest.mark.parametrize("region, exc, words", [
    ((0, 0, 21, 5), ValueError, r"region.*must satisfy 0 <= x0 < x1 <= 20"),
    ((5, 5, 5, 9), ValueError, "not empty"),
    (np.zeros((20, 20), bool), ValueError, "region mask is empty"),
    (np.ones((8, 8), bool), ValueError, r"shape \(20, 20\)"),
    ((1, 2, 3), TypeError, "region"),
    ([(0, 0, 4, 4), (0, 0, 4, 4), None], ValueError, r"one per view \(2 views\), got 3"),
    ([(0, 0, 4, 4), (0, 0, 40, 4)], ValueError, r"region\[1\] \(for camera 1, a 20x20 image\)"),
    ([None, np.ones((3, 3), bool)], ValueError, r"region\[1\].*shape \(20, 20\)"),
])
def test_bad_regions_name_the_region(shells, cam, region, exc, words):
    cams = [cam, vdtf.Camera.orbit(100, 10, size=(20, 20))]
    with pytest.raises(exc, match=words):
        energy.evaluate(shells, three_bells(), cams, region=region, **REF)
    with pytest.raises(exc, match=words):
        vdtf.optimize(shells, three_bells(), cams, region=region, **REF)
