"""The tooth at 256 slices without wood-grain rings: point sampling against pre-integration.

With narrow bells (σ ≤ 0.02) a bell covers only a few of the tooth's 8-bit values, so point
samples 256 slices apart land on either side of it and the enamel shows rings, one per slice
where the sampled value crosses the bell. ``integration="preintegrated"`` integrates the bin
table exactly along each piece of the ray between voxel planes and slice boundaries (design §2),
so at the same 256 slices the rings go; ``integration="quadratic"`` takes the value quadratic
along each piece, through its middle. The images are compared with point sampling at
``--converged`` slices (4096 by default), the converged image: the error is the mean absolute
difference of the premultiplied RGBA over all pixels, and the RMS.

The fifth image is the default (``slices="auto"``: the plan that keeps the image within 1e-3
mean absolute of the converged one, :mod:`vdtf.accuracy`).

Writes ``tooth_rings.png``: the five renderings, with a crop of the enamel under each.

Run from the repository root::

    python examples/gallery_rings.py --output docs/images
    python examples/gallery_rings.py --size 96 --converged 1024 --output out   # a quick look
"""

import sys

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402

import _common  # noqa: E402
import vdtf  # noqa: E402

#: narrow bells on the dentin-enamel boundary and the enamel (the tooth's normalized values)
NARROW = vdtf.GaussianMixture([0.45, 0.63, 0.9], [0.015, 0.015, 0.015], [0.15, 0.6, 0.95])


def parse_args(argv=None):
    p = _common.parser(__doc__, size=384, slices=256, bins=256)
    p.add_argument("--converged", type=int, default=4096,
                   help="slices of the converged point-sampled image")
    p.add_argument("--substeps", type=int, default=1, help="pre-integration sub-steps")
    return p.parse_args(argv)


def image_errors(img, ref):
    """Mean absolute and RMS difference of two premultiplied RGBA images."""
    d = np.asarray(img, np.float64) - np.asarray(ref, np.float64)
    return float(np.mean(np.abs(d))), float(np.sqrt(np.mean(d * d)))


def main(argv=None):
    args = parse_args(argv)
    run = _common.Run(args)
    vol = vdtf.datasets.tooth()
    cam = vdtf.Camera.orbit(30, 20, size=(args.size, args.size))
    kw = dict(bins=args.bins, shading=True, min_transmittance=1e-4)
    engine = run.engine
    if run.renderer is None:
        print("note: no GPU renderer; the float64 reference draws all three images (slowly)")
    images = {
        "sampled": engine.render(vol, NARROW, cam, slices=args.slices, **kw),
        "preintegrated": engine.render(vol, NARROW, cam, slices=args.slices,
                                       integration="preintegrated", substeps=args.substeps,
                                       **kw),
        "quadratic": engine.render(vol, NARROW, cam, slices=args.slices,
                                   integration="quadratic", substeps=args.substeps, **kw),
        "default": engine.render(vol, NARROW, cam, **kw),     # slices="auto", the default
        "converged": engine.render(vol, NARROW, cam, slices=args.converged, **kw),
    }
    info = getattr(images["default"], "info", {})
    plan = f"{info.get('integration')} {info.get('slices')}" + (
        f"×{info['substeps']}" if info.get("substeps", 1) > 1 else "")
    errs = {k: image_errors(images[k], images["converged"])
            for k in ("sampled", "preintegrated", "quadratic", "default")}
    for k, (mae, rms) in errs.items():
        where = f"the default ({plan})" if k == "default" else f"at {args.slices} slices"
        print(f"{k:>14} {where}: mean |error| {mae:.2e}, RMS {rms:.2e} "
              f"against {args.converged} point-sampled slices")

    from matplotlib.figure import Figure

    names = ("sampled", "preintegrated", "quadratic", "default", "converged")
    n = len(names)
    fig = Figure(figsize=(20, 8.6), dpi=100, facecolor="black")
    h = args.size
    y0, y1, x0, x1 = int(0.12 * h), int(0.42 * h), int(0.3 * h), int(0.6 * h)   # the enamel
    titles = {"sampled": f"point sampling, {args.slices} slices",
              "preintegrated": f"pre-integrated, {args.slices} slices",
              "quadratic": f"quadratic, {args.slices} slices",
              "default": f"the default, slices='auto': {plan}",
              "converged": f"point sampling, {args.converged} slices"}
    for k, name in enumerate(names):
        rgb = vdtf.plot.composite(images[name], (0, 0, 0))
        ax = fig.add_axes([k / n + 0.005, 0.36, 1 / n - 0.01, 0.56])
        ax.imshow(rgb, interpolation="nearest")
        ax.add_patch(matplotlib.patches.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False,
                                                  edgecolor="white", lw=0.8))
        ax.set_axis_off()
        sub = titles[name]
        if name in errs:
            sub += f"\nmean |error| {errs[name][0]:.1e}, RMS {errs[name][1]:.1e}"
        else:
            sub += "\n(the converged image)"
        ax.set_title(sub, color="white", fontsize=10)
        ax = fig.add_axes([k / n + 0.02, 0.01, 1 / n - 0.04, 0.33])
        ax.imshow(rgb[y0:y1, x0:x1], interpolation="nearest")
        ax.set_axis_off()
    fig.suptitle("tooth, narrow bells (σ = 0.015): rings from point sampling, gone with "
                 "pre-integration", color="white", fontsize=12)
    run.save(fig, "tooth_rings.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
