"""The transfer-function editor driven without a browser: set widget values, check results."""

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

pytest.importorskip("ipywidgets", reason="the editor needs ipywidgets")

import vdtf  # noqa: E402
from vdtf.backend import open_renderer  # noqa: E402
from vdtf.widgets import TransferFunctionEditor  # noqa: E402

KW = dict(size=(32, 32), bins=32, slices=24)


@pytest.fixture(scope="module")
def vol():
    """An off-centre block (value 1) inside a shell of value 0.5: the view matters."""
    data = np.zeros((12, 14, 16), np.float32)
    data[2:10, 2:12, 2:14] = 0.5
    data[3:7, 4:9, 3:8] = 1.0
    return vdtf.Volume(data, value_range=(0.0, 1.0), name="blocks")


def tf0():
    return vdtf.GaussianMixture([0.5, 1.0], [0.08, 0.08], [0.2, 0.6])


@pytest.fixture
def editor(vol):
    ed = TransferFunctionEditor(vol, tf=tf0(), renderer="reference", **KW)
    yield ed
    ed.close()


def test_builds_and_draws(editor):
    # the backend is the object itself (the editor's renderer); its description says which
    assert editor.backend is editor.renderer
    assert editor.backend.description == editor.backend_description == "reference (numpy)"
    assert "reference (numpy)" in editor.status.value and "reference (numpy)" in repr(editor)
    assert isinstance(editor.renderer, vdtf.ReferenceRenderer)
    assert editor.image.shape == (32, 32, 4)
    assert editor.vh.bins == 32
    assert editor.image_widget.value[:4] == b"\x89PNG"
    assert editor.vh_widget.value[:4] == b"\x89PNG"
    assert editor.last_latency > 0 and set(editor.timings) == {"render", "histogram", "region", "plot"}
    assert len(editor.sliders) == 2 and len(editor.explore_buttons) == 2
    # the editor's results are what the reference gives for the same inputs
    ref = vdtf.reference.visibility_histogram(editor.volume, editor.tf, editor.camera, bins=32,
                                              slices=24)
    np.testing.assert_allclose(editor.vh.values, ref.values)
    assert editor.widget is not None and "application/vnd.jupyter.widget-view+json" in \
        editor._repr_mimebundle_()


def test_amplitude_slider_changes_image_and_vh(editor):
    vh0, img0 = editor.vh.values.copy(), np.array(editor.image)
    png0 = editor.vh_widget.value
    editor.sliders[0]["amplitude"].value = 0.9
    assert editor.tf.amplitudes.tolist() == [0.9, 0.6]
    assert editor.target == editor.tf                     # a manual change is the new target O
    # more opacity in the shell (value 0.5): more of its visibility, the image changes
    b = 16                                                 # bin of value 0.5 with 32 bins
    assert editor.vh.values[b] > vh0[b]
    assert not np.allclose(np.array(editor.image), img0)
    assert editor.vh_widget.value != png0


def test_mean_and_width_sliders(editor):
    editor.sliders[1]["mean"].value = 0.9
    editor.sliders[1]["width"].value = 0.02
    assert editor.tf.means[1] == pytest.approx(0.9)
    assert editor.tf.sigmas[1] == pytest.approx(0.02)
    ref = vdtf.reference.visibility_histogram(editor.volume, editor.tf, editor.camera, bins=32,
                                              slices=24)
    np.testing.assert_allclose(editor.vh.values, ref.values)


def test_orbit_sliders_move_the_camera(editor):
    img0 = np.array(editor.image)
    editor.azimuth.value = 120.0
    editor.elevation.value = -40.0
    assert (editor.camera.azimuth, editor.camera.elevation) == (120.0, -40.0)
    assert editor.camera.size == (32, 32)
    assert not np.allclose(np.array(editor.image), img0)
    editor.set_view(10, 5)
    assert (editor.azimuth.value, editor.elevation.value) == (10.0, 5.0)
    assert (editor.camera.azimuth, editor.camera.elevation) == (10.0, 5.0)


