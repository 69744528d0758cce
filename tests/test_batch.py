"""vdtf.batch on a LocalCluster of 2 worker processes: rows equal serial vdtf.optimize, errors
become rows, resume, warm starts, a killed worker, the CLI and bad input.

Kept small for CI (2 cores, llvmpipe): 16³ phantoms, 16 px images, 16 slices, 32 bins, at most
3 iterations.
"""

import csv
import json
import os
import subprocess
import sys

import numpy as np
import pytest

import vdtf
from vdtf import batch, cli

distributed = pytest.importorskip("distributed")

KW = dict(bins=32, slices=16, options={"maxiter": 3})
TF0 = vdtf.GaussianMixture([0.33, 0.66, 1.0], [0.06, 0.06, 0.06], [0.3, 0.5, 0.8])


def cameras(n=2):
    return vdtf.Camera.sphere(n, size=(16, 16))


def phantoms():
    return [vdtf.datasets.shells(16), vdtf.datasets.shells(16, radii=(0.4, 0.7, 0.95))]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Two phantoms as .npy files, a corrupt .npy and a missing path."""
    d = tmp_path_factory.mktemp("vols")
    paths = []
    for i, v in enumerate(phantoms()):
        p = d / f"shells{i}.npy"
        np.save(p, v.data)
        paths.append(str(p))
    (d / "corrupt.npy").write_bytes(b"\x93NUMPY this is not an array")
    return d, paths, str(d / "corrupt.npy")


@pytest.fixture(scope="module")
def client():
    """A user's client on a LocalCluster of 2 one-thread worker processes."""
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", silence_logs=50) as lc, \
            distributed.Client(lc) as c:
        yield c


def serial(volume, camera, renderer, tf0=TF0):
    return vdtf.optimize(volume, tf0, camera, renderer=renderer, **KW)


def assert_row_equals(row, res):
    assert row["error"] is None, row["error"]
    assert row["fun"] == pytest.approx(res.fun, abs=1e-6)
    assert row["nit"] == res.nit
    theta = vdtf.TransferFunction.from_json(row["tf"]).params
    np.testing.assert_allclose(theta, res.x, atol=1e-6)


# ------------------------------------------------------------------------ results
def test_rows_equal_serial_optimize_on_an_embedded_cluster(renderer):
    """2 volumes × 2 views on client=None (2 processes): the same numbers as vdtf.optimize in
    this process, since the renderer is deterministic on llvmpipe."""
    vols, cams = phantoms(), cameras()
    out = batch.optimize_many(vols, TF0, cams, workers=2, progress=False, **KW)
    assert out.workers == 2 and len(out.rows) == 4 and out.skipped == 0
    assert [(r["volume_index"], r["view"]) for r in out.rows] == [(0, 0), (0, 1), (1, 0), (1, 1)]
    for row in out.rows:
        res = serial(vols[row["volume_index"]], cams[row["view"]], renderer)
        assert_row_equals(row, res)
        assert row["time_step"] is None and row["seconds"] > 0
        assert row["tf0"] == TF0.to_json()
        # shares of the Gaussians divide the (normalized) visibility: they sum to 1
        assert len(row["shares"]) == 3 and sum(row["shares"]) == pytest.approx(1.0, abs=1e-9)
    # one renderer per worker process: its context is made on its first task only
    by_worker = {}
    for row in out.rows:
        by_worker.setdefault(row["worker"], []).append(row["timings"]["context"])
    for times in by_worker.values():
        assert sum(t > 0 for t in times) <= 1
    # one load task per volume: the views of a volume on one worker share the loaded object
    # (so the renderer, which keeps the last volume by identity, uploads it once)
    loads = {}
    for row in out.rows:
        loads.setdefault((row["worker"], row["volume_index"]), set()).add(
            row["timings"]["load"])
    assert all(len(v) == 1 for v in loads.values())
    assert [tf.params.tolist() for tf in out.tfs] == \
        [vdtf.TransferFunction.from_json(r["tf"]).params.tolist() for r in out.rows]


