"""Accuracy on stiff, extreme and degenerate input, with run times (issue 6).

Every case of ``tests/test_robustness.py`` and ``tests/test_determinism.py`` at the test's size,
plus the large ones that are too slow for the test suite (4096 slices at 1024², 2048 slices at
256², 512³ uint8 at 256², 8192 slices through a uniform medium on every method). For each case
and method it records the error against the float64 reference or an analytic value, and the
run time (the second of two calls, so program compilation and volume upload are not counted;
the reference once).

Errors:

* ``rel_l1``: ``Σ|VH − VH_ref| / Σ VH_ref``, the renderer's tolerance measure (issue 3);
* ``rel``: ``|x − x_exact| / |x_exact|`` for an analytic total or bin;
* ``grad``: ``max|g − g_ref| / max|g_ref|`` for ``∂V/∂A``;
* ``jac``: ``max|J − J_fd| / max|J|`` over the Jacobian's columns (central differences);
* ``bits``: the largest difference between repeated runs (0 = bit-identical).

Writes ``benchmarks/results/accuracy.csv`` and prints the table (``--markdown`` prints it as the
Markdown of ``docs/accuracy.md``).

Usage::

    python benchmarks/accuracy.py             # everything (~10 min on llvmpipe, 2 cores)
    python benchmarks/accuracy.py --quick     # the test-sized cases only (~1 min)
    python benchmarks/accuracy.py --only large
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from pathlib import Path

import numpy as np

import vdtf
from vdtf import reference as ref

HERE = Path(__file__).resolve().parent
OUT = HERE / "results"
METHODS = ("compute", "scatter", "gather")
TF = vdtf.GaussianMixture([0.25, 0.55, 0.8], [0.08, 0.05, 0.1], [0.3, 0.6, 0.9])
ROWS = []


# ---------------------------------------------------------------------- helpers
def rel_l1(a, b):
    a = np.asarray(getattr(a, "values", a), dtype=np.float64)
    b = np.asarray(getattr(b, "values", b), dtype=np.float64)
    return float(np.abs(a - b).sum() / max(np.abs(b).sum(), 1e-300))


def timed(fn, repeat=True):
    out = fn()
    if not repeat:
        return out, None
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def once(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def row(group, case, method, error, kind, seconds, ref_seconds=None, samples=None, note=""):
    ROWS.append(dict(group=group, case=case, method=method, error=error, kind=kind,
                     seconds=seconds, ref_seconds=ref_seconds, samples=samples, note=note))
    e = "" if error is None else f"{error:.2e}"
    s = "" if seconds is None else f"{seconds:8.3f}"
    r = "" if ref_seconds is None else f"{ref_seconds:8.3f}"
    print(f"{group:12s} {case:38s} {method:10s} {kind:7s} {e:>9s} {s:>9s} {r:>9s} {note}",
          flush=True)


def smooth(shape=(14, 16, 18), seed=4, dtype=np.float32):
    return vdtf.datasets.noise(shape, seed=seed, smoothness=2.5, dtype=dtype)


def versus_reference(r, group, case, vol, tf, cam, *, methods=METHODS, interpolation="nearest",
                     bins=32, slices=32, expected=None, repeat=True, ref_seconds=None):
    kw = dict(bins=bins, slices=slices, interpolation=interpolation)
    ref_s = ref_seconds
    if expected is None:
        expected, ref_s = once(lambda: ref.visibility_histogram(vol, tf, cam, **kw))
    for m in methods:
        vh, s = timed(lambda: r.visibility_histogram(vol, tf, cam, method=m, **kw), repeat)
        if s is None:
            s = vh.info.get("seconds")
        w, h = cam.size
        row(group, case, m, rel_l1(vh, expected), "rel_l1", s, ref_s, w * h * slices,
            note=interpolation)
        ref_s = None
    return expected


def exact_camera(vol):
    nx, ny, nz = vol.dims
    sx, sy, sz = vol.spacing
    ox, oy, oz = vol.origin
    cx, cy = ox + ((nx - 1) / 2 - 0.25) * sx, oy + ((ny - 1) / 2 - 0.25) * sy
    top = oz + (nz - 1) * sz
    return vdtf.Camera.look_at((cx, cy, top + 10.0), (cx, cy, oz), up=(0, 1, 0),
                               projection="orthographic", height=(ny - 1) * sy,
                               size=(nx - 1, ny - 1))


def columns_volume():
    d = np.full((96, 32, 32), 0.25, np.float32)
    d[40:44, :, 14:18] = 0.75
    return vdtf.Volume(d, value_range=(0.0, 1.0))


def face_on(size, row_only=False):
    h = 31.0
    if not row_only:
        return vdtf.Camera.look_at((15.5, 15.5, 200), (15.5, 15.5, 0), up=(0, 1, 0),
                                   projection="orthographic", height=h, size=(size, size))
    y = 15.5 + 0.5 * h / size
    return vdtf.Camera.look_at((15.5, y, 200), (15.5, y, 0), up=(0, 1, 0),
                               projection="orthographic", height=h / size, size=(size, 1))


def table(bins, **levels):
    a = np.zeros(bins)
    for b, v in levels.items():
        a[int(b[1:])] = v
    return a


# ---------------------------------------------------------------------- cases
STIFF = {
    "A=1-1e-7": lambda n: np.full(n, 1 - 1e-7),
    "A=1": lambda n: np.full(n, 1.0),
    "A=1e-9": lambda n: np.full(n, 1e-9),
    "A=1e-16": lambda n: np.full(n, 1e-16),
    "A mixed": lambda n: np.resize([1 - 1e-7, 1.0, 1e-9, 0.0, 0.5, 1e-16], n),
}


def case_stiff(r):
    vol = smooth()
    cam = vdtf.Camera.orbit(30, 20, size=(20, 18))
    for name, f in STIFF.items():
        for interp in ("nearest", "linear"):
            versus_reference(r, "stiff", f"VH {name}", vol, f(32), cam, interpolation=interp)
    # analytic constant column: VH[0] = pixels·(1 - (1 - A)^8)
    col = vdtf.Volume(np.full((9, 7, 7), 2.0, np.float32))
    cam = exact_camera(col)
    for a in (1 - 1e-7, 1.0, 1e-9, 1e-16):
        t = np.zeros(4)
        t[0] = a
        exact = 36 * -math.expm1(8 * math.log1p(-a)) if a < 1 else 36.0
        for m in METHODS:
            vh, s = timed(lambda: r.visibility_histogram(col, t, cam, bins=4, slices=16,
                                                         interpolation="nearest", method=m))
            row("stiff", f"analytic column A={a:.7g}", m, abs(vh.values[0] / exact - 1), "rel",
                s)
    vol = smooth((12, 12, 12), seed=3)
    cam = vdtf.Camera.orbit(30, 20, size=(16, 16))
    imp = np.linspace(0, 1, 16)
    for name, f in STIFF.items():
        for normalized in (True, False):
            kw = dict(normalized=normalized, bins=16, slices=24)
            g_ref, ref_s = once(lambda: ref.visibility_gradient(vol, f(16), cam, imp, **kw))
            g, s = timed(lambda: r.visibility_gradient(vol, f(16), cam, imp, **kw))
            scale = np.abs(g_ref.grad_opacity).max()
            err = np.abs(g.grad_opacity - g_ref.grad_opacity).max() / scale if scale > 0 \
                else float(np.abs(g.grad_opacity).max())
            row("stiff", f"gradient {name} {'norm' if normalized else 'raw'}", "compute", err,
                "grad", s, ref_s)


EXTREME = {
    "sigma 1e-4": vdtf.GaussianMixture([100.5 / 256 + 2e-5], [1e-4], [0.8]),
    "sigma 1e3": vdtf.GaussianMixture([0.5], [1e3], [0.6]),
    "means outside [0,1]": vdtf.GaussianMixture([-0.5, 1.7, -3.0], [0.4, 0.5, 1.0],
                                                [0.9, 0.7, 0.95]),
    "300 components": vdtf.GaussianMixture(np.linspace(-0.2, 1.2, 300),
                                           np.geomspace(1e-3, 0.3, 300), np.full(300, 2e-3)),
}


def case_extreme(r):
    vol = smooth()
    cam = vdtf.Camera.orbit(40, 25, size=(18, 16))
    for name, tf in EXTREME.items():
        jac, s = once(lambda: tf.jacobian(256))
        theta = tf.params
        worst = 0.0
        for j in range(tf.n_params):
            h = 1e-4 * (tf.sigmas[j // 3] if j % 3 < 2 else 1.0)
            tp, tm = theta.copy(), theta.copy()
            tp[j] += h
            tm[j] -= h
            fd = (tf.with_params(tp).opacity(256) - tf.with_params(tm).opacity(256)) / (2 * h)
            scale = np.abs(jac[:, j]).max()
            if scale > 1e-8:
                worst = max(worst, np.abs(jac[:, j] - fd).max() / scale)
        row("extreme", f"Jacobian {name}", "numpy", worst, "jac", s,
            note="columns with |J| > 1e-8")
        versus_reference(r, "extreme", f"VH {name}", vol, tf, cam, bins=256, slices=24)


def case_accumulation(r, large):
    vol = columns_volume()
    t = table(8, b2=1e-6, b6=0.95)
    sizes = [(128, 2048, ("compute",)), (64, 512, METHODS)]
    if large:
        sizes += [(256, 2048, ("compute",)), (1024, 4096, ("compute",)),
                  (128, 4096, ("scatter", "gather"))]
    for size, slices, methods in sizes:
        kw = dict(bins=8, slices=slices, interpolation="nearest")
        e, ref_s = once(lambda: ref.visibility_histogram(vol, t, face_on(size, True), **kw))
        expected = e.values * size
        big = size * slices >= 1024 * 2048
        versus_reference(r, "accumulate", f"tiny+large {size}² x {slices}", vol, t,
                         face_on(size), methods=methods, bins=8, slices=slices,
                         expected=expected, repeat=not big, ref_seconds=ref_s)
    for a in (1e-4, 0.1):
        t = table(8, b2=a, b6=0.95)
        kw = dict(bins=8, slices=8192, interpolation="nearest")
        expected = ref.visibility_histogram(vol, t, face_on(32, True), **kw).values * 32
        versus_reference(r, "accumulate", f"uniform A={a} 32² x 8192", vol, t, face_on(32),
                         bins=8, slices=8192, expected=expected,
                         methods=METHODS if large else ("compute",))


def case_data(r, large):
    g = "data"
    for dtype, c in ((np.float32, 3.5), (np.uint8, 7), (np.int16, -1024)):
        vol = vdtf.Volume(np.full((6, 5, 5), c, dtype))
        t = table(16, b0=0.3, b15=0.9)
        exact = 16 * -math.expm1(5 * math.log1p(-0.3))
        for m in METHODS:
            vh, s = timed(lambda: r.visibility_histogram(vol, t, exact_camera(vol), bins=16,
                                                         slices=10, interpolation="nearest",
                                                         method=m))
            row(g, f"constant {np.dtype(dtype).name}", m, abs(vh.values[0] / exact - 1), "rel", s)
    rng = np.random.default_rng(1)
    two = vdtf.Volume(np.where(rng.random((12, 12, 12)) < 0.5, 10, 200).astype(np.uint8))
    versus_reference(r, g, "two-valued uint8 (exact camera)", two, np.full(64, 0.2),
                     exact_camera(two), bins=64, slices=22)
    tooth = vdtf.datasets.tooth()
    tf = vdtf.GaussianMixture([0.3, 0.8], [0.2, 0.1], [0.2, 0.6])
    for bins in (2, 4096):
        for interp in ("nearest", "linear"):
            versus_reference(r, g, f"tooth uint8, {bins} bins", tooth, tf,
                             vdtf.Camera.orbit(35, 15, size=(20, 20)), interpolation=interp,
                             bins=bins, slices=48)
    vals = np.arange(0, 201, 2, dtype=np.uint8)
    edges = vdtf.Volume(np.ascontiguousarray(np.broadcast_to(vals.reshape(1, 1, -1), (3, 2, 101))))
    versus_reference(r, g, "uint8 values on bin edges (0..200/100)", edges,
                     (np.arange(100) % 7 + 1) / 10.0, exact_camera(edges), bins=100, slices=4)
    noise = smooth((16, 18, 20)).data
    ct = vdtf.Volume(np.round(-1024 + noise * 4095).astype(np.int16))
    for bins in (4096, 256):
        for interp in ("nearest", "linear"):
            versus_reference(r, g, f"int16 CT -1024..3071, {bins} bins", ct, TF,
                             vdtf.Camera.orbit(50, -20, size=(20, 20)), interpolation=interp,
                             bins=bins, slices=40)
    base = smooth((12, 14, 16), seed=7).data.astype(np.float64)
    logspace = np.logspace(-30, 30, base.size).reshape(base.shape)
    np.random.default_rng(0).shuffle(logspace.reshape(-1))
    floats = {
        "float32 1e-30..1e30": logspace.astype(np.float32),
        "float64 1e-300..1e300": 10.0 ** (600 * base - 300),
        "float64 1e39..2e39": 1e39 * (1 + base),
        "float64 1e7 + [0,1]": 1e7 + base,
        "float32 1e5 + [0,4]": (1e5 + 4 * base).astype(np.float32),
        "float64 [0, 1e-40]": 1e-40 * base,
    }
    tf = vdtf.GaussianMixture([0.0, 0.4, 0.9], [0.05, 0.1, 0.1], [0.5, 0.4, 0.8])
    for name, data in floats.items():
        for interp in ("nearest", "linear"):
            versus_reference(r, g, name, vdtf.Volume(data), tf,
                             vdtf.Camera.orbit(30, 20, size=(18, 18)), interpolation=interp,
                             bins=64, slices=32)
    d = np.full((5, 5, 9), 0.5, np.float32)
    d[:, :, 0] = np.nan
    d[:, :, 1] = np.inf
    d[:, :, 2] = -np.inf
    d[2, :, 3] = np.nan
    d[0, 0, 8], d[0, 1, 8] = 0.0, 1.0
    nan = vdtf.Volume(d)
    t = table(4, b0=0.2, b2=0.3, b3=0.6)
    versus_reference(r, g, "NaN / +inf / -inf voxels (exact camera)", nan, t, exact_camera(nan),
                     bins=4, slices=8)
    versus_reference(r, g, "NaN / +inf / -inf voxels (oblique)", nan, t,
                     vdtf.Camera.orbit(20, 30, size=(16, 16)), interpolation="linear", bins=4)
    aniso = vdtf.Volume(smooth((10, 14, 14)).data, spacing=(1, 1, 5))
    for interp in ("nearest", "linear"):
        versus_reference(r, g, "spacing (1, 1, 5)", aniso, TF,
                         vdtf.Camera.orbit(30, 20, size=(16, 16)), interpolation=interp)
    thin = vdtf.Volume(smooth((2, 24, 24)).data)
    for az, el in ((0, 0), (0, 90), (30, 5)):
        versus_reference(r, g, f"2 voxels thick, view {az}/{el}", thin, TF,
                         vdtf.Camera.orbit(az, el, size=(20, 20)), slices=16)
    n = 512
    i = np.arange(n, dtype=np.uint8)
    data = np.empty((n, n, n), np.uint8)
    for z in range(n):
        np.add(i[None, :], (2 * i[:, None] + np.uint8(3 * z % 256)).astype(np.uint8),
               out=data[z])
    big = vdtf.Volume(data)
    tf = vdtf.GaussianMixture([0.3, 0.7], [0.1, 0.1], [0.05, 0.1])
    cam = vdtf.Camera.orbit(30, 20, size=(48, 48))
    t0 = time.perf_counter()
    r.visibility_histogram(big, tf, cam, bins=64, slices=128)
    row(g, "512³ uint8: upload + first histogram", "compute", None, "", time.perf_counter() - t0)
    versus_reference(r, g, "512³ uint8, 48² x 128", big, tf, cam, bins=64, slices=128,
                     methods=("compute",))
    if large:
        versus_reference(r, g, "512³ uint8, 256² x 256", big, tf,
                         vdtf.Camera.orbit(30, 20, size=(256, 256)), bins=64, slices=256)


AXES = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0),
        "+z": (0, 0, 1), "-z": (0, 0, -1), "diagonal": (1, 1, 1), "anti-diagonal": (-1, 1, -1)}


def case_views(r):
    g = "views"
    vol = smooth((12, 14, 16))
    c = vol.center
    for proj in ("orthographic", "perspective"):
        for interp in ("nearest", "linear"):
            worst = {m: 0.0 for m in METHODS}
            secs = {m: 0.0 for m in METHODS}
            for d in AXES.values():
                d = np.array(d, float)
                up = (0, 1, 0) if abs(d[2]) == 1 and abs(d).sum() == 1 else (0, 0, 1)
                cam = vdtf.Camera.look_at(c + 40 * d / np.linalg.norm(d), c, up=up,
                                          projection=proj, size=(18, 18))
                kw = dict(bins=32, slices=32, interpolation=interp)
                e = ref.visibility_histogram(vol, TF, cam, **kw)
                for m in METHODS:
                    vh, s = timed(lambda: r.visibility_histogram(vol, TF, cam, method=m, **kw))
                    worst[m] = max(worst[m], rel_l1(vh, e))
                    secs[m] += s / len(AXES)
            for m in METHODS:
                row(g, f"6 axes + 2 diagonals, {proj} (worst)", m, worst[m], "rel_l1", secs[m],
                    note=interp)
    s = smooth()
    inside = vdtf.Camera.look_at(s.center, s.center + (0.3, 0.2, 1), projection="perspective",
                                 fov=60, size=(20, 20))
    for interp in ("nearest", "linear"):
        versus_reference(r, g, "camera inside the volume, fov 60", s, TF, inside,
                         interpolation=interp, slices=64)
    beside = vdtf.Camera.look_at(s.center + (100, 0, 60), s.center + (100, 0, 0), up=(0, 1, 0),
                                 projection="perspective", fov=5, size=(8, 8))
    for m in METHODS:
        vh, sec = timed(lambda: r.visibility_histogram(s, TF, beside, bins=16, slices=16,
                                                       method=m))
        row(g, "view beside the volume: VH total", m, vh.total, "abs", sec)
    for fov in (170.0, 120.0, 1.0, 0.01):
        for interp in ("nearest", "linear"):
            versus_reference(r, g, f"fov {fov}°", s, TF,
                             vdtf.Camera.orbit(30, 20, fov=fov, size=(20, 20)),
                             interpolation=interp)
    far = vdtf.Camera.orbit(30, 20, distance=1e5, projection="orthographic", size=(20, 20))
    versus_reference(r, g, "orthographic eye 1e5 away", s, TF, far, interpolation="linear")


def case_determinism(r):
    g = "determinism"
    vol = vdtf.datasets.noise((20, 22, 24), seed=8, smoothness=2.0)
    cam = vdtf.Camera.orbit(40, 25, size=(40, 36))
    for m in METHODS:
        for bins in (64, 4096):
            runs = [r.visibility_histogram(vol, TF, cam, bins=bins, slices=48, method=m).values
                    for _ in range(3)]
            diff = max(float(np.abs(x - runs[0]).max()) for x in runs[1:])
            row(g, f"VH, 3 runs, {bins} bins", m, diff, "bits", None)
    for normalized in (True, False):
        runs = [r.visibility_gradient(vol, TF, cam, TF, normalized=normalized, bins=64,
                                      slices=48).grad_opacity for _ in range(3)]
        diff = max(float(np.abs(x - runs[0]).max()) for x in runs[1:]) / np.abs(runs[0]).max()
        row(g, f"gradient, 3 runs, {'normalized' if normalized else 'raw'}", "compute", diff,
            "bits", None, note="relative to max|g|")
    for m in ("compute", "slices"):
        runs = [r.render(vol, TF, cam, bins=64, slices=48, method=m) for _ in range(2)]
        row(g, "render, 2 runs", m, float(np.abs(runs[1] - runs[0]).max()), "bits", None)


def case_optimizer(r):
    vol = smooth((12, 12, 12))
    cam = vdtf.Camera.orbit(30, 20, size=(12, 12))
    tf0 = vdtf.GaussianMixture([0.45, 0.55], [0.1, 0.1], [1.0, 1.0])
    kw = dict(target=vdtf.GaussianMixture([0.3, 0.7], [0.1, 0.1], [0.5, 0.5]),
              weights=(0.5, 0.5, 1.0), bins=64, slices=16)
    e_ref, ref_s = once(lambda: vdtf.energy.evaluate(vol, tf0, cam, gradient="adjoint", **kw))
    e_gpu, s = timed(lambda: vdtf.energy.evaluate(vol, tf0, cam, renderer=r,
                                                  gradient="adjoint", **kw))
    row("optimizer", "dE/dθ from saturated A = 1", "compute",
        float(np.abs(e_gpu.grad - e_ref.grad).max() / np.abs(e_ref.grad).max()), "grad", s, ref_s)
    res, s = once(lambda: vdtf.optimize(vol, tf0, cam, renderer=r, options={"maxiter": 3}, **kw))
    row("optimizer", "optimize from A = 1, maxiter 3", "compute", None, "", s,
        note=f"nit={res.nit}, E {e_gpu.total:.4f} -> {res.fun:.4f}: {res.message}")


GROUPS = {"stiff": case_stiff, "extreme": case_extreme, "accumulate": case_accumulation,
          "data": case_data, "views": case_views, "determinism": case_determinism,
          "optimizer": case_optimizer}


def markdown():
    lines = ["| group | case | method | error | measure | GPU s | reference s | note |",
             "|---|---|---|---|---|---|---|---|"]
    for rw in ROWS:
        e = "" if rw["error"] is None else f"{rw['error']:.1e}"
        s = "" if rw["seconds"] is None else f"{rw['seconds']:.3f}"
        rs = "" if rw["ref_seconds"] is None else f"{rw['ref_seconds']:.2f}"
        lines.append(f"| {rw['group']} | {rw['case']} | {rw['method']} | {e} | {rw['kind']} | "
                     f"{s} | {rs} | {rw['note']} |")
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="skip the large cases")
    p.add_argument("--only", nargs="*", choices=sorted(GROUPS) + ["large"],
                   help="run only these groups ('large': only the large cases)")
    p.add_argument("--markdown", action="store_true", help="also print a Markdown table")
    p.add_argument("--output", type=Path, default=OUT / "accuracy.csv")
    args = p.parse_args(argv)
    large = not args.quick
    only = set(args.only or GROUPS)
    with vdtf.Renderer() as r:
        print(f"renderer: {r.renderer_string}")
        print(f"{'group':12s} {'case':38s} {'method':10s} {'measure':7s} {'error':>9s} "
              f"{'GPU s':>9s} {'ref s':>9s}")
        for name, fn in GROUPS.items():
            try:
                if "large" in only and name in ("accumulate", "data"):
                    fn(r, True)
                elif name in only:
                    fn(r, large) if name in ("accumulate", "data") else fn(r)
            except Exception as exc:  # record and go on: one broken case must not hide the rest
                row(name, "(failed)", "", None, "", None, note=f"{type(exc).__name__}: {exc}")
        renderer = r.renderer_string
    args.output.parent.mkdir(parents=True, exist_ok=True)
    with open(args.output, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(ROWS[0]) + ["renderer"])
        w.writeheader()
        for rw in ROWS:
            w.writerow(dict(rw, renderer=renderer))
    print(f"wrote {args.output} ({len(ROWS)} rows)")
    if args.markdown:
        print(markdown())
    return 0


if __name__ == "__main__":
    sys.exit(main())
