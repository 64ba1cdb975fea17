"""Accelerating the refinement rounds: fewer rounds to the same surface?

    python experiments/acceleration.py [--quick] [--out DIR]

The default's rounds (``refine.py``) are a fixed-point iteration ``V <- G(V)``, ``G`` one round
as ``surface()`` takes it (``model.host_round``: the metric, ``N*`` and formula (1) of ``V``,
the solve, its normal part kept). Each round costs a numeric factorisation and its assembly,
about half a biharmonic solve (README, "Speed"), and on the real shapes the steps shrink slowly
(the default takes its five). Two classic accelerations cost nothing beyond the rounds:

- over-relaxation, ``V <- V + w (G(V) - V)`` (:data:`RELAXATIONS`);
- Anderson mixing of depth ``m`` (type II, :data:`DEPTHS`): ``V <- G(V) - dG g``, ``g`` the
  least-squares coefficients that best cancel the last residual ``G(V) - V`` by the
  differences of the last ``m + 1`` residuals, ``dG`` those of ``G``'s values.

Both have the rounds' fixed points, and their first round is the plain one. For every network
with a truth (``_experiment.with_truth``: the analytic ones, the tilted ellipsoid and the real
shapes, at their default spacing), :data:`ROUNDS` rounds of each scheme from the paper's
surface with no stopping rule, and after each the RMS distance of the vertices to the truth in %
of its bounding-box diagonal and the step (largest vertex move in % of the network's size,
``refine.largest_move``).

``--quick``: the ellipsoid (principal sections; every patch's ``N*`` fitted) at twice its
default spacing, plain and Anderson of depth 1, four rounds.

Writes DIR/acceleration.csv (one row per network, scheme and round) and DIR/acceleration.md
(the RMS after 1, 2, 3, 5 and :data:`ROUNDS` rounds, and the first round at which each scheme
is as close as the plain rounds' fifth, the default's cap; the last in a quick run).
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
from curvejax import examples  # noqa: E402
from curvejax.algebraic import fitted_vertices  # noqa: E402
from curvejax.model import (Problem, build_model, discretize, evaluate, host_round,  # noqa: E402
                            round_fits)
from curvejax.options import ROUNDS as DEFAULT_ROUNDS, Options  # noqa: E402
from curvejax.refine import largest_move, network_size, tangential_shares  # noqa: E402
from curvejax.solvers import shared_analyses  # noqa: E402
from _experiment import ANALYTIC, arguments, print_rows, with_truth, write_csv  # noqa: E402

ROUNDS = 8
RELAXATIONS = (1.25, 1.5)
DEPTHS = (1, 2)
SHOWN = (1, 2, 3, 5, ROUNDS)


def schemes(quick: bool) -> list[str]:
    if quick:
        return ["plain", "anderson1"]
    return ["plain"] + [f"relaxed{w:g}" for w in RELAXATIONS] + [f"anderson{m}" for m in DEPTHS]


def next_surface(scheme: str, V: np.ndarray, G: np.ndarray, history: list) -> np.ndarray:
    """The next iterate of ``scheme`` from ``V (n,3)`` and its round ``G (n,3)``; ``history``
    holds the earlier ``(V, G)`` pairs (this one appended here)."""
    history.append((V.ravel(), G.ravel()))
    if scheme.startswith("relaxed"):
        return V + float(scheme[len("relaxed"):]) * (G - V)
    depth = int(scheme[len("anderson"):]) if scheme.startswith("anderson") else 0
    if depth == 0 or len(history) < 2:
        return G
    last = history[-(depth + 1):]
    f = np.stack([g - v for v, g in last], axis=1)  # residuals, oldest first
    g = np.stack([g for _, g in last], axis=1)
    gamma = np.linalg.lstsq(np.diff(f, axis=1), f[:, -1], rcond=None)[0]
    return (g[:, -1] - np.diff(g, axis=1) @ gamma).reshape(V.shape)


def network_rows(name, net, distance, spacing, scheme_names, rounds) -> list[dict]:
    problem = Problem.of(discretize(net, spacing))
    options, size = Options(), network_size(problem.X_c)
    rms = lambda X: float(np.sqrt(np.mean(distance(X) ** 2)))  # noqa: E731
    with shared_analyses():  # as solve_problem: the rounds' factors share the paper's analysis
        model, _ = build_model(problem, options, many_solves=True)
        first = evaluate(model, net.normals, {}, problem)
        del model
        fits = round_fits(problem, net.normals)
        share = tangential_shares(fitted_vertices(fits, problem.n))
        rows = []
        base = dict(network=name, spacing=spacing, vertices=problem.n)
        rows.append({**base, "scheme": "paper", "round": 0, "rms": rms(first.vertices),
                     "max": float(distance(first.vertices).max()),
                     "step": 100 * largest_move(first.initial_vertices, first.vertices, size)})
        for scheme in scheme_names:
            V, history = np.array(first.vertices), []
            for k in range(1, rounds + 1):
                G = host_round(problem, net.normals, options, V, fits, share)[0]
                X = next_surface(scheme, V, G, history)
                d = distance(X)
                rows.append({**base, "scheme": scheme, "round": k, "rms": float(np.sqrt(np.mean(d ** 2))),
                             "max": float(d.max()), "step": 100 * largest_move(V, X, size)})
                V = X
    return rows


def markdown(rows, rounds: int) -> str:
    shown = sorted({k for k in SHOWN if k <= rounds} | {rounds})
    cap = min(DEFAULT_ROUNDS, rounds)
    lines = ["| network | vertices | scheme | paper | " + " | ".join(f"{k} rounds" for k in shown)
             + f" | rounds to plain's {cap} |", "|---|---|---|---|" + "---|" * (len(shown) + 1)]
    networks = list(dict.fromkeys(r["network"] for r in rows))
    for name in networks:
        mine = [r for r in rows if r["network"] == name]
        paper = next(r for r in mine if r["scheme"] == "paper")
        at = {(r["scheme"], r["round"]): r for r in mine}
        goal = at[("plain", cap)]
        for scheme in dict.fromkeys(r["scheme"] for r in mine if r["scheme"] != "paper"):
            cells = [f"{at[scheme, k]['rms']:.4g} ({at[scheme, k]['step']:.2g})" for k in shown]
            reached = [k for k in range(1, rounds + 1) if at[scheme, k]["rms"] <= goal["rms"]]
            lines.append(f"| {name} | {paper['vertices']} | {scheme} | {paper['rms']:.4g} | "
                         + " | ".join(cells) + f" | {reached[0] if reached else '-'} |")
    return "\n".join(lines) + "\n"


def run(quick: bool, out):
    rounds = 4 if quick else ROUNDS
    names = ("ellipsoid",) if quick else ANALYTIC + ("tilted-ellipsoid",) + examples.REAL_SHAPES
    rows = []
    with warnings.catch_warnings():  # folded patches: the rows count what matters here
        warnings.simplefilter("ignore", UserWarning)
        for name, (net, distance) in tqdm(with_truth(names).items(), desc="acceleration"):
            spacing = net.median_spacing() * (2.0 if quick else 1.0)
            rows += network_rows(name, net, distance, spacing, schemes(quick), rounds)
    write_csv(out / "acceleration.csv", rows)
    (out / "acceleration.md").write_text(markdown(rows, rounds))
    return rows


if __name__ == "__main__":
    args = arguments(__doc__)
    print_rows(run(args.quick, args.out))