def test_shares_follow_the_papers_split(client):
    """Histogram rows: the normalized VH of the in-process reference, and shares computed as
    share_j = Σ_b VHn[b]·a_j g_j(x_b)/Σ_i a_i g_i(x_b)."""
    vols, cams = phantoms()[:1], cameras(1)
    out = batch.histograms_many(vols, TF0, cams, client=client, renderer="reference",
                                progress=False, bins=32, slices=16)
    row, = out.rows
    vh = vdtf.reference.visibility_histogram(vols[0], TF0, cams[0], bins=32, slices=16)
    np.testing.assert_allclose(row["vh"], vh.normalized(), atol=1e-12)
    assert row["total"] == pytest.approx(vh.total, rel=1e-12)
    x = (np.arange(32) + 0.5) / 32
    ag = TF0.amplitudes * np.exp(-0.5 * ((x[:, None] - TF0.means) / TF0.sigmas) ** 2)
    expected = vh.normalized() @ (ag / ag.sum(axis=1, keepdims=True))
    np.testing.assert_allclose(row["shares"], expected, atol=1e-12)


def test_histograms_many_on_the_gpu_match_the_renderer(client, renderer, files):
    d, paths, _ = files
    cams = cameras(2)
    out = batch.histograms_many(str(d / "shells*.npy"), TF0, cams, client=client,
                                progress=True, bins=32, slices=16)       # a glob, sorted
    assert [r["volume"] for r in out.rows] == [paths[0]] * 2 + [paths[1]] * 2
    assert len(out.rows) == 4 and not out.errors
    for row in out.rows:
        vol = vdtf.read(paths[row["volume_index"]])
        vh = renderer.visibility_histogram(vol, TF0, cams[row["view"]], bins=32, slices=16)
        np.testing.assert_allclose(row["vh"], vh.normalized(), atol=1e-12)
        assert sum(row["vh"]) == pytest.approx(1.0)


# ------------------------------------------------------------------------ failures
def test_a_corrupt_file_and_a_blind_camera_give_error_rows(client, files, renderer):
    d, paths, corrupt = files
    missing = str(d / "missing.npy")
    out = batch.optimize_many([paths[0], corrupt, missing], TF0, cameras(1), client=client,
                              progress=False, **KW)
    good, bad, gone = out.rows
    assert_row_equals(good, serial(vdtf.read(paths[0]), cameras(1)[0], renderer))
    assert bad["error"] and bad["volume"] == corrupt and bad["fun"] is None
    assert gone["error"].startswith("FileNotFoundError") and gone["volume"] == missing
    assert len(out.errors) == 2 and out.tfs[1:] == [None, None]
    # a camera looking away from the volume: nothing is visible, an error row; others go on
    away = vdtf.Camera.look_at((100, 100, 100), (200, 200, 200), size=(16, 16))
    out = batch.optimize_many(paths[:1], TF0, [cameras(1)[0], away], client=client,
                              progress=False, **KW)
    assert out.rows[0]["error"] is None and "nothing" in out.rows[1]["error"]


class KillOnce(distributed.WorkerPlugin):
    """Kills the worker process that starts the first optimization task (a marker file says
    it happened); the rerun elsewhere succeeds."""

    def __init__(self, marker):
        self.marker = marker

    def transition(self, key, start, finish, **kwargs):
        if finish == "executing" and "vdtf-optimize" in str(key) \
                and not os.path.exists(self.marker):
            with open(self.marker, "w") as fh:
                fh.write(str(key))
            os._exit(1)


