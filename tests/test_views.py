"""vdtf.best_views: candidate cameras ranked by their visibility histogram (viewpoint entropy,
the important share, the distance to a target), refinement over azimuth and elevation, joint
design over the best views, many volumes on Dask, and bad input.

The scene that decides: a core inside a shell with one window. From the window's side the core
is seen unoccluded, so the important share (and the spread of the VH over values) is largest
there; the best of 48 sphere views must lie within 25 degrees of the window's axis (the closest
of the 48 candidates lies 13 degrees away). Runs on the float64 reference at 32 px (at 24 px
the three candidates about the window score within the pixels' noise of each other).
"""

import math

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

import vdtf
from vdtf import views

KW = dict(bins=48, slices=32, renderer="reference")
AXIS = np.array([0.6, -0.5, 0.62]) / np.linalg.norm([0.6, -0.5, 0.62])
TF = vdtf.GaussianMixture([0.3, 0.8], [0.06, 0.06], [0.5, 0.6])
CORE = vdtf.GaussianMixture([0.8], [0.06], [1.0])


def window_phantom(n=32, axis=AXIS, half_angle=30.0):
    """A shell (value 0.3, radii 0.7-0.92) with a round window of ``half_angle`` about ``axis``
    (world x, y, z) around a core (0.8, radius 0.35)."""
    c = np.linspace(-1, 1, n)
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    r = np.sqrt(x * x + y * y + z * z)
    cos = (x * axis[0] + y * axis[1] + z * axis[2]) / np.maximum(r, 1e-9)
    d = np.zeros_like(r)
    d[(r > 0.7) & (r < 0.92) & (cos < math.cos(math.radians(half_angle)))] = 0.3
    d[r < 0.35] = 0.8
    return vdtf.Volume(gaussian_filter(d, 0.8).astype(np.float32), value_range=(0.0, 1.0))


@pytest.fixture(scope="module")
def vol():
    return window_phantom()


@pytest.fixture(scope="module")
def sphere():
    return vdtf.Camera.sphere(48, size=(32, 32))


def angle_to_axis(camera):
    return math.degrees(math.acos(float(np.clip(views.view_direction(camera) @ AXIS, -1, 1))))


# ---- the criteria ------------------------------------------------------------------------------

def test_viewpoint_entropy_by_hand():
    assert views.viewpoint_entropy([1.0, 0.0, 0.0]) == 0.0
    assert views.viewpoint_entropy(np.full(8, 1 / 8)) == pytest.approx(math.log(8), rel=1e-14)
    assert views.viewpoint_entropy([0.25, 0.75]) == pytest.approx(
        -(0.25 * math.log(0.25) + 0.75 * math.log(0.75)), rel=1e-14)
    assert views.viewpoint_entropy(np.zeros(4)) == 0.0            # nothing visible


def test_scores_follow_their_definitions(vol):
    cams = vdtf.Camera.sphere(6, size=(24, 24))
    vhns = [vdtf.reference.visibility_histogram(vol, TF, c, bins=48, slices=32).normalized()
            for c in cams]
    # entropy: H = -Σ p ln p of each view's VHn, ranked high first
    r = vdtf.best_views(vol, TF, cams, **KW)
    assert r.criterion == "entropy" and r.higher_is_better
    expected = [-(p[p > 0] * np.log(p[p > 0])).sum() for p in vhns]
    np.testing.assert_allclose(r.scores, np.array(expected)[r.order], rtol=1e-12)
    assert np.all(np.diff(r.scores) <= 0)
    assert [c is cams[i] for c, i in zip(r.cameras, r.order)] == [True] * 6
    # importance: s = Σ Î·VHn with Î = I/max I (the scale of I does not matter)
    imp = CORE.opacity(48)
    unit = imp / imp.max()
    r = vdtf.best_views(vol, TF, cams, importance=5.0 * imp, **KW)
    assert r.criterion == "importance"
    np.testing.assert_allclose(r.scores, np.array([unit @ p for p in vhns])[r.order],
                               rtol=1e-12)
    # target: KL(t ‖ s) over the shares, ranked low first
    t = np.array([0.3, 0.7])
    r = vdtf.best_views(vol, TF, cams, visibility_target=t, **KW)
    assert r.criterion == "target" and not r.higher_is_better
    kl = [float(np.sum(t * np.log(t / (vdtf.shares.component_shares(p, TF) + 1e-12))))
          for p in vhns]
    np.testing.assert_allclose(r.scores, np.array(kl)[r.order], rtol=1e-9)
    assert np.all(np.diff(r.scores) >= 0)
    np.testing.assert_allclose(r.shares[0], vdtf.shares.component_shares(vhns[r.order[0]], TF),
                               rtol=1e-12)
    assert r.passes == 6 and "reference" in r.backend