def test_set_view_has_no_private_keyword(editor, monkeypatch):
    # the public signature is (azimuth, elevation); the sliders go through a private method
    import inspect

    assert list(inspect.signature(TransferFunctionEditor.set_view).parameters) == \
        ["self", "azimuth", "elevation"]
    with pytest.raises(TypeError):
        editor.set_view(10, 5, _from_slider=True)
    redraws = []
    real = editor.update
    monkeypatch.setattr(editor, "update", lambda: (redraws.append(1), real())[1])
    editor.set_view(-60, 30)                               # one redraw, the sliders follow
    assert redraws == [1] and (editor.azimuth.value, editor.elevation.value) == (-60.0, 30.0)
    editor.azimuth.value = 45.0                            # a slider: one redraw as well
    assert redraws == [1, 1] and editor.camera.azimuth == 45.0
    assert editor.camera.elevation == 30.0


def test_add_and_remove_gaussians(editor):
    editor.add_button.click()
    assert editor.tf.n_components == 3 and len(editor.sliders) == 3
    assert editor.tf.means[2] == 0.5
    editor.sliders[2]["amplitude"].value = 0.7           # new rows are live
    assert editor.tf.amplitudes[2] == pytest.approx(0.7)
    editor.sliders[0]["remove"].click()
    assert editor.tf.n_components == 2
    np.testing.assert_allclose(editor.tf.means, [1.0, 0.5])
    editor.remove_component(0)
    assert editor.tf.n_components == 1
    assert editor.sliders[0]["remove"].disabled
    editor.remove_component(0)                            # refused with a message, no error
    assert editor.tf.n_components == 1 and "at least one" in editor.status.value


def test_hold_batches_redraws(editor, monkeypatch):
    import vdtf.widgets.model as model    # the editor's state renders there

    calls = []
    real = model._render
    monkeypatch.setattr(model, "_render", lambda *a, **k: (calls.append(1), real(*a, **k))[1])
    with editor.hold():
        editor.sliders[0]["amplitude"].value = 0.5
        editor.sliders[1]["amplitude"].value = 0.5
    assert editor.tf.amplitudes.tolist() == [0.5, 0.5]
    assert calls == [1]                                   # one redraw for both changes


def test_tf_setter_moves_the_sliders(editor):
    new = vdtf.GaussianMixture([0.3, 0.6, 0.95], [0.05, 0.1, 0.02], [0.1, 0.2, 0.3])
    editor.tf = new
    assert editor.tf == new and editor.target == new
    assert [row["mean"].value for row in editor.sliders] == pytest.approx([0.3, 0.6, 0.95])
    assert [row["width"].value for row in editor.sliders] == pytest.approx([0.05, 0.1, 0.02])
    with pytest.raises(TypeError, match="GaussianMixture"):
        editor.tf = vdtf.Box(0.2, 0.4)


def test_optimize_button_runs_with_progress(editor):
    seen = []
    editor.progress.observe(lambda ch: seen.append(ch["new"]), names="value")
    editor.maxiter.value = 2
    editor.betas[1].value = 0.9
    editor.optimize_button.click()
    res = editor.last_result
    assert res is not None and res.nit <= 2
    assert editor.weights == (0.5, 0.9, 1.0) and tuple(res.weights) == (0.5, 0.9, 1.0)
    assert editor.tf == res.tf
    assert editor.target == tf0()                         # O stays the user's design
    assert [row["amplitude"].value for row in editor.sliders] == \
        pytest.approx(res.tf.amplitudes.tolist(), abs=1e-3)
    assert editor.progress.value == editor.progress.max == 2
    assert 1 in seen                                      # the callback moved the bar
    assert res.fun <= res.history[0]["energy"]
    np.testing.assert_allclose(editor.vh.values, res.histogram.values, rtol=1e-9)
    assert "optimized" in editor.status.value
    editor.reset_button.click()
    assert editor.tf == tf0()


