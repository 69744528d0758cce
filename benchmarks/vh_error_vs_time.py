"""Visibility histogram: error against run time for every method (paper Figs. 4 and 5).

For each data set and resolution r (an r×r window and r slices) it times the GPU methods
("compute", "scatter", "gather") and the float64 numpy reference, and measures each one's error
against a converged histogram (the GPU compute path at the finest sampling, itself checked
against the float64 reference at equal settings). The error is the L1 distance of the normalized
histograms (both sum to 1). It also prints, as ratios measured in the same run:

* compute ÷ a bare shader that samples and composites the same samples (the limit);
* reference ÷ compute;
* ``render()`` ÷ pyvista's ``add_volume`` with the GPU mapper at the same window and sample
  distance (exact shader interpolation, and ``filtering="texture"`` like VTK's mapper).

Writes ``benchmarks/results/vh_error_vs_time.csv``, ``…_ratios.csv`` and a log-log plot.

**Both integrations** (``vh_integration.csv``, ``vh_integration.png``, and a markdown table for
docs/benchmarks.md): on the compute path, for wide (σ = 0.05) and narrow (σ = 0.013) bells,
``integration="sampled"`` at 0.25 … 128 samples per voxel of depth and
``integration="preintegrated"`` and ``"quadratic"`` with ``substeps`` 1 … 8 (their "samples per
voxel" are the segments per voxel of path: the voxel planes a ray crosses per voxel,
``Σ_i |f_i|·u/s_i`` for the view direction ``f``, times the substeps, plus the slab boundaries;
a quadratic piece interpolates twice), each timed and measured against a converged VH
(``"quadratic"`` with 16 substeps, itself compared with point sampling at 8192 slices). For each
pre-integrated point the table gives the samples per voxel that point sampling needs for the
same error (log-log interpolation of its curve) and the time it takes there.

Usage::

    python benchmarks/vh_error_vs_time.py                 # 64..512, foot + tooth
    python benchmarks/vh_error_vs_time.py --sizes 64 128  # quicker
"""

from __future__ import annotations

import argparse
import csv
import itertools
import sys
from pathlib import Path

import numpy as np

import vdtf
from vdtf import reference
from bench_common import median_time, save_figure
from pyvista_timing import pyvista_time

HERE = Path(__file__).resolve().parent
OUT = HERE / "results"

# methods and the largest resolution each is run at (the slow ones stop early)
LIMITS = {"compute": 512, "scatter": 256, "gather": 128, "reference": 512}


def datasets():
    out = {}
    try:
        out["foot"] = vdtf.datasets.load_shared("foot")
    except FileNotFoundError as exc:
        print(f"note: foot preview not found ({exc}); running on the tooth only")
    out["tooth"] = vdtf.datasets.tooth()
    return out


def transfer_function(name):
    if name == "foot":  # skin / flesh / bone (paper Fig. 1a)
        return vdtf.GaussianMixture([0.18, 0.35, 0.75], [0.04, 0.05, 0.08], [0.08, 0.2, 0.9])
    return vdtf.GaussianMixture([0.33, 0.55, 0.8], [0.05, 0.05, 0.06], [0.1, 0.3, 0.9])


timed = median_time  # (median seconds, result) after a warm-up: compile, upload


def l1(p, q):
    return float(np.abs(p - q).sum())




