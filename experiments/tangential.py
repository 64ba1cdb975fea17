"""The tangential part of a refinement round: what keeping a share of it does.

    python experiments/tangential.py [--quick] [--out DIR]

Each round of ``refine.py`` keeps the part of its update along the current surface's normals
(``refine.round_update``). This keeps a share ``s`` (:data:`SHARES`, ``refine.TANGENTIAL``) of
the rest too, where ``N*`` is propagated (``refine.tangential_shares``: a fitted patch keeps
none); a round's step, which the stopping rule reads, stays the normal part's. For every
network with a truth (``_experiment.with_truth``: the analytic ones and the real shapes, at
1.5x, 1x and 0.75x their default spacing) and the airplane's 14 plane sets of
``experiments/density.py`` (default spacing), the RMS distance of the output vertices to the
truth in % of its bounding-box diagonal: the paper's one-shot surface and the default rounds
with each share, and the rounds taken.

``--quick``: the sphere and the airplane's sparsest set, shares 0 and 0.5.

Writes DIR/tangential.csv (one row per network and spacing) and DIR/tangential.md.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
import curvejax  # noqa: E402
from curvejax import examples, metrics, refine  # noqa: E402
from _experiment import ANALYTIC, arguments, print_rows, with_truth, write_csv  # noqa: E402
from density import OFFSETS, PLANES  # noqa: E402

SHARES, QUICK_SHARES = (0.0, 0.5, 1.0), (0.0, 0.5)
FACTORS = (1.5, 1.0, 0.75)


def row(name, net, distance, spacing, shares) -> dict:
    rms = lambda s: float(np.sqrt(np.mean(distance(s.vertices) ** 2)))  # noqa: E731
    one = curvejax.surface(net, spacing=spacing, refine=0)
    out = dict(network=name, spacing=one.spacing, vertices=len(one.vertices), one_shot=rms(one))
    before = refine.TANGENTIAL
    for share in shares:
        refine.TANGENTIAL = share
        try:
            s = curvejax.surface(net, spacing=one.spacing)
        finally:
            refine.TANGENTIAL = before
        out[f"share{share:g}"], out[f"rounds{share:g}"] = rms(s), ",".join(map(str, s.rounds))
    return out


def airplane_sets(quick: bool):
    V, F = examples.sample_mesh("airplane")
    N = examples._area_normals(V, F)
    for k, offset in [(3, -0.011)] if quick else [(k, o) for k in PLANES for o in OFFSETS]:
        net, truth = examples.section_network(V, F, examples.even_planes(V, k, offset), N, every=3,
                                              name="airplane")
        yield (f"airplane {k} a side, {offset:+g}", net,
               lambda X, t=truth: metrics.percent_distance(X, t.vertices, t.faces))


def markdown(rows, shares) -> str:
    head = " | ".join(f"share {s:g} (rounds)" for s in shares)
    lines = [f"| network | spacing | vertices | one-shot | {head} | " +
             " | ".join(f"{s:g} / one-shot" for s in shares) + " |",
             "|---|---|---|---|" + "---|" * 2 * len(shares)]
    for r in rows:
        cells = [f"{r[f'share{s:g}']:.4g} ({r[f'rounds{s:g}']})" for s in shares]
        ratios = [f"{r[f'share{s:g}'] / r['one_shot']:.3f}" for s in shares]
        lines.append(f"| {r['network']} | {r['spacing']:.4g} | {r['vertices']} | {r['one_shot']:.4g} | "
                     + " | ".join(cells + ratios) + " |")
    return "\n".join(lines) + "\n"


def run(quick: bool, out):
    shares = QUICK_SHARES if quick else SHARES
    found = with_truth(("sphere",) if quick else ANALYTIC + ("tilted-ellipsoid",) + examples.REAL_SHAPES)
    cases = [(name, net, d, f) for name, (net, d) in found.items() for f in ((1.0,) if quick else FACTORS)]
    rows = []
    with warnings.catch_warnings():  # folded patches: the rows count what matters here
        warnings.simplefilter("ignore", UserWarning)
        for name, net, d, f in tqdm(cases, desc="tangential"):
            h = curvejax.surface(net, refine=0).spacing
            rows.append(row(name, net, d, f * h, shares))
        for name, net, d in tqdm(list(airplane_sets(quick)), desc="tangential airplane"):
            rows.append(row(name, net, d, None, shares))
    write_csv(out / "tangential.csv", rows)
    (out / "tangential.md").write_text(markdown(rows, shares))
    return rows


if __name__ == "__main__":
    args = arguments(__doc__)
    print_rows(run(args.quick, args.out))
