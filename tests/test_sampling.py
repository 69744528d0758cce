"""vdtf.Sampling: one plan through every layer, one default backend, capabilities, and
slices="auto" with a tolerance (docs/design.md, "One plan"; docs/accuracy.md, "auto").

Every field of Sampling must reach the backend from energy.evaluate, optimize, explore, the
batch runs and the command line; a user's own backend (an object that delegates to the
reference, no subclass) works in all of them; "auto" meets its tolerance against a converged
integral (quadratic pieces, many substeps) and says what it chose.
"""

import dataclasses
import warnings

import numpy as np
import pytest

import vdtf
from vdtf import accuracy, energy
from vdtf.backend import (BackendBase, Capabilities, ReferenceFallbackWarning, RenderedImage,
                          as_backend, capabilities_of)
from vdtf.sampling import IMAGE_TOLERANCE, VH_TOLERANCE, Sampling

RNG = np.random.default_rng(7)
VOL = vdtf.Volume(RNG.random((12, 13, 14)).astype(np.float32))
SMOOTH = vdtf.Volume(np.fromfunction(
    lambda z, y, x: np.exp(-((x - 7.5) ** 2 + (y - 7) ** 2 + (z - 6.5) ** 2) / 30.0),
    (14, 15, 16)).astype(np.float32))
TF = vdtf.GaussianMixture([0.3, 0.7], [0.08, 0.1], [0.4, 0.6])
CAM = vdtf.Camera.orbit(30, 20, size=(20, 18))

#: A value for every field, none of them the default (region: a box inside CAM's image).
FIELD_VALUES = dict(bins=48, slices=12, tolerance=5e-3, integration="preintegrated",
                    substeps=2, interpolation="nearest", opacity_unit=0.7, skip_threshold=0.01,
                    histogram_method="reference", min_transmittance=1e-3,
                    region=(2, 3, 15, 14))


class Recording:
    """A user's backend: delegates to the reference, subclasses nothing, records each call's
    plan."""

    def __init__(self):
        self.inner = vdtf.ReferenceRenderer()
        self.plans = []
        self.description = "recording (reference)"
        self.dtype = np.dtype(np.float64)

    def visibility_histogram(self, volume, tf, camera, *, sampling=None, **kw):
        self.plans.append(Sampling.merge(sampling, **kw))
        return self.inner.visibility_histogram(volume, tf, camera, sampling=sampling, **kw)

    def visibility_gradient(self, volume, tf, camera, importance, *, sampling=None,
                            normalized=True, **kw):
        self.plans.append(Sampling.merge(sampling, **kw))
        return self.inner.visibility_gradient(volume, tf, camera, importance,
                                              sampling=sampling, normalized=normalized, **kw)

    def render(self, volume, tf, camera, **kw):
        return self.inner.render(volume, tf, camera, **kw)


# --------------------------------------------------------------------------------------------
# the value
# --------------------------------------------------------------------------------------------

def test_sampling_is_frozen_validated_and_merged():
    s = Sampling(bins=64, slices=128)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.slices = 3
    assert s.auto is False and Sampling().auto is True
    assert Sampling().slices == "auto" and Sampling().integration == "auto"
    # merge: keywords replace fields, None means "not given", unknown names are a TypeError
    m = Sampling.merge(s, slices=32, bins=None)
    assert (m.bins, m.slices) == (64, 32) and s.slices == 128
    assert Sampling.merge(None) == Sampling()
    with pytest.raises(TypeError, match="unexpected sampling keyword 'slice'"):
        Sampling.merge(s, slice=3)
    with pytest.raises(TypeError, match="sampling must be a vdtf.Sampling"):
        Sampling.merge({"slices": 3})
    # a fixed plan: "auto" integration means sampled, substeps 1; fixed slices stay exactly N
    r = Sampling(slices=77).resolved()
    assert (r.slices, r.integration, r.substeps) == (77, "sampled", 1)
    assert Sampling(bins=(32, 8)).is_2d(TF) and not Sampling().is_2d(TF)
    assert Sampling().bins_for(vdtf.GaussianMixture2D([(0.5, 0.5)], [(0.1, 0.1)], [0.5])) \
        == (256, 64)
    assert set(Sampling.fields()) == set(FIELD_VALUES)
    assert "slices=12" in repr(Sampling(slices=12)) and Sampling(slices=12) == Sampling(slices=12)


