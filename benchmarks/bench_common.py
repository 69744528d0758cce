"""What the benchmark scripts share: their data sets and scene arguments, a CSV of their rows,
a Markdown table and the way a plot is saved.

Imported by the scripts beside it (``from bench_common import ...``), as ``pyvista_timing`` is.
"""

import argparse
import csv
from pathlib import Path

import numpy as np

import vdtf


def load_dataset(name, toy=False):
    """The volume ``name``: the built-in tooth, else a shared data set
    (:func:`vdtf.datasets.load_shared`, ``FileNotFoundError`` where it is absent); ``toy``
    keeps every 8th voxel on each axis (the tests' size)."""
    vol = vdtf.datasets.tooth() if name == "tooth" else vdtf.datasets.load_shared(name)
    if toy:
        vol = vdtf.Volume(np.ascontiguousarray(vol.data[::8, ::8, ::8]), spacing=vol.spacing,
                          value_range=vol.value_range)
    return vol


def available_datasets(names, toy=False):
    """``(name, volume)`` for each of ``names`` that can be loaded; a missing shared file is
    skipped with a note."""
    for name in names:
        try:
            vol = load_dataset(name, toy)
        except FileNotFoundError as exc:
            print(f"note: {name} skipped, its file is not in the shared data ({exc})")
            continue
        yield name, vol


def parse_view(text):
    """``"az,el"`` → (azimuth, elevation) in degrees."""
    try:
        az, el = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"a view is 'azimuth,elevation' in degrees (e.g. 30,20), got {text!r}") from None
    return az, el


def scene_arguments(ap, output, views=((30.0, 20.0),)):
    """Add the arguments of the timing scripts' scenes to ``ap``: ``--sizes`` (window sides,
    also the slice counts), ``--datasets``, ``--views`` (orbits, :func:`parse_view`),
    ``--bins``, ``--toy`` and ``--output`` (default ``output``)."""
    ap.add_argument("--sizes", type=int, nargs="+", default=[256, 512])
    ap.add_argument("--datasets", nargs="+", default=["tooth", "foot"])
    ap.add_argument("--views", nargs="+", default=list(views), type=parse_view,
                    help="azimuth,elevation of Camera.orbit (0,0 looks along -x, 90,0 along -y, "
                         "0,90 along -z)")
    ap.add_argument("--bins", type=int, default=256)
    ap.add_argument("--toy", action="store_true", help="every 8th voxel (for the tests)")
    ap.add_argument("--output", type=Path, default=output)


def median_time(fn, repeats=3):
    """``(median seconds, last result)`` of ``repeats`` calls of ``fn`` after one warm-up call
    (which compiles, uploads and fills the caches)."""
    import statistics
    import time

    fn()
    times = []
    out = None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def write_csv(path, rows, fieldnames=None):
    """Write ``rows`` (dicts) to ``path`` as CSV, columns in the first row's order unless
    ``fieldnames`` gives them."""
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(fieldnames or rows[0]))
        w.writeheader()
        w.writerows(rows)


def print_table(head, rows):
    """Print a Markdown table: ``head`` the column names, ``rows`` lists of cells (strings)."""
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for cells in rows:
        print("| " + " | ".join(cells) + " |")


def save_figure(fig, path):
    """Lay out ``fig``, write it to ``path`` (110 dpi) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
