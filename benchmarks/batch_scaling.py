"""vdtf.batch: throughput with 1 and 2 worker processes, and the per-task overheads.

For each worker count W it starts a LocalCluster of W one-thread processes (llvmpipe gets
``cores // W`` threads each), runs :func:`vdtf.batch.optimize_many` on V volumes × K views read
from ``.npy`` files, and reports the tasks per second. It then measures what a task costs
besides its optimization:

* **scheduling**: the round trip of an empty task (submit → result, one at a time) and the
  cost per task of a burst of empty tasks on the cluster;
* **loading**: ``vdtf.read`` of one volume file, on the worker (the rows' ``timings["load"]``);
* **upload**: the first visibility histogram of a new Volume object minus that of one already
  on the GPU (the 3-D texture upload), in this process;
* **context creation**: ``vdtf.Renderer()`` (the EGL context, once per worker process), in this
  process and on the workers (the rows' ``timings["context"]``).

Writes ``benchmarks/results/batch_scaling.csv`` (one line per worker count) and
``batch_scaling_overheads.csv``, and prints both tables.

Usage::

    python benchmarks/batch_scaling.py                      # 8 volumes x 4 views, 64³, 64 px
    python benchmarks/batch_scaling.py --volumes 2 --views 2 --volume-size 16 --size 16
"""

from __future__ import annotations

import argparse
import csv
import logging
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import vdtf
from bench_common import write_csv
from vdtf import batch

HERE = Path(__file__).resolve().parent
OUT = HERE / "results"


def _noop(i):
    return i


def make_volumes(folder, n, size):
    """``n`` nested-shell phantoms of ``size³`` float32 voxels, saved as .npy files."""
    paths = []
    for i in range(n):
        r = 0.25 + 0.3 * i / max(1, n - 1)
        vol = vdtf.datasets.shells(size, radii=(r, 0.6, 0.9), smooth=1.0)
        p = Path(folder) / f"shells_{i:03d}.npy"
        np.save(p, vol.data)
        paths.append(str(p))
    return paths


def scheduling(client, n_burst=200, n_round=20):
    """Seconds per empty task: sequential round trips, and a burst spread over the cluster."""
    trips = []
    for i in range(n_round):
        t0 = time.perf_counter()
        client.submit(_noop, i, pure=False).result()
        trips.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    client.gather(client.map(_noop, range(n_burst), pure=False))
    burst = (time.perf_counter() - t0) / n_burst
    return statistics.median(trips), burst


