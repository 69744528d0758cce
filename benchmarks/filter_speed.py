"""``render(..., filtering="texture")`` by the filtered copy it reads: z pairs or a 3-D texture.

The texture unit's filter reads a normalized copy of the data. By default that copy holds a
voxel and its z neighbour as two channels of a 2-D array texture
(``vdtf.gl.textures.z_pair_channels``): one bilinear fetch a sample, and the shader
interpolates between the two faces. Where the pairs (twice the voxels' bytes) do not fit the
memory budget, the copy is a 3-D texture of the voxels and its trilinear filter. This script
times both against the exact path (``filtering="shader"``, the shader's own interpolation) in
the same run:

* for the tooth (built in) and the foot (shared data; a missing file is skipped with a note),
* at each window size (``slices`` = the window side) and orbit (``--views``),
* at VTK's termination threshold with skipping at ``1e-5``, as ``vtk_speed.py`` times
  ``texture@1/255``,

interleaving the three round by round (median of ``--rounds``). The 3-D copy is made by a
``Renderer(memory_budget=...)`` that holds the data texture and the voxels once more, but not
the pairs. The table gives the times, the ratios, and each copy's largest and mean difference
from the exact image. Writes ``benchmarks/results/filter_speed.csv`` and ``filter_speed.png``.

Usage::

    python benchmarks/filter_speed.py
    python benchmarks/filter_speed.py --sizes 256 --views 30,20 0,0 90,0 0,90
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np

import vdtf
from bench_common import (available_datasets, print_table, save_figure, scene_arguments,
                          write_csv)
from layout_speed import interleaved
from vdtf.gl.textures import cell_factor, texel_layout
from vtk_speed import SKIP, VTK_MIN_TRANSMITTANCE, transfer_function

HERE = Path(__file__).resolve().parent
OUT = HERE / "results"
COPIES = ("shader", "pairs", "3-D")


def data_texture(vol):
    """``(data_layout, bytes)`` of the data texture ``"auto"`` gives ``vol``."""
    nbytes = vol.data.nbytes
    texels = texel_layout("auto", vol.data.dtype, vol.data.shape)
    if texels.startswith("cell"):
        return "cell", cell_factor(vol.data.dtype, nbytes) * nbytes
    return texels, (2 if texels == "pair" else 1) * nbytes


def plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    labels = [f"{x['dataset']} {x['view']} {x['r']}²" for x in rows]
    pos = np.arange(len(rows))
    for k, (key, colour) in enumerate((("pairs/shader", "C2"), ("3-D/shader", "C0"))):
        ax.bar(pos + (k - 0.5) * 0.38, [x[key] for x in rows], 0.38, color=colour,
               label=f"{key.split('/')[0]} copy")
    ax.axhline(1.0, color="0.5", lw=0.8)
    ax.set_xticks(pos, labels, rotation=45, ha="right", fontsize=8)
    ax.set_ylabel('time / filtering="shader"')
    ax.set_title('filtering="texture": z pairs against a 3-D copy (below 1: faster than exact)')
    ax.legend(fontsize=8)
    save_figure(fig, path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    scene_arguments(ap, OUT, views=((30.0, 20.0), (0.0, 90.0)))
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    rows = []
    for name, vol in available_datasets(args.datasets, args.toy):
        tf = transfer_function(name)
        layout, data_bytes = data_texture(vol)
        budget = data_bytes + vol.data.nbytes  # the 3-D copy fits, the pairs do not
        with vdtf.Renderer(data_layout=layout) as rnd, \
                vdtf.Renderer(data_layout=layout, memory_budget=budget) as rnd3:
            if not rows:
                print(f"renderer: {rnd.renderer_string}")
            for (az, el), r in itertools.product(args.views, args.sizes):
                cam = vdtf.Camera.orbit(az, el, size=(r, r))
                kw = dict(slices=r, bins=args.bins, min_transmittance=VTK_MIN_TRANSMITTANCE,
                          skip_threshold=SKIP)
                runs = {
                    "shader": lambda: rnd.render(vol, tf, cam, **kw),
                    "pairs": lambda: rnd.render(vol, tf, cam, filtering="texture", **kw),
                    "3-D": lambda: rnd3.render(vol, tf, cam, filtering="texture", **kw),
                }
                images = {k: f() for k, f in runs.items()}
                if np.array_equal(images["pairs"], images["3-D"]):
                    print(f"note: {name}: the budget of {budget} bytes did not keep the pairs "
                          "out (the two copies gave the same image)")
                t = interleaved(runs, args.rounds)
                row = {"dataset": name, "view": f"{az:g},{el:g}", "r": r}
                row.update({f"{k} ms": t[k] * 1e3 for k in COPIES})
                for k in ("pairs", "3-D"):
                    d = np.abs(images[k] - images["shader"])
                    row[f"{k}/shader"] = t[k] / t["shader"]
                    row[f"{k} max diff"] = float(d.max())
                    row[f"{k} mean diff"] = float(d.mean())
                row["pairs/3-D"] = t["pairs"] / t["3-D"]
                rows.append(row)
                print(f"{name} {row['view']} {r}: " + "  ".join(
                    f"{k} {t[k] * 1e3:.1f} ms" for k in COPIES), flush=True)
    if not rows:
        print("note: no data set found; nothing timed")
        return 0
    write_csv(args.output / "filter_speed.csv", rows)
    print(f"\nat VTK's threshold, skipping at {SKIP:g}; differences from the exact image "
          "(premultiplied RGBA)")
    print_table(["data", "view", "size", "shader ms", "pairs ms", "3-D ms", "pairs/shader",
                 "3-D/shader", "pairs/3-D", "pairs max (mean) diff", "3-D max (mean) diff"],
                [[x["dataset"], x["view"], str(x["r"]), f"{x['shader ms']:.1f}",
                  f"{x['pairs ms']:.1f}", f"{x['3-D ms']:.1f}", f"{x['pairs/shader']:.2f}",
                  f"{x['3-D/shader']:.2f}", f"{x['pairs/3-D']:.2f}",
                  f"{x['pairs max diff']:.1e} ({x['pairs mean diff']:.1e})",
                  f"{x['3-D max diff']:.1e} ({x['3-D mean diff']:.1e})"] for x in rows])
    plot(rows, args.output / "filter_speed.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
