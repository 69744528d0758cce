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

import sys

import matplotlib

matplotlib.use("Agg")

import _common  # noqa: E402
import vdtf  # noqa: E402
from vdtf.cli import default_tf  # noqa: E402


def parse_args(argv=None):
    p = _common.parser(__doc__)
    return p.parse_args(argv)


def foot():
    return _common.shared_or(
        "foot", lambda: vdtf.datasets.shells(64, radii=(0.25, 0.7, 0.9),
                                             values=(0.75, 0.3, 0.13), smooth=1.0),
        note="a synthetic stand-in (skin, flesh and bone shells)")


def main(argv=None):
    args = parse_args(argv)
    run = _common.Run(args)
    renderer = run.renderer
    engine = run.engine
    kw = run.kw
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

    run.save_panels(panels, "Visibility histograms as feedback (Correa & Ma 2009, Fig. 1)", "fig1_feedback.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