@pytest.mark.parametrize("kw,exc,word", [
    (dict(slices="many"), ValueError, "slices"),
    (dict(slices=0), ValueError, "slices"),
    (dict(slices=2.5), TypeError, "slices"),
    (dict(bins=1), ValueError, "bins"),
    (dict(bins="256"), TypeError, "bins"),
    (dict(integration="exact"), ValueError, "integration"),
    (dict(substeps=0), ValueError, "substeps"),
    (dict(tolerance="tight"), TypeError, "tolerance"),
    (dict(tolerance=-1e-3), ValueError, "tolerance"),
    (dict(tolerance=float("nan")), ValueError, "tolerance"),
    (dict(tolerance=float("inf")), ValueError, "tolerance"),
    (dict(tolerance=1e-9), ValueError, "float32"),
    (dict(skip_threshold=1.0), ValueError, "skip_threshold"),
    (dict(histogram_method=3), TypeError, "histogram_method"),
    (dict(min_transmittance=-0.1), ValueError, "min_transmittance"),
    (dict(opacity_unit=0.0), ValueError, "opacity_unit"),
    (dict(region=3), TypeError, "region"),
])
def test_bad_fields_name_the_field(kw, exc, word):
    with pytest.raises(exc, match=word):
        Sampling(**kw)


# --------------------------------------------------------------------------------------------
# every field reaches the backend
# --------------------------------------------------------------------------------------------

def _fields_reached(plans, name, value):
    got = [getattr(p, name) for p in plans]
    if name == "region":
        return all(tuple(g) == value for g in got)
    return all(g == value for g in got)


@pytest.mark.parametrize("name", sorted(FIELD_VALUES))
@pytest.mark.parametrize("layer", ["evaluate", "optimize", "explore"])
def test_every_field_reaches_the_backend(name, layer):
    value = FIELD_VALUES[name]
    if name == "tolerance":  # a tolerance only matters with slices="auto"
        kw = {"tolerance": value, "slices": "auto"}
    else:
        kw = {name: value, "slices": 12} if name != "slices" else {name: value}
    if name == "substeps":
        kw["integration"] = "quadratic"
    rec = Recording()
    common = dict(renderer=rec, weights=(0.5, 0.5, 1.0))
    for spelling in ("keyword", "sampling"):
        rec.plans.clear()
        args = kw if spelling == "keyword" else {"sampling": Sampling(**kw)}
        if layer == "evaluate":
            energy.evaluate(VOL, TF, CAM, **common, **args)
        elif layer == "optimize":
            vdtf.optimize(VOL, TF, CAM, options={"maxiter": 1}, **common, **args)
        else:
            vdtf.explore(VOL, TF, CAM, parameter=2, max_steps=1, **common, **args)
        assert rec.plans, layer
        if name == "tolerance":
            # chosen once at the start: the first call carries the tolerance, the rest the plan
            assert rec.plans[0].tolerance == value
            assert all(not p.auto for p in rec.plans[1:])
        else:
            assert _fields_reached(rec.plans, name, value), (layer, spelling, rec.plans)


@pytest.mark.parametrize("name", sorted(set(FIELD_VALUES) - {"region", "min_transmittance"}))
def test_every_field_reaches_the_backend_from_the_editor(name):
    # the editor's model takes sampling= whole: its histograms, its image and its optimizer run
    # with every field (the region is the editor's own region=, min_transmittance an image's)
    from vdtf.widgets.model import EditorModel

    value = FIELD_VALUES[name]
    kw = {name: value} if name != "tolerance" else {name: value, "slices": "auto"}
    kw.setdefault("slices", 12)
    if name == "substeps":
        kw["integration"] = "quadratic"
    rec = Recording()
    m = EditorModel(VOL, CAM, TF, rec, size=CAM.size, sampling=Sampling(**kw))
    try:
        m.compute()
        m.optimize(options={"maxiter": 1})
    finally:
        m.close()
    if name == "tolerance":
        assert rec.plans[0].tolerance == value and rec.plans[0].auto
    else:
        assert rec.plans and _fields_reached(rec.plans, name, value), rec.plans
    # the editor's own controls replace those fields, and the rest stays
    m = EditorModel(VOL, CAM, TF, rec, size=CAM.size, sampling=Sampling(**kw), bins=40)
    assert m.sampling.bins == 40 and m.bins == 40
    if name != "bins":
        assert getattr(m.sampling, name) == getattr(Sampling(**kw), name)


