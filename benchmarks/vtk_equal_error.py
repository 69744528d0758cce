"""Speed against VTK at equal image error: the comparison a user makes.

Equal settings are not equal accuracy. For the tooth at 256² this script renders

* with pyvista's GPU volume mapper (``add_volume(..., mapper="gpu")``, in a separate process) at
  several sample distances (the slice spacing of 128 … 1024 slices), timed with the screenshot
  that brings the image back, and each image's error against VTK's own converged image (its
  step at 4096 slices);
* with vdtf's ``render()`` point-sampled at the same slice counts, and with the default
  ``slices="auto"`` at a range of image tolerances, each against vdtf's converged image
  (point sampling at 4096 slices); auto's time includes its estimate (an empty plan cache);

every image as 8-bit RGBA, as a screenshot is (the error is the mean absolute difference in
[0, 1] units), and reports vdtf's time at the error VTK reaches at 512 steps (interpolated on
vdtf's auto curve in log-log) against VTK's time there: the target is ≤ 0.7×.

Usage::

    python benchmarks/vtk_equal_error.py
    python benchmarks/vtk_equal_error.py --size 128 --repeats 1      # quicker
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import vdtf
from bench_common import load_dataset, median_time, print_table, write_csv
from pyvista_timing import pyvista_time

HERE = Path(__file__).resolve().parent
STEPS = (128, 256, 512, 1024)
TOLERANCES = (4e-3, 2e-3, 1e-3, 5e-4, 2.5e-4)
TF = vdtf.GaussianMixture([0.33, 0.55, 0.8], [0.05, 0.05, 0.06], [0.1, 0.3, 0.9])


def eight_bit(img):
    return np.round(np.clip(np.asarray(img, np.float64), 0.0, 1.0) * 255.0) / 255.0


def err(a, b):
    return float(np.mean(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64))))


def at_error(points, target):
    """Time at ``target`` error on a curve of ``(error, seconds)`` (log-log interpolation;
    ``None`` outside the curve)."""
    pts = sorted(points)
    for (e0, t0), (e1, t1) in zip(pts, pts[1:]):
        if e0 <= target <= e1 and e0 > 0 and e1 > e0:
            w = (np.log(target) - np.log(e0)) / (np.log(e1) - np.log(e0))
            return float(np.exp(np.log(t0) + w * (np.log(t1) - np.log(t0))))
    return None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--converged", type=int, default=4096)
    ap.add_argument("--toy", action="store_true", help="every 8th voxel (for the tests)")
    ap.add_argument("--output", type=Path, default=HERE / "results")
    args = ap.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    vol = load_dataset("tooth", args.toy)
    cam = vdtf.Camera.orbit(30, 20, size=(args.size, args.size))
    tmp = Path(tempfile.mkdtemp(prefix="vdtf-vtk-"))
    rows = []
    vtk_images = {}
    for n in STEPS + (args.converged,):
        t = pyvista_time("tooth", TF, args.size, n, args.repeats if n in STEPS else 1,
                         toy=args.toy, readback=True, save=tmp / f"vtk{n}.npy")
        vtk_images[n] = (np.load(tmp / f"vtk{n}.npy").astype(np.float64) / 255.0, t)
    vtk_ref = vtk_images[args.converged][0]
    vtk = [(err(vtk_images[n][0], vtk_ref), vtk_images[n][1]) for n in STEPS]
    for n, (e, t) in zip(STEPS, vtk):
        rows.append(dict(who="vtk", setting=f"{n} steps", error=e, ms=1e3 * t))
    with vdtf.Renderer() as r:
        ref = eight_bit(r.render(vol, TF, cam, slices=args.converged, integration="sampled"))

        def timed(fn):
            return median_time(fn, args.repeats)

        fixed = []
        for n in STEPS:
            t, img = timed(lambda: r.render(vol, TF, cam, slices=n, integration="sampled"))
            fixed.append((err(eight_bit(img), ref), t))
            rows.append(dict(who="vdtf", setting=f"sampled {n}", error=fixed[-1][0], ms=1e3 * t))
        auto = []
        for tol in TOLERANCES:
            def fresh():
                r.auto_plans = None
                return r.render(vol, TF, cam, tolerance=tol)

            t, img = timed(fresh)
            info = img.info
            plan = f"{info['integration']} {info['slices']}" + (
                f"×{info['substeps']}" if info["substeps"] > 1 else "")
            auto.append((err(eight_bit(img), ref), t))
            rows.append(dict(who="vdtf auto", setting=f"tolerance {tol:g}: {plan}",
                             error=auto[-1][0], ms=1e3 * t))
        description = r.description
    write_csv(args.output / "vtk_equal_error.csv", rows)
    print(f"tooth at {args.size}², 8-bit RGBA, each against its own converged image; "
          f"{description}")
    print_table(["who", "setting", "error", "ms"],
                [[x["who"], x["setting"], f"{x['error']:.2e}", f"{x['ms']:.0f}"] for x in rows])
    e512, t512 = vtk[STEPS.index(512)]
    t_auto = at_error(auto, e512)
    t_fixed = at_error(fixed, e512)
    print(f"\nVTK at 512 steps: error {e512:.2e} in {1e3 * t512:.0f} ms")
    for name, t in (("vdtf auto (estimate included)", t_auto), ("vdtf sampled", t_fixed)):
        if t is None:
            print(f"{name}: this error is outside its curve")
        else:
            print(f"{name} at that error: {1e3 * t:.0f} ms = {t / t512:.2f}× VTK's time "
                  f"(target ≤ 0.7×)")
    return rows


if __name__ == "__main__":
    main()
