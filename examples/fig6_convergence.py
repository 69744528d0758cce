"""Paper Fig. 6: convergence of steepest descent and conjugate gradients.

Both optimizers start from the same transfer function on the built-in tooth and minimize the
same energy (paper eq. 8, default weights β = (0.5, 0.5, 1)); the plot shows the energy of every
iteration against the iteration number and against wall time, from
:attr:`vdtf.optimization.OptimizeResult.history`. The paper saw conjugate gradients reach a good
solution in under 10 iterations and steepest descent need up to five times as many.

Run::

    python examples/fig6_convergence.py --output out/fig6
"""

import argparse
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import vdtf  # noqa: E402
from vdtf import plot  # noqa: E402
from vdtf.cli import default_tf  # noqa: E402
from vdtf.widgets import open_renderer  # noqa: E402


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", type=int, default=128, help="image width and height (pixels)")
    p.add_argument("--slices", type=int, default=128, help="view-aligned slices")
    p.add_argument("--bins", type=int, default=128, help="histogram bins")
    p.add_argument("--maxiter", type=int, default=50, help="iterations of each method")
    p.add_argument("--renderer", choices=("auto", "gpu", "reference"), default="auto")
    p.add_argument("--output", default="out", help="folder for the PNG files")
    return p.parse_args(argv)


def iterations_to_within(history, best, rel=0.01):
    """First iteration whose energy is within ``rel`` of ``best`` (relative to |best|)."""
    for h in history:
        if h["energy"] - best <= rel * abs(best):
            return h["iteration"]
    return None


def main(argv=None):
    args = parse_args(argv)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    renderer, owned, description = open_renderer(args.renderer)
    t0 = time.perf_counter()
    vol = vdtf.datasets.tooth()
    tf = default_tf(vol)
    cam = vdtf.Camera.orbit(30, 20, size=(args.size, args.size))
    runs = {}
    for method in ("sd", "cg"):
        runs[method] = vdtf.optimize(vol, tf, cam, renderer=renderer, method=method,
                                     options={"maxiter": args.maxiter}, bins=args.bins,
                                     slices=args.slices)
    best = min(r.fun for r in runs.values())
    print(f"{'method':<7}{'iterations':>11}{'to 1 % of best':>16}{'evaluations':>13}"
          f"{'time (s)':>10}{'final E':>12}")
    for method, r in runs.items():
        k = iterations_to_within(r.history, best)
        print(f"{method:<7}{r.nit:>11}{'-' if k is None else k:>16}{r.nfev:>13}"
              f"{r.history[-1]['time']:>10.2f}{r.fun:>12.5g}")

    fig = plot.figure(figsize=(9.0, 3.2))
    axes = plot.plot_convergence(runs, ax=fig.subplots(1, 2))
    for a in axes:
        a.axhline(best, color="0.5", linewidth=0.8, linestyle=":")
    fig.suptitle("Convergence: steepest descent vs conjugate gradients "
                 "(Correa & Ma 2009, Fig. 6)")
    path = out / "fig6_convergence.png"
    fig.savefig(path, dpi=90)
    if owned:
        renderer.release()
    print(f"wrote {path} ({description}, {time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
