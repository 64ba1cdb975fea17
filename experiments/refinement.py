"""Refinement beyond V*: what the rounds of ``refine.py`` do, on every network with a truth.

    python experiments/refinement.py [--quick] [--out DIR]

**Table** (DIR/refinement.csv, DIR/refinement.md): for each network and three spacings (the
default, 1.5x and 0.75x it; ``--quick``: the default only), the distance from every output
vertex to the truth in % of the truth's bounding-box diagonal (RMS and max) for the paper's
one-shot surface (``refine=0``) and for ``refine=5`` (rounds stop early by
``refine.taken``), the rounds taken, the largest vertex move of the paper's solve from
``V*`` and of each round tried (``moves %``: in % of the network's size,
``refine.network_size``; the first round's is what ``refine.FIRST_STEP`` bounds) and the
seconds of each (warm: the one-shot surface compiled beforehand). Networks: Table 1's sphere and torus, the ellipsoid of
Figure 6 (truth: a fine mesh of it), the same ellipsoid cut by three tilted planes through its
centre (``examples.tilted_ellipsoid``: sections that are not lines of curvature), and the real
shapes of ``examples.real_shape`` (spot and
the lilium from ``../shared``, the others when pymeshlab is installed).

**Rounds** (DIR/refinement_rounds.csv): five rounds on each network at its default spacing,
each round's full update and, separately, only its normal part (what ``refine.py`` keeps):
the distance to the truth, the largest move, the share of negative cotangent weights and the
worst triangle quality ``4 sqrt(3) A / sum l^2`` (1 for an equilateral triangle). The full
update degrades the triangles round after round (the cause of the divergence seen when a
surface is fed back as the initial mesh); the normal part keeps them.
"""

from __future__ import annotations

import time

import numpy as np
from tqdm import tqdm

import curvejax
from curvejax import examples
from curvejax.errors import CurvejaxError
from curvejax.operators import laplacian_and_areas
from curvejax.model import Problem, build_model, discretize, evaluate
from curvejax.refine import largest_move, network_size, normal_update
from _experiment import ANALYTIC, arguments, print_rows, with_truth, write_csv

ROUNDS = 5


def table(name, net, distance, factor) -> dict:
    h = net.median_spacing() * factor
    row = dict(network=name, spacing=h)
    try:  # compiled once first, so that both are timed warm
        curvejax.surface(net, spacing=h)
    except CurvejaxError as e:  # a spacing too coarse for a patch, say: a row that says so
        return {**row, "error": str(e)}
    for refine in (0, ROUNDS):
        t = time.perf_counter()
        s = curvejax.surface(net, spacing=h, refine=refine)
        seconds = time.perf_counter() - t
        d = distance(s.vertices)
        key = "refined" if refine else "oneshot"
        row.update({f"{key}_rms": float(np.sqrt(np.mean(d**2))), f"{key}_max": float(d.max()),
                    f"{key}_seconds": seconds})
        if refine:
            (moves,) = s.refinement  # every network here is one component
            row.update(n_vertices=len(s.vertices), rounds=s.rounds[0],
                       moves=" ".join(f"{100 * m:.3g}" for m in moves))
    return row


def rounds(name, net, distance) -> list[dict]:
    """Five rounds from the one-shot surface, full updates and normal parts apart."""
    disc = discretize(net)
    problem = Problem.of(disc)
    F, n, size = problem.F, problem.n, network_size(problem.X_c)
    rows = []
    for update in ("full", "normal"):
        model, _ = build_model(problem)
        V = evaluate(model, net.normals, {}, problem)[0]
        for k in range(1, ROUNDS + 1):
            model, _ = build_model(problem, initial=V)
            X = evaluate(model, net.normals, {}, problem)[0]
            if update == "normal":
                X = normal_update(V, X, F)
            L, _ = laplacian_and_areas(X[F], F, n)
            off = L.tocoo()
            d = distance(X)
            rows.append(dict(network=name, update=update, round=k, rms=float(np.sqrt(np.mean(d**2))),
                             max=float(d.max()), move=100 * largest_move(V, X, size),
                             negative_weights=float(np.mean(off.data[off.row != off.col] < 0)),
                             worst_triangle=worst_triangle(X, F)))
            V = X
    return rows


def worst_triangle(V, F) -> float:
    """The smallest ``4 sqrt(3) A / (l0^2 + l1^2 + l2^2)`` over the faces (1: equilateral)."""
    E = V[F] - V[np.roll(F, 1, axis=1)]
    area = 0.5 * np.linalg.norm(np.cross(E[:, 0], E[:, 1]), axis=1)
    return float(np.min(4 * np.sqrt(3) * area / np.sum(E**2, axis=(1, 2))))


def markdown(rows) -> str:
    head = ("| network | spacing | vertices | one-shot RMS % | max % | refined RMS % | max % | rounds "
            "| moves % | seconds (one-shot / refined) |\n"
            "|---|---|---|---|---|---|---|---|---|---|\n")
    return head + "".join(
        f"| {r['network']} | {r['spacing']:.4g} | {r['error']} |\n" if "error" in r else
        f"| {r['network']} | {r['spacing']:.4g} | {r['n_vertices']} | {r['oneshot_rms']:.4f} | "
        f"{r['oneshot_max']:.3f} | {r['refined_rms']:.4f} | {r['refined_max']:.3f} | {r['rounds']} | "
        f"{r['moves']} | {r['oneshot_seconds']:.2f} / "
        f"{r['refined_seconds']:.2f} |\n" for r in rows)


def run(quick: bool, out):
    found = with_truth(ANALYTIC + ("tilted-ellipsoid",)
                       + (examples.REAL_SHAPES[:2] if quick else examples.REAL_SHAPES))
    factors = (1.0,) if quick else (1.5, 1.0, 0.75)
    rows = [table(name, net, d, f) for name, (net, d) in tqdm(found.items(), desc="refinement")
            for f in factors]
    write_csv(out / "refinement.csv", rows)
    (out / "refinement.md").write_text(markdown(rows))
    per_round = [r for name, (net, d) in found.items() for r in rounds(name, net, d)]
    write_csv(out / "refinement_rounds.csv", per_round)
    return rows, per_round


if __name__ == "__main__":
    args = arguments(__doc__)
    rows, per_round = run(args.quick, args.out)
    print((args.out / "refinement.md").read_text())
    print_rows(per_round)
