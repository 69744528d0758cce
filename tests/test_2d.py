"""2D visibility histograms and transfer functions over value × gradient magnitude (TVCG 2011).

Expected values come from analytic cases (a linear ramp, a bell at its mean), invariants (the
2D VH sums to the image's alpha; under a 1D transfer function its marginal is the 1D VH), the
float64 reference (the GPU's oracle) and central differences (every analytic derivative).
"""

import numpy as np
import pytest

import vdtf
from vdtf import energy
from vdtf import reference as ref
from vdtf.histogram2d import VisibilityHistogram2D
from vdtf.transfer2d import GaussianMixture2D, opacity_table_2d, table_2d
from vdtf.validation import MAX_GRADIENT_BINS, check_bins_2d

BINS = (16, 8)
KW = dict(bins=BINS, slices=24)
# the energy and the optimizer run on the float64 reference unless a test names the GPU
REF = dict(KW, renderer="reference")


def _volume(shape=(12, 13, 14), spacing=(1.0, 0.8, 1.2), seed=0):
    z, y, x = np.mgrid[0:shape[0], 0:shape[1], 0:shape[2]]
    rng = np.random.default_rng(seed)
    data = np.sin(x / 3.0) + np.cos(y / 4.0) + 0.5 * np.sin(z / 2.5) + 0.2 * rng.random(shape)
    return vdtf.Volume(data.astype(np.float32), spacing=spacing)


VOL = _volume()
CAM = vdtf.Camera.orbit(30, 20, size=(16, 16))
TF2 = GaussianMixture2D([[0.45, 0.3], [0.7, 0.7]], [[0.12, 0.2], [0.15, 0.15]], [0.5, 0.6])
TF1 = vdtf.GaussianMixture([0.4, 0.7], [0.1, 0.12], [0.5, 0.6])


# ---------------------------------------------------------------------- gradient magnitude
def test_gradient_magnitude_is_central_differences_in_world_units():
    vol = VOL
    v = vol.data.astype(np.float64)
    sx, sy, sz = vol.spacing
    gx = (v[1:-1, 1:-1, 2:] - v[1:-1, 1:-1, :-2]) / (2 * sx)
    gy = (v[1:-1, 2:, 1:-1] - v[1:-1, :-2, 1:-1]) / (2 * sy)
    gz = (v[2:, 1:-1, 1:-1] - v[:-2, 1:-1, 1:-1]) / (2 * sz)
    expected = np.sqrt(gx ** 2 + gy ** 2 + gz ** 2)
    np.testing.assert_allclose(vol.gradient_magnitude[1:-1, 1:-1, 1:-1], expected, rtol=1e-12)


def test_gradient_magnitude_follows_spacing_and_is_cached():
    ramp = np.broadcast_to(np.arange(6.0), (4, 5, 6)).copy()   # v = x index
    a = vdtf.Volume(ramp, spacing=(1, 1, 1))
    b = vdtf.Volume(ramp, spacing=(2, 1, 1))
    assert np.allclose(a.gradient_magnitude, 1.0) and np.allclose(b.gradient_magnitude, 0.5)
    assert a.gradient_magnitude is a.gradient_magnitude        # computed once
    a.spacing = (4, 1, 1)
    assert np.allclose(a.gradient_magnitude, 0.25)              # recomputed for a new spacing


def test_gradient_range_default_setter_and_nan():
    vol = _volume()
    assert vol.gradient_range == (0.0, float(vol.gradient_magnitude.max()))
    top = float(np.percentile(vol.gradient_magnitude, 99))
    vol.gradient_range = (0, top)
    assert vol.gradient_range == (0.0, top)
    assert vol.normalize_gradient().max() == 1.0
    vol.gradient_range = None
    assert vol.gradient_range[1] == float(vol.gradient_magnitude.max())
    with pytest.raises(ValueError, match="gradient_range"):
        vol.gradient_range = (1, 0)
    const = vdtf.Volume(np.ones((3, 3, 3)))
    assert const.gradient_range == (0.0, 1.0)
    d = np.ones((4, 4, 4))
    d[0, 0, 0] = np.nan
    assert np.isfinite(vdtf.Volume(d).gradient_magnitude).all()


