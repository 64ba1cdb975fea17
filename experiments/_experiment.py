"""What the experiment scripts share: their command line and their CSV files.

Not an experiment itself (``curvejax reproduce`` skips names starting with ``_``); the scripts
import it from their own folder, which ``python experiments/NAME.py`` and ``curvejax
reproduce`` both put on ``sys.path``.
"""

from __future__ import annotations

import argparse
import csv
import tempfile
from contextlib import contextmanager
from pathlib import Path


def arguments(doc: str) -> argparse.Namespace:
    """``--quick`` (a coarse version, under two minutes) and ``--out DIR`` (default
    ``paper_figs/``, created); the description is the first paragraph of ``doc``."""
    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a coarse version, under two minutes")
    ap.add_argument("--out", type=Path, default=Path("paper_figs"), help="output folder")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    return args


def write_csv(path: Path, rows: list[dict]) -> Path:
    """Write ``rows`` (dicts) to ``path`` with a header of every key in order (a row without a
    key leaves its cell empty); floats keep 6 significant digits."""
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
        w.writeheader()
        w.writerows({k: f"{v:.6g}" if isinstance(v, float) else v for k, v in r.items()} for r in rows)
    return path


def print_rows(rows: list[dict]):
    """The rows as an aligned text table on stdout."""
    cells = [[f"{v:.4g}" if isinstance(v, float) else str(v) for v in r.values()] for r in rows]
    head = list(rows[0])
    width = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(head)]
    for line in [head, *cells]:
        print("  ".join(c.rjust(w) for c, w in zip(line, width)))


@contextmanager
def scratch():
    """A temporary folder for the single panels that ``viz.panel_grid`` combines."""
    with tempfile.TemporaryDirectory(prefix="curvejax-panels-") as folder:
        yield Path(folder)