# ---- the window --------------------------------------------------------------------------------

@pytest.mark.parametrize("criterion, kw", [("importance", {"importance": CORE}),
                                           ("entropy", {})])
def test_the_best_of_48_views_looks_through_the_window(vol, sphere, criterion, kw):
    r = vdtf.best_views(vol, TF, sphere, criterion=criterion, **kw, **KW)
    assert len(r) == 48 and sorted(r.order.tolist()) == list(range(48))
    assert angle_to_axis(r.best) < 25.0, (criterion, angle_to_axis(r.best))
    # the worst view looks at the closed side of the shell
    assert angle_to_axis(r.cameras[-1]) > 90.0


def test_refine_moves_the_best_candidates_towards_the_window(vol, sphere):
    r0 = vdtf.best_views(vol, TF, sphere, importance=CORE, **KW)
    r = vdtf.best_views(vol, TF, sphere, importance=CORE, refine=2, refine_evaluations=10, **KW)
    assert len(r.refined) == 2
    for e in r.refined:
        assert e["score"] >= e["start_score"] and e["evaluations"] <= 10
    assert r.scores[0] >= r0.scores[0]
    assert angle_to_axis(r.best) <= angle_to_axis(r0.best) + 1e-9
    assert r.passes == 48 + sum(e["evaluations"] for e in r.refined)
    assert len(r.cameras) == 48 and r.best.is_orbit


def test_joint_design_over_the_best_views(vol, sphere):
    # a transfer function for the best 3 views together: the mean visibility term over them
    r = vdtf.best_views(vol, TF, sphere, importance=CORE, **KW)
    top = r.top(3)
    assert top == r.cameras[:3]
    res = vdtf.optimize(vol, TF, top, importance=CORE, options={"maxiter": 5}, **KW)
    assert isinstance(res.histogram, list) and len(res.histogram) == 3
    start = np.mean([vdtf.reference.visibility_histogram(vol, TF, c, bins=48, slices=32)
                     .component_shares(TF) for c in top], axis=0)
    assert res.shares[1] > start[1]                       # the core's share grew in all three
    with pytest.raises(ValueError, match="k"):
        r.top(49)


# ---- many volumes on Dask --------------------------------------------------------------------

@pytest.mark.slow
def test_best_views_many_equals_best_views_per_volume():
    distributed = pytest.importorskip("distributed")
    vols = [window_phantom(16), window_phantom(16, axis=-AXIS)]
    cams = vdtf.Camera.sphere(6, size=(12, 12))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", silence_logs=50) as lc, \
            distributed.Client(lc) as c:
        many = views.best_views_many(vols, TF, cams, importance=CORE, client=c,
                                     renderer="reference", bins=32, slices=16)
    assert len(many) == 2
    for v, got in zip(vols, many):
        one = vdtf.best_views(v, TF, cams, importance=CORE, renderer="reference", bins=32,
                              slices=16)
        np.testing.assert_array_equal(got.order, one.order)
        np.testing.assert_allclose(got.scores, one.scores, rtol=1e-9)


# ---- bad input -------------------------------------------------------------------------------