# ---------------------------------------------------------------------- transfer function
def test_mixture_2d_values_jacobian_and_json():
    tf = TF2
    a = tf.opacity(BINS)
    assert a.shape == BINS and a.min() >= 0 and a.max() <= 1
    assert tf.opacity(np.array([[0.45, 0.3]]))[0] == pytest.approx(
        0.5 + 0.6 * np.exp(-0.5 * ((0.25 / 0.15) ** 2 + (0.4 / 0.15) ** 2)))
    jac = tf.jacobian(BINS)
    assert jac.shape == BINS + (10,)
    h = 1e-6
    for i in range(tf.n_params):
        e = np.zeros(tf.n_params)
        e[i] = h
        fd = (tf.with_params(tf.params + e).opacity(BINS)
              - tf.with_params(tf.params - e).opacity(BINS)) / (2 * h)
        np.testing.assert_allclose(jac[..., i], fd, atol=1e-8)
    coloured = GaussianMixture2D(tf.means, tf.sigmas, tf.amplitudes, colormap="bone")
    back = GaussianMixture2D.from_json(coloured.to_json())
    assert back == coloured and back.colormap == "bone"
    assert back.params.tolist() == coloured.params.tolist()
    c = coloured.colors(BINS)
    assert c.shape == BINS + (3,) and np.array_equal(c[:, 0], c[:, -1])
    assert tf.param_names[:5] == ["mean[0].value", "mean[0].gradient", "sigma[0].value",
                                  "sigma[0].gradient", "amplitude[0]"]


def test_mixture_2d_bad_input():
    with pytest.raises(ValueError, match="sigmas"):
        GaussianMixture2D([[0.5, 0.5]], [[0.1, 0.0]], [0.5])
    with pytest.raises(ValueError, match="same number"):
        GaussianMixture2D([[0.5, 0.5]], [[0.1, 0.1]], [0.5, 0.2])
    with pytest.raises(ValueError, match="amplitudes"):
        GaussianMixture2D([[0.5, 0.5]], [[0.1, 0.1]], [1.5])
    with pytest.raises(ValueError, match=r"theta\[2\] \(sigma\[0\].value\)"):
        TF2.with_params(np.r_[0.5, 0.5, -0.1, 0.1, 0.5, TF2.params[5:]])


def test_1d_transfer_function_broadcasts_along_the_gradient_axis():
    t = opacity_table_2d(TF1, BINS)
    assert t.shape == BINS
    for c in range(BINS[1]):
        np.testing.assert_array_equal(t[:, c], TF1.opacity(BINS[0]))
    np.testing.assert_array_equal(table_2d(np.arange(16.0), BINS, "importance")[:, 3],
                                  np.arange(16.0))


def test_bins_2d_checks_name_the_argument():
    assert check_bins_2d([256, 64]) == (256, 64)
    with pytest.raises(TypeError, match="bins must be a pair"):
        check_bins_2d(256)
    with pytest.raises(ValueError, match="bins must be a pair"):
        check_bins_2d((256,))
    with pytest.raises(ValueError, match=r"bins\[1\] \(gradient bins Ng\)"):
        check_bins_2d((16, MAX_GRADIENT_BINS + 1))
    with pytest.raises(ValueError, match="at most Nv·Ng"):
        check_bins_2d((4096, 64))
    with pytest.raises(TypeError, match=r"bins\[0\]"):
        check_bins_2d((2.5, 4))
    with pytest.raises(TypeError, match="bins must be a pair"):
        ref.visibility_histogram_2d(VOL, TF2, CAM, bins=16)


