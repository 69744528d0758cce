"""How long the editor takes to redraw (target: at most 150 ms at 256² on llvmpipe).

A :class:`vdtf.widgets.TransferFunctionEditor` on the built-in tooth, its default transfer
function of three bells and its default view, is driven as a user drives it, and each redraw is
timed by the editor itself (:attr:`~vdtf.widgets.TransferFunctionEditor.timings`: render, the
whole image's VH, the region's VH, the plot with both PNG encodings):

* ``slider``: an opacity slider moves (image, VH and plot are redrawn);
* ``slider+region``: the same with a region set (a centred rectangle of ``--region-fraction``
  of the image), so the region's VH is computed too;
* ``region drag``: only the region changes, as a mouse drag on the image ends (the region's VH
  and the plot; the image and the whole VH stand).

It prints the median of ``--repeats`` redraws of each part and of the total (wall clock), the
best and 90th-percentile totals, the median CPU time of the process (all its threads, llvmpipe's
included: the work, which other load on the machine does not inflate) and whether the median
meets the target, with the load average at the start, and writes ``editor_redraw.csv`` (every redraw),
``editor_redraw_summary.csv`` and ``editor_redraw.png`` (median parts, stacked, per size) to
``--output`` (default ``benchmarks/results/``).

Usage::

    python benchmarks/editor_redraw.py                   # 128, 256, 512 on the GPU renderer
    python benchmarks/editor_redraw.py --sizes 32 --slices 16 --bins 32 --repeats 2 \\
        --output /tmp/editor                             # toy size (the tests run this)
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

import vdtf
from bench_common import write_csv
from vdtf.backend import open_renderer
from vdtf.widgets import TransferFunctionEditor

HERE = Path(__file__).resolve().parent
OUT = HERE / "results"
TARGET_MS = 150.0
PARTS = ("render", "histogram", "region", "plot")
SCENARIOS = ("slider", "slider+region", "region drag")
TF = dict(means=[0.45, 0.63, 0.9], sigmas=[0.03, 0.03, 0.03], amplitudes=[0.3, 0.6, 0.9])


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--renderer", choices=("gpu", "reference"), default="gpu")
    p.add_argument("--sizes", type=int, nargs="+", default=[128, 256, 512],
                   help="image widths = heights (pixels)")
    p.add_argument("--slices", type=int, default=128, help="the editor's default")
    p.add_argument("--bins", type=int, default=128, help="the editor's default")
    p.add_argument("--repeats", type=int, default=15)
    p.add_argument("--region-fraction", type=float, default=0.25,
                   help="area of the region as a fraction of the image")
    p.add_argument("--output", default=str(OUT))
    return p.parse_args(argv)


def centred_region(size, fraction):
    side = max(1, int(round(size * np.sqrt(fraction))))
    x0 = (size - side) // 2
    return (x0, x0, x0 + side, x0 + side)


def region_at(size, fraction, k):
    """The k-th region of a drag: the centred one, moved by a few pixels."""
    x0, y0, x1, y1 = centred_region(size, fraction)
    d = min(x0, 1 + k % 5)
    return (x0 - d, y0, x1 - d, y1)


def run_size(renderer, volume, size, args):
    rows = []
    tf = vdtf.GaussianMixture(**TF)
    with TransferFunctionEditor(volume, vdtf.Camera.orbit(30, 20), tf, renderer=renderer,
                                size=(size, size), slices=args.slices, bins=args.bins) as ed:
        slider = ed.sliders[0]["amplitude"]
        for scenario in SCENARIOS:
            ed.region = None if scenario == "slider" else centred_region(size,
                                                                         args.region_fraction)
            for k in range(args.repeats + 1):                  # the first is a warm-up
                c0 = time.process_time()
                if scenario == "region drag":
                    ed.region = region_at(size, args.region_fraction, k)
                else:
                    slider.value = 0.2 + 0.02 * (k % 10)       # always a new value
                cpu = time.process_time() - c0
                if k == 0:
                    continue
                t = dict(ed.timings)
                rows.append(dict(size=size, scenario=scenario, repeat=k,
                                 **{p: round(1e3 * t[p], 3) for p in PARTS},
                                 total=round(1e3 * ed.last_latency, 3),
                                 cpu=round(1e3 * cpu, 3)))
    return rows


def summarize(rows):
    out = []
    keys = sorted({(r["size"], r["scenario"]) for r in rows},
                  key=lambda k: (k[0], SCENARIOS.index(k[1])))
    for size, scenario in keys:
        sel = [r for r in rows if r["size"] == size and r["scenario"] == scenario]
        tot = np.array([r["total"] for r in sel])
        s = dict(size=size, scenario=scenario, repeats=len(sel))
        s.update({p: round(float(np.median([r[p] for r in sel])), 2) for p in PARTS})
        s.update(median=round(float(np.median(tot)), 2), best=round(float(tot.min()), 2),
                 p90=round(float(np.percentile(tot, 90)), 2),
                 cpu=round(float(np.median([r["cpu"] for r in sel])), 2),
                 meets=bool(np.median(tot) <= TARGET_MS))
        out.append(s)
    return out


def plot(summary, path, title):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 3.6), dpi=90)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    labels = [f"{s['size']}²\n{s['scenario']}" for s in summary]
    x = np.arange(len(summary))
    bottom = np.zeros(len(summary))
    colours = dict(render="#1f77b4", histogram="#ff7f0e", region="#2ca02c", plot="#7f7f7f")
    names = dict(render="render", histogram="VH", region="region VH", plot="plot + PNG")
    for p in PARTS:
        v = np.array([s[p] for s in summary])
        ax.bar(x, v, bottom=bottom, color=colours[p], label=names[p], width=0.7)
        bottom += v
    ax.scatter(x, [s["median"] for s in summary], color="k", marker="_", s=200, zorder=3,
               label="median total")
    ax.axhline(TARGET_MS, color="#d62728", linestyle="--", linewidth=1, label="150 ms")
    ax.set_xticks(x, labels, fontsize=7)
    ax.set_ylabel("ms (median of repeats)")
    ax.set_title(title, fontsize=8)
    ax.legend(fontsize=7, ncol=3, frameon=False)
    fig.tight_layout()
    fig.savefig(path)


def main(argv=None):
    args = parse_args(argv)
    if args.repeats < 1:
        sys.exit("--repeats must be at least 1")
    renderer, owned, description = open_renderer(args.renderer)
    volume = vdtf.datasets.tooth()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"renderer: {description}; tooth {volume.shape}, {args.slices} slices, {args.bins} "
          f"bins, region {args.region_fraction:.0%} of the image; load average {load:.1f}")
    rows = []
    try:
        for size in args.sizes:
            t0 = time.perf_counter()
            rows += run_size(renderer, volume, size, args)
            print(f"  {size}²: {time.perf_counter() - t0:.1f} s")
    finally:
        if owned:
            renderer.release()
    summary = summarize(rows)
    print(f"\n{'size':>5} {'scenario':<14}{'render':>8}{'VH':>8}{'region':>8}{'plot':>8}"
          f"{'median':>9}{'best':>8}{'p90':>8}{'CPU':>8}  ≤ {TARGET_MS:.0f} ms")
    for s in summary:
        print(f"{s['size']:>5} {s['scenario']:<14}{s['render']:>8.1f}{s['histogram']:>8.1f}"
              f"{s['region']:>8.1f}{s['plot']:>8.1f}{s['median']:>9.1f}{s['best']:>8.1f}"
              f"{s['p90']:>8.1f}{s['cpu']:>8.1f}  {'yes' if s['meets'] else 'NO'}")
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "editor_redraw.csv", rows)
    write_csv(out / "editor_redraw_summary.csv", summary)
    plot(summary, out / "editor_redraw.png",
         f"editor redraw, {description.split('|')[0].strip()}, {args.slices} slices, "
         f"{args.bins} bins (load {load:.1f})")
    print(f"\nwrote {out}/editor_redraw.csv, editor_redraw_summary.csv, editor_redraw.png")


if __name__ == "__main__":
    main()
