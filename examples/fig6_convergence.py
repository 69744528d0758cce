"""Paper Fig. 6: convergence of steepest descent and conjugate gradients.

Both optimizers start from the same transfer function on the built-in tooth and minimize the
same energy (paper eq. 8, default weights β = (0.5, 0.5, 1)); the plot shows the energy of every
iteration against the iteration number and against wall time, from
:attr:`vdtf.optimization.OptimizeResult.history`. The paper saw conjugate gradients reach a good
solution in under 10 iterations and steepest descent need up to five times as many.

Run::

    python examples/fig6_convergence.py --output out/fig6
"""

import sys

import matplotlib

matplotlib.use("Agg")

import _common  # noqa: E402
import vdtf  # noqa: E402
from vdtf import plot  # noqa: E402
from vdtf.cli import default_tf  # noqa: E402


def parse_args(argv=None):
    p = _common.parser(__doc__, size=128, slices=128, maxiter=50)
    return p.parse_args(argv)


def iterations_to_within(history, best, rel=0.01):
    """First iteration whose energy is within ``rel`` of ``best`` (relative to |best|)."""
    for h in history:
        if h["energy"] - best <= rel * abs(best):
            return h["iteration"]
    return None


def main(argv=None):
    args = parse_args(argv)
    run = _common.Run(args)
    renderer = run.renderer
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
    run.save(fig, "fig6_convergence.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