def test_a_2d_transfer_function_where_only_1d_is_taken():
    with pytest.raises(TypeError, match="tf is a 2D transfer function"):
        ref.visibility_histogram(VOL, TF2, CAM, bins=16, slices=8)
    with pytest.raises(TypeError, match="importance is a 2D transfer function"):
        ref.visibility_gradient(VOL, TF1, CAM, TF2, bins=16, slices=8)
    with pytest.raises(TypeError, match="bins must be a pair"):
        energy.evaluate(VOL, TF2, CAM, bins=16, slices=8)


# ---------------------------------------------------------------------- reference
@pytest.mark.parametrize("interpolation", ["linear", "nearest"])
def test_2d_vh_sums_to_the_image_alpha(interpolation):
    vh = ref.visibility_histogram_2d(VOL, TF2, CAM, interpolation=interpolation, **KW)
    img = ref.render_2d(VOL, TF2, CAM, interpolation=interpolation, min_transmittance=0, **KW)
    assert isinstance(vh, VisibilityHistogram2D) and vh.values.shape == BINS
    assert vh.total > 1.0
    assert vh.total == pytest.approx(img[..., 3].sum(), rel=1e-12)


@pytest.mark.parametrize("interpolation", ["linear", "nearest"])
def test_marginal_under_a_1d_tf_is_the_1d_vh(interpolation):
    vh2 = ref.visibility_histogram_2d(VOL, TF1, CAM, interpolation=interpolation, **KW)
    vh1 = ref.visibility_histogram(VOL, TF1, CAM, bins=BINS[0], slices=24,
                                   interpolation=interpolation)
    m = vh2.marginal()
    assert isinstance(m, vdtf.VisibilityHistogram)
    assert np.abs(m.values - vh1.values).sum() <= 1e-5 * vh1.total
    assert vh2.marginal("gradient").sum() == pytest.approx(vh1.total)


def test_histogram_2d_object(tmp_path):
    vh = ref.visibility_histogram_2d(VOL, TF2, CAM, **KW)
    ve, ge = vh.edges
    assert ve[0] == VOL.value_range[0] and ge[-1] == VOL.gradient_range[1]
    assert vh.normalized().sum() == pytest.approx(1.0)
    assert vh.info["bins"] == BINS
    path = tmp_path / "vh2.csv"
    vh.to_csv(path)
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    assert table.shape == (BINS[0] * BINS[1], 6)
    np.testing.assert_allclose(table[:, 4].reshape(BINS), vh.values, rtol=1e-9)
    assert vh.component_shares().sum() == pytest.approx(1.0)
    with vdtf.ReferenceRenderer() as rr:
        same = rr.visibility_histogram_2d(VOL, TF2, CAM, **KW)
    np.testing.assert_array_equal(same.values, vh.values)


# ---------------------------------------------------------------------- one histogram base
def _histograms():
    from vdtf.histogram import VisibilityHistogram

    tf1 = vdtf.GaussianMixture([0.25, 0.75], [0.05, 0.05], [0.5, 0.5])
    tf2 = GaussianMixture2D([[0.25, 0.5], [0.75, 0.5]], [[0.05, 0.3], [0.05, 0.3]], [0.5, 0.5])
    h1 = VisibilityHistogram(np.array([3.0, 0.0, 0.0, 1.0]), (0, 2), tf=tf1, info={"n": 1},
                             method="scatter")
    h2 = VisibilityHistogram2D(np.array([[1.0, 2.0], [0.0, 0.0], [0.0, 0.0], [0.5, 0.5]]),
                               (0, 2), (0, 3), tf=tf2, info={"n": 2}, method="compute")
    return h1, h2


