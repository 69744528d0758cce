"""How far the demo's pictures are from converged ones (the rings of point sampling).

Runs ``vdtf demo`` (README's main job) with its defaults into a folder, then renders its
``before`` and ``after`` transfer functions again with 4096 point-sampled slices (shaded, the
same camera and colours) and compares the PNGs the demo wrote with those renders written the same
way: the mean absolute difference in [0, 1] units, beside the 8-bit rounding (1/255/2 ≈ 2e-3 at
most, 1/1020 ≈ 1e-3 on average for uniform errors) that any PNG carries. Also prints what the
demo chose (its summary's ``sampling``) and its times.

Usage::

    python benchmarks/demo_accuracy.py                 # 256², as README runs it
    python benchmarks/demo_accuracy.py --size 64       # quicker
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

import vdtf
from vdtf import cli, plot


def read_png(path):
    import matplotlib.image as mpimg

    return np.asarray(mpimg.imread(path), dtype=np.float64)[..., :3]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--converged", type=int, default=4096, help="slices of the comparison")
    ap.add_argument("--output", type=Path, default=None)
    args = ap.parse_args(argv)
    out = args.output or Path(tempfile.mkdtemp(prefix="vdtf-demo-"))
    t0 = time.perf_counter()
    status = cli.main(["demo", "--output", str(out), "--size", str(args.size), "--quiet"])
    seconds = time.perf_counter() - t0
    if status != 0:
        raise SystemExit(f"vdtf demo failed ({status})")
    summary = json.loads((out / "summary.json").read_text())
    vol = vdtf.datasets.tooth()
    cam = vdtf.Camera.orbit(summary["camera"]["azimuth"], summary["camera"]["elevation"],
                            size=tuple(summary["camera"]["size"]))
    rows = []
    with vdtf.Renderer() as r:
        for which in ("before", "after"):
            tf = vdtf.TransferFunction.load(out / f"tf_{which}.json")
            img = r.render(vol, tf, cam, shading=True, slices=args.converged,
                           integration="sampled")
            ref_png = out / f"converged_{which}.png"
            plot.Image(img, background="black").save(ref_png)
            demo = read_png(out / f"{which}.png")
            conv = read_png(ref_png)
            rows.append((which, float(np.mean(np.abs(demo - conv)))))
    print(f"vdtf demo at {args.size}²: {seconds:.1f} s in all ({summary['seconds']}); "
          f"{summary['renderer']}")
    print(f"its plans: {summary['sampling']}")
    print("| image | mean abs difference from the converged render (PNG against PNG) |")
    print("|---|---|")
    for which, err in rows:
        print(f"| {which}.png | {err:.2e} |")
    return rows


if __name__ == "__main__":
    main()