def test_optimize_opacities_only_keeps_means_and_widths(editor):
    editor.fit.value = "amplitudes"
    editor.maxiter.value = 3
    res = editor.optimize()
    assert res.method == "cg"                             # the default, with fit= held exactly
    np.testing.assert_array_equal(res.tf.means, tf0().means)
    np.testing.assert_array_equal(res.tf.sigmas, tf0().sigmas)
    assert not np.array_equal(res.tf.amplitudes, tf0().amplitudes)


def test_target_sliders_start_at_the_shares_and_drive_the_optimizer(editor):
    # the sliders start at each bell's share of the first view, which the VH gives
    shares = editor.vh.component_shares(editor.tf)
    np.testing.assert_allclose(editor.shares, shares)
    assert [s.value for s in editor.target_sliders] == pytest.approx(shares, abs=0.005)
    assert not editor.use_targets.value
    assert "now" in editor._share_labels[0].value
    # the outer shell (bell 0) hides the block: at the start it holds ~95 % of the visibility.
    # Asking for an even split: moving a target ticks "use targets", the optimizer gets the
    # normalized shares and ends closer to them than it started
    start = editor.vh.component_shares(editor.tf)
    assert start[0] > 0.8
    editor.target_sliders[0].value = 0.3
    editor.target_sliders[1].value = 0.3
    assert editor.use_targets.value
    np.testing.assert_allclose(editor.visibility_target, [0.5, 0.5])
    editor.maxiter.value = 8
    res = editor.optimize()
    assert res.shares is not None
    assert abs(res.shares[0] - 0.5) < 0.5 * abs(start[0] - 0.5)
    np.testing.assert_allclose(editor.shares, editor.vh.component_shares(editor.tf))
    assert "shares" in editor.status.value
    # all targets 0: refused with a message
    for s in editor.target_sliders:
        s.value = 0.0
    with pytest.raises(ValueError, match="visibility targets"):
        editor.optimize()
    assert "every target share is 0" in editor.status.value
    editor.status.value = ""
    editor.optimize_button.click()                         # a click does not raise: it says so
    assert "every target share is 0" in editor.status.value


def test_target_rows_follow_the_components(editor):
    editor.add_component(0.8, 0.05, 0.3)
    assert len(editor.target_sliders) == 3 == len(editor.shares)
    np.testing.assert_allclose(editor.shares, editor.vh.component_shares(editor.tf))
    editor.remove_component(0)
    assert len(editor.target_sliders) == 2


def test_explore_buttons(editor):
    minus, plus = editor.explore_buttons[0]["amplitude"]
    minus.click()
    res = editor.last_result
    assert res.name == "amplitude[0]"
    assert res.value <= 0.2 and editor.tf.amplitudes[0] == pytest.approx(res.value)
    assert res.fun <= res.energies[0]
    plus.click()
    assert editor.last_result.name == "amplitude[0]"
    editor.explore_buttons[1]["width"][1].click()
    assert editor.last_result.name == "sigma[1]"


def test_bad_arguments(vol):
    with pytest.raises(TypeError, match="volume must be a vdtf.Volume"):
        TransferFunctionEditor(np.zeros((4, 4, 4)))
    with pytest.raises(TypeError, match="GaussianMixture"):
        TransferFunctionEditor(vol, tf=vdtf.Box(0.1, 0.2), renderer="reference", **KW)
    # bins and slices go through vdtf.validation, as in every other entry point
    with pytest.raises(TypeError, match="bins"):
        TransferFunctionEditor(vol, renderer="reference", size=(8, 8), bins=2.5, slices=8)
    with pytest.raises(ValueError, match="slices"):
        TransferFunctionEditor(vol, renderer="reference", size=(8, 8), bins=8, slices=0)
    with pytest.raises(ValueError, match="renderer must be"):
        open_renderer("cuda")
    with pytest.raises(TypeError, match="renderer must be"):
        open_renderer(object())