def test_both_histograms_share_the_base_contract():
    from vdtf.histogram import HistogramBase, VisibilityHistogram

    h1, h2 = _histograms()
    assert isinstance(h1, HistogramBase) and isinstance(h2, HistogramBase)
    assert not isinstance(h2, VisibilityHistogram) and not isinstance(h1, VisibilityHistogram2D)
    assert (h1.ndim, h2.ndim) == (1, 2)
    assert (h1.bins, h2.bins, h1.shape, h2.shape) == (4, (4, 2), (4,), (4, 2))
    assert (h1.method, h2.method, h1.info, h2.info) == ("scatter", "compute", {"n": 1}, {"n": 2})
    for h in (h1, h2):
        assert h.total == 4.0 and not h.values.flags.writeable
        np.testing.assert_array_equal(h.normalized(), h.values / 4.0)
        np.testing.assert_array_equal(h.value_edges, [0.0, 0.5, 1.0, 1.5, 2.0])
        shares = h.component_shares()
        assert shares.shape == (2,) and shares.sum() == pytest.approx(1.0)
        np.testing.assert_allclose(shares, [0.75, 0.25], atol=1e-9)
        with pytest.raises(ValueError, match=r"component_shares needs the transfer function"):
            type(h)(h.values, *([h.value_range] if h.ndim == 1 else
                                [h.value_range, h.gradient_range])).component_shares()
    # edges: an array in 1D, a (value, gradient) pair in 2D
    np.testing.assert_array_equal(h1.edges, h1.value_edges)
    ve, ge = h2.edges
    np.testing.assert_array_equal(ve, h2.value_edges)
    np.testing.assert_array_equal(ge, [0.0, 1.5, 3.0])
    # zero visibility normalizes to zeros in both
    for h in (vdtf.VisibilityHistogram(np.zeros(4), (0, 1)),
              VisibilityHistogram2D(np.zeros((4, 2)), (0, 1), (0, 1))):
        assert h.total == 0.0 and not h.normalized().any()


def test_both_histograms_export_through_the_base(tmp_path):
    h1, h2 = _histograms()
    d1, d2 = h1.to_dict(), h2.to_dict()
    assert list(d1) == ["method", "value_range", "edges", "values", "normalized", "total"]
    assert list(d2) == ["method", "value_range", "gradient_range", "value_edges",
                        "gradient_edges", "values", "normalized", "total"]
    assert d2["gradient_edges"] == [0.0, 1.5, 3.0] and d2["values"][0] == [1.0, 2.0]
    assert d1["normalized"] == h1.normalized().tolist()
    assert d2["normalized"] == h2.normalized().tolist() and d2["total"] == 4.0
    h1.to_csv(tmp_path / "h1.csv")
    h2.to_csv(tmp_path / "h2.csv")
    lines1 = (tmp_path / "h1.csv").read_text().splitlines()
    lines2 = (tmp_path / "h2.csv").read_text().splitlines()
    assert lines1[0] == "lo,hi,visibility,normalized" and lines1[1] == "0,0.5,3,0.75"
    assert lines2[0] == "value_lo,value_hi,gradient_lo,gradient_hi,visibility,normalized"
    assert lines2[1:3] == ["0,0.5,0,1.5,1,0.25", "0,0.5,1.5,3,2,0.5"]
    assert len(lines1) == 5 and len(lines2) == 9
    assert repr(h1) == ("VisibilityHistogram(bins=4, total=4, method='scatter', "
                        "value_range=(0.0, 2.0))")
    assert repr(h2) == ("VisibilityHistogram2D(bins=(4, 2), total=4, method='compute', "
                        "value_range=(0.0, 2.0), gradient_range=(0.0, 3.0))")


def test_both_histograms_plot_through_the_base():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h1, h2 = _histograms()
    for h in (h1, h2):
        out = h.plot(data_histogram=False)
        assert out is not None
    plt.close("all")