def test_the_energy_chooses_its_plan_without_a_histogram():
    # a backend with plan(): choosing "auto" costs the probe, not an extra pass
    obj = energy.Objective(SMOOTH, TF, CAM, renderer="reference", bins=64)
    obj(gradient=None)
    assert obj.passes == 1 and not obj.plans()[0].auto
    plan, report = vdtf.ReferenceRenderer().plan(SMOOTH, TF, CAM, bins=64)
    assert plan == obj.plans()[0] and report["error_estimate"] == obj.error_estimate()
    fixed, none = vdtf.ReferenceRenderer().plan(SMOOTH, TF, CAM, slices=9)
    assert (fixed.slices, fixed.integration, none) == (9, "sampled", None)
    with pytest.raises(ValueError, match="goal"):
        vdtf.ReferenceRenderer().plan(SMOOTH, TF, CAM, goal="sound")


_BATCH_PLANS = []


class _BatchRecording(Recording):
    def visibility_histogram(self, *a, **kw):
        out = super().visibility_histogram(*a, **kw)
        _BATCH_PLANS.append(self.plans[-1])
        return out

    def visibility_gradient(self, *a, **kw):
        out = super().visibility_gradient(*a, **kw)
        _BATCH_PLANS.append(self.plans[-1])
        return out

    def release(self):
        pass


def test_every_field_reaches_the_backend_from_a_batch(tmp_path):
    distributed = pytest.importorskip("distributed")
    kw = {k: v for k, v in FIELD_VALUES.items() if k not in ("tolerance",)}
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=1,
                            dashboard_address=None) as client:
        _BATCH_PLANS.clear()
        out = vdtf.batch.optimize_many([VOL], TF, [CAM], client=client, renderer=_BatchRecording,
                                       options={"maxiter": 1}, progress=False, **kw)
        assert not out.errors, out.errors
        assert _BATCH_PLANS
        for name, value in kw.items():
            assert _fields_reached(_BATCH_PLANS, name, value), name
        _BATCH_PLANS.clear()
        out = vdtf.batch.histograms_many([VOL], TF, [CAM], client=client,
                                         renderer=_BatchRecording, progress=False,
                                         sampling=Sampling(**kw))
        assert not out.errors and len(_BATCH_PLANS) == 1
        for name, value in kw.items():
            assert _fields_reached(_BATCH_PLANS, name, value), name
        # the old spelling of the histogram pass still works, with a DeprecationWarning
        with pytest.warns(DeprecationWarning, match="histogram_method"):
            vdtf.batch.histograms_many([VOL], TF, [CAM], client=client,
                                       renderer=_BatchRecording, progress=False, slices=8,
                                       method="reference")
        assert _BATCH_PLANS[-1].histogram_method == "reference"


def test_the_command_line_reaches_the_backend(monkeypatch, tmp_path, capsys):
    from vdtf import backend as backend_module
    from vdtf import cli

    rec = Recording()
    rec.release = lambda: None
    rec.capabilities = rec.inner.capabilities   # the CLI checks choices against them
    monkeypatch.setattr(backend_module, "as_backend", lambda choice, **kw: (rec, False))
    status = cli.main(["histogram", "tooth", "--size", "12", "--slices", "9", "--bins", "40",
                       "--integration", "quadratic", "--output", str(tmp_path / "vh.csv")])
    assert status == 0
    s = rec.plans[-1]
    assert (s.slices, s.bins, s.integration) == (9, 40, "quadratic")
    status = cli.main(["histogram", "tooth", "--size", "12", "--tolerance", "4e-3", "--output",
                       str(tmp_path / "vh.csv")])
    assert status == 0 and rec.plans[-1].tolerance == 4e-3 and rec.plans[-1].slices == "auto"
    status = cli.main(["optimize", "tooth", "--size", "12", "--slices", "7", "--bins", "33",
                       "--maxiter", "1", "--output", str(tmp_path / "tf.json")])
    assert status == 0 and all((p.slices, p.bins) == (7, 33) for p in rec.plans[-2:])
    # batch's --bins refuses a histogram of one bin (it used to accept it)
    capsys.readouterr()
    assert cli.main(["batch", "x.npy", "--output", str(tmp_path / "b"), "--bins", "1"]) == 2
    assert "--bins must be an integer in [2, 65536]" in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# backends: one default, capabilities, a user's own
# --------------------------------------------------------------------------------------------

