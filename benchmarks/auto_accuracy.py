"""``slices="auto"`` against every fixed plan: error against the converged integral, and time.

For each case (volume × transfer function × view) the script computes the converged VH
(``"quadratic"``, 1024 slices, 4 substeps, as docs/accuracy.md checks it against
``"preintegrated"`` at 1024 slices and 8 substeps) and then, on the same backend:

* every fixed plan of the sweep: ``"sampled"`` at 64 … 4096 slices, ``"preintegrated"`` and
  ``"quadratic"`` at 32 … 256 slices (and the quadratic at 16 slices with 1 … 4 substeps, the
  pieces "auto" refines): its relative L1 error ``Σ|VH − VH*|/Σ VH*`` and its time (median of
  three after a warm-up);
* ``"auto"`` at the tolerance: the plan it picks, the error that plan reaches, and its time
  with its own estimate (median of three calls, each from an empty plan cache) and without
  (a repeated call: the plan is cached);
* the cheapest fixed plan that meets the tolerance, and today's old default (sampled, 256).

With ``--oracle`` it times nothing and instead checks the GPU against the float64 reference at
equal settings: for each case, auto's plan at each tolerance run on both backends (their
relative L1 distance), beside auto's distance to the converged VH (``results/auto_oracle.csv``).

It prints a Markdown table per tolerance (the targets of docs/accuracy.md: achieved error
≤ 1.5× the tolerance; auto's time ≤ 1.5× the cheapest fixed plan that meets it), writes
``results/auto_accuracy.csv`` and a plot of every case's error-vs-time frontier with auto's
point on it (``results/auto_accuracy.png``).

Usage::

    python benchmarks/auto_accuracy.py                        # tooth, neghip, foot, headsq
    python benchmarks/auto_accuracy.py --datasets tooth --size 64 --toy   # the tests' size
"""

from __future__ import annotations

import argparse
from pathlib import Path


import vdtf
from vdtf.accuracy import histogram_error
from bench_common import (available_datasets, median_time, print_table, save_figure,
                          write_csv)

HERE = Path(__file__).resolve().parent

SAMPLED = (64, 128, 256, 512, 1024, 2048, 4096)
PIECES = (32, 64, 128, 256)
SUBSTEPS = (1, 2, 3, 4)


def transfer_functions():
    """Narrow and wide bells at the same places (the issue's two columns)."""
    means = [0.3, 0.55, 0.8]
    return {"narrow": vdtf.GaussianMixture(means, [0.015, 0.02, 0.02], [0.15, 0.35, 0.9]),
            "wide": vdtf.GaussianMixture(means, [0.08, 0.1, 0.1], [0.15, 0.35, 0.9])}


def plans():
    out = [dict(integration="sampled", slices=n) for n in SAMPLED]
    out += [dict(integration=i, slices=n) for i in ("preintegrated", "quadratic") for n in PIECES]
    out += [dict(integration="quadratic", slices=16, substeps=k) for k in SUBSTEPS]
    return out


def label(plan):
    k = plan.get("substeps", 1)
    return f"{plan['integration']} {plan['slices']}" + (f"×{k}" if k > 1 else "")