def test_adjoint_2d_against_central_differences():
    rng = np.random.default_rng(1)
    table = np.clip(TF2.opacity(BINS), 0.02, 0.9)
    imp = rng.random(BINS)
    vg = ref.visibility_gradient_2d(VOL, table, CAM, imp, **KW)
    h = 1e-6
    hist = vg.histogram.values
    bins = [tuple(i) for i in np.argwhere(hist > 0.01 * hist.max())[:6]]
    assert len(bins) >= 4
    for b in bins:
        up, dn = table.copy(), table.copy()
        up[b] += h
        dn[b] -= h
        fd = (ref.visibility_gradient_2d(VOL, up, CAM, imp, **KW).value
              - ref.visibility_gradient_2d(VOL, dn, CAM, imp, **KW).value) / (2 * h)
        assert vg.grad_opacity[b] == pytest.approx(fd, rel=1e-5, abs=1e-9)


# ---------------------------------------------------------------------- design in 2D
@pytest.mark.parametrize("extra", [{}, {"visibility_target": [0.3, 0.7]},
                                   {"importance": np.linspace(0, 1, 128).reshape(BINS)}])
def test_energy_2d_adjoint_matches_finite_differences(extra):
    target = GaussianMixture2D([[0.4, 0.35], [0.7, 0.6]], [[0.12, 0.2], [0.2, 0.15]],
                               [0.4, 0.7])
    ea = energy.evaluate(VOL, TF2, CAM, target=target, **REF, **extra)
    ef = energy.evaluate(VOL, TF2, CAM, target=target, gradient="fd", **REF, **extra)
    assert ea.total == pytest.approx(ef.total, rel=1e-12)
    assert ea.terms["S"] > 0 and ea.opacity.shape == BINS and ea.target.shape == BINS
    assert ea.grad.shape == (10,)
    np.testing.assert_allclose(ea.grad, ef.grad, rtol=1e-5, atol=1e-5 * np.abs(ef.grad).max())
    assert ea.shares.sum() == pytest.approx(1.0)


def test_energy_with_a_1d_tf_over_2d_bins_equals_1d():
    e2 = energy.evaluate(VOL, TF1, CAM, visibility_target=[0.5, 0.5], **REF)
    e1 = energy.evaluate(VOL, TF1, CAM, visibility_target=[0.5, 0.5], bins=BINS[0], slices=24,
                        renderer="reference")
    assert e2.total == pytest.approx(e1.total, rel=1e-9)
    np.testing.assert_allclose(e2.grad, e1.grad, rtol=1e-7, atol=1e-12)


def test_optimize_2d_towards_visibility_target():
    start = energy.evaluate(VOL, TF2, CAM, visibility_target=[0.3, 0.7], **REF)
    res = vdtf.optimize(VOL, TF2, CAM, visibility_target=[0.3, 0.7], options={"maxiter": 6},
                        **REF)
    assert isinstance(res.tf, GaussianMixture2D)
    assert res.fun < start.total
    assert abs(res.shares[0] - 0.3) < abs(start.shares[0] - 0.3)


# ---------------------------------------------------------------------- GPU
@pytest.mark.parametrize("interpolation,tol", [("nearest", 1e-4), ("linear", 1e-3)])
@pytest.mark.parametrize("method", ["compute", "scatter"])
def test_gpu_2d_vh_matches_the_reference(renderer, interpolation, tol, method):
    want = ref.visibility_histogram_2d(VOL, TF2, CAM, interpolation=interpolation, **KW)
    got = renderer.visibility_histogram_2d(VOL, TF2, CAM, interpolation=interpolation,
                                           method=method, **KW)
    assert isinstance(got, VisibilityHistogram2D) and got.method == method
    assert np.abs(got.values - want.values).sum() / want.total <= tol


@pytest.mark.parametrize("dtype", [np.uint8, np.int16, np.float64])
@pytest.mark.parametrize("interpolation,tol", [("nearest", 1e-4), ("linear", 1e-3)])
def test_gpu_2d_vh_matches_the_reference_for_every_upload(renderer, dtype, interpolation, tol):
    # 8- and 16-bit data go packed (RG16UI), float64 rebased (RG32F); integer values and
    # g' = q/65535 sit exactly on bin edges, where nearest interpolation must agree
    data = VOL.data.astype(np.float64)
    data = (data - data.min()) / (data.max() - data.min())
    data = np.round(data * 200 - (100 if dtype == np.int16 else 0)).astype(dtype)
    vol = vdtf.Volume(data, spacing=(1.0, 0.8, 1.2))
    want = ref.visibility_histogram_2d(vol, TF2, CAM, interpolation=interpolation, **KW)
    got = renderer.visibility_histogram_2d(vol, TF2, CAM, interpolation=interpolation,
                                           method="compute", **KW)
    assert want.total > 1.0
    assert np.abs(got.values - want.values).sum() / want.total <= tol