def test_a_users_backend_works_in_evaluate_optimize_and_explore():
    rec = Recording()
    ref = dict(renderer="reference", slices=12, bins=48)
    e = energy.evaluate(VOL, TF, CAM, renderer=rec, slices=12, bins=48)
    e_ref = energy.evaluate(VOL, TF, CAM, **ref)
    assert e.total == e_ref.total                        # delegation changes nothing
    np.testing.assert_array_equal(e.grad, e_ref.grad)
    res = vdtf.optimize(VOL, TF, CAM, renderer=rec, slices=12, bins=48, options={"maxiter": 2})
    res_ref = vdtf.optimize(VOL, TF, CAM, options={"maxiter": 2}, **ref)
    np.testing.assert_array_equal(res.x, res_ref.x)
    assert res.backend == "recording (reference)" and res_ref.backend == "reference (numpy)"
    ex = vdtf.explore(VOL, TF, CAM, parameter=2, renderer=rec, slices=12, bins=48, max_steps=3)
    assert ex.backend == "recording (reference)"
    assert capabilities_of(rec).name == "Recording" and capabilities_of(rec).gradient


def test_capabilities_of_both_backends(renderer):
    rr = vdtf.ReferenceRenderer()
    for b in (rr, renderer):
        caps = b.capabilities
        assert isinstance(caps, Capabilities) and caps.auto_slices and caps.two_d
        assert caps.integrations == ("sampled", "preintegrated", "quadratic")
        assert caps.integrations_for(True) == ("sampled",)
        assert caps.as_dict()["two_d"] is True
    assert rr.capabilities.precision == "float64" and renderer.capabilities.precision == "float32"
    assert renderer.capabilities.integrations_for(False, "scatter") == ("sampled",)
    assert renderer.capabilities.integrations_for(False, "compute")[-1] == "quadratic"
    assert rr.capabilities.histogram_methods == ("auto", "reference")


def test_as_backend_names_classes_factories_and_objects():
    b, owned = as_backend("reference")
    assert isinstance(b, vdtf.ReferenceRenderer) and not owned
    b, owned = as_backend(vdtf.ReferenceRenderer)
    assert isinstance(b, vdtf.ReferenceRenderer) and owned
    b, owned = as_backend(lambda: Recording(), required=("visibility_histogram",))
    assert isinstance(b, Recording) and owned
    rec = Recording()
    assert as_backend(rec, required=("visibility_histogram",)) == (rec, False)
    with pytest.raises(ValueError, match="renderer must be one of"):
        as_backend("vulkan")
    with pytest.raises(TypeError, match="without render"):
        as_backend(object())
    with pytest.raises(TypeError, match="factory returning one; got .* without render"):
        as_backend(lambda: object())      # a factory whose result is no backend


def test_auto_is_the_gpu_where_a_context_can_be_made(gl_context):
    b, owned = as_backend("auto")
    assert not owned and b.capabilities.name == "gpu"
    assert as_backend("auto")[0] is b                   # the process's shared default
    res = vdtf.optimize(VOL, TF, CAM, slices=12, bins=48, options={"maxiter": 1})
    assert res.backend.startswith("gpu: ")


def test_auto_falls_back_to_the_reference_with_a_warning(monkeypatch):
    import vdtf.gl.renderer as glr
    from vdtf.gl import GLUnavailableError

    def broken(*a, **k):
        raise GLUnavailableError("no EGL display (test)")

    monkeypatch.setattr(glr, "Renderer", broken)
    with pytest.warns(ReferenceFallbackWarning, match="float64 reference"):
        b, owned = as_backend("auto", shared=False)
    assert isinstance(b, vdtf.ReferenceRenderer)
    with pytest.raises(GLUnavailableError):
        as_backend("gpu")


def test_one_api_for_1d_and_2d_on_both_backends(renderer):
    tf2 = vdtf.GaussianMixture2D([(0.4, 0.3), (0.7, 0.6)], [(0.1, 0.2), (0.1, 0.2)], [0.4, 0.6])
    kw = dict(slices=10, bins=(24, 6))
    for b in (vdtf.ReferenceRenderer(), renderer):
        vh = b.visibility_histogram(VOL, tf2, CAM, **kw)
        assert vh.values.shape == (24, 6) and vh.ndim == 2
        assert np.array_equal(vh.values, b.visibility_histogram_2d(VOL, tf2, CAM, **kw).values)
        img = b.render(VOL, tf2, CAM, **kw)
        assert img.shape == (18, 20, 4) and img.info["slices"] == 10
        shaded = b.render(VOL, tf2, CAM, shading=True, **kw)
        assert np.array_equal(shaded[..., 3], img[..., 3])   # shading changes colour only
        assert not np.array_equal(shaded[..., :3], img[..., :3])
        vg = b.visibility_gradient(VOL, tf2, CAM, tf2, **kw)
        assert vg.grad_opacity.shape == (24, 6)
        t = b.transmittance(VOL, tf2, CAM, **kw)
        np.testing.assert_allclose(t, 1.0 - b.render(VOL, tf2, CAM, min_transmittance=0.0,
                                                     **kw)[..., 3], atol=1e-5)
    ref = vdtf.ReferenceRenderer()
    np.testing.assert_allclose(renderer.render(VOL, tf2, CAM, shading=True, **kw),
                               ref.render(VOL, tf2, CAM, shading=True, **kw), atol=2e-5)