def test_default_tf_and_camera(vol):
    with TransferFunctionEditor(vol, renderer="reference", **KW) as ed:
        assert ed.tf == vdtf.cli.default_tf(vol)
        assert (ed.camera.azimuth, ed.camera.elevation) == (30.0, 20.0)


def test_gpu_editor_matches_the_reference(vol, renderer):
    with TransferFunctionEditor(vol, tf=tf0(), renderer=renderer, **KW) as ed:
        assert ed.renderer is renderer and ed.backend is renderer
        assert ed.backend.description.startswith("gpu") and ed.backend_description.startswith("gpu")
        ed.sliders[0]["amplitude"].value = 0.5
        ref = vdtf.reference.visibility_histogram(vol, ed.tf, ed.camera, bins=32, slices=24)
        assert np.abs(ed.vh.values - ref.values).sum() / ref.values.sum() < 1e-4
    assert not renderer._released                          # not the editor's to release


def _ref_vh(ed, region=None):
    return vdtf.reference.visibility_histogram(ed.volume, ed.tf, ed.camera, bins=32, slices=24,
                                               region=region)


def test_region_vh_is_the_backends_and_follows_the_tf(editor):
    assert editor.region is None and editor.region_vh is None
    png = editor.vh_widget.value
    editor.region = (4, 6, 20, 30)
    assert editor.region == (4, 6, 20, 30)
    np.testing.assert_allclose(editor.region_vh.values, _ref_vh(editor, (4, 6, 20, 30)).values)
    assert editor.vh_widget.value != png                  # the region's line is drawn
    assert editor.timings["render"] == 0.0 and editor.timings["region"] > 0   # VH only
    assert "region (4, 6)–(20, 30)" in editor.status.value
    assert editor.image_widget.region == [4, 6, 20, 30]   # the frame in the browser
    # a slider or the view moves: the region stays and its VH is measured again
    editor.sliders[0]["amplitude"].value = 0.7
    editor.azimuth.value = 80.0
    np.testing.assert_allclose(editor.region_vh.values, _ref_vh(editor, (4, 6, 20, 30)).values)
    # the whole VH, measured as region + rest (a partition), is still the image's VH
    np.testing.assert_allclose(editor.vh.values, _ref_vh(editor).values, rtol=1e-9, atol=1e-12)
    assert editor.vh.info["region"] is None and editor.timings["region"] > 0
    editor.region = None
    assert editor.region_vh is None and editor.image_widget.region == []


def test_region_vhs_of_a_partition_sum_to_the_whole(editor):
    # the left and right halves cover every pixel once: their VHs add up to the image's
    left, right = (0, 0, 13, 32), (13, 0, 32, 32)
    editor.region = left
    a = editor.region_vh.values
    editor.region = right
    b = editor.region_vh.values
    np.testing.assert_allclose(a + b, editor.vh.values, rtol=1e-9, atol=1e-12)
    mask = np.zeros((32, 32), bool)
    mask[:, 13:] = True
    editor.region = mask                                   # a mask works too
    np.testing.assert_allclose(editor.region_vh.values, b)
    assert editor.image_widget.region == []                # no frame for a mask
    assert "mask" in editor.status.value


def test_a_drag_in_the_browser_sets_the_region(editor):
    # what the browser sends when a drag ends: the widget's region trait
    editor.image_widget.region = [8, 8, 24, 16]
    assert editor.region == (8, 8, 24, 16)
    np.testing.assert_allclose(editor.region_vh.values, _ref_vh(editor, (8, 8, 24, 16)).values)
    editor.image_widget.region = []                        # a click clears it
    assert editor.region is None and editor.region_vh is None
    editor.image_widget.region = [30, 0, 40, 5]            # off the image: refused, said so
    assert editor.region is None and "region not applied" in editor.status.value