def test_gradient_is_stored_in_16_bits():
    g = VOL.normalize_gradient()
    q = g * vdtf.volume.GRADIENT_LEVELS
    assert np.array_equal(q, np.round(q)) and g.max() == 1.0


def test_gpu_2d_marginal_gradient_and_render(renderer):
    vh2 = renderer.visibility_histogram_2d(VOL, TF1, CAM, method="compute", **KW)
    vh1 = renderer.visibility_histogram(VOL, TF1, CAM, bins=BINS[0], slices=24,
                                        method="compute")
    assert np.abs(vh2.marginal().values - vh1.values).sum() <= 1e-5 * vh1.total
    imp = np.linspace(0, 1, 128).reshape(BINS)
    a = ref.visibility_gradient_2d(VOL, TF2, CAM, imp, **KW)
    b = renderer.visibility_gradient_2d(VOL, TF2, CAM, imp, **KW)
    assert b.grad_opacity.shape == BINS
    assert np.abs(a.grad_opacity - b.grad_opacity).sum() <= 1e-4 * np.abs(a.grad_opacity).sum()
    img_ref = ref.render_2d(VOL, TF2, CAM, **KW)
    img = renderer.render_2d(VOL, TF2, CAM, **KW)
    assert np.abs(img - img_ref).max() < 1e-4


def test_gpu_gradient_texture_only_for_2d(renderer):
    vol = _volume(seed=3)
    renderer.visibility_histogram(vol, TF1, CAM, bins=16, slices=8, method="compute")
    assert renderer.textures.gradmag is None and renderer.textures.gradient is None
    renderer.visibility_histogram_2d(vol, TF2, CAM, bins=BINS, slices=8, method="compute")
    assert renderer.textures.gradmag is not None and renderer.textures.gradient is None


def test_gpu_2d_bad_input(renderer):
    with pytest.raises(TypeError, match="bins must be a pair"):
        renderer.visibility_histogram_2d(VOL, TF2, CAM, bins=16)
    with pytest.raises(ValueError, match="Ng"):
        renderer.visibility_histogram_2d(VOL, TF2, CAM, bins=(16, 4096))
    with pytest.raises(ValueError, match="method"):
        renderer.visibility_histogram_2d(VOL, TF2, CAM, bins=BINS, method="gather")
    with pytest.raises(TypeError, match="tf is a 2D transfer function"):
        renderer.visibility_histogram(VOL, TF2, CAM, bins=16)


# ---------------------------------------------------------------------- command line, example
def test_cli_bins_2d(tmp_path, capsys):
    from vdtf import cli

    tf_path = tmp_path / "tf2.json"
    TF2.save(tf_path)
    out = tmp_path / "vh.csv"
    rc = cli.main(["histogram", "tooth", "--bins", "16x8", "--size", "16", "--slices", "16",
                   "--tf", str(tf_path), "--renderer", "reference", "--output", str(out)])
    assert rc == 0, capsys.readouterr().err
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    assert table.shape == (128, 6) and table[:, 5].sum() == pytest.approx(1.0)
    assert cli.main(["bench", "--bins", "16x8"]) == 2
    assert "2D bins" in capsys.readouterr().err
    assert cli.main(["histogram", "tooth", "--bins", "16x4096", "--output", str(out)]) == 2
    assert "Ng" in capsys.readouterr().err