def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[64, 128, 256, 512])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--bins", type=int, default=256)
    ap.add_argument("--converged", type=int, default=None,
                    help="resolution of the converged histogram (default 2 x the largest size)")
    ap.add_argument("--no-pyvista", action="store_true")
    ap.add_argument("--output", type=Path, default=OUT)
    ap.add_argument("--study-size", type=int, default=128,
                    help="window side of the integration study (0: leave it out)")
    ap.add_argument("--study-converged", type=int, default=8192,
                    help="slices of the point-sampled check of the converged VH")
    ap.add_argument("--only-study", action="store_true",
                    help="run the integration study alone")
    args = ap.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    rows, ratios = [], []
    with vdtf.Renderer() as rnd:
        print(f"renderer: {rnd.renderer_string}")
        if args.study_size > 0:
            integration_study(rnd, args)
        if args.only_study:
            return 0
        for name, vol in datasets().items():
            tf = transfer_function(name)
            conv_r = args.converged or 2 * max(args.sizes)
            cam_conv = vdtf.Camera.orbit(30, 20, size=(min(conv_r, 1024),) * 2)
            conv = rnd.visibility_histogram(vol, tf, cam_conv, bins=args.bins, slices=conv_r)
            conv_n = conv.normalized()
            # the converged GPU histogram against the float64 reference at equal settings
            chk_cam = vdtf.Camera.orbit(30, 20, size=(128, 128))
            chk_g = rnd.visibility_histogram(vol, tf, chk_cam, bins=args.bins, slices=256)
            chk_r = reference.visibility_histogram(vol, tf, chk_cam, bins=args.bins, slices=256)
            chk = l1(chk_g.values, chk_r.values) / chk_r.total
            print(f"\n{name}: {vol!r}\nconverged: compute at {cam_conv.size[0]}² x {conv_r} "
                  f"slices; GPU vs float64 reference at 128² x 256: relative L1 {chk:.2e}")
            print(f"{'r':>5} {'method':>10} {'time [s]':>10} {'error':>10}")
            for r in args.sizes:
                cam = vdtf.Camera.orbit(30, 20, size=(r, r))
                kw = dict(bins=args.bins, slices=r)
                reps = args.repeats if r <= 256 else 1
                for method, limit in LIMITS.items():
                    if r > limit:
                        continue
                    if method == "reference":
                        t, vh = timed(lambda: reference.visibility_histogram(vol, tf, cam, **kw),
                                      1 if r >= 256 else reps)
                    else:
                        t, vh = timed(lambda: rnd.visibility_histogram(vol, tf, cam,
                                                                      method=method, **kw), reps)
                    err = l1(vh.normalized(), conv_n)
                    rows.append(dict(dataset=name, r=r, method=method, seconds=t, error=err))
                    print(f"{r:>5} {method:>10} {t:>10.4f} {err:>10.2e}")
                t_bare, _ = timed(lambda: rnd.transmittance(vol, tf, cam, **kw), reps)
                t_comp = next(x["seconds"] for x in rows if x["dataset"] == name and
                              x["r"] == r and x["method"] == "compute")
                t_ref = next((x["seconds"] for x in rows if x["dataset"] == name and
                              x["r"] == r and x["method"] == "reference"), float("nan"))
                t_render, _ = timed(lambda: rnd.render(vol, tf, cam, **kw), reps)
                t_render_tex, _ = timed(lambda: rnd.render(vol, tf, cam, filtering="texture",
                                                           **kw), reps)
                t_pv = float("nan")
                if not args.no_pyvista:
                    try:
                        t_pv = pyvista_time(name, tf, r, r, max(reps, 3))
                    except Exception as exc:  # pyvista without a working GPU mapper
                        print(f"note: pyvista timing failed: {exc}")
                ratios.append(dict(dataset=name, r=r, bare=t_bare, compute=t_comp,
                                   reference=t_ref, render=t_render, pyvista=t_pv,
                                   compute_over_bare=t_comp / t_bare,
                                   reference_over_compute=t_ref / t_comp,
                                   render_over_pyvista=t_render / t_pv,
                                   render_texture=t_render_tex,
                                   render_texture_over_pyvista=t_render_tex / t_pv))
    with open(args.output / "vh_error_vs_time.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    with open(args.output / "vh_error_vs_time_ratios.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(ratios[0]))
        w.writeheader()
        w.writerows(ratios)
    print("\nratios measured in this run (targets on llvmpipe: compute/bare <= 1.3, "
          "reference/compute >= 20 at 256, render/pyvista <= 1)")
    print(f"{'data':>6} {'r':>5} {'compute/bare':>13} {'ref/compute':>12} {'render/pyvista':>15} "
          f"{'render(texture)/pyvista':>24}")
    for x in ratios:
        print(f"{x['dataset']:>6} {x['r']:>5} {x['compute_over_bare']:>13.2f} "
              f"{x['reference_over_compute']:>12.1f} {x['render_over_pyvista']:>15.2f} "
              f"{x['render_texture_over_pyvista']:>24.2f}")
    plot(rows, args.output / "vh_error_vs_time.png")
    return 0


SPV = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0)
SUBSTEPS = (1, 2, 4, 8)
PREINTEGRATIONS = ("preintegrated", "quadratic")
WIDTHS = {"wide": 0.05, "narrow": 0.013}