def test_candidates_that_miss_the_volume_are_named(vol):
    away = vdtf.Camera.look_at((0.0, -200.0, 0.0), (0.0, -400.0, 0.0), projection="perspective",
                               size=(24, 24))
    cams = [vdtf.Camera.orbit(0, 0, size=(24, 24)), away]
    with pytest.raises(ValueError, match=r"candidates\[1\] sees none of the volume"):
        vdtf.best_views(vol, TF, cams, **KW)


@pytest.mark.parametrize("kwargs, exc, words", [
    (dict(criterion="beauty"), ValueError, "criterion must be one of"),
    (dict(importance=np.zeros(48)), ValueError, "not zero in every one of the 48 bins"),
    (dict(importance=-np.ones(48)), ValueError, "importance must be >= 0"),
    (dict(importance=np.ones(7)), ValueError, "importance must have shape"),
    (dict(criterion="importance"), ValueError, "needs importance="),
    (dict(criterion="target"), ValueError, "needs visibility_target="),
    (dict(importance=CORE, visibility_target=[0.5, 0.5]), ValueError, "not both"),
    (dict(visibility_target=[1, 2, 3]), ValueError, "2 shares"),
    (dict(refine=-1), ValueError, "refine"),
    (dict(refine_evaluations=1), ValueError, "refine_evaluations"),
])
def test_bad_input_is_named(vol, kwargs, exc, words):
    with pytest.raises(exc, match=words):
        vdtf.best_views(vol, TF, vdtf.Camera.sphere(3, size=(8, 8)), **kwargs, **KW)


def test_bad_candidates_and_transfer_functions(vol):
    with pytest.raises(TypeError, match=r"candidates\[1\]"):
        vdtf.best_views(vol, TF, [vdtf.Camera.orbit(size=(8, 8)), "front"], **KW)
    with pytest.raises(ValueError, match="empty"):
        vdtf.best_views(vol, TF, [], **KW)
    placed = vdtf.Camera.look_at((0, -100, 0), (0, 0, 0), size=(8, 8))
    with pytest.raises(ValueError, match="orbit cameras"):
        vdtf.best_views(vol, TF, [placed], refine=True, **KW)
    tf2 = vdtf.GaussianMixture2D([(0.5, 0.5)], [(0.1, 0.1)], [0.5])
    with pytest.raises(TypeError, match="1D transfer function"):
        vdtf.best_views(vol, tf2, vdtf.Camera.sphere(2, size=(8, 8)), **KW)
    with pytest.raises(ValueError, match="nothing is visible"):
        vdtf.best_views(vol, vdtf.GaussianMixture([0.5], [0.1], [0.0]),
                        vdtf.Camera.sphere(2, size=(8, 8)), **KW)


# ---- the command line ------------------------------------------------------------------------

def test_demo_and_optimize_take_the_best_view(tmp_path, capsys):
    import json

    from vdtf import cli

    out = tmp_path / "demo"
    assert cli.main(["demo", "--output", str(out), "--size", "24", "--slices", "16",
                     "--bins", "32", "--maxiter", "2", "--renderer", "reference",
                     "--best-view", "6"]) == 0
    text = capsys.readouterr().out
    assert "best view of 6 (entropy" in text
    cam = json.loads((out / "summary.json").read_text())["camera"]
    tooth = vdtf.datasets.tooth()
    r = vdtf.best_views(tooth, cli.default_tf(tooth), vdtf.Camera.sphere(6, size=(24, 24)),
                        bins=32, slices=16, renderer="reference")
    assert (cam["azimuth"], cam["elevation"]) == (r.best.azimuth, r.best.elevation)
    assert cam["best_view_of"] == 6
    assert cli.main(["optimize", "tooth", "--output", str(tmp_path / "tf.json"), "--size", "16",
                     "--slices", "8", "--bins", "32", "--maxiter", "1", "--renderer",
                     "reference", "--best-view", "4", "--visibility-target", "0.3,0.3,0.4"]) == 0
    assert "best view of 4 (target" in capsys.readouterr().out
