"""Volumes larger than memory: peak memory and time of the bricked passes (docs/benchmarks.md).

Cases, each in a child process of its own so that its peak resident memory (``ru_maxrss``) is
its own:

- ``incore``: an ``N³`` uint8 volume in memory (``--incore-size``, 1024 by default: 1 GiB) with
  every default: the first and a later VH, the layout or the bricks it took, peak memory.
- ``zarr``: a zarr store of ``--zarr-gib`` GiB of uint8 (written once into ``--workdir``),
  opened lazily (:func:`vdtf.chunked.open_zarr`), one VH under ``Renderer(memory_budget=
  --zarr-budget-mib)``: bricks read chunk by chunk from the store, peak memory.
- ``speed``: a volume that fits both ways (``--speed-size``³ uint8): the same VH in one
  texture and under budgets that split it into more and more bricks; the passes' time (the
  bricks' uploads timed apart) against the in-core time, and how it grows with the bricks
  (a least-squares line, and a plot).

Every bricked result is checked against the in-core one (relative L1 of the VH).

Run: ``python benchmarks/large_volume.py`` (all cases; ``--cases`` picks some, ``--toy`` runs
them at test sizes).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_common import print_table, save_figure, write_csv  # noqa: E402

HERE = Path(__file__).resolve().parent


def peak_gib():
    """This process's peak resident memory so far, GiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def smooth_uint8(shape, seed=0):
    """A smooth uint8 field with noise, built a z slab at a time (no float copy of it all)."""
    rng = np.random.default_rng(seed)
    nz, ny, nx = shape
    y, x = np.mgrid[0:ny, 0:nx].astype(np.float32)
    out = np.empty(shape, np.uint8)
    for z in range(nz):
        f = (np.sin(9.0 * x / nx) + np.cos(7.0 * y / ny) + np.sin(5.0 * z / nz)) * 40.0 + 128.0
        f += rng.normal(0.0, 4.0, (ny, nx)).astype(np.float32)
        out[z] = np.clip(f, 0, 255)
    return out


def scene(size):
    import vdtf

    tf = vdtf.GaussianMixture([0.3, 0.6, 0.8], [0.05, 0.08, 0.1], [0.02, 0.05, 0.1])
    return tf, vdtf.Camera.orbit(30, 20, size=(size, size))


def case_incore(args):
    import vdtf

    n = args.incore_size
    vol = vdtf.Volume(smooth_uint8((n, n, n)))
    data_peak = peak_gib()
    tf, cam = scene(args.image)
    r = vdtf.Renderer()
    t = time.perf_counter()
    vh = r.visibility_histogram(vol, tf, cam, bins=128, slices=args.slices)
    first = time.perf_counter() - t
    t = time.perf_counter()
    vh = r.visibility_histogram(vol, tf, cam, bins=128, slices=args.slices)
    later = time.perf_counter() - t
    tex = r.textures
    return {"case": "incore", "volume": f"{n}^3 uint8", "data_gib": vol.nbytes / 2**30,
            "first_s": first, "later_s": later, "bricks": vh.info["bricks"],
            "layout": getattr(tex, "texels", "bricks"), "peak_gib": peak_gib(),
            "peak_after_data_gib": data_peak, "budget_gib": r._budget()[0] / 2**30}


def write_store(path, shape, chunks):
    """A zarr store of ``shape`` uint8, written a chunk row of z at a time."""
    import zarr

    z = zarr.create_array(str(path), shape=shape, chunks=chunks, dtype="uint8",
                          compressors=None, overwrite=True)
    for z0 in range(0, shape[0], chunks[0]):
        z1 = min(z0 + chunks[0], shape[0])
        z[z0:z1] = smooth_uint8((z1 - z0,) + tuple(shape[1:]), seed=z0)
    return path


