"""What the benchmark scripts share: their data sets, a CSV of their rows and a Markdown table.

Imported by the scripts beside it (``from bench_common import ...``), as ``pyvista_timing`` is.
"""

import csv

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
