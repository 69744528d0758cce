"""What the benchmark scripts share to report: a CSV of their rows and a Markdown table.

Imported by the scripts beside it (``from bench_tables import write_csv, print_table``), as
``pyvista_timing`` is.
"""

import csv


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