def case_zarr(args):
    import vdtf
    from vdtf.chunked import open_zarr

    nbytes = int(args.zarr_gib * 2**30)
    side = int(round((nbytes / 2) ** (1 / 3)))
    shape = (2 * side, side, side)  # z twice as deep: a long store
    path = Path(args.workdir) / f"large_{shape[0]}x{shape[1]}x{shape[2]}.zarr"
    if not (path / "zarr.json").exists():
        write_store(path, shape, (64, 128, 128))
    before = peak_gib()
    t = time.perf_counter()
    vol = open_zarr(path, memory_budget=4 * 2**30)
    opened = time.perf_counter() - t
    tf, cam = scene(args.image)
    budget = int(args.zarr_budget_mib * 2**20)
    r = vdtf.Renderer(memory_budget=budget)
    t = time.perf_counter()
    vh = r.visibility_histogram(vol, tf, cam, bins=128, slices=args.slices)
    seconds = time.perf_counter() - t
    row = {"case": "zarr", "volume": f"{shape[2]}x{shape[1]}x{shape[0]} uint8 zarr",
           "data_gib": vol.nbytes / 2**30, "open_s": opened, "first_s": seconds,
           "bricks": vh.info["bricks"], "budget_gib": budget / 2**30, "peak_gib": peak_gib(),
           "peak_before_gib": before}
    if args.check:  # the same VH from the volume in memory (GPU, one texture); after the
        # peak above was taken, since it loads the whole volume
        whole = vdtf.Volume(np.asarray(vol.data))
        with vdtf.Renderer() as r2:
            want = r2.visibility_histogram(whole, tf, cam, bins=128, slices=args.slices)
        row["rel_l1"] = float(np.abs(vh.values - want.values).sum() / want.total)
    return row


