"""Paper Fig. 8: a flow field, the optimized opacity, and the importance shifted.

The paper shows a vortex simulation; its data are not public, so this uses the speed of the
carotid-artery flow shipped with VTK (``../shared/data/carotid.vtk``), or a synthetic vortex
ring when that file is absent.

(a) The user puts Gaussian bells evenly along the speeds (coloured blue → red) and sets their
    opacity by intervals. The slow, blue layers around the vessels occlude the faster ones.
(b) Automatic classification (:func:`vdtf.optimize`, peak opacities only, importance = the
    user's opacity): the unimportant blue layers fade, the fast core becomes visible and the
    rest stays as context.
(c) The importance is shifted towards slower speeds (between blue and green): the outermost
    blue layer fades further while the green ones gain visibility.

Run from the repository root::

    python examples/fig8_flow.py --output out/fig8
"""

import sys

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402

import _common  # noqa: E402
import vdtf  # noqa: E402
from vdtf import plot  # noqa: E402


def parse_args(argv=None):
    p = _common.parser(__doc__)
    return p.parse_args(argv)


def vortex_ring(n=64):
    """Speed of a synthetic vortex ring: fastest on a circle, decaying away from it."""
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float32) / (n - 1) * 2 - 1
    rho = np.sqrt(x ** 2 + y ** 2)
    d2 = (rho - 0.5) ** 2 + (z * 1.4) ** 2
    speed = 400 * np.exp(-d2 / 0.03) + 120 * np.exp(-d2 / 0.25) + 20 * (1 + 0.3 * x)
    return vdtf.Volume(speed.astype(np.float32), name="vortex ring (synthetic)")


def flow():
    try:
        return vdtf.datasets.load_shared("carotid"), vdtf.Camera.orbit(90, 20)
    except FileNotFoundError as exc:
        print(f"note: {exc}; using a synthetic vortex ring")
        return vortex_ring(), vdtf.Camera.orbit(30, 35)


def main(argv=None):
    args = parse_args(argv)
    run = _common.Run(args)
    renderer = run.renderer
    engine = run.engine
    kw = run.kw
    vol, cam = flow()
    cam = cam.with_size((args.size, args.size))
    means = np.linspace(0.3, 0.75, 6)                  # evenly along the speeds above the bulk
    user = vdtf.GaussianMixture(means, [0.03] * 6, [0.2, 0.3, 0.5, 0.6, 0.5, 0.4],
                                colormap="turbo")
    shifted = vdtf.GaussianMixture(means, [0.03] * 6, [0.1, 0.6, 0.6, 0.2, 0.1, 0.1])
    p = user.params
    lo, hi = p.copy(), p.copy()
    lo[2::3], hi[2::3] = 0.0, 1.0                      # only the peak opacities move
    opts = dict(renderer=renderer, weights=(0.8, 0.2, 1.0), bounds=(lo, hi),
                method="L-BFGS-B", options={"maxiter": args.maxiter}, **kw)

    panels = []
    vh = engine.visibility_histogram(vol, user, cam, **kw)
    panels.append({"image": engine.render(vol, user, cam, **kw), "vh": vh, "tf": user,
                   "title": "(a) user's opacity: blue layers occlude"})
    res_b = vdtf.optimize(vol, user, cam, **opts)
    panels.append({"image": engine.render(vol, res_b.tf, cam, **kw), "vh": res_b.histogram,
                   "tf": res_b.tf, "target": user, "title": "(b) optimized (importance = O)"})
    # the paper's linear E_V (eq. 6): with importance= the default is its log (optimization.md)
    res_c = vdtf.optimize(vol, user, cam, importance=shifted, visibility_energy="paper", **opts)
    panels.append({"image": engine.render(vol, res_c.tf, cam, **kw), "vh": res_c.histogram,
                   "tf": res_c.tf, "target": user,
                   "title": "(c) optimized, importance shifted to slower speeds"})
    a_lo, a_hi = vol.value_range
    for tag, h, tf in (("a", vh, user), ("b", res_b.histogram, res_b.tf),
                       ("c", res_c.histogram, res_c.tf)):
        shares = [h.interval(a_lo + (a_hi - a_lo) * (m - 0.045), a_lo + (a_hi - a_lo) *
                             (m + 0.045)) for m in means]
        print(f"({tag}) opacities {np.round(tf.amplitudes, 2).tolist()}, visibility per bell "
              f"{[round(s, 2) for s in shares]}")

    fig = plot.plot_panels(panels, ncols=1, fig=plot.figure(), panel_size=(7.5, 2.8),
                           title=f"{vol.name}: classification of a flow "
                                 "(Correa & Ma 2009, Fig. 8)")
    run.save(fig, "fig8_flow.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
