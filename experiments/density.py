"""Section density: closed real shapes cut by more and more evenly spaced planes, surfaced by
ours, the paper's one-shot surface, the biharmonic baseline and screened Poisson of the same
oriented samples, against the mesh they came from.

    python experiments/density.py [--quick] [--out DIR]

Each shape of :data:`SHAPES` (pymeshlab's sample meshes, ``examples.SAMPLE_SHAPES``: the
bunnies as ``examples.real_shape`` makes them, the bone and the airplane Loop-subdivided) is
cut by ``k`` planes a side (:data:`PLANES`), at the fractions ``(i + 1/2) / k + offset`` of its
bounding box along each axis (``examples.even_planes``), every third edge crossing a sample
(``examples.section_network``). Two plane sets per ``k``, shifted by the two :data:`OFFSETS`,
show how much a figure depends on where the planes fall. Every network is surfaced at its own
default spacing; Poisson runs at ``baselines``' defaults (the depth and point weight that
``realshapes``' sweep chose). Distances are from every output vertex to the truth mesh
(point-to-triangle), RMS in % of the truth's bounding-box diagonal. A plane set whose network
cannot be built or surfaced is a row too, with the error's message (``error``).

``--quick``: the bunny, four and six planes a side, one offset.

Writes DIR/density.csv (one row per shape, ``k`` and offset: curves, samples, our vertices,
the patches whose projection folded (``folded``, laid flat by their developed boundary), RMS
and max distance of each method, ``error``) and DIR/density.md (the README's table:
:func:`markdown`).
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _experiment import arguments, print_rows, write_csv  # noqa: E402

import curvejax  # noqa: E402
from curvejax import examples, metrics  # noqa: E402
from curvejax.errors import CurvejaxError  # noqa: E402

SHAPES = ("bunny", "bunny-bored", "bone", "airplane")
PLANES, QUICK_PLANES = (3, 4, 5, 6, 7, 8, 9), (4, 6)
OFFSETS, QUICK_OFFSETS = (-0.011, 0.013), (0.013,)
METHODS = ("ours", "paper", "biharmonic", "poisson")
#: surface()'s options per method name
OPTIONS = {"ours": {}, "paper": dict(refine=0), "biharmonic": dict(method="biharmonic"),
           "poisson": dict(method="poisson")}


def first_sentence(e: Exception) -> str:
    return str(e).split(". ")[0].split("; ")[0]


def row_for(shape: str, V, F, N, k: int, offset: float) -> dict:
    row = dict(shape=shape, planes=k, offset=offset)
    try:
        net, truth = examples.section_network(V, F, examples.even_planes(V, k, offset), N, every=3, name=shape)
        row.update(curves=len(net.curves), samples=len(net.points))
        for method in METHODS:
            with warnings.catch_warnings():  # the folded patches are counted in the row instead
                warnings.simplefilter("ignore", UserWarning)
                s = curvejax.surface(net, **OPTIONS[method])
            d = metrics.percent_distance(s.vertices, truth.vertices, truth.faces)
            if method == "ours":
                row["vertices"], row["folded"] = len(s.vertices), len(s.fallback)
            row[f"{method}_rms"], row[f"{method}_max"] = float(np.sqrt(np.mean(d**2))), float(d.max())
    except CurvejaxError as e:
        row["error"] = first_sentence(e)
    return row


def markdown(rows: list[dict]) -> str:
    """Per shape and ``k``: the RMS % of each method for each offset (``a / b``), and ours over
    Poisson; a plane set that failed shows as ``-``."""
    offsets = sorted({r["offset"] for r in rows})
    lines = [f"| network | planes a side | curves | {' | '.join(METHODS)} | ours / Poisson |",
             "|---|---|---|" + "---|" * (len(METHODS) + 1)]

    def cell(rs, f):
        return " / ".join(f(r) if "error" not in r else "-" for r in rs)

    for shape in dict.fromkeys(r["shape"] for r in rows):
        for k in sorted({r["planes"] for r in rows if r["shape"] == shape}):
            rs = [next(r for r in rows if (r["shape"], r["planes"], r["offset"]) == (shape, k, o))
                  for o in offsets]
            cells = [cell(rs, lambda r: str(r["curves"]))]
            cells += [cell(rs, lambda r, m=m: f"{r[f'{m}_rms']:.3f}") for m in METHODS]
            cells.append(cell(rs, lambda r: f"{r['ours_rms'] / r['poisson_rms']:.2f}"))
            lines.append(f"| {shape} | {k} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def run(quick: bool, out: Path):
    shapes = SHAPES[:1] if quick else SHAPES
    counts, offsets = (QUICK_PLANES, QUICK_OFFSETS) if quick else (PLANES, OFFSETS)
    rows = []
    for shape in shapes:
        V, F = examples.sample_mesh(shape)
        N = examples._area_normals(V, F)
        for k, offset in tqdm([(k, o) for k in counts for o in offsets], desc=f"density {shape}"):
            rows.append(row_for(shape, V, F, N, k, offset))
    write_csv(out / "density.csv", rows)
    (out / "density.md").write_text(markdown(rows))
    print_rows([{k: r.get(k, "") for k in ("shape", "planes", "offset", "curves", "ours_rms", "poisson_rms",
                                           "error")} for r in rows])
    return rows


if __name__ == "__main__":
    args = arguments(__doc__)
    run(args.quick, args.out)
