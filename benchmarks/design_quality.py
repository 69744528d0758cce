"""Semi-automatic design on data the project never tuned for: visibility targets, context, a
hidden core from a cold start, several views; CG against SD (paper §4.2).

Cases (each a Gaussian mixture the user drew, and a target of component shares):

* ``tooth`` (built in), ``foot`` and ``hydrogen`` (``../shared/data``, skipped with a note when
  absent): the target is the shares that *another* design of the same bells (other peaks)
  achieves, so it is feasible by construction; the run starts from the user's design.
* ``core``: three nested shells seen from outside, the core holding ~1e-5 of the visibility at
  the start; target (0.2, 0.3, 0.5), which needs the outer peaks ~100x fainter.
* ``views``: the tooth's target for the mean over four views on a Fibonacci sphere.
* ``head`` (``headsq``, the MRI-head set-up of the issue): no target, the importance on the
  brightest bell; what is measured is the context kept (the least share, at the end, of a bell
  that held >= 5 % at the start; the promise is >= 1 %), with and without the context term.
  ``head (defaults)`` is the same run at the library's defaults (``slices="auto"``, 256 bins):
  the end game of the context floor (target: <= 15 iterations and <= 120 passes, the promise
  kept, the important bell's share x1.5 or more), with the floor as a constraint (the default)
  and as a penalty alone (``options={"active_set": False}``).
* ``hidden``: the three shells with the core at ~5e-5 of the visibility and ``importance`` on
  the core's bins, no target, the defaults (target: the core's share >= 0.2): the default
  visibility term ``-ln s`` against the paper's linear ``E_V = -Σ I·VHn`` (``"paper"``, which
  stops at a local minimum) and ``"kl"``.
* ``region``: the tooth's target for a screen region (the lower middle of the image), measured
  on the region's rays (target: within 0.05); ``whole`` is what the whole image then shows.

Then, on ``core``, the parametrizations of the peaks: ``ln a`` (the default) against linear, for
CG and SD, and scipy's L-BFGS-B (linear, bounded). Last, ``window``: a core inside a shell with
one window; the best of 48 sphere candidates by :func:`vdtf.best_views` (importance on the core,
and the viewpoint entropy; with and without ``refine``) and its angle to the window's axis
(target: <= 25 degrees).

Columns: target and achieved shares, their largest difference (``err``; met when <= 0.05), the
context kept, the important bell's share at the start and the end, iterations, backend passes
and seconds. Writes ``benchmarks/results/design_quality.csv``, ``design_views.csv`` and
``design_quality.png`` (target against achieved).

Usage::

    python benchmarks/design_quality.py                 # GPU renderer (else the reference)
    python benchmarks/design_quality.py --size 32 --slices 32 --bins 32 --maxiter 5 --quick
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import math

import numpy as np

import vdtf
from vdtf.backend import open_renderer

HERE = Path(__file__).resolve().parent
OUT = HERE / "results"
DATA = HERE.parent.parent / "shared" / "data"


def resample(vol, n):
    """``vol`` resampled to about ``n`` voxels along its longest axis (trilinear)."""
    from scipy.ndimage import zoom

    f = min(1.0, n / max(vol.shape))
    data = zoom(vol.data.astype(np.float32), f, order=1) if f < 1 else vol.data
    spacing = tuple(float(s) / f for s in vol.spacing)
    return vdtf.Volume(data, spacing=spacing, value_range=vol.value_range, name=vol.name)


def cases(args):
    """``(name, volume, tf0, camera, kwargs, note)`` for every case that has its data."""
    size = (args.size, args.size)
    tooth = resample(vdtf.datasets.tooth(), args.volume_size)
    tf_tooth = vdtf.GaussianMixture([0.3, 0.55, 0.8], [0.05, 0.05, 0.06], [0.15, 0.3, 0.9])
    yield ("tooth", tooth, tf_tooth, vdtf.Camera.orbit(30, 20, size=size),
           {"design": [0.02, 0.1, 0.9]}, "")
    shared = {}
    if DATA.is_dir():
        for name in ("foot", "hydrogen", "headsq"):
            try:
                shared[name] = vdtf.datasets.load_shared(name, root=DATA)
            except Exception as exc:                      # noqa: BLE001 - reported, not hidden
                print(f"note: {name} not loaded ({exc})")
    else:
        print(f"note: {DATA} is absent: the foot, hydrogen and head cases are skipped")
    if "foot" in shared:
        foot = resample(shared["foot"], args.volume_size)
        yield ("foot", foot, vdtf.GaussianMixture([0.1, 0.25, 0.6], [0.03, 0.05, 0.1],
                                                  [0.15, 0.3, 0.9]),
               vdtf.Camera.orbit(0, 90, size=size), {"design": [0.01, 0.05, 0.9]}, "")
    if "hydrogen" in shared:
        hyd = resample(shared["hydrogen"], args.volume_size)
        yield ("hydrogen", hyd, vdtf.GaussianMixture([0.1, 0.3, 0.7], [0.04, 0.06, 0.08],
                                                     [0.3, 0.3, 0.6]),
               vdtf.Camera.orbit(30, 20, size=size), {"design": [0.02, 0.05, 0.6]}, "")
    core = vdtf.datasets.shells(args.volume_size, radii=(0.95, 0.65, 0.35),
                                values=(0.2, 0.5, 0.8), background=0.0)
    tf_core = vdtf.GaussianMixture([0.2, 0.5, 0.8], [0.04, 0.04, 0.04], [0.6, 0.6, 0.6])
    yield ("core", core, tf_core, vdtf.Camera.orbit(30, 20, size=size),
           {"target": [0.2, 0.3, 0.5], "opacity_unit": 0.12 * args.volume_size / 32}, "")
    yield ("views", tooth, tf_tooth, vdtf.Camera.sphere(4, size=size),
           {"design": [0.02, 0.1, 0.9]}, "")
    if "headsq" in shared:
        head = resample(shared["headsq"], args.volume_size)
        yield ("head", head, vdtf.GaussianMixture([0.12, 0.27, 0.45], [0.03, 0.03, 0.05],
                                                  [0.3, 0.3, 0.6]),
               vdtf.Camera.orbit(90, 10, size=size), {"importance": 2}, "")
    else:
        print("note: the head cases are skipped (headsq is not in ../shared/data)")
    hidden = vdtf.datasets.shells(args.volume_size, radii=(0.95, 0.65, 0.35),
                                  values=(0.2, 0.5, 0.8), background=0.0)
    yield ("hidden", hidden, tf_core, vdtf.Camera.orbit(30, 20, size=size),
           {"importance": 2, "opacity_unit": 0.2 * args.volume_size / 32, "defaults": True},
           "")
    yield ("region", tooth, tf_tooth, vdtf.Camera.orbit(30, 20, size=size),
           {"design": [0.02, 0.1, 0.9], "region": region_box(args.size)}, "")


def region_box(n):
    """The lower middle of an ``n``-pixel image: columns n/4 .. 3n/4, rows n/2 .. n."""
    return (n // 4, n // 2, 3 * n // 4, n)


def mean_shares(renderer, vol, tf, cams, **kw):
    cams = cams if isinstance(cams, list) else [cams]
    out = []
    for c in cams:
        vh = vdtf.backend.visibility_histogram(renderer, vol, tf, c, **kw)
        out.append(vh.component_shares(tf))
    return np.mean(out, axis=0)


def run_case(renderer, name, vol, tf0, cam, spec, args, method, context="auto", options=None,
             defaults=None, visibility_energy="auto", label=None):
    """One optimization and its row. ``defaults`` (default: the spec's) runs the library's
    sampling defaults (``slices="auto"``, 256 bins) instead of ``--bins``/``--slices``."""
    defaults = spec.get("defaults", False) if defaults is None else defaults
    kw = {} if defaults else dict(bins=args.bins, slices=args.slices)
    if "opacity_unit" in spec:
        kw["opacity_unit"] = spec["opacity_unit"]
    if "region" in spec:
        kw["region"] = spec["region"]
    opt = dict(method=method, renderer=renderer, options={"maxiter": args.maxiter,
                                                           **(options or {})},
               visibility_energy=visibility_energy, **kw)
    target = None
    if "design" in spec:
        design = vdtf.GaussianMixture(tf0.means, tf0.sigmas, spec["design"])
        target = mean_shares(renderer, vol, design, cam, **kw)
    elif "target" in spec:
        target = np.array(spec["target"], dtype=float)
    j = spec.get("importance")
    if target is not None:
        opt.update(visibility_target=target, fit="amplitudes")
    else:
        opt.update(importance=vdtf.GaussianMixture([tf0.means[j]], [tf0.sigmas[j]], [1.0]),
                   context=context)
    t0 = time.perf_counter()
    res = vdtf.optimize(vol, tf0, cam, **opt)
    dt = time.perf_counter() - t0
    start, end = res.start_shares, res.shares
    kept = start >= 0.05
    whole = ""
    if "region" in spec:
        seen = mean_shares(renderer, vol, res.tf, cam, **{k: v for k, v in kw.items()
                                                          if k != "region"})
        whole = " ".join(f"{v:.3f}" for v in seen)
    row = {"case": label or name, "method": method, "context": str(context),
           "log_amplitudes": (options or {}).get("log_amplitudes", True),
           "E_V": res.energy.visibility_energy,
           "sampling": "defaults" if defaults else "fixed",
           "target": "" if target is None else " ".join(f"{v:.3f}" for v in target),
           "start": " ".join(f"{v:.2e}" for v in start),
           "achieved": " ".join(f"{v:.3f}" for v in end),
           "err": "" if target is None else f"{np.max(np.abs(end - target)):.3f}",
           "context_kept": f"{np.min(end[kept]):.3f}" if kept.any() else "",
           "important": ("" if j is None or target is not None else
                         f"{start[j]:.2e} -> {end[j]:.3f} (x{end[j] / start[j]:.3g})"),
           "whole": whole,
           "nit": res.nit, "passes": res.passes, "seconds": f"{dt:.1f}",
           "message": res.message}
    return row, target, end


def window_phantom(n, axis=(0.6, -0.5, 0.62), half_angle=30.0):
    """A shell (value 0.3, radii 0.7-0.92) with a round window of ``half_angle`` degrees about
    ``axis`` (world x, y, z) around a core (0.8, radius 0.35), smoothed; and the unit axis."""
    from scipy.ndimage import gaussian_filter

    u = np.asarray(axis, dtype=float)
    u /= np.linalg.norm(u)
    c = np.linspace(-1, 1, n)
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    r = np.sqrt(x * x + y * y + z * z)
    cos = (x * u[0] + y * u[1] + z * u[2]) / np.maximum(r, 1e-9)
    d = np.zeros_like(r)
    d[(r > 0.7) & (r < 0.92) & (cos < math.cos(math.radians(half_angle)))] = 0.3
    d[r < 0.35] = 0.8
    return vdtf.Volume(gaussian_filter(d, 0.8).astype(np.float32), value_range=(0.0, 1.0)), u


def view_rows(renderer, args):
    """The window case: the best of 48 sphere views by each criterion, and its angle to the
    window's axis."""
    vol, axis = window_phantom(args.volume_size)
    tf = vdtf.GaussianMixture([0.3, 0.8], [0.06, 0.06], [0.5, 0.6])
    core = vdtf.GaussianMixture([0.8], [0.06], [1.0])
    cams = vdtf.Camera.sphere(48, size=(args.size, args.size))

    def angle(cam):
        d = vdtf.views.view_direction(cam)
        return math.degrees(math.acos(float(np.clip(d @ axis, -1.0, 1.0))))

    closest = min(angle(c) for c in cams)
    rows = []
    for criterion, kw in (("importance", {"importance": core}), ("entropy", {})):
        for refine in (False, True):
            t0 = time.perf_counter()
            r = vdtf.best_views(vol, tf, cams, criterion=criterion, refine=refine,
                                renderer=renderer, bins=args.bins, slices=args.slices, **kw)
            rows.append({"case": "window", "criterion": criterion, "refine": refine,
                         "best_angle": f"{angle(r.best):.1f}",
                         "closest_candidate": f"{closest:.1f}",
                         "score": f"{r.scores[0]:.4g}", "passes": r.passes,
                         "seconds": f"{time.perf_counter() - t0:.1f}"})
    return rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--renderer", default="auto", help="auto, gpu or reference")
    p.add_argument("--size", type=int, default=96, help="image width and height (pixels)")
    p.add_argument("--slices", type=int, default=96)
    p.add_argument("--bins", type=int, default=96)
    p.add_argument("--volume-size", type=int, default=64,
                   help="volumes are resampled to about this many voxels per axis")
    p.add_argument("--maxiter", type=int, default=40)
    p.add_argument("--quick", action="store_true", help="CG only, no parametrization study")
    p.add_argument("--output", type=Path, default=OUT)
    args = p.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    renderer, owned, description = open_renderer(args.renderer)
    print(f"renderer: {description}; {args.size}² px, {args.slices} slices, {args.bins} bins, "
          f"volumes ~{args.volume_size}³, maxiter {args.maxiter}")
    rows, plots, views = [], [], []
    try:
        for name, vol, tf0, cam, spec, _ in cases(args):
            methods = ("cg",) if args.quick else ("cg", "sd")
            if name == "hidden":
                for method, energy in ((("cg", "auto"),) if args.quick else
                                       (("cg", "auto"), ("sd", "auto"), ("cg", "paper"),
                                        ("sd", "paper"), ("L-BFGS-B", "paper"),
                                        ("cg", "kl"))):
                    rows.append(run_case(renderer, name, vol, tf0, cam, spec, args, method,
                                         visibility_energy=energy)[0])
                continue
            for method in methods:
                row, target, end = run_case(renderer, name, vol, tf0, cam, spec, args, method)
                rows.append(row)
                if method == "cg" and target is not None:
                    plots.append((name, target, end))
                if "importance" in spec:
                    rows.append(run_case(renderer, name, vol, tf0, cam, spec, args, method,
                                         context=None)[0])
            if name == "head":
                label = "head (defaults)"
                rows.append(run_case(renderer, name, vol, tf0, cam, spec, args, "cg",
                                     defaults=True, label=label)[0])
                if not args.quick:
                    rows.append(run_case(renderer, name, vol, tf0, cam, spec, args, "cg",
                                         defaults=True, label=label + ", penalty only",
                                         options={"active_set": False})[0])
                    rows.append(run_case(renderer, name, vol, tf0, cam, spec, args, "sd",
                                         defaults=True, label=label)[0])
                    rows.append(run_case(renderer, name, vol, tf0, cam, spec, args, "cg",
                                         defaults=True, label=label + ", paper E_V",
                                         visibility_energy="paper")[0])
            if name == "core" and not args.quick:
                for method, log in (("cg", False), ("sd", False), ("L-BFGS-B", None)):
                    options = {} if log is None else {"log_amplitudes": log}
                    row = run_case(renderer, name, vol, tf0, cam, spec, args, method,
                                   options=options)[0]
                    if log is None:
                        row["log_amplitudes"] = "(θ)"
                    rows.append(row)
        views = view_rows(renderer, args)
    finally:
        if owned and renderer is not None:
            renderer.release()
    cols = ["case", "method", "log_amplitudes", "E_V", "sampling", "context", "target", "start",
            "achieved", "err", "context_kept", "important", "whole", "nit", "passes", "seconds"]
    widths = {c: max(len(c), *(len(str(r[c])) for r in rows)) for c in cols}
    print("  ".join(c.ljust(widths[c]) for c in cols))
    for r in rows:
        print("  ".join(str(r[c]).ljust(widths[c]) for c in cols))
    with open(args.output / "design_quality.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols + ["message"])
        w.writeheader()
        w.writerows(rows)
    vcols = list(views[0])
    print()
    print("  ".join(vcols))
    for r in views:
        print("  ".join(str(r[c]) for c in vcols))
    with open(args.output / "design_views.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=vcols)
        w.writeheader()
        w.writerows(views)
    if plots:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(plots), figsize=(2.6 * len(plots), 2.6), squeeze=False)
        for ax, (name, target, end) in zip(axes[0], plots):
            k = np.arange(len(target))
            ax.bar(k - 0.18, target, 0.36, label="target", color="0.7")
            ax.bar(k + 0.18, end, 0.36, label="achieved (CG)", color="tab:purple")
            ax.set_title(name)
            ax.set_xticks(k, [f"bell {i}" for i in k])
            ax.set_ylim(0, 1)
        axes[0][0].set_ylabel("share of the visibility")
        axes[0][0].legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(args.output / "design_quality.png", dpi=100)
    print(f"wrote {args.output / 'design_quality.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