def test_example_fig_2d_boundary_runs(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "examples" / "fig_2d_boundary.py"
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONWARNINGS="error::RuntimeWarning")
    proc = subprocess.run([sys.executable, str(script), "--size", "32", "--slices", "24",
                           "--bins", "32", "--gradient-bins", "16", "--volume-size", "32",
                           "--output", str(tmp_path)], capture_output=True, text=True,
                          timeout=180, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert (tmp_path / "fig_2d_boundary.png").stat().st_size > 1000
    # the point of the example: 2D puts the opacity on B's surface, 1D cannot
    lines = {ln.split("  ")[0]: ln for ln in proc.stdout.splitlines() if "over B" in ln}
    share = {k: float(v.split("over B")[1].split("%")[0]) for k, v in lines.items()}
    assert share["2D: value 0.5, high gradient"] > 90.0
    assert share["1D: value 0.5"] < 70.0


# ---------------------------------------------------------------------- interop
def test_vtk_2d_transfer_function_round_trip():
    from vtkmodules.vtkRenderingCore import vtkVolumeProperty

    from vdtf import interop

    prop = interop.to_vtk_volume_property_2d(TF2, VOL, bins=BINS)
    assert prop.GetTransferFunctionMode() == vtkVolumeProperty.TF_2D
    img = prop.GetTransferFunction2D(0)
    assert img.GetDimensions() == (BINS[0], BINS[1], 1)
    assert img.GetOrigin()[1] == pytest.approx(VOL.gradient_range[1] / (2 * BINS[1]))
    opacity, colors = interop.from_vtk_2d(prop)
    np.testing.assert_allclose(opacity, TF2.opacity(BINS), atol=1e-7)    # float32 image
    assert colors.shape == BINS + (3,)
    # the table drives the renderer as the transfer function itself does
    a = ref.visibility_histogram_2d(VOL, opacity, CAM, **KW)
    b = ref.visibility_histogram_2d(VOL, TF2, CAM, **KW)
    assert np.abs(a.values - b.values).sum() <= 1e-5 * b.total
    with pytest.raises(TypeError, match="tf must be"):
        interop.to_vtk_2d("not a tf", VOL)


def test_paraview_2d_state_round_trip():
    import json

    from vdtf import interop

    state = interop.to_paraview_2d(TF2, VOL)
    boxes = state["TransferFunction2D"]["Boxes"]
    assert len(boxes) == 2 * interop.PARAVIEW_BOX_SIZE and state["UseGradientForTransfer2D"] == 1
    lo, hi = VOL.value_range
    assert boxes[0] == pytest.approx(lo + (hi - lo) * (0.45 - 2 * 0.12))
    back = interop.from_paraview_2d(json.loads(json.dumps(state)))
    np.testing.assert_allclose(back.params, TF2.params, atol=1e-12)
    with pytest.raises(ValueError, match="8 numbers each"):
        interop.from_paraview_2d([1.0, 2.0, 3.0], VOL)


def test_vh2d_cost_benchmark_runs(tmp_path, gl_context):
    import csv
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "vh2d.csv"
    proc = subprocess.run([sys.executable, str(root / "benchmarks" / "vh2d_cost.py"), "--size",
                           "24", "--slices", "16", "--bins", "32", "--gradient-bins", "8",
                           "--repeats", "1", "--volume-size", "24", "--output", str(out)],
                          capture_output=True, text=True, timeout=300, cwd=root)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["method"] for r in rows} == {"compute", "scatter"}
    assert all(float(r["ratio_median"]) > 0 for r in rows)


