"""Speed of ``render()`` against pyvista's GPU volume mapper, readback counted on both sides.

For the tooth (built in) and the foot (shared data; a missing file is skipped with a note) at
256² and 512² windows, with the same camera and sample distance (``slices`` = the window side, VTK's
``SampleDistance`` = vdtf's slice spacing; ``--views`` adds other orbits than the default
(30°, 20°), e.g. rays along one axis of the data), it times:

* ``vtk``: pyvista's ``add_volume(..., mapper="gpu")``, ``render()`` plus ``screenshot()`` (the
  image back in numpy), in a separate process so that the two OpenGL contexts stay apart;
* ``exact@1/255`` and ``exact@1e-6``: vdtf's ``render()`` (exact shader interpolation) with
  early ray termination at VTK's threshold (a ray stops once its alpha passes 1 − 1/255,
  ``g_opacityThreshold`` in ``vtkVolumeShaderComposer.h``) and at vdtf's default;
* ``skip@1/255``: the same with empty-space skipping, ``skip_threshold=1e-5``;
* ``texture@1/255``: ``filtering="texture"`` (the texture unit's filter, like VTK's), skipping on;
* ``vh`` and ``bare``: the compute visibility histogram and the bare pass over the same samples;
* the profile of the exact path by what it is made of: ``voxel@1/255`` is ``exact@1/255`` with
  the data texture in the voxel layout (eight ``texelFetch`` a trilinear sample, where the
  default layout takes one: cells for the tooth, ``"pair"`` for the foot; the layouts
  against each other: ``layout_speed.py``), ``nearest@1/255`` with nearest interpolation (one
  fetch and no arithmetic: the floor of what interpolation can cost);

and reports each as a ratio to ``vtk`` (``vh`` to ``bare``), with the fraction of bricks skipped.
Writes ``benchmarks/results/vtk_speed.csv``.

Usage::

    python benchmarks/vtk_speed.py                       # tooth + foot, 256 and 512
    python benchmarks/vtk_speed.py --sizes 256 --repeats 3
    python benchmarks/vtk_speed.py --sizes 256 --views 30,20 0,0 90,0 0,90   # rays along x, y, z
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import vdtf
from bench_common import (available_datasets, median_time, print_table, scene_arguments,
                          write_csv)
from pyvista_timing import pyvista_time

HERE = Path(__file__).resolve().parent
OUT = HERE / "results"

#: VTK's early-termination threshold on the transmittance (alpha > 1 − 1/255 stops a ray).
VTK_MIN_TRANSMITTANCE = 1.0 / 255.0
#: The skipping threshold of the timed runs (vdtf.gl.bricks states the error bound).
SKIP = 1e-5


def transfer_function(name):
    if name == "foot":  # skin / flesh / bone (paper Fig. 1a)
        return vdtf.GaussianMixture([0.18, 0.35, 0.75], [0.04, 0.05, 0.08], [0.08, 0.2, 0.9])
    return vdtf.GaussianMixture([0.33, 0.55, 0.8], [0.05, 0.05, 0.06], [0.1, 0.3, 0.9])


def timed(fn, repeats):
    """Median seconds after a warm-up (compile, upload, brick grid)."""
    return median_time(fn, repeats)[0]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    scene_arguments(ap, OUT)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-pyvista", action="store_true")
    args = ap.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    rows = []
    with vdtf.Renderer() as rnd, vdtf.Renderer(data_layout="voxel") as rnd_voxel:
        print(f"renderer: {rnd.renderer_string}")
        for name, vol in available_datasets(args.datasets, args.toy):
            tf = transfer_function(name)
            for (az, el), r in itertools.product(args.views, args.sizes):
                cam = vdtf.Camera.orbit(az, el, size=(r, r))
                kw = dict(bins=args.bins, slices=r)
                vtk = float("nan")
                if not args.no_pyvista:
                    try:
                        vtk = pyvista_time(name, tf, r, r, args.repeats, toy=args.toy,
                                           readback=True, view=(az, el))
                    except Exception as exc:  # pyvista without a working GPU mapper
                        print(f"note: pyvista timing failed: {exc}")
                t = {
                    "exact@1/255": timed(lambda: rnd.render(
                        vol, tf, cam, min_transmittance=VTK_MIN_TRANSMITTANCE, **kw),
                        args.repeats),
                    "exact@1e-6": timed(lambda: rnd.render(vol, tf, cam, **kw), args.repeats),
                    "skip@1/255": timed(lambda: rnd.render(
                        vol, tf, cam, min_transmittance=VTK_MIN_TRANSMITTANCE,
                        skip_threshold=SKIP, **kw), args.repeats),
                    "texture@1/255": timed(lambda: rnd.render(
                        vol, tf, cam, min_transmittance=VTK_MIN_TRANSMITTANCE,
                        filtering="texture", skip_threshold=SKIP, **kw), args.repeats),
                    "voxel@1/255": timed(lambda: rnd_voxel.render(
                        vol, tf, cam, min_transmittance=VTK_MIN_TRANSMITTANCE, **kw),
                        args.repeats),
                    "nearest@1/255": timed(lambda: rnd.render(
                        vol, tf, cam, min_transmittance=VTK_MIN_TRANSMITTANCE,
                        interpolation="nearest", **kw), args.repeats),
                    "vh": timed(lambda: rnd.visibility_histogram(vol, tf, cam, method="compute",
                                                                 **kw), args.repeats),
                    "bare": timed(lambda: rnd.transmittance(vol, tf, cam, **kw), args.repeats),
                }
                skipped = rnd.visibility_histogram(vol, tf, cam, method="compute",
                                                   skip_threshold=SKIP, **kw).info["skipped"]
                row = dict(dataset=name, view=f"{az:g},{el:g}", r=r, vtk=vtk, **t,
                           skipped=skipped)
                for k in ("exact@1/255", "exact@1e-6", "skip@1/255", "texture@1/255"):
                    row[f"{k}/vtk"] = t[k] / vtk
                row["vh/bare"] = t["vh"] / t["bare"]
                row["voxel/exact"] = t["voxel@1/255"] / t["exact@1/255"]
                row["nearest/exact"] = t["nearest@1/255"] / t["exact@1/255"]
                rows.append(row)
    if not rows:
        print("note: no data set found; nothing timed")
        return 0
    write_csv(args.output / "vtk_speed.csv", rows)
    print("\ntimes in ms (median), ratios to pyvista's GPU mapper with its readback; "
          f"skipping at {SKIP:g}; vh/bare is the compute VH over the bare pass")
    table = []
    for x in rows:
        cells = [x["dataset"], x["view"], str(x["r"]), f"{1e3 * x['vtk']:.0f}"]
        for k in ("exact@1/255", "exact@1e-6", "skip@1/255", "texture@1/255"):
            cells.append(f"{1e3 * x[k]:.0f} ({x[k + '/vtk']:.2f}×)")
        table.append(cells + [f"{x['vh/bare']:.2f}", f"{x['skipped']:.0%}"])
    print_table(["data", "view", "r", "vtk", "exact@1/255", "exact@1e-6", "skip@1/255",
                 "texture@1/255", "vh/bare", "skipped"], table)
    print("\nthe exact path by part (ms, at VTK's threshold; ratios to the default exact render)")
    print_table(["data", "view", "r", "exact (auto layout)", "voxel layout", "nearest", "vh",
                 "bare"],
                [[x["dataset"], x["view"], str(x["r"]), f"{1e3 * x['exact@1/255']:.0f}",
                  f"{1e3 * x['voxel@1/255']:.0f} ({x['voxel/exact']:.2f}×)",
                  f"{1e3 * x['nearest@1/255']:.0f} ({x['nearest/exact']:.2f}×)",
                  f"{1e3 * x['vh']:.0f}", f"{1e3 * x['bare']:.0f}"] for x in rows])
    print(f"wrote {args.output / 'vtk_speed.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
