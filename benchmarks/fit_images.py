"""A transfer function reconstructed from pictures: DiffDVR's protocol (Weiss & Westermann 2021,
§6) scaled to what a software rasterizer allows (docs/benchmarks.md, "Fitting to pictures").

A hidden Gaussian-mixture transfer function renders a volume from 8 views on a Fibonacci
sphere (:meth:`vdtf.Camera.sphere`) over a white background; :func:`vdtf.fit_images` starts from
a perturbed one (means moved, widths and peaks scaled) and fits it to the pictures with each
method. Reported per method: iterations, passes, seconds per iteration, the final loss, the
image RMSE on two views *not* used in the fit (against the start's), the largest parameter
error, and the opacity error weighted by the data's histogram (the parameters of a bell over
values the volume hardly has are not seen in any picture, so they cannot be recovered; the
opacity where the data is, can). Also the cost of the image's adjoint against a render of the
same image. A figure shows a held-out view (truth, start, fit) and the loss curves.

Run: ``python benchmarks/fit_images.py`` (``--toy`` for the tests' sizes).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_common import available_datasets, median_time, print_table, save_figure, write_csv  # noqa: E402

import vdtf  # noqa: E402

HERE = Path(__file__).resolve().parent
WHITE = (1.0, 1.0, 1.0)


def hidden_tf(vol):
    """Three bells at the data's upper quantiles (so each is seen), viridis colours."""
    hist = vol.data_histogram(256)
    cdf = np.cumsum(hist) / hist.sum()
    q = [float(np.searchsorted(cdf, p) + 0.5) / 256 for p in (0.55, 0.8, 0.95)]
    return vdtf.GaussianMixture(q, [0.04, 0.05, 0.05], [0.15, 0.4, 0.8], colormap="viridis")


def perturbed(tf, rng):
    k = tf.n_components
    return vdtf.GaussianMixture(np.clip(tf.means + rng.uniform(-0.06, 0.06, k), 0.02, 0.98),
                                tf.sigmas * rng.uniform(0.7, 1.4, k),
                                np.clip(tf.amplitudes * rng.uniform(0.3, 0.7, k), 0.01, 0.99),
                                colormap="viridis")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--datasets", nargs="+", default=["tooth"])
    ap.add_argument("--size", type=int, default=128, help="image side (DiffDVR: 512)")
    ap.add_argument("--views", type=int, default=8)
    ap.add_argument("--bins", type=int, default=128)
    ap.add_argument("--slices", type=int, default=128)
    ap.add_argument("--maxiter", type=int, default=60)
    ap.add_argument("--methods", nargs="+", default=["cg", "sd", "L-BFGS-B"])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--toy", action="store_true", help="test sizes")
    ap.add_argument("--output", type=Path, default=HERE / "results")
    args = ap.parse_args(argv)
    if args.toy:
        args.size, args.views, args.bins, args.slices, args.maxiter = 16, 3, 32, 24, 8
    args.output.mkdir(parents=True, exist_ok=True)
    kw = dict(bins=args.bins, slices=args.slices)
    rows, curves = [], {}
    with vdtf.Renderer() as r:
        for name, vol in available_datasets(args.datasets, toy=args.toy):
            true = hidden_tf(vol)
            start = perturbed(true, np.random.default_rng(args.seed))
            cams = vdtf.Camera.sphere(args.views, size=(args.size, args.size))
            held = [vdtf.Camera.orbit(a, e, size=(args.size, args.size))
                    for a, e in ((75.0, 35.0), (200.0, -25.0))]
            pics = [np.asarray(r.render(vol, true, c, background=WHITE, **kw))[..., :3]
                    for c in cams]
            truth = [np.asarray(r.render(vol, true, c, background=WHITE, **kw))[..., :3]
                     for c in held]

            def rmse(tf):
                return float(np.sqrt(np.mean([np.mean((np.asarray(
                    r.render(vol, tf, c, background=WHITE, **kw))[..., :3] - t) ** 2)
                    for c, t in zip(held, truth)])))

            hist = vol.data_histogram(args.bins)
            wts = hist / hist.sum()

            def opacity_error(tf):
                return float(wts @ np.abs(tf.opacity(args.bins) - true.opacity(args.bins)))

            # the adjoint's cost against a render of the same image
            cot = np.random.default_rng(0).normal(size=(args.size, args.size, 4))
            t_render, _ = median_time(lambda: r.render(vol, start, cams[0], **kw))
            t_vjp, _ = median_time(lambda: r.render_gradient(vol, start, cams[0], cot, **kw))
            r0 = rmse(start)
            for method in args.methods:
                t = time.perf_counter()
                res = vdtf.fit_images(vol, start, cams, pics, background=WHITE, renderer=r,
                                      method=method, options={"maxiter": args.maxiter}, **kw)
                seconds = time.perf_counter() - t
                curves[(name, method)] = [h["energy"] for h in res.history]
                rows.append({"dataset": name, "method": method, "iterations": res.nit,
                             "passes": res.passes, "seconds": seconds,
                             "s_per_iteration": seconds / max(res.nit, 1),
                             "loss_start": res.history[0]["energy"], "loss": res.fun,
                             "heldout_rmse_start": r0, "heldout_rmse": rmse(res.tf),
                             "heldout_ratio": rmse(res.tf) / r0,
                             "param_error": float(np.abs(res.tf.params - true.params).max()),
                             "opacity_error": opacity_error(res.tf),
                             "opacity_error_start": opacity_error(start),
                             "vjp_over_render": t_vjp / t_render, "message": res.message})
                if method == args.methods[0]:
                    fitted = res.tf
            print(f"\n{name}: {args.views} views at {args.size}², {args.bins} bins, "
                  f"{args.slices} slices; the image's adjoint takes {t_vjp / t_render:.2f}× a "
                  f"render of the same image ({t_vjp * 1e3:.1f} ms against "
                  f"{t_render * 1e3:.1f} ms)\n")
            print_table(["method", "iterations", "passes", "s / iteration", "loss",
                         "held-out RMSE (start → fit)", "ratio", "max param error",
                         "opacity error (start → fit)"],
                        [[r_["method"], str(r_["iterations"]), str(r_["passes"]),
                          f"{r_['s_per_iteration']:.3f}",
                          f"{r_['loss_start']:.2e} → {r_['loss']:.2e}",
                          f"{r_['heldout_rmse_start']:.4f} → {r_['heldout_rmse']:.4f}",
                          f"{r_['heldout_ratio']:.3f}", f"{r_['param_error']:.3f}",
                          f"{r_['opacity_error_start']:.4f} → {r_['opacity_error']:.4f}"]
                         for r_ in rows if r_["dataset"] == name])
            _figure(args, name, vol, true, start, fitted, held[0], r, kw, curves)
    write_csv(args.output / "fit_images.csv", rows)
    return rows


def _figure(args, name, vol, true, start, fitted, cam, r, kw, curves):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(12, 3.2))
    for ax, (title, tf) in zip(axes, (("hidden", true), ("start", start),
                                      (f"fitted ({args.methods[0]})", fitted))):
        img = np.clip(np.asarray(r.render(vol, tf, cam, background=WHITE, **kw))[..., :3], 0, 1)
        ax.imshow(img)
        ax.set_title(f"{title}, held-out view")
        ax.axis("off")
    ax = axes[3]
    for (ds, method), e in curves.items():
        if ds == name:
            ax.semilogy(e, label=method)
    ax.set_xlabel("iteration")
    ax.set_ylabel("image loss (L2)")
    ax.legend()
    save_figure(fig, args.output / f"fit_images_{name}.png")


if __name__ == "__main__":
    main()