def upload_and_context(path, tf, cam, kw, repeats=3):
    """Median seconds of Renderer() and of a volume upload, in this process."""
    contexts, uploads = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = vdtf.Renderer()
        contexts.append(time.perf_counter() - t0)
        r.release()
    with vdtf.Renderer() as r:
        vol = vdtf.read(path)
        r.visibility_histogram(vol, tf, cam, **kw)   # compile, targets
        for _ in range(repeats):
            t0 = time.perf_counter()
            r.visibility_histogram(vol, tf, cam, **kw)
            warm = time.perf_counter() - t0
            fresh = vdtf.Volume(vol.data.copy(), spacing=vol.spacing, origin=vol.origin)
            t0 = time.perf_counter()
            r.visibility_histogram(fresh, tf, cam, **kw)
            uploads.append(max(0.0, time.perf_counter() - t0 - warm))
    return statistics.median(contexts), statistics.median(uploads)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--volumes", type=int, default=8)
    ap.add_argument("--views", type=int, default=4)
    ap.add_argument("--volume-size", type=int, default=64)
    ap.add_argument("--size", type=int, default=64, help="image size in pixels")
    ap.add_argument("--slices", type=int, default=64)
    ap.add_argument("--bins", type=int, default=128)
    ap.add_argument("--maxiter", type=int, default=5)
    ap.add_argument("--workers", default="1,2", help="worker counts, comma-separated")
    ap.add_argument("--output", default=str(OUT), help="folder of the CSV files")
    ap.add_argument("--burst", type=int, default=200, help="empty tasks timed in a burst")
    ap.add_argument("--name", default="batch_scaling", help="CSV files NAME.csv and "
                                                            "NAME_overheads.csv")
    args = ap.parse_args(argv)
    import distributed

    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    tf0 = vdtf.GaussianMixture([0.33, 0.66, 1.0], [0.05, 0.05, 0.05], [0.3, 0.5, 0.8])
    cams = vdtf.Camera.sphere(args.views, size=(args.size, args.size))
    kw = dict(bins=args.bins, slices=args.slices)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    with tempfile.TemporaryDirectory() as tmp:
        paths = make_volumes(tmp, args.volumes, args.volume_size)
        tasks = args.volumes * args.views
        rows = []
        for w in [int(v) for v in args.workers.split(",")]:
            env = {"LP_NUM_THREADS": str(max(1, cores // w))}
            t0 = time.perf_counter()
            with distributed.LocalCluster(n_workers=w, threads_per_worker=1, processes=True,
                                          dashboard_address=":0", silence_logs=logging.ERROR,
                                          env=env) as lc, distributed.Client(lc) as client:
                start = time.perf_counter() - t0
                res = batch.optimize_many(paths, tf0, cams, client=client, progress=False,
                                          options={"maxiter": args.maxiter}, **kw)
                trip, burst = scheduling(client, n_burst=args.burst)
            if res.errors:
                sys.exit(f"batch_scaling: {len(res.errors)} tasks failed: "
                         f"{res.errors[0]['error']}")
            work = sum(r["seconds"] for r in res.rows)
            loads = [r["timings"]["load"] for r in res.rows]
            ctx = [r["timings"]["context"] for r in res.rows if r["timings"]["context"] > 0]
            rows.append({
                "workers": w, "lp_num_threads": env["LP_NUM_THREADS"], "tasks": tasks,
                "cluster_start_s": start, "wall_s": res.seconds,
                "tasks_per_s": tasks / res.seconds,
                "optimize_s_per_task": work / tasks,
                "overhead_s_per_task": (res.seconds * w - work) / tasks,
                "load_s_per_volume": statistics.median(loads),
                "context_s_per_worker": statistics.median(ctx) if ctx else 0.0,
                "empty_task_round_trip_s": trip, "empty_task_burst_s": burst,
            })
        context, upload = upload_and_context(paths[0], tf0, cams[0], kw)
    with vdtf.Renderer() as r:
        renderer_string = r.renderer_string
    write_csv(out / f"{args.name}.csv", rows)
    base = rows[0]
    overheads = [
        ("scheduling: empty task round trip", base["empty_task_round_trip_s"]),
        (f"scheduling: empty task in a burst of {args.burst}", rows[-1]["empty_task_burst_s"]),
        ("batch overhead per task (wall x workers - optimize time)",
         rows[-1]["overhead_s_per_task"]),
        ("loading: vdtf.read of one volume on a worker", base["load_s_per_volume"]),
        ("upload: 3-D texture of one volume", upload),
        ("context creation: Renderer() in this process", context),
        ("context creation: on a worker (first task)", base["context_s_per_worker"]),
        ("optimization per task (for scale)", base["optimize_s_per_task"]),
    ]
    with open(out / f"{args.name}_overheads.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["what", "seconds"])
        writer.writerows(overheads)
    print(f"renderer: {renderer_string}; {cores} cores; {args.volumes} volumes "
          f"{args.volume_size}^3 x {args.views} views, {args.size}^2 px, {args.slices} slices, "
          f"{args.bins} bins, maxiter {args.maxiter}")
    print(f"{'workers':>7} {'LP threads':>10} {'wall s':>8} {'tasks/s':>8} {'opt s/task':>10} "
          f"{'overhead s/task':>15} {'start s':>8}")
    for r in rows:
        print(f"{r['workers']:>7} {r['lp_num_threads']:>10} {r['wall_s']:>8.2f} "
              f"{r['tasks_per_s']:>8.2f} {r['optimize_s_per_task']:>10.3f} "
              f"{r['overhead_s_per_task']:>15.4f} {r['cluster_start_s']:>8.2f}")
    print("speed-up with the most workers:", f"{rows[-1]['tasks_per_s'] / base['tasks_per_s']:.2f}")
    for what, s in overheads:
        print(f"  {what:<58} {1000 * s:9.2f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