def test_optimize_for_the_dragged_region(editor):
    # no region: the button is off, and asking anyway says what to do
    assert editor.optimize_region_button.disabled
    with pytest.raises(ValueError, match="drag a rectangle"):
        editor.optimize_region()
    assert "drag a region" in editor.status.value
    # a drag turns it on; the run measures the region's rays only: the shares it aims at and
    # reports are the region's, which the whole image's differ from
    editor.image_widget.region = [0, 0, 16, 32]
    assert not editor.optimize_region_button.disabled
    editor.fit.value = "amplitudes"
    editor.maxiter.value = 10
    box = (0, 0, 16, 32)
    res = editor.optimize_region(visibility_target=[0.5, 0.5])
    assert res.histogram.info["region"] == box
    region_vh = vdtf.reference.visibility_histogram(editor.volume, res.tf, editor.camera,
                                                    bins=32, slices=24, region=box)
    np.testing.assert_allclose(res.shares, region_vh.component_shares(res.tf), rtol=1e-9)
    assert np.max(np.abs(res.shares - 0.5)) < 0.05, res.shares
    whole = vdtf.reference.visibility_histogram(editor.volume, res.tf, editor.camera, bins=32,
                                                slices=24).component_shares(res.tf)
    assert np.max(np.abs(whole - res.shares)) > 1e-3
    assert "for the region" in editor.status.value
    assert not editor.optimize_region_button.disabled       # back on after the run
    # a click clears the region and turns the button off
    editor.image_widget.region = []
    assert editor.optimize_region_button.disabled


def test_model_optimize_region(vol):
    from vdtf.widgets.model import EditorModel

    m = EditorModel(vol, tf=tf0(), renderer="reference", **KW)
    try:
        with pytest.raises(ValueError, match="no region to optimize for"):
            m.optimize_region()
        m.region = (16, 0, 32, 32)
        res = m.optimize_region(options={"maxiter": 3}, fit="amplitudes")
        assert res.histogram.info["region"] == (16, 0, 32, 32)
        assert m.tf == res.tf                         # the result became the TF
        with pytest.raises(TypeError, match="own region"):
            m.optimize_region(region=(0, 0, 4, 4))
    finally:
        m.close()


@pytest.mark.parametrize("region, exc, match", [
    ((0, 0, 40, 5), ValueError, r"region \(x0, y0, x1, y1\) = \(0, 0, 40, 5\) must satisfy"),
    ((5, 5, 5, 9), ValueError, "not empty"),
    ((-1, 0, 4, 4), ValueError, "inside the 32x32 image"),
    ((1, 2, 3), TypeError, "region must be None, a pixel rectangle"),
    ((0.0, 0, 4, 4), TypeError, "4 integers"),
    ("0 0 4 4", TypeError, "region must be None"),
    (np.zeros((32, 32)), TypeError, "boolean array"),
    (np.zeros((32, 32), bool), ValueError, "region mask is empty"),
    (np.ones((8, 8), bool), ValueError, r"shape \(32, 32\)"),
])
def test_bad_regions_are_refused(editor, region, exc, match):
    with pytest.raises(exc, match=match):
        editor.region = region
    assert editor.region is None
    with pytest.raises(exc, match=match):
        TransferFunctionEditor(editor.volume, tf=tf0(), renderer="reference", region=region,
                               **KW)


def test_region_at_construction(vol):
    with TransferFunctionEditor(vol, tf=tf0(), renderer="reference", region=(0, 0, 16, 16),
                                **KW) as ed:
        assert ed.region == (0, 0, 16, 16) and ed.image_widget.region == [0, 0, 16, 16]
        np.testing.assert_allclose(ed.region_vh.values, _ref_vh(ed, (0, 0, 16, 16)).values)


def test_gpu_editor_region_matches_the_reference(vol, renderer):
    with TransferFunctionEditor(vol, tf=tf0(), renderer=renderer, region=(4, 4, 28, 20),
                                **KW) as ed:
        ref = _ref_vh(ed, (4, 4, 28, 20))
        assert np.abs(ed.region_vh.values - ref.values).sum() / ref.values.sum() < 1e-4
        whole = renderer.visibility_histogram(vol, ed.tf, ed.camera, bins=32, slices=24)
        # region + rest on the GPU: the partition sums to the whole image's VH
        np.testing.assert_allclose(ed.vh.values, whole.values, rtol=1e-6,
                                   atol=1e-6 * whole.values.max())


