"""What a trilinear sample's fetches cost, by the layout of the data texture (llvmpipe or a GPU).

A small compute kernel marches one orthographic ray per pixel through the volume, inside it all
the way (no ray is clamped at a side), with no classification and no early termination, and
sums the trilinearly interpolated values. The rays run obliquely from the face z = 0 to the face
z = nz − 1 (every variant), and then along each axis of the data (the cell layouts and the
alternatives to them that take less memory): the texture's x is its contiguous axis, so rays
along y or z fetch a new row or slice at every sample. Only the fetches differ between the
variants; the arithmetic after them is the same:

* ``none``: no fetch (the corners are made up from the cell index): the loop's own cost;
* ``voxel``: one value a texel (R8UI), eight ``texelFetch`` (``Renderer(data_layout="voxel")``);
* ``cell4``: a cell face's four corners a texel (RGBA8UI), two ``texelFetch``
  (``data_layout="cell"`` for uint8 volumes above ``vdtf.gl.textures.CELL8_MAX_BYTES`` of
  cells);
* ``cell8``: all eight corners in one RG32UI texel, one ``texelFetch`` (the cell layout for
  smaller uint8 volumes; what ``"auto"`` gives the tooth);
* ``gather``: one value a texel in a 2D array texture (R8UI, a layer per z), two
  ``textureGather`` (the same exact corners from a quarter of ``cell4``'s memory;
  ``data_layout="gather"``, what ``"auto"`` gives the foot);
* ``filter``: the texture unit's trilinear filter on a normalized R8 copy (``render(...,
  filtering="texture")``, and what VTK's mapper samples), one ``texture()``; its weights may
  be rounded (8 fractional bits on most hardware), so its sum differs a little.

The exact variants must give the same sum as ``voxel`` (same corners, same arithmetic; along
the axes, where ``voxel`` does not run, as ``cell4``); the script says so for each. Each
variant is timed in turn, round after round, so that all see the same machine load; the table
gives medians and the ratio to ``cell4``. Writes
``benchmarks/results/fetch_cost.csv`` and ``fetch_cost.png``.

The kernel's rays march in lockstep, half a voxel to a voxel apart, and reuse much more of what
they fetch than a render's rays do: it ranks the layouts by their fetches' cost while the data
stays in the caches, not by what a render costs once it does not (``layout_speed.py`` times the
layouts in the passes themselves).

Usage::

    python benchmarks/fetch_cost.py                   # foot and tooth, 256² rays, 256 steps
    python benchmarks/fetch_cost.py --datasets tooth --size 128 --rounds 3
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import vdtf
from bench_common import available_datasets, print_table, save_figure, write_csv
from vdtf.gl.textures import cell_corners, cell_corners_8

HERE = Path(__file__).resolve().parent
OUT = HERE / "results"

# The kernel (benchmark-only GLSL: it measures the fetch schemes, it is not a pass of vdtf).
HEADER = """#version 430
layout(local_size_x = 8, local_size_y = 8) in;
layout(std430, binding = 0) buffer Out { float o[]; };
uniform ivec3 u_dims;
uniform int u_size;
uniform int u_steps;
uniform vec3 u_across;  // voxels from the first ray to the last along the image's x
                        // (the SIMD lanes)