def case_speed(args):
    import vdtf

    n = args.speed_size
    vol = vdtf.Volume(smooth_uint8((n, n, n)))
    tf, cam = scene(args.speed_image)
    kw = dict(bins=128, slices=args.speed_slices, histogram_method="compute")
    rows = []
    whole = vdtf.Renderer(data_layout="pair")
    want = whole.visibility_histogram(vol, tf, cam, **kw)

    def incore():
        t = time.perf_counter()
        whole.visibility_histogram(vol, tf, cam, **kw)
        return time.perf_counter() - t

    for split in args.splits:
        # two bricks of about n/split voxels a side in the pair layout (2 bytes a voxel, with
        # the ghost voxels: vdtf.gl.bricked.brick_edge), and below the volume's own bytes
        budget = min(int(4 * (-(-n // split) + 3) ** 3 * 1.02), vol.nbytes - 1)
        r = vdtf.Renderer(memory_budget=budget)
        vh = r.visibility_histogram(vol, tf, cam, **kw)       # compile, first uploads
        holder = r.textures
        totals, uploads, passes, ins = [], [], [], []
        for _ in range(args.rounds):   # interleaved with the in-core runs: the same noise
            u0 = getattr(holder, "upload_seconds", 0.0)
            t = time.perf_counter()
            vh = r.visibility_histogram(vol, tf, cam, **kw)
            total = time.perf_counter() - t
            up = getattr(holder, "upload_seconds", 0.0) - u0
            totals.append(total)
            uploads.append(up)
            passes.append(total - up)
            ins.append(incore())
        t_in = float(np.median(ins))
        rows.append({"case": "speed", "volume": f"{n}^3 uint8",
                     "image": f"{args.speed_image}^2", "slices": args.speed_slices,
                     "bricks": vh.info["bricks"], "budget_mib": budget / 2**20,
                     "incore_s": t_in, "passes_s": float(np.median(passes)),
                     "uploads_s": float(np.median(uploads)),
                     "total_s": float(np.median(totals)),
                     "passes_ratio": float(np.median(passes)) / t_in,
                     "total_ratio": float(np.median(totals)) / t_in,
                     "rel_l1": float(np.abs(vh.values - want.values).sum() / want.total)})
        r.release()
    return rows


CASES = {"incore": case_incore, "zarr": case_zarr, "speed": case_speed}


def child(args):
    out = CASES[args.child](args)
    print("RESULT " + json.dumps(out))


def run_child(name, argv):
    proc = subprocess.run([sys.executable, __file__, "--child", name, *argv],
                          capture_output=True, text=True)
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            out = json.loads(line[7:])
            return out if isinstance(out, list) else [out]
    raise RuntimeError(f"case {name} failed (rc {proc.returncode}):\n{proc.stdout}\n"
                       f"{proc.stderr[-3000:]}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    ap.add_argument("--incore-size", type=int, default=1024)
    ap.add_argument("--zarr-gib", type=float, default=2.0)
    ap.add_argument("--zarr-budget-mib", type=float, default=512)
    ap.add_argument("--image", type=int, default=96, help="image side of incore and zarr")
    ap.add_argument("--slices", type=int, default=256)
    ap.add_argument("--speed-size", type=int, default=256)
    ap.add_argument("--speed-image", type=int, default=256)
    ap.add_argument("--speed-slices", type=int, default=256)
    ap.add_argument("--splits", type=int, nargs="+", default=[2, 3, 4, 5],
                    help="bricks per axis the speed case's budgets aim at")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--check", action="store_true",
                    help="zarr: compare with the same volume in memory")
    ap.add_argument("--workdir", default=os.environ.get("VDTF_BENCH_DIR", tempfile.gettempdir()))
    ap.add_argument("--toy", action="store_true", help="test sizes")
    ap.add_argument("--output", type=Path, default=HERE / "results")
    ap.add_argument("--child", choices=list(CASES), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.toy:
        args.incore_size, args.zarr_gib, args.zarr_budget_mib = 48, 2**-12, 0.1
        args.image, args.slices, args.speed_size, args.speed_image = 24, 32, 40, 32
        args.speed_slices, args.splits, args.rounds, args.check = 32, [2, 3], 1, True
    if args.child:
        return child(args)
    # the children get the same arguments but --cases and its values
    clean, skip = [], False
    for a in (argv if argv is not None else sys.argv[1:]):
        if a == "--cases":
            skip = True
            continue
        if skip and not a.startswith("--"):
            continue
        skip = False
        clean.append(a)
    args.output.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in args.cases:
        rows += run_child(name, clean)
    mem = [r for r in rows if r["case"] in ("incore", "zarr")]
    if mem:
        print("\nPeak resident memory (one child process each)\n")
        print_table(["case", "volume", "data (GiB)", "budget (GiB)", "bricks", "first VH (s)",
                     "peak RSS (GiB)", "VH rel. L1 to in memory"],
                    [[r["case"], r["volume"], f"{r['data_gib']:.3g}", f"{r['budget_gib']:.3g}",
                      str(r["bricks"]), f"{r['first_s']:.2f}", f"{r['peak_gib']:.2f}",
                      f"{r['rel_l1']:.1e}" if "rel_l1" in r else "-"] for r in mem])
        write_csv(args.output / "large_volume_memory.csv", mem,
                  fieldnames=sorted({k for r in mem for k in r}))
    speed = [r for r in rows if r["case"] == "speed"]
    if speed:
        print(f"\nBricks against one texture ({speed[0]['volume']}, {speed[0]['image']}, "
              f"{speed[0]['slices']} slices; medians of {args.rounds})\n")
        print_table(["bricks", "budget (MiB)", "in-core (s)", "passes (s)", "uploads (s)",
                     "passes / in-core", "total / in-core", "VH rel. L1"],
                    [[str(r["bricks"]), f"{r['budget_mib']:.1f}", f"{r['incore_s']:.3f}",
                      f"{r['passes_s']:.3f}", f"{r['uploads_s']:.3f}",
                      f"{r['passes_ratio']:.2f}", f"{r['total_ratio']:.2f}",
                      f"{r['rel_l1']:.1e}"] for r in speed])
        b = np.array([r["bricks"] for r in speed], dtype=float)
        p = np.array([r["passes_s"] for r in speed])
        if len(b) > 1:
            slope, icpt = np.polyfit(b, p, 1)
            resid = p - (slope * b + icpt)
            print(f"\npasses time ≈ {icpt:.4f} s + {slope * 1e3:.3f} ms per brick "
                  f"(largest residual {np.abs(resid).max() * 1e3:.2f} ms)")
        write_csv(args.output / "large_volume_speed.csv", speed)
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5.5, 3.6))
        ax.plot(b, [r["passes_s"] for r in speed], "o-", label="passes")
        ax.plot(b, [r["total_s"] for r in speed], "s--", label="passes + uploads")
        ax.axhline(float(np.median([r["incore_s"] for r in speed])), color="k", lw=0.8,
                   label="one texture")
        ax.set_xlabel("bricks")
        ax.set_ylabel("seconds per VH")
        ax.set_title(f"{speed[0]['volume']}, {speed[0]['image']}, {speed[0]['slices']} slices")
        ax.legend()
        save_figure(fig, args.output / "large_volume_speed.png")
    return rows


if __name__ == "__main__":
    main()
