"""Helpers shared by the experiment scripts (a leading underscore: not an experiment itself)."""

from __future__ import annotations

import csv


def write_csv(path, rows: list[dict]) -> None:
    """Write ``rows`` (dicts) to the CSV file ``path``, with a header of every key in order."""
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