def test_shade_box_shades_the_image_only(editor):
    img0, vh0 = np.array(editor.image), editor.vh.values.copy()
    editor.shade.value = True
    ref = vdtf.reference.render(editor.volume, editor.tf, editor.camera, bins=32, slices=24,
                                shading=True)
    np.testing.assert_allclose(np.array(editor.image), ref, atol=1e-6)
    assert not np.allclose(np.array(editor.image), img0)
    np.testing.assert_array_equal(editor.vh.values, vh0)   # visibility is not shading's
    with pytest.raises(TypeError, match="shading must be True or False"):
        TransferFunctionEditor(editor.volume, tf=tf0(), renderer="reference", shading="yes",
                               **KW)


@pytest.mark.parametrize("integration", ["preintegrated", "quadratic"])
def test_integration_menu_drives_every_pass_and_the_optimizer(editor, integration):
    # the menu switches the image, the VH (and a region's) and the optimizer to the
    # pre-integrated integration: what the reference gives for the same keywords
    # "auto" (the default) lets slices="auto" choose; with the fixture's slices=24, sampled
    assert editor.integration.value == "auto" and editor.model.plan().integration == "sampled"
    assert list(editor.integration.options) == ["auto", "sampled", "preintegrated",
                                                "quadratic"]
    editor.region = (4, 4, 20, 20)
    editor.integration.value = integration
    kw = dict(bins=32, slices=24, integration=integration)
    ref = vdtf.reference.visibility_histogram(editor.volume, editor.tf, editor.camera, **kw)
    np.testing.assert_allclose(editor.vh.values, ref.values, rtol=1e-9, atol=1e-12)
    sampled = vdtf.reference.visibility_histogram(editor.volume, editor.tf, editor.camera,
                                                  bins=32, slices=24)
    assert np.abs(ref.values - sampled.values).sum() > 1e-3 * sampled.total   # it matters
    np.testing.assert_allclose(np.array(editor.image), vdtf.reference.render(
        editor.volume, editor.tf, editor.camera, **kw), atol=1e-6)
    reg = vdtf.reference.visibility_histogram(editor.volume, editor.tf, editor.camera,
                                              region=(4, 4, 20, 20), **kw)
    np.testing.assert_allclose(editor.region_vh.values, reg.values, rtol=1e-9, atol=1e-12)
    editor.maxiter.value = 1
    res = editor.optimize()
    assert res.history[0]["energy"] == pytest.approx(vdtf.energy.evaluate(
        editor.volume, tf0(), editor.camera, target=tf0(), weights=editor.weights,
        renderer="reference", **kw).total, rel=1e-9)     # the editor's backend
    with pytest.raises(ValueError, match="integration"):
        TransferFunctionEditor(editor.volume, tf=tf0(), renderer="reference",
                               integration="exact", **KW)


# ------------------------------------------------------------------------- package data
def _region_esm_text():
    from importlib.resources import files

    res = files("vdtf.widgets").joinpath("static", "region_image.js")
    assert res.is_file(), "static/region_image.js is not in the vdtf.widgets package"
    return res.read_text(encoding="utf-8")


def test_region_image_javascript_is_package_data():
    # the editor's JavaScript is a file shipped in the package, found through
    # importlib.resources, and it is exactly what the widget sends to the browser
    pytest.importorskip("anywidget")
    from vdtf.widgets import RegionImage

    text = _region_esm_text()
    assert "export default { render }" in text and "model.save_changes()" in text
    assert RegionImage._esm == text
    widget = RegionImage()
    try:
        assert widget._esm == text
    finally:
        widget.close()


