"""What the experiment scripts share: their command line and their CSV files.

Not an experiment itself (``curvejax reproduce`` skips names starting with ``_``); the scripts
import it from their own folder, which ``python experiments/NAME.py`` and ``curvejax
reproduce`` both put on ``sys.path``.
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path

from curvejax.cli import OneLineParser


#: The committed figures and tables: only a full run writes here unless told otherwise.
PAPER_FIGS = Path(__file__).resolve().parents[1] / "paper_figs"
#: Where a ``--quick`` run writes unless given ``--out`` (relative to the working folder; the
#: repository ignores ``out/``): a quick run must never replace the committed results.
QUICK_OUT = Path("out") / "quick"


def arguments(doc: str, extra=None, argv=None) -> argparse.Namespace:
    """``--quick`` (a coarse version, under two minutes) and ``--out DIR`` (created), plus what
    ``extra(parser)`` adds; the description is the first paragraph of ``doc``. The default
    folder is the repository's ``paper_figs/`` for a full run and ``out/quick/`` for a quick one
    (:func:`output_folder`)."""
    ap = OneLineParser(description=doc.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a coarse version, under two minutes")
    ap.add_argument("--out", type=Path, default=None,
                    help=f"output folder (default: {PAPER_FIGS.name}/ of the repository for a full "
                         f"run, {QUICK_OUT}/ for --quick)")
    if extra is not None:
        extra(ap)
    args = ap.parse_args(argv)
    args.out = output_folder(args.out, args.quick, PAPER_FIGS)
    return args


def output_folder(out: Path | None, quick: bool, committed: Path) -> Path:
    """``out`` if given, else ``committed`` (the repository's results) for a full run and
    :data:`QUICK_OUT` for a quick one; created, and named on stderr when it was not given."""
    if out is None:
        out = QUICK_OUT if quick else committed
        print(f"writing to {out}" + (" (a --quick run; --out chooses another folder)" if quick else ""),
              file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    return out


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


#: The analytic networks with a closed-form (or finely meshed) truth, for :func:`with_truth`.
ANALYTIC = ("sphere", "torus", "ellipsoid")


def with_truth(names) -> dict:
    """``{name: (network, distance)}`` for the networks ``names`` that can be had here (analytic
    ones and ``examples.REAL_SHAPES``; a real shape whose data or pymeshlab is missing is skipped
    with a line saying so), ``distance(V) -> (n,)`` the distance of points ``V (n,3)`` to the
    truth in % of its bounding-box diagonal: closed form on Table 1's sphere and torus, a fine
    mesh of the ellipsoid (an icosphere scaled by its semi-axes), the mesh the others came from
    (``"tilted-ellipsoid"``: ``examples.tilted_ellipsoid``)."""
    import numpy as np

    from curvejax import examples, metrics
    from curvejax.errors import CurvejaxError

    out = {}
    for name in names:
        if name in ("sphere", "torus"):
            d = metrics.sphere_distance if name == "sphere" else metrics.torus_distance
            diag = 2 * np.sqrt(3) if name == "sphere" else np.linalg.norm([12, 12, 4])
            out[name] = (getattr(examples, name)(), lambda V, d=d, diag=diag: 100 * np.abs(d(V)) / diag)
        elif name == "tilted-ellipsoid":
            net, truth = examples.tilted_ellipsoid()
            out[name] = (net, lambda X, t=truth: metrics.percent_distance(X, t.vertices, t.faces))
        elif name == "ellipsoid":
            import gpytoolbox as gp

            V, F = gp.icosphere(6)
            V = V * np.array([1.5, 1.0, 0.75])  # examples.ellipsoid's semi-axes
            out[name] = (examples.ellipsoid(), lambda X, V=V, F=F: metrics.percent_distance(X, V, F))
        else:
            try:
                net, truth = examples.real_shape(name)
            except CurvejaxError as e:  # pymeshlab or ../shared missing
                print(f"skipping {name}: {e}")
                continue
            out[name] = (net, lambda X, t=truth: metrics.percent_distance(X, t.vertices, t.faces))
    return out
