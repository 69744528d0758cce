"""The cost of a 2D visibility histogram (value × gradient magnitude) against the 1D one.

Both histograms take the same samples of the same volume from the same view; the 2D one also
bins each sample's interpolated gradient magnitude (one texture holds the value and the
gradient, so both come from the same fetches) into an ``Nv × Ng`` table. The script times the
1D histogram (``bins=Nv``) and the 2D one (``bins=(Nv, Ng)``) for each GPU method, alternating
the two calls so that both see the same machine load, and reports the best and the median of
each and their ratios, all in one run. The target: the 2D histogram costs at most 1.3× the 1D
one (compute path, llvmpipe).

Writes ``benchmarks/results/vh2d_cost.csv``.

Usage::

    python benchmarks/vh2d_cost.py                  # 256², 256 slices, 256 vs 256x64 bins
    python benchmarks/vh2d_cost.py --size 128 --repeats 5
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import vdtf
from bench_common import write_csv

HERE = Path(__file__).resolve().parent
OUT = HERE / "results"
TARGET = 1.3


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--size", type=int, default=256, help="image width and height")
    p.add_argument("--slices", type=int, default=256)
    p.add_argument("--bins", type=int, default=256, help="value bins Nv")
    p.add_argument("--gradient-bins", type=int, default=64, help="gradient bins Ng")
    p.add_argument("--repeats", type=int, default=9)
    p.add_argument("--methods", nargs="+", default=["compute", "scatter"])
    p.add_argument("--volume-size", type=int, default=0,
                   help="resample the tooth to this many voxels a side (0: as it is)")
    p.add_argument("--output", default=str(OUT / "vh2d_cost.csv"))
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    vol = vdtf.datasets.tooth()
    if args.volume_size:
        import numpy as np

        idx = [np.linspace(0, n - 1, args.volume_size).round().astype(int) for n in vol.shape]
        vol = vdtf.Volume(vol.data[np.ix_(*idx)], name="tooth (resampled)")
    tf1 = vdtf.GaussianMixture([0.33, 0.55, 0.8], [0.05, 0.05, 0.06], [0.1, 0.3, 0.9])
    tf2 = vdtf.GaussianMixture2D.from_mixture(tf1, gradient_mean=0.5, gradient_sigma=0.4)
    cam = vdtf.Camera.orbit(30, 20, size=(args.size, args.size))
    b1, b2 = args.bins, (args.bins, args.gradient_bins)
    rows = []
    with vdtf.Renderer() as r:
        print(f"renderer: {r.description}")
        print(f"volume {vol.name} {vol.shape}, {args.size}², {args.slices} slices, bins {b1} "
              f"vs {b2[0]}x{b2[1]}, {args.repeats} alternating runs each")
        for method in args.methods:
            calls = {
                "1D": lambda: r.visibility_histogram(vol, tf1, cam, bins=b1, slices=args.slices,
                                                     method=method),
                "2D": lambda: r.visibility_histogram_2d(vol, tf2, cam, bins=b2,
                                                        slices=args.slices, method=method),
            }
            for fn in calls.values():     # warm-up: compile, upload, make the 2D texture
                fn()
            times = {k: [] for k in calls}
            for _ in range(args.repeats):
                for k, fn in calls.items():
                    t = time.perf_counter()
                    fn()
                    times[k].append(time.perf_counter() - t)
            best = {k: min(v) for k, v in times.items()}
            med = {k: statistics.median(v) for k, v in times.items()}
            ratio_best, ratio_med = best["2D"] / best["1D"], med["2D"] / med["1D"]
            ok = "meets" if ratio_med <= TARGET else "misses"
            print(f"{method:8s} 1D {best['1D'] * 1e3:8.1f} ms (median {med['1D'] * 1e3:8.1f})  "
                  f"2D {best['2D'] * 1e3:8.1f} ms (median {med['2D'] * 1e3:8.1f})  "
                  f"2D/1D {ratio_best:.3f} best, {ratio_med:.3f} median ({ok} <= {TARGET})")
            rows.append({"method": method, "size": args.size, "slices": args.slices,
                         "bins_1d": b1, "bins_2d": f"{b2[0]}x{b2[1]}",
                         "best_1d_s": best["1D"], "best_2d_s": best["2D"],
                         "median_1d_s": med["1D"], "median_2d_s": med["2D"],
                         "ratio_best": ratio_best, "ratio_median": ratio_med,
                         "renderer": r.description})
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_csv(out, rows)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