@pytest.mark.slow
def test_region_image_javascript_ships_in_the_wheel(tmp_path):
    # pip builds a wheel of the project and installs it into a folder of its own: the
    # installed vdtf.widgets finds its JavaScript there (not in the source tree)
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    target = tmp_path / "site"
    env = dict(os.environ, PIP_DISABLE_PIP_VERSION_CHECK="1")
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target",
                    str(target), str(root)], check=True, env=env, cwd=tmp_path)
    check = ("import sys; sys.path.insert(0, sys.argv[1]); "
             "from importlib.resources import files; import vdtf.widgets as w; "
             "f = files('vdtf.widgets').joinpath('static', 'region_image.js'); "
             "print(w.__file__); print(f.read_text(encoding='utf-8') == w.RegionImage._esm)")
    out = subprocess.run([sys.executable, "-c", check, str(target)], check=True,
                         capture_output=True, text=True, cwd=tmp_path, env=env)
    file, same = out.stdout.split()
    assert file.startswith(str(target)) and same == "True"
    assert (target / "vdtf" / "widgets" / "static" / "region_image.js").read_text(
        encoding="utf-8") == _region_esm_text()


# ------------------------------------------------------------------------- model and view
def test_public_names_are_importable_as_before():
    # vdtf.widgets was one module; its names are still there, and the same objects as in
    # the modules they now live in
    import vdtf.widgets as widgets
    from vdtf.widgets import (AMPLITUDE_RANGE, MEAN_RANGE, PARAMS, PARAMS_2D,  # noqa: F401
                              REGION_COLOR, STAGE_COLOR, WIDTH_LOG_RANGE, RegionImage,
                              TransferFunction2DEditor, open_renderer)
    from vdtf.widgets import model, region, view

    assert widgets.__all__ == ["TransferFunctionEditor", "RegionImage", "open_renderer",
                               "TransferFunction2DEditor"]
    assert widgets.TransferFunctionEditor is view.TransferFunctionEditor is TransferFunctionEditor
    assert widgets.TransferFunction2DEditor is view.TransferFunction2DEditor
    assert widgets.RegionImage is region.RegionImage
    assert widgets.open_renderer is vdtf.backend.open_renderer
    assert PARAMS == ("mean", "width", "amplitude") and PARAMS is model.PARAMS
    assert PARAMS_2D == ("mean_value", "mean_gradient", "width_value", "width_gradient",
                         "amplitude")
    assert (MEAN_RANGE, AMPLITUDE_RANGE, WIDTH_LOG_RANGE) == \
        ((-0.2, 1.2, 0.002), (0.0, 1.0, 0.001), (-4.0, 0.0, 0.01))
    assert (STAGE_COLOR, REGION_COLOR) == ("#101014", "#111111")
    assert vdtf.widgets.TransferFunctionEditor is TransferFunctionEditor   # lazy attribute


def test_the_model_needs_no_widgets():
    # the state and what is computed from it (vdtf.widgets.model) work where ipywidgets and
    # anywidget cannot be imported; only the editors ask for them
    import subprocess
    import sys

    code = "\n".join([
        "import sys",
        "sys.modules['ipywidgets'] = sys.modules['anywidget'] = None     # not importable",
        "import vdtf",
        "from vdtf.widgets import RegionImage, TransferFunctionEditor",
        "from vdtf.widgets.model import EditorModel",
        "vol = vdtf.datasets.box((8, 8, 8), value=1.0, margin=2)",
        "m = EditorModel(vol, renderer='reference', size=(8, 8), bins=16, slices=8)",
        "m.compute()",
        "print(RegionImage, m.vh.bins, m.image.shape)",
        "try:",
        "    TransferFunctionEditor(vol, renderer='reference', size=(8, 8), bins=16, slices=8)",
        "except ImportError as exc:",
        "    print('ImportError', 'vdtf[widgets]' in str(exc))",
    ])
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True)
    assert out.stdout.split() == ["None", "16", "(8,", "8,", "4)", "ImportError", "True"]