def run_case(backend, vol, tf, cam, tols, bins):
    truth = backend.visibility_histogram(vol, tf, cam, bins=bins, slices=1024,
                                         integration="quadratic", substeps=4).values
    fixed = []
    for plan in plans():
        t, vh = median_time(lambda: backend.visibility_histogram(vol, tf, cam, bins=bins,
                                                                 **plan))
        fixed.append((label(plan), histogram_error(vh.values, truth), t))
    autos = []
    for tol in tols:
        def fresh():
            backend.auto_plans = None           # an empty cache: the estimate is timed too
            return backend.visibility_histogram(vol, tf, cam, bins=bins, tolerance=tol)

        t_auto, vh = median_time(fresh)
        t_cached, _ = median_time(lambda: backend.visibility_histogram(vol, tf, cam, bins=bins,
                                                                       tolerance=tol))
        info = vh.info
        plan = f"{info['integration']} {info['slices']}" + (
            f"×{info['substeps']}" if info["substeps"] > 1 else "")
        meeting = [f for f in fixed if f[1] <= tol]
        cheapest = min(meeting, key=lambda f: f[2]) if meeting else None
        autos.append(dict(tolerance=tol, plan=plan, error=histogram_error(vh.values, truth),
                          estimate=info["error_estimate"], time=t_auto, cached=t_cached,
                          probe=info["auto"]["probe_seconds"], cheapest=cheapest))
    return fixed, autos


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datasets", nargs="+", default=["tooth", "neghip", "foot", "headsq"])
    ap.add_argument("--size", type=int, default=96)
    ap.add_argument("--bins", type=int, default=256)
    ap.add_argument("--tolerances", type=float, nargs="+", default=[2e-3, 1e-2])
    ap.add_argument("--views", nargs="+", default=["30,20", "120,-10"])
    ap.add_argument("--renderer", choices=("gpu", "reference"), default="gpu")
    ap.add_argument("--toy", action="store_true", help="every 8th voxel (for the tests)")
    ap.add_argument("--oracle", action="store_true",
                    help="check auto's plans on the GPU against the float64 reference instead "
                         "of timing")
    ap.add_argument("--output", type=Path, default=HERE / "results")
    args = ap.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    views = [tuple(float(v) for v in text.split(",")) for text in args.views]
    backend, owned = vdtf.backend.as_backend(args.renderer)
    if args.oracle:
        try:
            return oracle(backend, args, views)
        finally:
            if owned:
                backend.release()
    rows, frontiers = [], []
    try:
        for name, vol in available_datasets(args.datasets, toy=args.toy):
            for tf_name, tf in transfer_functions().items():
                for az, el in views:
                    cam = vdtf.Camera.orbit(az, el, size=(args.size, args.size))
                    fixed, autos = run_case(backend, vol, tf, cam, args.tolerances, args.bins)
                    case = f"{name} {tf_name} {az:g},{el:g}"
                    frontiers.append((case, fixed, autos))
                    for a in autos:
                        c = a["cheapest"]
                        rows.append(dict(
                            case=case, tolerance=a["tolerance"], auto_plan=a["plan"],
                            auto_error=a["error"], auto_estimate=a["estimate"],
                            auto_ms=1e3 * a["time"], auto_cached_ms=1e3 * a["cached"],
                            probe_ms=1e3 * a["probe"],
                            cheapest_plan=c[0] if c else "", cheapest_error=c[1] if c else "",
                            cheapest_ms=1e3 * c[2] if c else "",
                            ratio=a["time"] / c[2] if c else "",
                            cached_ratio=a["cached"] / c[2] if c else "",
                            old_default_error=fixed[2][1], old_default_ms=1e3 * fixed[2][2]))
                        print(f"{case} tol {a['tolerance']:g}: auto {a['plan']} err "
                              f"{a['error']:.2e} (est {a['estimate']:.1e}) "
                              f"{1e3 * a['time']:.0f} ms; cheapest "
                              f"{c[0] if c else '-'} {1e3 * c[2] if c else float('nan'):.0f} ms",
                              flush=True)
    finally:
        if owned:
            backend.release()
    write_csv(args.output / "auto_accuracy.csv", rows)
    for tol in args.tolerances:
        sel = [r for r in rows if r["tolerance"] == tol]
        print(f"\ntolerance {tol:g} on {backend.description}, {args.size}², {args.bins} bins")
        print_table(["case", "auto's plan", "error", "auto ms (with estimate / cached)",
                     "cheapest fixed that meets it", "its ms", "ratio", "old default: error, ms"],
                    [[r["case"], r["auto_plan"], f"{r['auto_error']:.2e}",
                      f"{r['auto_ms']:.0f} / {r['auto_cached_ms']:.0f}", r["cheapest_plan"] or "-",
                      f"{r['cheapest_ms']:.0f}" if r["cheapest_ms"] != "" else "-",
                      f"{r['ratio']:.2f} / {r['cached_ratio']:.2f}" if r["ratio"] != "" else "-",
                      f"{r['old_default_error']:.1e}, {r['old_default_ms']:.0f}"] for r in sel])
        over = [r for r in sel if r["auto_error"] > 1.5 * tol]
        print(f"achieved error over 1.5× the tolerance: {len(over)} of {len(sel)}; over 2×: "
              f"{sum(r['auto_error'] > 2 * tol for r in sel)}")
    plot(frontiers, args.output / "auto_accuracy.png")
    return rows


def oracle(backend, args, views):
    """GPU against the float64 reference at auto's plans, and auto against the converged VH."""
    ref = vdtf.ReferenceRenderer()
    rows = []
    for name, vol in available_datasets(args.datasets, toy=args.toy):
        for tf_name, tf in transfer_functions().items():
            for az, el in views:
                cam = vdtf.Camera.orbit(az, el, size=(args.size, args.size))
                truth = backend.visibility_histogram(vol, tf, cam, bins=args.bins, slices=1024,
                                                     integration="quadratic", substeps=4).values
                for tol in args.tolerances:
                    plan, _ = backend.plan(vol, tf, cam, bins=args.bins, tolerance=tol)
                    gpu = backend.visibility_histogram(vol, tf, cam, sampling=plan).values
                    oracle_vh = ref.visibility_histogram(vol, tf, cam, sampling=plan).values
                    rows.append(dict(
                        case=f"{name} {tf_name} {az:g},{el:g}", tolerance=tol,
                        plan=f"{plan.integration} {plan.slices}x{plan.substeps}",
                        gpu_vs_reference=histogram_error(gpu, oracle_vh),
                        auto_vs_converged=histogram_error(gpu, truth)))
                    r = rows[-1]
                    print(f"{r['case']} tol {tol:g}: {r['plan']}: GPU vs reference "
                          f"{r['gpu_vs_reference']:.1e}, vs converged "
                          f"{r['auto_vs_converged']:.1e}", flush=True)
    write_csv(args.output / "auto_oracle.csv", rows)
    worst = max(r["gpu_vs_reference"] for r in rows)
    print(f"\nGPU against the float64 reference at auto's plans: at most {worst:.1e} "
          f"(relative L1) over {len(rows)} plans")
    return rows


def plot(frontiers, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(frontiers)
    cols = min(4, n)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.0 * rows), squeeze=False)
    marks = {"sampled": "o", "preintegrated": "s", "quadratic": "^"}
    for ax, (case, fixed, autos) in zip(axes.ravel(), frontiers):
        for kind, m in marks.items():
            pts = [(t, e) for lab, e, t in fixed if lab.startswith(kind)]
            if pts:
                ax.loglog([1e3 * t for t, _ in pts], [max(e, 1e-9) for _, e in pts], m + "-",
                          ms=3, lw=0.8, label=kind)
        for a in autos:
            ax.loglog(1e3 * a["time"], max(a["error"], 1e-9), "r*", ms=10)
            ax.axhline(a["tolerance"], color="r", lw=0.5, ls=":")
        ax.set_title(case, fontsize=8)
        ax.set_xlabel("ms")
        ax.set_ylabel("VH rel. L1 error")
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=7)
    save_figure(fig, path)


if __name__ == "__main__":
    main()
