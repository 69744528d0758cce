"""Paper Fig. 1: the visibility histogram as feedback, on the foot and the tooth.

(a) The foot with the user's skin/flesh/bone opacity: the VH shows that skin and flesh take
    most of the image and the bone, though the most opaque, is hardly seen.
(b) The user lowers the skin and flesh bells by hand (what the VH tells them to do) until the
    bone is visible.
(c) The tooth with an opacity for the boundary shell, the dentin and the enamel: the outer
    shell occludes the rest.
(d) The tooth after the automatic search (:func:`vdtf.optimize`, peak opacities only): the
    occluding shell is made transparent, the inner layers gain visibility.

Run from the repository root (uses ``../shared/data`` for the foot when it is there, else a
synthetic stand-in)::

    python examples/fig1_feedback.py --output out/fig1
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
    p.add_argument("--size", type=int, default=256, help="image width and height (pixels)")
    p.add_argument("--slices", type=int, default=256, help="view-aligned slices")
    p.add_argument("--bins", type=int, default=128, help="histogram bins")
    p.add_argument("--maxiter", type=int, default=30, help="optimizer iterations")
    p.add_argument("--renderer", choices=("auto", "gpu", "reference"), default="auto")
    p.add_argument("--output", default="out", help="folder for the PNG files")
    return p.parse_args(argv)


def foot():
    try:
        return vdtf.datasets.load_shared("foot")
    except FileNotFoundError as exc:
        print(f"note: {exc}; using a synthetic stand-in (skin, flesh and bone shells)")
        vol = vdtf.datasets.shells(64, radii=(0.25, 0.7, 0.9), values=(0.75, 0.3, 0.13),
                                   smooth=1.0)
        vol.name = "foot (synthetic stand-in)"
        return vol


def main(argv=None):
    args = parse_args(argv)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    renderer, owned, description = open_renderer(args.renderer)
    engine = renderer if renderer is not None else vdtf.reference
    kw = dict(bins=args.bins, slices=args.slices)
    t0 = time.perf_counter()
    panels = []

    # (a), (b): the foot, by hand
    vol = foot()
    cam = vdtf.Camera.orbit(180, 10, size=(args.size, args.size))
    skin, flesh, bone = (0.13, 0.025), (0.3, 0.05), (0.75, 0.1)
    user = vdtf.GaussianMixture([skin[0], flesh[0], bone[0]], [skin[1], flesh[1], bone[1]],
                                [0.15, 0.3, 0.9])
    manual = vdtf.GaussianMixture(user.means, [0.015, 0.03, 0.1], [0.05, 0.08, 0.9])
    lo, hi = vol.value_range
    bone_interval = (lo + (hi - lo) * 0.55, hi)
    for tag, tf, what in (("a", user, "user's opacity"), ("b", manual, "skin and flesh "
                                                                       "lowered by hand")):
        img = engine.render(vol, tf, cam, **kw)
        vh = engine.visibility_histogram(vol, tf, cam, **kw)
        share = vh.interval(*bone_interval)
        print(f"({tag}) foot, {what}: bone gets {share:.1%} of the visibility")
        panels.append({"image": img, "vh": vh, "tf": tf,
                       "title": f"({tag}) foot: {what}; bone {share:.0%} visible"})

    # (c), (d): the tooth, automatically
    tooth = vdtf.datasets.tooth()
    cam = vdtf.Camera.orbit(30, 20, size=(args.size, args.size))
    tf = default_tf(tooth)                # bells at the shell, the dentin and the enamel
    img = engine.render(tooth, tf, cam, **kw)
    vh = engine.visibility_histogram(tooth, tf, cam, **kw)
    panels.append({"image": img, "vh": vh, "tf": tf, "title": "(c) tooth: user's opacity"})
    p = tf.params
    lo_b, hi_b = p.copy(), p.copy()
    lo_b[2::3], hi_b[2::3] = 0.0, 1.0       # only the peak opacities move
    res = vdtf.optimize(tooth, tf, cam, renderer=renderer, weights=(0.8, 0.2, 1.0),
                        bounds=(lo_b, hi_b), method="L-BFGS-B",
                        options={"maxiter": args.maxiter}, **kw)
    img = engine.render(tooth, res.tf, cam, **kw)
    panels.append({"image": img, "vh": res.histogram, "tf": res.tf, "target": tf,
                   "title": "(d) tooth: optimized (dashed: user's opacity)"})
    print(f"(c→d) tooth: peak opacities {tf.amplitudes.round(2).tolist()} -> "
          f"{res.tf.amplitudes.round(2).tolist()} in {res.nit} iterations")

    fig = plot.plot_panels(panels, ncols=2, fig=plot.figure(), panel_size=(7.0, 2.8),
                           title="Visibility histograms as feedback (Correa & Ma 2009, Fig. 1)")
    path = out / "fig1_feedback.png"
    fig.savefig(path, dpi=90)
    if owned:
        renderer.release()
    print(f"wrote {path} ({description}, {time.perf_counter() - t0:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