def test_a_killed_worker_has_its_task_rerun(tmp_path, renderer):
    vols, cams = phantoms(), cameras()
    marker = tmp_path / "killed"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", silence_logs=50) as lc, \
            distributed.Client(lc) as c:
        c.register_plugin(KillOnce(str(marker)), name="kill-once")
        out = batch.optimize_many(vols, TF0, cams, client=c, progress=False, **KW)
    assert marker.exists(), "no worker was killed"
    assert len(out.rows) == 4 and not out.errors
    for row in out.rows:
        assert_row_equals(row, serial(vols[row["volume_index"]], cams[row["view"]], renderer))


# ------------------------------------------------------------------------ output and resume
def test_output_files_and_resume_skip_finished_tasks(client, files, tmp_path):
    _, paths, _ = files
    out_dir = tmp_path / "runs"
    first = batch.optimize_many(paths, TF0, cameras(), client=client, output=out_dir,
                                progress=False, **KW)
    saved = sorted(out_dir.glob("*.json"))
    assert len(saved) == 4 and not list(out_dir.glob("*.tmp"))
    assert {json.loads(p.read_text())["fun"] for p in saved} == {r["fun"] for r in first.rows}
    again = batch.optimize_many(paths, TF0, cameras(), client=client, output=out_dir,
                                progress=False, **KW)
    assert again.skipped == 4 and all(r["resumed"] for r in again.rows)
    assert [r["fun"] for r in again.rows] == [r["fun"] for r in first.rows]
    # one task lost: only it runs again, the 3 others are read back
    saved[1].unlink()
    third = batch.optimize_many(paths, TF0, cameras(), client=client, output=out_dir,
                                progress=False, **KW)
    assert third.skipped == 3 and sum(not r["resumed"] for r in third.rows) == 1
    assert [r["fun"] for r in third.rows] == [r["fun"] for r in first.rows]
    # other inputs (another tf0) are not mistaken for finished tasks
    other = batch.optimize_many(paths, TF0.with_params(TF0.params * 0.99), cameras(),
                                client=client, output=out_dir, progress=False, **KW)
    assert other.skipped == 0
    # the CSV holds one row per task with the documented columns first
    first.to_csv(tmp_path / "rows.csv")
    with open(tmp_path / "rows.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 4
    assert list(table[0])[:9] == ["volume", "view", "time_step", "fun", "nit", "seconds",
                                  "shares", "tf", "error"]
    assert float(table[0]["fun"]) == first.rows[0]["fun"]
    assert vdtf.TransferFunction.from_json(table[0]["tf"]) == first.tfs[0]


def test_warm_start_previous_chains_the_time_steps(client, renderer):
    """Step t starts from step t − 1's result, so step 1 equals a serial run from step 0's."""
    steps = [vdtf.datasets.shells(16, radii=(0.3 + 0.05 * t, 0.6, 0.9)) for t in range(3)]
    cam = cameras(1)
    out = batch.optimize_many(steps, TF0, cam, client=client, warm_start="previous",
                              progress=False, **KW)
    assert [r["time_step"] for r in out.rows] == [0, 1, 2]
    assert out.rows[0]["tf0"] == TF0.to_json()
    for t in (1, 2):
        assert out.rows[t]["tf0"] == out.rows[t - 1]["tf"]
    assert_row_equals(out.rows[1], serial(steps[1], cam[0], renderer, tf0=out.tfs[0]))


# ------------------------------------------------------------------------ clients and workers
def test_a_users_client_is_used_and_left_open(client, files):
    _, paths, _ = files
    out = batch.optimize_many(paths[0], TF0, cameras(1)[0], client=client, progress=False,
                              **KW)
    assert len(out.rows) == 1 and not out.errors
    assert client.status == "running"
    assert out.rows[0]["worker"] in client.nthreads()
    # a later batch on the same client finds the renderers of the workers that had a task
    # already made (the plugin is registered again, but idempotently)
    first = batch.optimize_many(paths, TF0, cameras(2), client=client, progress=False, **KW)
    seen = {r["worker"] for r in first.rows} | {out.rows[0]["worker"]}
    again = batch.optimize_many(paths, TF0, cameras(2), client=client, progress=False, **KW)
    reused = [r["timings"]["context"] for r in again.rows if r["worker"] in seen]
    assert reused and reused == [0.0] * len(reused)
    # the plugin fixed llvmpipe's threads from the worker's cores (nthreads = 1) before GL
    env = client.run(lambda: os.environ.get("LP_NUM_THREADS"))
    expected = os.environ.get("LP_NUM_THREADS", "1")
    assert set(env.values()) == {expected}


def test_a_list_of_cameras_is_one_task_over_those_views(client, renderer):
    """An element of cameras that is a list: one joint optimization (vdtf.optimize with several
    cameras), next to a single view."""
    vol, cams = phantoms()[0], cameras(2)
    out = batch.optimize_many([vol], TF0, [cams, cams[0]], client=client, progress=False,
                              fit="amplitudes", **KW)
    assert len(out.rows) == 2 and not out.errors
    assert_row_equals(out.rows[0], vdtf.optimize(vol, TF0, cams, renderer=renderer,
                                                 fit="amplitudes", **KW))
    assert_row_equals(out.rows[1], vdtf.optimize(vol, TF0, cams[0], renderer=renderer,
                                                 fit="amplitudes", **KW))
    with pytest.raises(TypeError, match=r"cameras\[0\]"):
        batch.histograms_many([vol], TF0, [cams], client=client, progress=False)


def test_import_vdtf_and_vdtf_batch_import_no_dask():
    code = ("import sys, vdtf, vdtf.batch; "
            "print(any(m.split('.')[0] in ('dask', 'distributed') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


# ------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("volumes, cams, kw, error, words", [
    ([], None, {}, ValueError, "volumes"),
    (None, [], {}, ValueError, "cameras"),
    (None, None, {"client": "tcp://localhost:8786"}, TypeError, "client"),
    (None, None, {"warm_start": "next"}, ValueError, "warm_start"),
    (None, None, {"workers": 0}, ValueError, "workers"),
    (None, None, {"renderer": "cuda"}, ValueError, "renderer"),
    (None, None, {"maxiterations": 3}, TypeError, "maxiterations"),
    (None, None, {"callback": print}, TypeError, "callback"),
    ([3.0], None, {}, TypeError, "volumes[0]"),
    (None, ["front"], {}, TypeError, "cameras[0]"),
    ("/nonexistent/dir/*.nrrd", None, {}, ValueError, "matched no file"),
])
def test_bad_input_names_the_argument(volumes, cams, kw, error, words):
    volumes = phantoms()[:1] if volumes is None else volumes
    cams = cameras(1) if cams is None else cams
    with pytest.raises(error, match=words.replace("[", r"\[").replace("]", r"\]")):
        batch.optimize_many(volumes, TF0, cams, progress=False, **kw)