uniform vec3 u_down;    // the same along the image's y
uniform vec3 u_step;    // voxels per sample along the rays
"""
BODY = """
void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    if (p.x >= u_size || p.y >= u_size) return;
    // every ray stays inside the volume all the way (none is clamped at a side, which would
    // fetch the same texels again)
    vec2 at = vec2(p) / float(max(u_size - 1, 1));
    vec3 c = at.x * u_across + at.y * u_down;
    vec3 st = u_step;
    float s = 0.0;
    for (int k = 0; k < u_steps; ++k) {
        vec3 q = clamp(c + st * float(k), vec3(0.0), vec3(u_dims - 1));
        ivec3 i0 = min(ivec3(floor(q)), u_dims - 2);
        vec3 f = q - vec3(i0);
        float v;
        SAMPLE
        s += v;
    }
    o[p.y * u_size + p.x] = s;
}
"""
TRILINEAR = """
        float c00 = mix(q0.x, q0.y, f.x), c10 = mix(q0.z, q0.w, f.x);
        float c01 = mix(q1.x, q1.y, f.x), c11 = mix(q1.z, q1.w, f.x);
        v = mix(mix(c00, c10, f.y), mix(c01, c11, f.y), f.z);"""
UNPACK = "vec4(uvec4({0}, {0} >> 8u, {0} >> 16u, {0} >> 24u) & 255u)"
VARIANTS = {
    "none": ("uniform usampler3D t;",
             "vec4 q0 = vec4(i0.xyzx), q1 = vec4(i0.yzxy) + f.x;" + TRILINEAR),
    "voxel": ("uniform usampler3D t;\n"
              "#define F(x, y, z) texelFetch(t, i0 + ivec3(x, y, z), 0).r", """
        vec4 q0 = vec4(F(0, 0, 0), F(1, 0, 0), F(0, 1, 0), F(1, 1, 0));
        vec4 q1 = vec4(F(0, 0, 1), F(1, 0, 1), F(0, 1, 1), F(1, 1, 1));""" + TRILINEAR),
    "cell4": ("uniform usampler3D t;", """
        vec4 q0 = vec4(texelFetch(t, i0, 0)), q1 = vec4(texelFetch(t, i0 + ivec3(0, 0, 1), 0));"""
              + TRILINEAR),
    "cell8": ("uniform usampler3D t;", f"""
        uvec2 w = texelFetch(t, i0, 0).rg;
        vec4 q0 = {UNPACK.format("w.x")}, q1 = {UNPACK.format("w.y")};""" + TRILINEAR),
    # textureGather returns the 2x2 footprint as (i, j+1), (i+1, j+1), (i+1, j), (i, j); the
    # point (i0 + 1) / n lies half a texel inside that footprint, so float rounding cannot move it
    "gather": ("uniform usampler2DArray t;\nuniform vec2 u_inv;", """
        vec2 uv = (vec2(i0.xy) + 1.0) * u_inv;
        vec4 q0 = vec4(textureGather(t, vec3(uv, float(i0.z)), 0).wzxy);
        vec4 q1 = vec4(textureGather(t, vec3(uv, float(i0.z + 1)), 0).wzxy);""" + TRILINEAR),
    "filter": ("uniform sampler3D t;",
               "v = 255.0 * texture(t, (q + 0.5) / vec3(u_dims)).r;"),
}
BYTES_PER_VOXEL = {"none": 0, "voxel": 1, "cell4": 4, "cell8": 8, "gather": 1, "filter": 1}
EXACT = ("voxel", "cell4", "cell8", "gather")


def make_texture(ctx, kind, data):
    import moderngl
    nz, ny, nx = data.shape
    if kind == "none":
        tex = ctx.texture3d((2, 2, 2), 1, bytes(8), dtype="u1", alignment=1)
    elif kind == "voxel":
        tex = ctx.texture3d((nx, ny, nz), 1, data.tobytes(), dtype="u1", alignment=1)
    elif kind == "cell4":
        tex = ctx.texture3d((nx, ny, nz), 4, cell_corners(data).tobytes(), dtype="u1",
                            alignment=1)
    elif kind == "cell8":
        tex = ctx.texture3d((nx, ny, nz), 2, cell_corners_8(data).tobytes(), dtype="u4",
                            alignment=1)
    elif kind == "gather":
        tex = ctx.texture_array((nx, ny, nz), 1, data.tobytes(), dtype="u1", alignment=1)
    else:  # normalized R8, linear filter
        tex = ctx.texture3d((nx, ny, nz), 1, data.tobytes(), dtype="f1", alignment=1)
    linear = moderngl.LINEAR if kind == "filter" else moderngl.NEAREST
    tex.filter = (linear, linear)
    tex.repeat_x = tex.repeat_y = False
    if kind != "gather":
        tex.repeat_z = False
    return tex


#: The rays: oblique (mostly along z) with every variant; along each axis with the exact cell
#: layouts and the filter. The image's x (the SIMD lanes) runs along x where it can.
DIRECTIONS = {"oblique": tuple(VARIANTS), "along x": ("cell4", "cell8", "gather", "filter"),
              "along y": ("cell4", "cell8", "gather", "filter"),
              "along z": ("cell4", "cell8", "gather", "filter")}


def geometry(direction, dims, steps):
    """``u_across, u_down, u_step`` (voxels) for rays that stay inside the volume all the way."""
    n = np.asarray(dims, dtype=np.float64) - 1.0
    e = np.eye(3)
    if direction == "oblique":
        d = np.array([0.5, 0.35, 1.0])
        room = np.maximum(n[:2] - d[:2] * n[2], 0.0)
        return room[0] * e[0], room[1] * e[1], d * n[2] / steps
    a = "xyz".index(direction[-1])
    b, c = [i for i in range(3) if i != a]
    return n[b] * e[b], n[c] * e[c], e[a] * n[a] / steps


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datasets", nargs="+", default=["foot", "tooth"])
    ap.add_argument("--size", type=int, default=256, help="rays per side")
    ap.add_argument("--steps", type=int, default=None, help="samples per ray (default: size)")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--toy", action="store_true", help="every 8th voxel (for the tests)")
    ap.add_argument("--output", type=Path, default=OUT)
    args = ap.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    size, steps = args.size, args.steps or args.size
    rows = []
    with vdtf.Renderer() as rnd:
        ctx = rnd.ctx
        print(f"renderer: {rnd.renderer_string}")
        buf = ctx.buffer(reserve=size * size * 4)
        buf.bind_to_storage_buffer(0)
        progs = {k: ctx.compute_shader(HEADER + decl + BODY.replace("SAMPLE", code))
                 for k, (decl, code) in VARIANTS.items()}
        for name, vol in available_datasets(args.datasets, args.toy):
            data = np.ascontiguousarray(vol.data)
            if data.dtype != np.uint8:
                raise ValueError(f"{name}: the kernel reads uint8 data, this volume is "
                                 f"{data.dtype}")
            nz, ny, nx = data.shape
            texs = {k: make_texture(ctx, k, data) for k in VARIANTS}
            cases = [(dn, k) for dn, ks in DIRECTIONS.items() for k in ks]
            times = {c: [] for c in cases}
            sums = {}

            def run(case):
                direction, k = case
                prog = progs[k]
                prog["u_dims"].value = (nx, ny, nz)
                prog["u_size"].value = size
                prog["u_steps"].value = steps
                for u, v in zip(("u_across", "u_down", "u_step"),
                                geometry(direction, (nx, ny, nz), steps)):
                    prog[u].value = tuple(float(x) for x in v)
                if "u_inv" in prog:
                    prog["u_inv"].value = (1.0 / nx, 1.0 / ny)
                texs[k].use(0)
                prog.run((size + 7) // 8, (size + 7) // 8)
                ctx.finish()

            for c in cases:  # warm-up (compilation) and the sums
                run(c)
                sums[c] = float(np.frombuffer(buf.read(), np.float32).astype(np.float64).sum())
            for _ in range(args.rounds):
                for c in cases:
                    t = time.perf_counter()
                    run(c)
                    times[c].append(time.perf_counter() - t)
            for tex in texs.values():
                tex.release()
            for direction, k in cases:
                med = statistics.median(times[(direction, k)])
                base = statistics.median(times[(direction, "cell4")])
                # the exact variants against the voxel layout where it ran, else cell4
                ref = "voxel" if (direction, "voxel") in sums else "cell4"
                diff = sums[(direction, k)] - sums[(direction, ref)]
                same = ("" if k not in EXACT else "reference" if k == ref
                        else f"same as {ref}" if diff == 0 else f"differs from {ref} by {diff:.3g}")
                rows.append(dict(dataset=name, dims=f"{nx}x{ny}x{nz}", size=size, steps=steps,
                                 rays=direction, variant=k, bytes_per_voxel=BYTES_PER_VOXEL[k],
                                 median_ms=1e3 * med, best_ms=1e3 * min(times[(direction, k)]),
                                 ratio_to_cell4=med / base, sum=sums[(direction, k)],
                                 exact=same))
        buf.release()
    if not rows:
        print("note: no data set found; nothing timed")
        return 0
    write_csv(args.output / "fetch_cost.csv", rows)
    print(f"\nmedian ms of {args.rounds} rounds, {size}² rays × {steps} samples")
    print_table(["data", "rays", "variant", "bytes/voxel", "median [ms]", "best [ms]",
                 "÷ cell4", "exact sum"],
                [[r["dataset"], r["rays"], r["variant"], str(r["bytes_per_voxel"]),
                  f"{r['median_ms']:.1f}", f"{r['best_ms']:.1f}", f"{r['ratio_to_cell4']:.2f}",
                  r["exact"] or "—"] for r in rows])
    plot(rows, args.output / "fetch_cost.png")
    print(f"wrote {args.output / 'fetch_cost.csv'} and {args.output / 'fetch_cost.png'}")
    return 0


def plot(rows, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names = list(dict.fromkeys(r["dataset"] for r in rows))
    fig, axes = plt.subplots(2, len(names), figsize=(4.8 * len(names), 6.4), squeeze=False)
    for col, name in enumerate(names):
        sub = [r for r in rows if r["dataset"] == name and r["rays"] == "oblique"]
        ax = axes[0][col]
        ax.bar([r["variant"] for r in sub], [r["median_ms"] for r in sub],
               color=["0.6" if r["variant"] in ("none", "filter") else "C0" for r in sub])
        ax.set_title(f"{name} ({sub[0]['dims']}), oblique rays")
        ax.set_ylabel("ms (median)")
        ax.tick_params(axis="x", rotation=30)
        ax = axes[1][col]
        dirs = [d for d in DIRECTIONS if d != "oblique"]
        ks = DIRECTIONS["along x"]
        width = 0.8 / len(ks)
        for i, k in enumerate(ks):
            vals = [next(r["median_ms"] for r in rows if r["dataset"] == name
                         and r["rays"] == d and r["variant"] == k) for d in dirs]
            ax.bar(np.arange(len(dirs)) + width * (i - (len(ks) - 1) / 2), vals, width=width,
                   label=k)
        ax.set_xticks(np.arange(len(dirs)), dirs)
        ax.set_ylabel("ms (median)")
        ax.set_title("rays along one axis of the data (x: contiguous)")
        ax.legend(fontsize=8)
    fig.suptitle("trilinear sample fetches by data layout (grey: not exact / no fetch)")
    save_figure(fig, path)


if __name__ == "__main__":
    sys.exit(main())