def study_tf(name, sigma):
    means = [0.18, 0.35, 0.75] if name == "foot" else [0.33, 0.55, 0.8]
    amps = [0.08, 0.2, 0.9] if name == "foot" else [0.1, 0.3, 0.9]
    return vdtf.GaussianMixture(means, [sigma] * 3, amps)


def _interp_loglog(xs, ys, y):
    """x where the (decreasing) curve ys(xs) reaches y, log-log; None outside its range."""
    lx, ly = np.log(np.asarray(xs)), np.log(np.maximum(np.asarray(ys), 1e-300))
    target = np.log(max(y, 1e-300))
    for i in range(len(xs) - 1):
        a, b = ly[i], ly[i + 1]
        if (a - target) * (b - target) <= 0 and a != b:
            return float(np.exp(lx[i] + (target - a) * (lx[i + 1] - lx[i]) / (b - a)))
    return None


def integration_study(rnd, args):
    """Error against samples and time for both integrations (see the module docstring)."""
    out_rows, table = [], []
    size = args.study_size
    for name, vol in datasets().items():
        cam = vdtf.Camera.orbit(30, 20, size=(size, size))
        plan = vdtf.sampling.plan_slices(vol, cam, 1)
        depth = plan.ds / plan.unit                      # the slab range in voxels (u)
        f = np.abs(plan.camera.forward)
        planes = float(np.sum(f * plan.unit / np.asarray(vol.spacing)))  # per voxel of path
        for width, sigma in WIDTHS.items():
            tf = study_tf(name, sigma)
            kw = dict(bins=args.bins, method="compute")
            conv = rnd.visibility_histogram(vol, tf, cam, slices=1,
                                            integration="quadratic", substeps=16, **kw)
            conv_n = conv.normalized()
            fine = rnd.visibility_histogram(vol, tf, cam, slices=args.study_converged, **kw)
            print(f"\nintegration study, {name}, {width} bells (sigma {sigma}), {size}² px, "
                  f"{depth:.0f} voxels deep, {planes:.2f} voxel planes per voxel of path; "
                  f"converged (quadratic, 16 substeps) vs {args.study_converged} point "
                  f"samples: L1 {l1(fine.normalized(), conv_n):.2e}")
            print(f"{'integration':>14} {'spv':>6} {'time [s]':>9} {'error':>9}")
            pts = {"sampled": [], "preintegrated": [], "quadratic": []}
            for spv in SPV:
                slices = max(1, int(round(spv * depth)))
                t, vh = timed(lambda: rnd.visibility_histogram(vol, tf, cam, slices=slices,
                                                               **kw), args.repeats)
                pts["sampled"].append((slices / depth, t, l1(vh.normalized(), conv_n)))
            for m, integ in itertools.product(SUBSTEPS, PREINTEGRATIONS):
                t, vh = timed(lambda: rnd.visibility_histogram(
                    vol, tf, cam, slices=1, integration=integ, substeps=m, **kw),
                    args.repeats)
                pts[integ].append((planes * m + 1.0 / depth, t, l1(vh.normalized(), conv_n)))
            for integ, p in pts.items():
                for spv, t, err in p:
                    out_rows.append(dict(dataset=name, bells=width, sigma=sigma,
                                         integration=integ, samples_per_voxel=spv, seconds=t,
                                         error=err))
                    print(f"{integ:>14} {spv:>6.2f} {t:>9.4f} {err:>9.2e}")
            s_spv, s_t, s_err = zip(*pts["sampled"])
            for integ, spv, t, err in [(i, *p) for i in PREINTEGRATIONS for p in pts[i]]:
                need = _interp_loglog(s_spv, s_err, err)
                t_need = None if need is None else _interp_loglog_time(s_spv, s_t, need)
                # point sampling's error at the same time (log-log along its time axis; None
                # outside the times it was measured at)
                order = np.argsort(s_t)
                ts, es = np.asarray(s_t)[order], np.asarray(s_err)[order]
                e_same = None
                if ts[0] <= t <= ts[-1]:
                    e_same = float(np.exp(np.interp(np.log(t), np.log(ts),
                                                    np.log(np.maximum(es, 1e-300)))))
                table.append(dict(dataset=name, bells=width, integration=integ, spv=spv,
                                  error=err, seconds=t,
                                  sampled_spv=need, sampled_seconds=t_need,
                                  sampled_error_same_time=e_same))
    if not out_rows:
        return
    with open(args.output / "vh_integration.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(out_rows[0]))
        w.writeheader()
        w.writerows(out_rows)
    print("\npre-integration against point sampling at equal error (compute path):")
    print("| data | bells | integration | spv | error | time [ms] | sampled spv for that "
          "error | samples ratio | sampled time [ms] | time ratio | sampled error at equal "
          "time |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for x in table:
        if x["sampled_spv"] is None:
            srows = _rows_of(out_rows, x, "sampled")
            best = min(e for d, b, i, v, tt, e in srows)
            if x["error"] < best:   # lower bounds: point sampling at its finest is still worse
                v_max, t_max = max((v, tt) for d, b, i, v, tt, e in srows)
                cells = [f"beyond {SPV[-1]:g}", f"> {v_max / x['spv']:.1f}×",
                         f"> {1e3 * t_max:.1f}", f"> {t_max / x['seconds']:.2f}×"]
            else:
                cells = [f"below {SPV[0]:g}", "-", "-", "-"]
        else:
            cells = [f"{x['sampled_spv']:.2f}", f"{x['sampled_spv'] / x['spv']:.2f}×",
                     f"{1e3 * x['sampled_seconds']:.1f}",
                     f"{x['sampled_seconds'] / x['seconds']:.2f}×"]
        e_same = x["sampled_error_same_time"]
        cells.append("-" if e_same is None else f"{e_same:.2e}")
        print(f"| {x['dataset']} | {x['bells']} | {x['integration']} | {x['spv']:.2f} | "
              f"{x['error']:.2e} | "
              f"{1e3 * x['seconds']:.1f} | " + " | ".join(cells) + " |")
    plot_study(out_rows, args.output / "vh_integration.png")


def _rows_of(rows, x, integ):
    return [(r["dataset"], r["bells"], r["integration"], r["samples_per_voxel"], r["seconds"],
             r["error"]) for r in rows if r["dataset"] == x["dataset"] and
            r["bells"] == x["bells"] and r["integration"] == integ]


def _interp_loglog_time(xs, ts, x):
    lx, lt = np.log(np.asarray(xs)), np.log(np.asarray(ts))
    return float(np.exp(np.interp(np.log(x), lx, lt)))


def plot_study(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = sorted({(r["dataset"], r["bells"]) for r in rows})
    fig, axes = plt.subplots(2, len(keys), figsize=(4.2 * len(keys), 7), squeeze=False)
    for j, (name, bells) in enumerate(keys):
        for integ, style in (("sampled", "o-"), ("preintegrated", "s-"), ("quadratic", "^-")):
            pts = [(r["samples_per_voxel"], r["seconds"], max(r["error"], 1e-9)) for r in rows
                   if r["dataset"] == name and r["bells"] == bells and r["integration"] == integ]
            spv, t, e = zip(*pts)
            axes[0, j].loglog(spv, e, style, label=integ)
            axes[1, j].loglog(t, e, style, label=integ)
        axes[0, j].set_title(f"{name}, {bells} bells")
        axes[0, j].set_xlabel("samples (segments) per voxel")
        axes[1, j].set_xlabel("time [s]")
        for ax in axes[:, j]:
            ax.set_ylabel("L1 error of the normalized VH")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend()
    save_figure(fig, path)
    print(f"wrote {path}")


def plot(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted({x["dataset"] for x in rows})
    fig, axes = plt.subplots(1, len(names), figsize=(5 * len(names), 4), squeeze=False)
    for ax, name in zip(axes[0], names):
        for method in LIMITS:
            pts = [(x["seconds"], max(x["error"], 1e-8), x["r"]) for x in rows
                   if x["dataset"] == name and x["method"] == method]
            if not pts:
                continue
            t, e, r = zip(*pts)
            ax.loglog(t, e, "o-", label=method)
            for ti, ei, ri in pts:
                ax.annotate(str(ri), (ti, ei), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("L1 error of the normalized VH")
        ax.set_title(name)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
    save_figure(fig, path)
    print(f"wrote {path}")


if __name__ == "__main__":
    sys.exit(main())
