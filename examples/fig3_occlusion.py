"""Paper Fig. 3: occlusion signatures, the foot against the hydrogen atom's nested shells.

For each data set the same transfer function is drawn twice: once with the occluding interval
as the user set it, once with that interval's opacity cut to a tenth. The VH (purple) is drawn
over the data histogram (grey), so one sees where the image's opacity comes from compared with
where the values are.

(a) Foot: skin and flesh are a strong occluder. With a little less opacity there, the bone's
    visibility (in pixels) grows several times (paper: "a little opacity in the interval of the
    occluder has a dramatic effect in the visibility of the hidden features").
(b) Hydrogen: nested shells of smoothly varying probability. Lowering the outer shell helps the
    inner shells much less: no interval is a strong occluder.

Run from the repository root (uses ``../shared/data`` when it is there, else synthetic
stand-ins)::

    python examples/fig3_occlusion.py --output out/fig3
"""

import sys

import matplotlib

matplotlib.use("Agg")

import _common  # noqa: E402
import vdtf  # noqa: E402


def parse_args(argv=None):
    p = _common.parser(__doc__)
    return p.parse_args(argv)


def intervals(tf, volume):
    """Data-unit intervals μ ± 2σ of each bell."""
    lo, hi = volume.value_range
    return [(lo + (hi - lo) * (m - 2 * s), lo + (hi - lo) * (m + 2 * s))
            for m, s in zip(tf.means, tf.sigmas)]


def main(argv=None):
    args = parse_args(argv)
    run = _common.Run(args)
    engine = run.engine
    kw = run.kw

    foot = _common.shared_or("foot", lambda: vdtf.datasets.shells(64, radii=(0.25, 0.7, 0.9),
                                                     values=(0.75, 0.3, 0.13), smooth=1.0))
    hydrogen = _common.shared_or("hydrogen", lambda: vdtf.datasets.shells(64, radii=(0.2, 0.45, 0.7, 0.95),
                                                             values=(0.75, 0.55, 0.35, 0.15),
                                                             smooth=2.0))
    cases = [
        ("a", foot, vdtf.Camera.orbit(180, 10, size=(args.size, args.size)),
         vdtf.GaussianMixture([0.13, 0.3, 0.75], [0.025, 0.05, 0.1], [0.15, 0.3, 0.9]),
         [0, 1], "skin and flesh"),
        ("b", hydrogen, vdtf.Camera.orbit(30, 20, size=(args.size, args.size)),
         vdtf.GaussianMixture([0.15, 0.35, 0.55, 0.75], [0.04] * 4, [0.3] * 4),
         [0], "outer shell"),
    ]
    panels = []
    for tag, vol, cam, tf, occluders, what in cases:
        faint = tf.amplitudes.copy()
        faint[occluders] *= 0.1
        tf_faint = vdtf.GaussianMixture(tf.means, tf.sigmas, faint)
        rest = [i for i in range(tf.n_components) if i not in occluders]
        seen = []
        for label, t in ((f"{what} as set", tf), (f"{what} at 1/10", tf_faint)):
            img = engine.render(vol, t, cam, **kw)
            vh = engine.visibility_histogram(vol, t, cam, **kw)
            ivs = intervals(t, vol)
            pixels = sum(vh.interval(*ivs[i], normalized=False) for i in rest)
            seen.append(pixels)
            panels.append({"image": img, "vh": vh, "tf": t,
                           "title": f"({tag}) {vol.name}: {label}"})
        gain = seen[1] / seen[0] if seen[0] > 0 else float("inf")
        panels[-1]["title"] += f"; the rest {gain:.1f}× more visible"
        print(f"({tag}) {vol.name}: cutting the {what} to 1/10 makes the other intervals "
              f"{gain:.1f}× more visible ({seen[0]:.0f} -> {seen[1]:.0f} pixels)")

    run.save_panels(panels, "Occlusion signatures (Correa & Ma 2009, Fig. 3)", "fig3_occlusion.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