def test_the_editor_draws_what_its_model_holds(editor, vol):
    from vdtf.widgets.model import EditorModel

    m = editor.model
    assert isinstance(m, EditorModel)
    assert editor.vh is m.vh and editor.image is m.image and editor.shares is m.shares
    assert editor.tf is m.tf and editor.target is m.target and editor.camera is m.camera
    assert editor.renderer is m.renderer and (editor.bins, editor.slices) == (32, 24)
    editor.sliders[0]["amplitude"].value = 0.4           # a slider changes the model
    editor.betas[2].value = 0.25
    editor.integration.value = "preintegrated"
    assert m.tf.amplitudes[0] == 0.4 and m.target is m.tf
    assert m.weights == editor.weights == (0.5, 0.5, 0.25)
    assert m.sampling == vdtf.Sampling(bins=32, slices=24, integration="preintegrated")
    # the model alone, in the same state, computes what the editor shows
    alone = EditorModel(vol, editor.camera, editor.tf, "reference",
                        integration="preintegrated", **KW)
    try:
        parts = alone.compute()
        assert set(parts) == {"render", "histogram", "region"}
        np.testing.assert_array_equal(alone.vh.values, editor.vh.values)
        np.testing.assert_array_equal(np.array(alone.image), np.array(editor.image))
        np.testing.assert_allclose(alone.shares, editor.shares)
    finally:
        alone.close()


def test_model_state_and_refusals(vol):
    from vdtf.widgets.model import EditorModel

    m = EditorModel(vol, tf=tf0(), renderer="reference", **KW)
    try:
        assert m.vh is None and m.image is None and m.shares.tolist() == [0.0, 0.0]
        m.set_view(100, -10)
        assert (m.camera.azimuth, m.camera.elevation, m.camera.size) == (100.0, -10.0, (32, 32))
        m.add_component(0.7, 0.05, 0.3)
        assert m.tf.n_components == 3 and m.target is m.tf and len(m.shares) == 3
        m.remove_component(0)
        m.remove_component(0)
        with pytest.raises(ValueError, match="at least one Gaussian"):
            m.remove_component(0)
        with pytest.raises(ValueError):
            m.set_parameter(0, "width", -1.0)                # refused: the TF stays
        assert m.tf.n_components == 1 and m.tf.sigmas[0] == 0.05
        with pytest.raises(TypeError, match="GaussianMixture"):
            m.set_tf(vdtf.Box(0.2, 0.4), target=True)
        with pytest.raises(ValueError, match="3 numbers"):
            m.weights = (1.0, 2.0)
        m.region = (0, 0, 16, 32)
        parts = m.compute()
        assert parts["region"] > 0 and m.region_vh is not None
        np.testing.assert_allclose(m.region_vh.values, vdtf.reference.visibility_histogram(
            vol, m.tf, m.camera, bins=32, slices=24, region=(0, 0, 16, 32)).values)
        with pytest.raises(ValueError):
            m.region = (0, 0, 40, 5)
        assert m.region == (0, 0, 16, 32)
    finally:
        m.close()
        m.close()                                          # idempotent
    assert m.renderer is None


def test_backend_is_the_object_in_both_editors(vol):
    from vdtf.widgets import TransferFunction2DEditor

    ref = vdtf.ReferenceRenderer()
    tf2 = vdtf.GaussianMixture2D([[0.5, 0.5]], [[0.1, 0.4]], [0.5])
    with TransferFunction2DEditor(vol, tf=tf2, renderer=ref, bins=(16, 8), slices=8,
                                  size=(16, 16)) as ed2:
        assert ed2.backend is ed2.renderer is ref
        assert ed2.backend_description == ref.description == "reference (numpy)"
        assert "(reference (numpy))" in ed2.status.value
        assert "backend='reference (numpy)'" in repr(ed2)
    ed = TransferFunctionEditor(vol, tf=tf0(), renderer="reference", **KW)
    assert isinstance(ed.backend, vdtf.ReferenceRenderer)
    assert "backend='reference (numpy)'" in repr(ed)
    ed.close()
    # closed: no backend any more, the description stays for the record
    assert ed.backend is None and ed.backend_description == "reference (numpy)"
