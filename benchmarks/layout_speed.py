"""The data texture's layouts in the real passes: ``render()`` and the compute VH, by layout.

``Renderer(data_layout=...)`` holds the values as cells (a cell's corners a texel: one or two
fetches a trilinear sample, 4-8× the memory), as ``"gather"`` (one value a texel of a 2-D array
texture, two ``textureGather`` a sample), as ``"pair"`` (a voxel and its z neighbour a texel of
a 2-D array texture, one ``textureGather`` a sample, twice the memory: 8- and 16-bit integers)
or as voxels (eight fetches). Every layout gives
bit-identical results; they differ in fetches and in memory, and which one is faster depends on
whether the cells stay in the caches. This script times them where it matters, in the passes
themselves (a kernel that times the fetches alone, ``fetch_cost.py``, reuses far more of what
it fetches than a render does):

* for the tooth (built in), the foot (shared data; a missing file is skipped with a note) and
  centred crops of the foot (``--crops``: edges in voxels, so that the cell texture's size runs
  between the two),
* at each window size (``slices`` = the window side) and orbit (``--views``),
* ``render()`` at VTK's termination threshold, and the compute VH (``--passes``),

interleaving the layouts round by round (median of ``--rounds``), and checking that their
results are equal to the last bit. The table gives each layout's time and its ratio to the
cells', and which layout ``"auto"`` takes. Writes ``benchmarks/results/layout_speed.csv`` and
``layout_speed.png`` (the gather and pair layouts' time over the cells' against the cells'
memory).

Usage::

    python benchmarks/layout_speed.py                         # tooth, foot, crops; 256 and 512
    python benchmarks/layout_speed.py --sizes 256 --views 30,20 0,0 90,0 0,90
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time
from pathlib import Path

import numpy as np

import vdtf
from bench_common import (available_datasets, print_table, save_figure, scene_arguments,
                          write_csv)
from vdtf.gl.textures import cell_factor, texel_layout
from vtk_speed import VTK_MIN_TRANSMITTANCE, transfer_function

HERE = Path(__file__).resolve().parent
OUT = HERE / "results"
LAYOUTS = ("cell", "gather", "pair", "voxel")


def volumes(names, crops, toy):
    """``(label, tf name, volume)``: the data sets, then the foot's centred crops."""
    wanted = list(names) + (["foot"] if crops and "foot" not in names else [])
    loaded = dict(available_datasets(wanted, toy))
    for name in names:
        if name in loaded:
            yield name, name, loaded[name]
    foot = loaded.get("foot")
    for n in crops if foot is not None else ():
        a = foot.data
        if n >= min(a.shape):
            print(f"note: a crop of {n} voxels is not smaller than the foot; left out")
            continue
        o = [(s - n) // 2 for s in a.shape]
        sub = np.ascontiguousarray(a[o[0]:o[0] + n, o[1]:o[1] + n, o[2]:o[2] + n])
        yield f"foot crop {n}", "foot", vdtf.Volume(sub, spacing=foot.spacing,
                                                      value_range=foot.value_range)


def pass_of(name, vol, tf, cam, size, bins):
    """``run(renderer)``: the pass ``name`` ("render" at VTK's threshold, or "vh") of one
    scene, returning what the layouts must agree on."""
    if name == "render":
        return lambda rnd: rnd.render(vol, tf, cam, slices=size, bins=bins,
                                      min_transmittance=VTK_MIN_TRANSMITTANCE)
    return lambda rnd: rnd.visibility_histogram(vol, tf, cam, slices=size, bins=bins,
                                                method="compute").values


def interleaved(fns, rounds):
    """Median seconds of each of ``fns`` (a dict), the order turned round every round."""
    keys = list(fns)
    for f in fns.values():  # warm up: compile, upload
        f()
    times = {k: [] for k in keys}
    for i in range(rounds):
        order = keys[i % len(keys):] + keys[:i % len(keys)]
        for k in order:
            t = time.perf_counter()
            fns[k]()
            times[k].append(time.perf_counter() - t)
    return {k: statistics.median(v) for k, v in times.items()}


def plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from vdtf.gl.textures import CELL_AUTO_MAX_BYTES

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for (pas, r), marker in zip(sorted({(x["pass"], int(x["r"])) for x in rows}), "os^vDP"):
        pts = [x for x in rows if (x["pass"], int(x["r"])) == (pas, r)]
        for layout, colour in (("gather", "C0"), ("pair", "C2")):
            ax.scatter([float(x["cells MiB"]) for x in pts],
                       [float(x[f"{layout}/cell"]) for x in pts], marker=marker, color=colour,
                       label=f"{layout}: {pas}, {r}²", alpha=0.75)
    ax.axhline(1.0, color="0.5", lw=0.8)
    ax.axvline(CELL_AUTO_MAX_BYTES / 2**20, color="C3", lw=0.8, ls="--",
               label='"auto" takes cells up to here')
    ax.set_xscale("log")
    mibs = sorted({round(float(x["cells MiB"])) for x in rows})
    ax.set_xticks(mibs, [str(m) for m in mibs])
    ax.minorticks_off()
    ax.set_xlabel("cell texture (MiB)")
    ax.set_ylabel("layout's time / cells'")
    ax.set_title("Which layout is faster, by the cells' memory (below 1: not the cells)")
    ax.legend(fontsize=8)
    save_figure(fig, path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    scene_arguments(ap, OUT)
    ap.add_argument("--crops", type=int, nargs="*", default=[128, 160, 192],
                    help="edges of centred crops of the foot (none: --crops with no value)")
    ap.add_argument("--passes", nargs="+", default=["render", "vh"], choices=["render", "vh"])
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    rows = []
    renderers = {k: vdtf.Renderer(data_layout=k) for k in LAYOUTS}
    try:
        print(f"renderer: {renderers['cell'].renderer_string}")
        for label, tf_name, vol in volumes(args.datasets, args.crops, args.toy):
            tf = transfer_function(tf_name)
            nbytes = vol.data.nbytes
            cells_mib = cell_factor(vol.data.dtype, nbytes) * nbytes / 2**20
            auto = texel_layout("auto", vol.data.dtype, vol.data.shape)
            for (az, el), r, pas in itertools.product(args.views, args.sizes, args.passes):
                run = pass_of(pas, vol, tf, vdtf.Camera.orbit(az, el, size=(r, r)), r, args.bins)
                outs = {k: run(rnd) for k, rnd in renderers.items()}
                same = all(np.array_equal(outs["voxel"], o) for o in outs.values())
                t = interleaved({k: (lambda rnd=rnd: run(rnd)) for k, rnd in renderers.items()},
                                args.rounds)
                row = {"dataset": label, "cells MiB": round(cells_mib, 1),
                       "auto": auto, "view": f"{az:g},{el:g}", "r": r, "pass": pas}
                row.update({f"{k} ms": t[k] * 1e3 for k in LAYOUTS})
                row["gather/cell"] = t["gather"] / t["cell"]
                row["pair/cell"] = t["pair"] / t["cell"]
                row["voxel/cell"] = t["voxel"] / t["cell"]
                row["bit-identical"] = "yes" if same else "NO"
                rows.append(row)
                print(f"{label} {row['view']} {r} {pas}: " + "  ".join(
                    f"{k} {t[k] * 1e3:.1f} ms" for k in LAYOUTS), flush=True)
    finally:
        for rnd in renderers.values():
            rnd.release()
    if not rows:
        print("note: no data set found; nothing timed")
        return 0
    write_csv(args.output / "layout_speed.csv", rows)
    print_table(["data", "cells MiB", "auto", "view", "size", "pass", "cell ms", "gather ms",
                 "pair ms", "voxel ms", "gather/cell", "pair/cell", "voxel/cell",
                 "bit-identical"],
                [[x["dataset"], f"{x['cells MiB']:g}", x["auto"], x["view"], str(x["r"]),
                  x["pass"], f"{x['cell ms']:.1f}", f"{x['gather ms']:.1f}",
                  f"{x['pair ms']:.1f}", f"{x['voxel ms']:.1f}", f"{x['gather/cell']:.2f}",
                  f"{x['pair/cell']:.2f}", f"{x['voxel/cell']:.2f}", x["bit-identical"]]
                 for x in rows])
    plot(rows, args.output / "layout_speed.png")
    bad = [x for x in rows if x["bit-identical"] != "yes"]
    if bad:
        print(f"error: {len(bad)} runs differ between layouts")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
