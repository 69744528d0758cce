"""The examples run end to end at tiny sizes, and the editor notebook executes."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
TINY = ["--size", "24", "--slices", "12", "--bins", "32"]

CASES = {
    "fig1_feedback": (TINY + ["--maxiter", "2"], "fig1_feedback.png"),
    "fig3_occlusion": (TINY, "fig3_occlusion.png"),
    "fig6_convergence": (TINY + ["--maxiter", "2"], "fig6_convergence.png"),
    "fig8_flow": (TINY + ["--maxiter", "2"], "fig8_flow.png"),
    "fig9_layers": (TINY + ["--maxiter", "2", "--grid", "24"], "fig9_layers.png"),
    "gallery_rings": (TINY + ["--converged", "48"], "tooth_rings.png"),
    "targets_foot": (TINY + ["--maxiter", "2", "--volume-size", "24"], "targets_foot.png"),
}


def _env():
    env = dict(os.environ)
    env["MPLBACKEND"] = "Agg"
    env["PYTHONWARNINGS"] = "error::RuntimeWarning"     # numerical warnings fail the example
    return env


@pytest.mark.parametrize("name", sorted(CASES))
def test_example_runs_and_writes_its_figure(name, tmp_path):
    args, png = CASES[name]
    proc = subprocess.run([sys.executable, str(EXAMPLES / f"{name}.py"), *args, "--output",
                           str(tmp_path)], capture_output=True, text=True, timeout=120,
                          env=_env(), cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = tmp_path / png
    assert out.is_file() and out.stat().st_size > 1000
    assert "wrote" in proc.stdout
    from matplotlib.image import imread

    img = imread(out)
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100


def test_examples_say_what_they_use_when_shared_data_is_missing(tmp_path):
    env = _env()
    env["VDTF_SHARED_DATA"] = str(tmp_path / "nowhere")     # load_shared then fails
    (tmp_path / "nowhere").mkdir()
    proc = subprocess.run([sys.executable, str(EXAMPLES / "fig3_occlusion.py"), *TINY,
                           "--output", str(tmp_path)], capture_output=True, text=True,
                          timeout=120, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "synthetic stand-in" in proc.stdout
    assert (tmp_path / "fig3_occlusion.png").is_file()


def test_editor_notebook_executes(tmp_path):
    try:
        import ipykernel  # noqa: F401
        import nbclient
        import nbformat
    except ImportError as exc:
        pytest.skip(f"executing the notebook needs nbclient, nbformat and ipykernel: {exc}")
    nb = nbformat.read(EXAMPLES / "editor.ipynb", as_version=4)
    old = {k: os.environ.get(k) for k in ("VDTF_EDITOR_SIZE", "VDTF_EDITOR_SLICES",
                                          "VDTF_EDITOR_MAXITER", "MPLBACKEND")}
    os.environ.update(VDTF_EDITOR_SIZE="32", VDTF_EDITOR_SLICES="24", VDTF_EDITOR_MAXITER="2",
                      MPLBACKEND="Agg")
    try:
        client = nbclient.NotebookClient(nb, timeout=120, kernel_name="python3",
                                         resources={"metadata": {"path": str(tmp_path)}})
        client.execute()
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    kinds = set().union(*(o.get("data", {}).keys() for o in outputs))
    assert "application/vnd.jupyter.widget-view+json" in kinds      # the editor displayed
    assert "image/png" in kinds                                      # editor.image showed
    assert (tmp_path / "tooth_tf.json").is_file()
