"""What the example scripts share: their command-line options, the renderer they run on, the
shared data sets with synthetic stand-ins, and how they finish."""

import argparse
import time
from pathlib import Path

import vdtf
from vdtf.backend import open_renderer


def parser(doc, *, size=256, slices=256, bins=128, maxiter=30):
    """The options every example takes (``--size --slices --bins --maxiter --renderer
    --output``); ``doc`` is the script's docstring (its first line is the description)."""
    p = argparse.ArgumentParser(description=doc.split("\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", type=int, default=size, help="image width and height (pixels)")
    p.add_argument("--slices", type=int, default=slices, help="view-aligned slices")
    p.add_argument("--bins", type=int, default=bins, help="histogram bins")
    p.add_argument("--maxiter", type=int, default=maxiter, help="optimizer iterations")
    p.add_argument("--renderer", choices=("auto", "gpu", "reference"), default="auto")
    p.add_argument("--output", default="out", help="folder for the PNG files")
    return p


def shared_or(name, stand_in, note="a synthetic stand-in"):
    """The shared data set ``name`` (``vdtf.datasets.load_shared``), or ``stand_in()`` with a
    printed note when ``../shared/data`` is not there."""
    try:
        return vdtf.datasets.load_shared(name)
    except FileNotFoundError as exc:
        print(f"note: {exc}; using {note}")
        vol = stand_in()
        vol.name = f"{name} (synthetic stand-in)"
        return vol


class Run:
    """One example run: the output folder, the renderer (GPU, or the reference when asked or
    when GL is unavailable), the sampling keywords and the clock."""

    def __init__(self, args):
        self.out = Path(args.output)
        self.out.mkdir(parents=True, exist_ok=True)
        self.renderer, self._owned, self.description = open_renderer(args.renderer)
        self.engine = self.renderer if self.renderer is not None else vdtf.reference
        self.kw = dict(bins=args.bins, slices=args.slices)
        self.t0 = time.perf_counter()

    def save_panels(self, panels, title, filename):
        """Lay ``panels`` (image + VH pairs, :func:`vdtf.plot.plot_panels`) out two to a row
        under ``title`` and :meth:`save` the figure."""
        from vdtf import plot

        fig = plot.plot_panels(panels, ncols=2, fig=plot.figure(), panel_size=(7.0, 2.8),
                               title=title)
        return self.save(fig, filename)

    def save(self, fig, filename, dpi=90):
        """Write ``fig`` as ``filename`` in the output folder, release the renderer, report."""
        path = self.out / filename
        fig.savefig(path, dpi=dpi)
        if self._owned:
            self.renderer.release()
        print(f"wrote {path} ({self.description}, {time.perf_counter() - self.t0:.1f} s)")
        return path