# ---------------------------------------------------------------------- the 2D editor
def test_2d_editor_sliders_feedback_and_optimize(renderer):
    pytest.importorskip("ipywidgets")
    from vdtf.widgets import TransferFunction2DEditor

    with TransferFunction2DEditor(VOL, camera=CAM, tf=TF2, renderer=renderer, bins=BINS,
                                  slices=24, size=(16, 16)) as ed:
        first = ed.vh.total
        want = ref.visibility_histogram_2d(VOL, TF2, CAM, **KW)
        assert abs(first - want.total) <= 1e-4 * want.total
        ed.sliders[1]["amplitude"].value = 0.1           # a slider moves the bell ...
        assert ed.tf.amplitudes[1] == pytest.approx(0.1)
        assert ed.vh.total < first                        # ... and the feedback follows
        ed.sliders[0]["width_gradient"].value = -1.0      # log10 σ
        assert ed.tf.sigmas[0, 1] == pytest.approx(0.1)
        for s, t in zip(ed.target_sliders, (0.2, 0.8)):
            s.value = t
        ed.use_targets.value = True
        ed.maxiter.value = 4
        before = abs(ed.shares[0] - 0.2)
        res = ed.optimize()
        assert isinstance(res.tf, vdtf.GaussianMixture2D) and ed.tf == res.tf
        assert abs(ed.shares[0] - 0.2) < before
        assert ed.sliders[1]["amplitude"].value == pytest.approx(res.tf.amplitudes[1], abs=1e-3)
        with pytest.raises(TypeError, match="GaussianMixture2D"):
            ed.tf = TF1
    with pytest.raises(TypeError, match="GaussianMixture2D"):
        TransferFunction2DEditor(VOL, tf=TF1, renderer="reference")


def test_2d_refuses_preintegration_clearly():
    with pytest.raises(ValueError, match="not available for 2D bins"):
        energy.evaluate(VOL, TF2, CAM, integration="preintegrated", **REF)


def test_gpu_2d_on_a_downsampled_upload(gl_context):
    from vdtf.gl.textures import DownsampledWarning, downsample

    vol = vdtf.datasets.noise((30, 21, 25), seed=1, smoothness=2.0)
    cam = vdtf.Camera.orbit(30, 20, size=(16, 16))
    # 7600 bytes: f = 3 (2520 bytes of data, f = 2 would take 8580) and the 5040 bytes of its
    # value and gradient texture beside it
    with vdtf.Renderer(memory_budget=7600, on_large="downsample") as r:
        with pytest.warns(DownsampledWarning):
            got = r.visibility_histogram_2d(vol, TF2, cam, bins=BINS, slices=16,
                                            method="compute")
    # the downsampled grid, its gradient normalized on the volume's own gradient axis
    sub = downsample(vol, 3)
    sub.gradient_range = vol.gradient_range
    want = ref.visibility_histogram_2d(sub, TF2, cam.resolve(vol), bins=BINS, slices=16,
                                       opacity_unit=float(np.min(vol.spacing)))
    assert got.gradient_range == vol.gradient_range
    assert np.abs(got.values - want.values).sum() <= 1e-3 * want.total


def test_2d_texture_beyond_the_budget_names_it(gl_context):
    # a float32 volume's 2D texture takes 8 bytes a voxel beside its 4: both count against
    # the memory budget, as the shading gradient does
    vol = vdtf.datasets.shells(16)                  # 16 KiB of data, 32 KiB of 2D texture
    cam = vdtf.Camera.orbit(size=(8, 8))
    with vdtf.Renderer(context=gl_context, memory_budget=48 * 2**10 - 1, on_large="error") as r:
        r.render(vol, vdtf.GaussianMixture([0.5], [0.1], [0.5]), cam, bins=16, slices=8)
        with pytest.raises(ValueError, match=r"2D transfer function needs a value and gradient "
                                             r"texture of 32,768 bytes.*budget of 49,151 "
                                             r"bytes.*memory_budget"):
            r.visibility_histogram_2d(vol, TF2, cam, bins=(16, 8), slices=8, method="compute")
    with vdtf.Renderer(context=gl_context, memory_budget=48 * 2**10) as r:   # exactly: fits
        vh = r.visibility_histogram_2d(vol, TF2, cam, bins=(16, 8), slices=8, method="compute")
        assert vh.total > 0 and r.textures.nbytes == 48 * 2**10
