"""The benchmark scripts run (at toy sizes, so they do not rot); their numbers are read by
people, never asserted here."""

import csv
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.gl  # they drive the GPU renderer


def _run(script, *args):
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *args],
                         capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    return out.stdout


def test_vh_error_vs_time_writes_its_table_and_plot(tmp_path, gl_context):
    text = _run("vh_error_vs_time.py", "--sizes", "16", "--repeats", "1", "--converged", "32",
                "--no-pyvista", "--study-size", "0", "--output", str(tmp_path))
    assert "renderer:" in text and "compute/bare" in text
    with open(tmp_path / "vh_error_vs_time.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["method"] for r in rows} == {"compute", "scatter", "gather", "reference"}
    # every method samples the same points: equal errors against the converged histogram
    errs = {r["method"]: float(r["error"]) for r in rows if r["dataset"] == "tooth"}
    assert max(errs.values()) - min(errs.values()) < 1e-3 * max(errs.values()) + 1e-6
    assert (tmp_path / "vh_error_vs_time.png").stat().st_size > 0


def test_convergence_and_accuracy_run(tmp_path, gl_context):
    _run("convergence.py", "--size", "16", "--slices", "12", "--bins", "32", "--volume-size",
         "24", "--maxiter", "3", "--datasets", "tooth", "--problems", "default", "--repeats",
         "1", "--output", str(tmp_path / "conv"))
    assert list((tmp_path / "conv").glob("convergence_gpu*.csv"))
    _run("accuracy.py", "--quick", "--only", "stiff", "--output", str(tmp_path / "acc.csv"))
    assert (tmp_path / "acc.csv").stat().st_size > 0


def test_editor_redraw_writes_its_table_and_plot(tmp_path, gl_context):
    pytest.importorskip("ipywidgets", reason="the editor needs ipywidgets")
    text = _run("editor_redraw.py", "--sizes", "24", "--slices", "12", "--bins", "32",
                "--repeats", "2", "--output", str(tmp_path))
    assert "renderer: gpu" in text and "≤ 150 ms" in text
    with open(tmp_path / "editor_redraw.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3 * 2                               # 3 scenarios × 2 repeats
    assert {r["scenario"] for r in rows} == {"slider", "slider+region", "region drag"}
    for r in rows:
        parts = sum(float(r[k]) for k in ("render", "histogram", "region", "plot"))
        assert parts > 0 and abs(parts - float(r["total"])) < 0.005   # parts add up (ms, ±rounding)
        if r["scenario"] == "region drag":                  # only the region is measured again
            assert float(r["render"]) == float(r["histogram"]) == 0.0 < float(r["region"])
    assert (tmp_path / "editor_redraw.png").stat().st_size > 0
    assert (tmp_path / "editor_redraw_summary.csv").stat().st_size > 0


def test_design_quality_writes_its_table(tmp_path, gl_context):
    text = _run("design_quality.py", "--size", "16", "--slices", "12", "--bins", "32",
                "--volume-size", "16", "--maxiter", "2", "--quick", "--output", str(tmp_path))
    assert "renderer:" in text and "achieved" in text
    with open(tmp_path / "design_quality.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {"tooth", "core", "views"} <= {r["case"] for r in rows}
    assert (tmp_path / "design_quality.png").stat().st_size > 0


def test_pyvista_coexist_writes_its_tables(tmp_path, gl_context):
    text = _run("pyvista_coexist.py", "--cycles", "2", "--lost-cycles", "1", "--warmup", "1",
                "--output", str(tmp_path / "pyvista_coexist.txt"))
    assert "after 3 pyvista plotters" in text and "bit-identical" in text
    assert (tmp_path / "pyvista_coexist.txt").stat().st_size > 0


def test_integration_study_tabulates_every_integration(tmp_path, gl_context):
    text = _run("vh_error_vs_time.py", "--only-study", "--study-size", "8",
                "--study-converged", "64", "--repeats", "1", "--output", str(tmp_path))
    assert "pre-integration against point sampling" in text
    assert "| quadratic |" in text and "| preintegrated |" in text
    with open(tmp_path / "vh_integration.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["integration"] for r in rows} == {"sampled", "preintegrated", "quadratic"}
    assert {r["bells"] for r in rows} == {"wide", "narrow"}
    assert (tmp_path / "vh_integration.png").stat().st_size > 0


def test_vtk_speed_runs_at_toy_size(tmp_path, gl_context):
    text = _run("vtk_speed.py", "--toy", "--sizes", "16", "--repeats", "1", "--no-pyvista",
                "--views", "30,20", "0,90", "--output", str(tmp_path))
    assert "renderer:" in text
    if "nothing timed" not in text:  # the shared data may be absent
        with open(tmp_path / "vtk_speed.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        assert rows and all(0.0 <= float(r["skipped"]) <= 1.0 for r in rows)
        assert {r["view"] for r in rows} == {"30,20", "0,90"}


def test_vtk_speed_refuses_a_bad_view(tmp_path):
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "vtk_speed.py"), "--views",
                          "30", "--output", str(tmp_path)], capture_output=True, text=True,
                         timeout=120, cwd=ROOT)
    assert out.returncode == 2 and "azimuth,elevation" in out.stderr and "'30'" in out.stderr


def test_fetch_cost_runs_and_the_exact_layouts_agree(tmp_path, gl_context):
    """The exact layouts interpolate the same corners with the same arithmetic, so their sums
    must equal the voxel layout's to the last bit (the texture filter's need not)."""
    text = _run("fetch_cost.py", "--toy", "--size", "16", "--rounds", "1", "--datasets",
                "tooth", "--output", str(tmp_path))
    assert "renderer:" in text
    with open(tmp_path / "fetch_cost.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["rays"] for r in rows} == {"oblique", "along x", "along y", "along z"}
    exact = [r for r in rows if r["variant"] in ("voxel", "cell4", "cell8", "gather")]
    assert all(float(r["sum"]) > 0 for r in exact)
    refs = {r["rays"]: r["variant"] for r in exact if r["exact"] == "reference"}
    assert refs == {"oblique": "voxel", "along x": "cell4", "along y": "cell4", "along z": "cell4"}
    compared = [r for r in exact if r["exact"] != "reference"]
    # oblique: cell4, cell8, gather against voxel; along each axis: cell8, gather against cell4
    assert len(compared) == 3 + 3 * 2
    assert all(r["exact"] == f"same as {refs[r['rays']]}" for r in compared)
    assert (tmp_path / "fetch_cost.png").stat().st_size > 0


def test_layout_speed_runs_and_the_layouts_agree(tmp_path, gl_context):
    """Every layout interpolates the same corners with the same arithmetic: the script checks
    that each pass gives bit-identical results in all of them, and fails where one differs."""
    text = _run("layout_speed.py", "--toy", "--sizes", "16", "--rounds", "1", "--datasets",
                "tooth", "--crops", "--output", str(tmp_path))
    assert "renderer:" in text
    with open(tmp_path / "layout_speed.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["pass"] for r in rows} == {"render", "vh"} and len(rows) == 2
    assert all(r["bit-identical"] == "yes" for r in rows)
    # the toy tooth (13x12x21 uint8) is far below the limit: "auto" takes all eight corners
    assert {r["auto"] for r in rows} == {"cell8"}
    assert all(float(r[f"{k} ms"]) > 0 for r in rows
               for k in ("cell", "gather", "pair", "voxel"))
    assert (tmp_path / "layout_speed.png").stat().st_size > 0


def test_filter_speed_times_both_filtered_copies(tmp_path, gl_context):
    """The budget the script gives its second renderer keeps the z pairs out and the 3-D copy
    in: the two copies then draw different images, both within the texture filter's error of
    the exact one (test_renderer's bound), and the script says so when they do not differ."""
    text = _run("filter_speed.py", "--toy", "--sizes", "16", "--rounds", "1", "--datasets",
                "tooth", "--views", "30,20", "--output", str(tmp_path))
    assert "renderer:" in text and "did not keep the pairs out" not in text
    with open(tmp_path / "filter_speed.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 1
    (row,) = rows
    assert all(float(row[f"{k} ms"]) > 0 for k in ("shader", "pairs", "3-D"))
    assert 0 < float(row["pairs max diff"]) < 0.02 and 0 < float(row["3-D max diff"]) < 0.03
    assert (tmp_path / "filter_speed.png").stat().st_size > 0


def test_auto_accuracy_tabulates_auto_against_every_fixed_plan(tmp_path, gl_context):
    text = _run("auto_accuracy.py", "--datasets", "tooth", "--toy", "--size", "20",
                "--tolerances", "1e-2", "--views", "30,20", "--output", str(tmp_path))
    assert "auto's plan" in text and "achieved error over 1.5× the tolerance" in text
    with open(tmp_path / "auto_accuracy.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["case"] for r in rows} == {"tooth narrow 30,20", "tooth wide 30,20"}
    for r in rows:   # the error is measured against the converged VH, and auto meets it
        assert float(r["auto_error"]) <= 1.5 * float(r["tolerance"]), r
    assert (tmp_path / "auto_accuracy.png").stat().st_size > 0
    # --oracle: auto's plans on the GPU against the float64 reference at equal settings
    text = _run("auto_accuracy.py", "--oracle", "--datasets", "tooth", "--toy", "--size", "16",
                "--tolerances", "1e-2", "--views", "30,20", "--output", str(tmp_path))
    with open(tmp_path / "auto_oracle.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 and all(float(r["gpu_vs_reference"]) < 1e-4 for r in rows)


def test_demo_accuracy_compares_the_demo_with_a_converged_render(tmp_path, gl_context):
    text = _run("demo_accuracy.py", "--size", "24", "--converged", "256", "--output",
                str(tmp_path))
    assert "after.png" in text and "its plans" in text
    assert (tmp_path / "converged_after.png").stat().st_size > 0


def test_vtk_equal_error_compares_at_equal_image_error(tmp_path, gl_context):
    text = _run("vtk_equal_error.py", "--toy", "--size", "16", "--repeats", "1", "--converged",
                "256", "--output", str(tmp_path))
    assert "VTK at 512 steps" in text
    with open(tmp_path / "vtk_equal_error.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["who"] for r in rows} == {"vtk", "vdtf", "vdtf auto"}


def test_large_volume_runs_every_case_at_toy_size(tmp_path, gl_context):
    # each case in a child process; the bricked VHs equal the in-core ones (float32 rounding)
    text = _run("large_volume.py", "--toy", "--workdir", str(tmp_path), "--output",
                str(tmp_path))
    assert "| incore | 48^3 uint8 |" in text and "uint8 zarr |" in text
    assert "per brick" in text
    with open(tmp_path / "large_volume_speed.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 and all(int(r["bricks"]) > 1 for r in rows)
    assert all(float(r["rel_l1"]) <= 1e-5 for r in rows)
    with open(tmp_path / "large_volume_memory.csv") as f:
        mem = list(csv.DictReader(f))
    zarr_row = next(r for r in mem if r["case"] == "zarr")
    assert int(zarr_row["bricks"]) > 1 and float(zarr_row["rel_l1"]) <= 1e-5
    assert (tmp_path / "large_volume_speed.png").stat().st_size > 1000


def test_fit_images_benchmark_runs_at_toy_size(tmp_path, gl_context):
    # DiffDVR's protocol at toy size: every method lowers the loss; CG's fit brings the
    # held-out views' RMSE down
    text = _run("fit_images.py", "--toy", "--output", str(tmp_path))
    assert "the image's adjoint takes" in text
    with open(tmp_path / "fit_images.csv") as f:
        rows = list(csv.DictReader(f))
    assert {r["method"] for r in rows} == {"cg", "sd", "L-BFGS-B"}
    assert all(float(r["loss"]) < float(r["loss_start"]) for r in rows)
    cg = next(r for r in rows if r["method"] == "cg")
    assert float(cg["heldout_ratio"]) < 0.5
    assert (tmp_path / "fit_images_tooth.png").stat().st_size > 1000