def test_an_output_folder_that_cannot_be_written(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ValueError, match="output .* is not a folder"):
        batch.optimize_many(phantoms()[:1], TF0, cameras(1), output=blocker, progress=False)
    with pytest.raises(PermissionError, match="output folder .* cannot be written"):
        batch.optimize_many(phantoms()[:1], TF0, cameras(1), output=blocker / "sub",
                            progress=False)
    with pytest.raises(TypeError, match="tf0"):
        batch.optimize_many(phantoms()[:1], {"means": [0.5]}, cameras(1), progress=False)


# ------------------------------------------------------------------------ command line
def test_cli_batch_on_a_scheduler_and_locally(client, files, tmp_path, capsys):
    _, paths, corrupt = files
    TF0.save(tmp_path / "tf.json")
    common = ["--tf", tmp_path / "tf.json", "--views", "2", "--size", "16", "--slices", "16",
              "--bins", "32", "--maxiter", "2", "-q"]
    status = cli.main([str(a) for a in ["batch", *paths, "--output", tmp_path / "a",
                                        "--scheduler", client.scheduler.address, *common]])
    assert status == 0, capsys.readouterr().err
    with open(tmp_path / "a" / "results.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 4 and not any(r["error"] for r in table)
    assert len(list((tmp_path / "a").glob("*.json"))) == 4
    # the same through the library: identical numbers
    out = batch.optimize_many(paths, TF0, vdtf.Camera.sphere(2, size=(16, 16)), client=client,
                              progress=False, bins=32, slices=16, options={"maxiter": 2},
                              weights=(0.5, 0.5, 1.0), method="cg", gradient="adjoint")
    assert [float(r["fun"]) for r in table] == [r["fun"] for r in out.rows]
    # an embedded cluster of 2 workers; a corrupt file fails its rows: exit 1, one line
    status = cli.main([str(a) for a in ["batch", paths[0], corrupt, "--output", tmp_path / "b",
                                        "--workers", "2", *common]])
    err = capsys.readouterr().err
    assert status == 1 and err.count("\n") == 1 and "2 of 4 tasks failed" in err
    # bad options: exit 2 with one line
    for argv in (["batch", paths[0], "--output", tmp_path / "c", "--views", "0"],
                 ["batch", "--output", tmp_path / "c"],
                 ["batch", str(tmp_path / "none*.npy"), "--output", tmp_path / "c"]):
        status = cli.main([str(a) for a in argv])
        err = capsys.readouterr().err
        assert status == 2 and err.startswith("vdtf: error: ") and err.count("\n") == 1, err


def test_the_scaling_benchmark_runs(tmp_path):
    """benchmarks/batch_scaling.py at a toy size (its numbers are read by people)."""
    script = os.path.join(os.path.dirname(__file__), "..", "benchmarks", "batch_scaling.py")
    out = subprocess.run([sys.executable, script, "--volumes", "2", "--views", "1",
                          "--volume-size", "16", "--size", "16", "--slices", "16", "--bins",
                          "32", "--maxiter", "1", "--burst", "20", "--output", str(tmp_path)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    with open(tmp_path / "batch_scaling.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["workers"] for r in rows] == ["1", "2"]
    assert (tmp_path / "batch_scaling_overheads.csv").stat().st_size > 0


def test_histograms_many_over_zarr_stores_read_brick_by_brick(client, renderer, tmp_path):
    # a zarr array and an OME-Zarr image as paths: each worker opens the store itself
    # (vdtf.read -> vdtf.chunked.open_zarr) and, under a budget smaller than the volume, runs
    # the passes in bricks read chunk by chunk; the VHs are those of the volume in memory
    import functools
    import warnings

    zarr = pytest.importorskip("zarr")
    vols = phantoms()
    z = zarr.create_array(str(tmp_path / "a.zarr"), shape=vols[0].shape, chunks=(8, 8, 8),
                          dtype=vols[0].dtype)
    z[:] = vols[0].data
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # ome-zarr's deprecations at import and write time
        from ome_zarr.format import FormatV04
        from ome_zarr.writer import write_image

        g = zarr.open_group(str(tmp_path / "b.ome.zarr"), mode="w", zarr_format=2)
        write_image(vols[1].data, g, axes="zyx", fmt=FormatV04(), scale_factors=())
    paths = [str(tmp_path / "a.zarr"), str(tmp_path / "b.ome.zarr")]
    cams = cameras(2)
    small = functools.partial(vdtf.Renderer, memory_budget=vols[0].nbytes // 2)
    out = batch.histograms_many(paths, TF0, cams, client=client, renderer=small,
                                progress=False, bins=32, slices=16)
    assert not out.errors and len(out.rows) == 4
    for row in out.rows:
        vol = vols[row["volume_index"]]
        vh = renderer.visibility_histogram(vol, TF0, cams[row["view"]], bins=32, slices=16)
        np.testing.assert_allclose(row["vh"], vh.normalized(), atol=1e-7)
