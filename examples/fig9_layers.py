"""Paper Fig. 9: layered shells, optimized, re-weighted, and explored from a second viewpoint.

The paper's supernova entropy field is not public; this uses nested, off-centre shells whose
value rises inwards (blue outside, red in the core), built below. The core sits towards +x, so
seen from −x it lies under thick layers and seen from +x under thin ones.

(a) Bells at the five layer values with opacities rising linearly: the outer layers take most
    of the image.
(b) After optimization (peak opacities only) the outer, occluding layer gets less opacity and
    the inner layers gain visibility.
(c) The user lowers the expected opacity of the middle layers and optimizes again: more of the
    image goes to the inner layers.
(d) Another viewpoint (from +x), where the inner layers lie under thinner ones: exploring the
    opacity of the outer blue layer upwards from (b) (:func:`vdtf.explore`, paper §4.3) finds
    that it can now be raised a little before the energy rises.

The energy's visibility term grows with the importance-weighted share of the image while the
user term only penalizes squared opacity differences, so with opacities this low the weights
lean strongly on the user term, β = (0.997, 0.003, 1).

Run::

    python examples/fig9_layers.py --output out/fig9
"""

import sys

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from scipy import ndimage  # noqa: E402

import _common  # noqa: E402
import vdtf  # noqa: E402

VALUES = (0.2, 0.4, 0.6, 0.8, 1.0)         # outer → inner


def parse_args(argv=None):
    p = _common.parser(__doc__)
    p.add_argument("--grid", type=int, default=64, help="voxels per axis of the phantom")
    return p.parse_args(argv)


def layered_shells(n=64):
    """Nested spheres of radius 0.9 … 0.25 whose centres move towards +x as they shrink."""
    z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float64) / (n - 1) * 2 - 1
    data = np.zeros((n, n, n))
    radii = np.linspace(0.9, 0.25, len(VALUES))
    for value, r in zip(VALUES, radii):
        cx = 0.9 - r                                   # every shell touches x = 0.9
        inside = (x - cx) ** 2 + y ** 2 + z ** 2 <= r ** 2
        data[inside] = value
    data = ndimage.gaussian_filter(data, sigma=n / 64.0, mode="nearest")
    return vdtf.Volume(data.astype(np.float32), value_range=(0.0, 1.0), name="layered shells")


def main(argv=None):
    args = parse_args(argv)
    run = _common.Run(args)
    renderer = run.renderer
    engine = run.engine
    kw = run.kw
    vol = layered_shells(args.grid)
    size = (args.size, args.size)
    deep = vdtf.Camera.orbit(180, 15, size=size)     # the core under thick layers
    shallow = vdtf.Camera.orbit(0, 15, size=size)    # the core near the surface
    sig = [0.035] * len(VALUES)
    user = vdtf.GaussianMixture(VALUES, sig, [0.04, 0.08, 0.12, 0.16, 0.2],
                                colormap="coolwarm")
    lowered = vdtf.GaussianMixture(VALUES, sig, [0.04, 0.04, 0.04, 0.16, 0.2],
                                   colormap="coolwarm")
    weights = (0.997, 0.003, 1.0)
    p = user.params
    lo, hi = p.copy(), p.copy()
    lo[2::3], hi[2::3] = 0.0, 1.0                    # only the peak opacities move
    opts = dict(renderer=renderer, weights=weights, bounds=(lo, hi), method="L-BFGS-B",
                options={"maxiter": args.maxiter}, **kw)

    def inner(vh):
        """Visibility of the two inner layers (values 0.8 and 1.0)."""
        return vh.interval(0.73, 1.0)

    panels = []
    vh = engine.visibility_histogram(vol, user, deep, **kw)
    panels.append({"image": engine.render(vol, user, deep, **kw), "vh": vh, "tf": user,
                   "title": f"(a) linear ramp: inner layers {inner(vh):.0%} visible"})
    res_b = vdtf.optimize(vol, user, deep, **opts)
    panels.append({"image": engine.render(vol, res_b.tf, deep, **kw), "vh": res_b.histogram,
                   "tf": res_b.tf, "target": user,
                   "title": f"(b) optimized: inner layers {inner(res_b.histogram):.0%}"})
    res_c = vdtf.optimize(vol, res_b.tf, deep, target=lowered, **opts)
    panels.append({"image": engine.render(vol, res_c.tf, deep, **kw), "vh": res_c.histogram,
                   "tf": res_c.tf, "target": lowered,
                   "title": f"(c) middle layers lowered, optimized: inner "
                            f"{inner(res_c.histogram):.0%}"})
    vh_d0 = engine.visibility_histogram(vol, res_b.tf, shallow, **kw)
    res_d = vdtf.explore(vol, res_b.tf, shallow, parameter="amplitude[0]", direction=+1,
                         renderer=renderer, target=user, weights=weights, **kw)
    panels.append({"image": engine.render(vol, res_d.tf, shallow, **kw),
                   "vh": res_d.histogram, "tf": res_d.tf, "target": res_b.tf,
                   "title": f"(d) from +x, blue explored up {res_d.start:.3f}→"
                            f"{res_d.value:.3f} (dashed: (b))"})
    for tag, tf in (("a", user), ("b", res_b.tf), ("c", res_c.tf), ("d", res_d.tf)):
        print(f"({tag}) opacities {np.round(tf.amplitudes, 3).tolist()}")
    print(f"(d) from +x the inner layers have {inner(vh_d0):.0%} of the visibility before "
          f"exploring, {inner(res_d.histogram):.0%} after raising the blue layer from "
          f"{res_d.start:.3f} to {res_d.value:.3f}")

    run.save_panels(panels, "Layered shells (a stand-in for the paper's supernova, Fig. 9)", "fig9_layers.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