def test_images_say_what_ran():
    img = vdtf.ReferenceRenderer().render(VOL, TF, CAM, slices=9)
    assert isinstance(img, RenderedImage) and isinstance(img, np.ndarray)
    assert img.info["slices"] == 9 and img.info["integration"] == "sampled"
    assert img.info["error_estimate"] is None
    assert type(img + 1.0) is np.ndarray                  # arithmetic gives plain arrays


# --------------------------------------------------------------------------------------------
# slices="auto"
# --------------------------------------------------------------------------------------------

def _converged(backend, volume, tf, cam, **kw):
    return backend.visibility_histogram(volume, tf, cam, slices=64, integration="quadratic",
                                        substeps=16, **kw).values


@pytest.mark.parametrize("tol", [VH_TOLERANCE, 1e-2])
def test_auto_meets_its_tolerance_on_the_reference(tol):
    rr = vdtf.ReferenceRenderer()
    for tf in (TF, vdtf.GaussianMixture([0.5], [0.02], [0.5])):
        truth = _converged(rr, SMOOTH, tf, CAM)
        vh = rr.visibility_histogram(SMOOTH, tf, CAM, tolerance=tol)
        err = accuracy.histogram_error(vh.values, truth)
        assert err <= 1.5 * tol, (vh.info["auto"], err)
        info = vh.info
        assert info["tolerance"] == tol and info["error_estimate"] <= tol
        assert info["integration"] in ("sampled", "quadratic") and isinstance(info["slices"], int)
        assert set(info["auto"]["candidates"]) == {"sampled", "quadratic"}
    # the same call again is not probed again
    again = rr.visibility_histogram(SMOOTH, tf, CAM, tolerance=tol)
    assert again.info["auto"]["cached"] and np.array_equal(again.values, vh.values)


def test_auto_images_meet_their_tolerance():
    rr = vdtf.ReferenceRenderer()
    truth = rr.render(SMOOTH, TF, CAM, slices=64, integration="quadratic", substeps=16)
    img = rr.render(SMOOTH, TF, CAM)
    assert img.info["tolerance"] == IMAGE_TOLERANCE
    assert accuracy.image_error(img, truth) <= 1.5 * IMAGE_TOLERANCE, img.info["auto"]


def test_auto_keeps_the_region_and_a_fixed_integration():
    rr = vdtf.ReferenceRenderer()
    box = (3, 2, 14, 15)
    vh = rr.visibility_histogram(SMOOTH, TF, CAM, region=box, integration="sampled")
    assert vh.info["region"] == box and vh.info["integration"] == "sampled"
    truth = _converged(rr, SMOOTH, TF, CAM, region=box)
    assert accuracy.histogram_error(vh.values, truth) <= 1.5 * VH_TOLERANCE


def test_a_backend_that_cannot_estimate_runs_a_fixed_plan_with_a_warning():
    class Fixed(vdtf.ReferenceRenderer):
        capabilities = dataclasses.replace(vdtf.ReferenceRenderer.capabilities,
                                           auto_slices=False)

    with pytest.warns(RuntimeWarning, match="not estimated"):
        vh = Fixed().visibility_histogram(VOL, TF, CAM)
    assert vh.info["slices"] == 256 and vh.info["error_estimate"] is None


def test_the_optimizer_chooses_once_and_reports_it():
    rec = Recording()
    res = vdtf.optimize(SMOOTH, TF, CAM, renderer=rec, bins=64, options={"maxiter": 2})
    assert not res.sampling.auto and res.error_estimate is not None
    assert res.error_estimate <= VH_TOLERANCE
    assert rec.plans[0].auto and all(p == res.sampling for p in rec.plans[1:])
    assert res.energy.info["sampling"]["error_estimate"] == res.error_estimate


@pytest.mark.gl
def test_gpu_auto_meets_its_tolerance(renderer):
    truth = _converged(renderer, SMOOTH, TF, CAM)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        vh = renderer.visibility_histogram(SMOOTH, TF, CAM)
    assert accuracy.histogram_error(vh.values, truth) <= 1.5 * VH_TOLERANCE, vh.info["auto"]
    ref = _converged(vdtf.ReferenceRenderer(), SMOOTH, TF, CAM)
    assert accuracy.histogram_error(truth, ref) < 1e-5   # GPU and oracle at equal settings
