"""The vdtf command line: each command on tiny inputs, outputs checked against the library, and
errors reported as one line with the documented exit status."""

import json
import subprocess
import sys
import time

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.image import imread  # noqa: E402

import vdtf  # noqa: E402
from vdtf import cli, plot  # noqa: E402

TINY = ["--size", "24", "--slices", "16", "--bins", "32", "--renderer", "reference"]


def run(capsys, *argv):
    status = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def assert_one_line_error(err, *words):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("vdtf: error: "), err
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], (w, lines[0])


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A small .npy volume and a transfer-function file."""
    d = tmp_path_factory.mktemp("in")
    data = np.zeros((10, 12, 14), np.float32)
    data[2:8, 3:9, 2:12] = 0.5
    data[4:6, 5:7, 5:9] = 1.0
    np.save(d / "vol.npy", data)
    tf = vdtf.GaussianMixture([0.5, 1.0], [0.08, 0.08], [0.3, 0.8])
    tf.save(d / "tf.json")
    return d, vdtf.Volume(data), tf


# ------------------------------------------------------------------------ help
def test_help_is_there_for_everyone(capsys):
    status, out, _ = run(capsys, "--help")
    assert status == 0
    for word in ("render", "histogram", "optimize", "demo", "bench", "examples:", "tooth"):
        assert word in out
    for cmd in ("render", "histogram", "optimize", "demo", "bench"):
        status, out, _ = run(capsys, cmd, "--help")
        assert status == 0 and "example" in out and "--size" in out


def test_no_command_prints_help(capsys):
    status, out, _ = run(capsys)
    assert status == 2 and "COMMAND" in out


def test_python_dash_m_runs_the_cli():
    proc = subprocess.run([sys.executable, "-m", "vdtf", "--version"], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == f"vdtf {vdtf.__version__}"


# ------------------------------------------------------------------------ commands
def test_render_matches_the_reference(capsys, small, tmp_path):
    d, vol, tf = small
    out = tmp_path / "img.png"
    status, stdout, _ = run(capsys, "render", d / "vol.npy", "--tf", d / "tf.json", *TINY,
                            "--azimuth", 40, "--elevation", 10, "--background", "white",
                            "--output", out)
    assert status == 0 and f"wrote {out}" in stdout
    cam = vdtf.Camera.orbit(40, 10, size=(24, 24))
    ref = vdtf.reference.render(vol, tf, cam, slices=16, bins=32)
    expected = np.round(plot.composite(ref, "white") * 255) / 255
    np.testing.assert_allclose(imread(out)[..., :3], expected, atol=1e-6)


def test_render_builtin_with_default_tf(capsys, tmp_path):
    status, _, _ = run(capsys, "render", "neghip", *TINY, "--projection", "orthographic",
                       "--size", "20x12", "--output", tmp_path / "n.png")
    assert status == 0
    assert imread(tmp_path / "n.png").shape[:2] == (12, 20)


def test_raw_needs_shape_and_dtype(capsys, tmp_path):
    raw = tmp_path / "v.raw"
    np.arange(4 * 5 * 6, dtype=np.uint8).tofile(raw)
    status, _, err = run(capsys, "render", raw, *TINY, "--output", tmp_path / "r.png")
    assert status == 2
    assert_one_line_error(err, "shape")
    status, _, err = run(capsys, "render", raw, "--shape", "4,5,6", "--dtype", "uint8", *TINY,
                         "--output", tmp_path / "r.png")
    assert status == 0, err
    status, _, err = run(capsys, "render", raw, "--shape", "4,5,6", "--dtype", "uint9", *TINY,
                         "--output", tmp_path / "r.png")
    assert status == 2
    assert_one_line_error(err, "--dtype")


@pytest.mark.parametrize("suffix", [".csv", ".json"])
def test_histogram_writes_the_vh(capsys, small, tmp_path, suffix):
    d, vol, tf = small
    out = tmp_path / f"vh{suffix}"
    status, stdout, _ = run(capsys, "histogram", d / "vol.npy", "--tf", d / "tf.json", *TINY,
                            "--output", out, "--plot", tmp_path / "vh.png")
    assert status == 0 and "share of the visibility" in stdout
    ref = vdtf.reference.visibility_histogram(vol, tf, vdtf.Camera.orbit(30, 20, size=(24, 24)),
                                              bins=32, slices=16)
    if suffix == ".csv":
        table = np.loadtxt(out, delimiter=",", skiprows=1)
        np.testing.assert_allclose(table[:, 2], ref.values, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(table[:, 0], ref.edges[:-1], rtol=1e-9)
    else:
        doc = json.loads(out.read_text())
        np.testing.assert_allclose(doc["values"], ref.values)
    assert imread(tmp_path / "vh.png").shape[2] in (3, 4)


def test_optimize_writes_a_fitted_tf(capsys, small, tmp_path):
    d, vol, tf = small
    out = tmp_path / "opt.json"
    status, stdout, _ = run(capsys, "optimize", d / "vol.npy", "--tf", d / "tf.json", *TINY,
                            "--weights", "0.5,0.5,1", "--maxiter", 2, "--output", out,
                            "--image", tmp_path / "after.png", "--plot", tmp_path / "plot.png")
    assert status == 0, stdout
    fitted = vdtf.TransferFunction.load(out)
    assert isinstance(fitted, vdtf.GaussianMixture) and fitted.n_components == 2
    cam = vdtf.Camera.orbit(30, 20, size=(24, 24))
    res = vdtf.optimize(vol, tf, cam, weights=(0.5, 0.5, 1), options={"maxiter": 2}, bins=32,
                        renderer="reference",
                        slices=16)
    np.testing.assert_allclose(fitted.params, res.x, rtol=1e-9, atol=1e-12)
    assert "energy" in stdout and (tmp_path / "after.png").exists()
    assert (tmp_path / "plot.png").exists()


def test_optimize_amplitudes_only(capsys, small, tmp_path):
    d, _, tf = small
    status, stdout, err = run(capsys, "optimize", d / "vol.npy", "--tf", d / "tf.json", *TINY,
                              "--fit", "amplitudes", "--maxiter", 2, "--output",
                              tmp_path / "o.json")
    assert status == 0, err
    fitted = vdtf.TransferFunction.load(tmp_path / "o.json")
    # the paper's CG holds the means and widths exactly (a one-point domain, by projection)
    np.testing.assert_array_equal(fitted.means, tf.means)
    np.testing.assert_array_equal(fitted.sigmas, tf.sigmas)
    assert "cg" in stdout
    for method in ("sd", "L-BFGS-B"):
        status, _, err = run(capsys, "optimize", d / "vol.npy", "--tf", d / "tf.json", *TINY,
                             "--fit", "amplitudes", "--method", method, "--maxiter", 2,
                             "--output", tmp_path / "o.json")
        assert status == 0, err
        fitted = vdtf.TransferFunction.load(tmp_path / "o.json")
        np.testing.assert_array_equal(fitted.means, tf.means)


def test_optimize_to_a_visibility_target(capsys, tmp_path):
    d = tmp_path
    vol = np.zeros((12, 12, 12), np.float32)
    vol[3:9, 3:9, 3:9] = 1.0
    vol[5:7, 5:7, 5:7] = 2.0
    np.save(d / "vol.npy", vol)
    tf = vdtf.GaussianMixture([0.5, 1.0], [0.1, 0.1], [0.6, 0.6])
    tf.save(d / "tf.json")
    status, stdout, err = run(capsys, "optimize", d / "vol.npy", "--tf", d / "tf.json", *TINY,
                              "--visibility-target", "0.5,0.5", "--maxiter", 5, "--output",
                              d / "o.json")
    assert status == 0, err and "after" in stdout
    assert "deprecated" not in err
    new = vdtf.TransferFunction.load(d / "o.json")
    status, _, err = run(capsys, "optimize", d / "vol.npy", "--tf", d / "tf.json", *TINY,
                         "--visibility-target", "0.2,0.3,0.5", "--output", d / "o.json")
    assert status == 2
    assert_one_line_error(err, "2 shares")
    status, _, err = run(capsys, "optimize", d / "vol.npy", "--tf", d / "tf.json", *TINY,
                         "--visibility-target", "0,-1", "--output", d / "o.json")
    assert status == 2 and "--visibility-target" in err
    # the old spelling still works, the same run, with a note that says what to use
    status, _, err = run(capsys, "optimize", d / "vol.npy", "--tf", d / "tf.json", *TINY,
                         "--target", "0.5,0.5", "--maxiter", 5, "--output", d / "old.json")
    assert status == 0 and "--target is deprecated, use --visibility-target" in err
    assert vdtf.TransferFunction.load(d / "old.json") == new


def test_demo_writes_everything(capsys, tmp_path):
    status, stdout, err = run(capsys, "demo", "--output", tmp_path / "demo", *TINY,
                              "--maxiter", 2)
    assert status == 0, err
    names = {p.name for p in (tmp_path / "demo").iterdir()}
    assert {"before.png", "after.png", "vh_before.png", "vh_after.png", "convergence.png",
            "tf_before.json", "tf_after.json", "vh_before.csv", "vh_after.csv",
            "summary.json"} <= names
    summary = json.loads((tmp_path / "demo" / "summary.json").read_text())
    assert summary["volume"]["name"] == "tooth" and summary["fit"] == "amplitudes"
    assert summary["energy_after"] <= summary["energy_before"]
    assert "vdtf demo: tooth" in stdout and "before:" in stdout and "after:" in stdout


def test_bench_reference_only(capsys):
    status, stdout, _ = run(capsys, "bench", "--renderer", "reference", "--size", 12,
                            "--slices", 8, "--bins", 16, "--volume", "neghip")
    assert status == 0
    assert "histogram  reference" in stdout and "Msamples/s" in stdout


# ------------------------------------------------------------------------ errors
@pytest.mark.parametrize("argv, words", [
    (["render", "no_such_volume.vti", "--output", "x.png"], ["no_such_volume.vti"]),
    (["render", "tooth", "--output", "x.jpg"], ["--output", ".png"]),
    (["render", "tooth", "--tf", "missing.json", "--output", "x.png"], ["missing.json"]),
    (["render", "tooth", "--size", "0", "--output", "x.png"], ["--size"]),
    (["render", "tooth", "--colormap", "viridiss", "--output", "x.png"], ["viridiss"]),
    (["render", "tooth", "--background", "nocolour", "--output", "x.png"], ["background"]),
    (["optimize", "tooth", "--weights", "1,2", "--output", "x.json"], ["--weights"]),
    (["optimize", "tooth", "--weights", "0,0,0", "--output", "x.json"], ["--weights"]),
    (["histogram", "tooth", "--output", "x.txt"], [".csv", ".json"]),
    (["render", "tooth"], ["--output"]),
    (["frobnicate"], ["frobnicate"]),
])
def test_bad_input_is_one_line_and_exit_2(capsys, tmp_path, monkeypatch, argv, words):
    monkeypatch.chdir(tmp_path)
    status, _, err = run(capsys, *argv)
    assert status == 2
    assert_one_line_error(err, *words)


def test_invalid_tf_file(capsys, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"type": "GaussianMixture", "means": [0.5], "sigmas": [-1],
                               "amplitudes": [0.5]}))
    status, _, err = run(capsys, "render", "tooth", *TINY, "--tf", bad, "--output",
                         tmp_path / "x.png")
    assert status == 2
    assert_one_line_error(err, "bad.json", "sigma")


def test_gpu_unavailable_is_exit_1(capsys, tmp_path, monkeypatch):
    import vdtf.gl.renderer as glr
    from vdtf.gl import GLUnavailableError

    def broken(*a, **k):
        raise GLUnavailableError("no EGL here")

    monkeypatch.setattr(glr, "Renderer", broken)
    status, _, err = run(capsys, "render", "tooth", "--size", 8, "--slices", 4, "--renderer",
                         "gpu", "--output", tmp_path / "x.png")
    assert status == 1
    assert_one_line_error(err, "no EGL here")
    # "auto" falls back to the reference with a note
    status, _, err = run(capsys, "render", "tooth", "--size", 8, "--slices", 4, "--output",
                         tmp_path / "x.png")
    assert status == 0 and "reference" in err


def test_gpu_render_matches_reference(capsys, tmp_path, gl_context):
    status, _, err = run(capsys, "histogram", "tooth", "--size", 24, "--slices", 16, "--bins",
                         32, "--renderer", "gpu", "--output", tmp_path / "vh.json")
    assert status == 0, err
    doc = json.loads((tmp_path / "vh.json").read_text())
    vol = vdtf.datasets.tooth()
    ref = vdtf.reference.visibility_histogram(vol, cli.default_tf(vol),
                                              vdtf.Camera.orbit(30, 20, size=(24, 24)),
                                              bins=32, slices=16)
    assert np.abs(np.array(doc["values"]) - ref.values).sum() / ref.values.sum() < 1e-4


@pytest.mark.slow
def test_demo_default_size_runs_the_papers_method_on_the_gpu(capsys, tmp_path, gl_context):
    # README's main job at its default sizes (its run time is measured by the benchmarks, not
    # asserted here): conjugate gradients with the peaks free, every bell keeps its context
    status, stdout, err = run(capsys, "demo", "--renderer", "gpu", "--output", tmp_path / "d")
    assert status == 0, err
    summary = json.loads((tmp_path / "d" / "summary.json").read_text())
    assert summary["method"] == "cg" and summary["fit"] == "amplitudes"
    before = [s for _, s in summary["shares_before"]]
    after = [s for _, s in summary["shares_after"]]
    assert all(a >= 0.01 for b, a in zip(before, after) if b >= 0.05)


def test_bench_times_every_gpu_method(capsys, gl_context):
    status, stdout, err = run(capsys, "bench", "--size", 16, "--slices", 8, "--bins", 16,
                              "--repeat", 1, "--volume", "neghip")
    assert status == 0, err
    for method in ("compute", "slices", "scatter", "gather"):
        assert method in stdout
    # every GPU row agrees with the reference (last column, relative L1)
    rows = [ln.split() for ln in stdout.splitlines()
            if ln.startswith(("render ", "histogram ")) and "reference" not in ln]
    assert len(rows) >= 4 and all(float(r[-1]) < 1e-3 for r in rows)


def test_render_method_needs_the_gpu(capsys, tmp_path):
    status, _, err = run(capsys, "render", "tooth", *TINY, "--method", "slices", "--output",
                         tmp_path / "x.png")
    assert status == 2
    assert_one_line_error(err, "--method", "GPU")
