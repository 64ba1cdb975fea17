"""The differentiable map's refinement rounds: their factors from SciPy's product or a plan.

    python benchmarks/bench_rounds.py [--runs N] [--shapes sphere spot bunny] [--out DIR]

Each round of ``normals_to_vertices``'s map factorises its metric's matrix on the host
(``refine.MetricSolves``). Until this version the free block of ``L_s M^-1 L_s`` came from
SciPy (the whole product, its blocks, its upper triangle: :func:`scipy_factor`, the previous
version's ``MetricSolves.factor``); now it is summed from a list of its products made once per
map (``propagate.FreeBlockPlan``). In one process, for Table 1's sphere (one fitted round) and the
real shapes spot and the bunny at their default spacings (five and four rounds; skipped with a
line where their data or pymeshlab is missing): a re-solve (``fn`` with new normals, as an
optimisation loop calls it: more normal sets than a round keeps factors for) and a gradient of a
scalar of the vertices, with each assembly in turn, ``--runs`` times. Each ratio is the median
over the runs of the ratio within a run. Writes DIR/bench_rounds.md (default benchmarks/results/).
"""

from __future__ import annotations

import hashlib
import itertools
import statistics
import time
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp

import curvejax
from curvejax import examples
from curvejax.cli import OneLineParser
from curvejax.errors import CurvejaxError
from curvejax.model import vertices_from_normals
from curvejax.propagate import biharmonic_matrix
from curvejax.refine import MetricSolves
from curvejax.solvers import Direct, min_quad_with_fixed

RESULTS = Path(__file__).resolve().parent / "results"


def scipy_factor(self: MetricSolves, values, M):
    """``MetricSolves.factor`` as it was: the free block of SciPy's whole ``L_s M^-1 L_s``."""
    key = hashlib.blake2b(values.tobytes() + M.tobytes(), digest_size=16).digest()
    if key in self._factors:
        self._factors.move_to_end(key)
        return self._factors[key]
    Q = biharmonic_matrix(self.pattern.csr(values), M)
    factor = self._factors[key] = min_quad_with_fixed(Q, self.c, Direct(), many_solves=True).system.factor
    if len(self._factors) > self.keep:
        self._factors.popitem(last=False)
    return factor


def network(shape: str):
    return examples.sphere() if shape == "sphere" else examples.real_shape(shape)[0]


def bench(shape: str, runs: int) -> dict:
    net = network(shape)
    fn, n0 = curvejax.normals_to_vertices(net)
    rounds = fn.model.rounds.rounds if fn.model.rounds is not None else 0
    # more sets than a round keeps factors for: each call meets new metrics
    sets = [jnp.asarray(examples.perturb_normals(net, 5.0, seed=k).normals)
            for k in range(1, max(MetricSolves.KEEP, rounds) + 4)]
    grad = jax.jit(jax.grad(lambda n, model: jnp.sum(vertices_from_normals(model, n)[:, 2] ** 2)))
    fn(n0).block_until_ready()
    grad(n0, fn.model).block_until_ready()
    normals = itertools.cycle(sets)
    plan_factor = MetricSolves.factor
    times = {(a, job): [] for a in ("scipy", "plan") for job in ("re-solve", "gradient")}
    try:
        for _ in range(runs):
            for assembly, factor in (("scipy", scipy_factor), ("plan", plan_factor)):
                MetricSolves.factor = factor
                for job, f in (("re-solve", lambda n: fn(n)), ("gradient", lambda n: grad(n, fn.model))):
                    t = time.perf_counter()
                    jax.block_until_ready(f(next(normals)))
                    times[assembly, job].append(time.perf_counter() - t)
    finally:
        MetricSolves.factor = plan_factor

    def paired(a, b):
        return statistics.median(x / y for x, y in zip(times[a], times[b]))

    row = dict(shape=shape, vertices=len(fn.model.V_star), rounds=rounds)
    for key, v in times.items():
        row[f"{key[1]} {key[0]} (ms)"] = 1000 * statistics.median(v)
    row["re-solve plan / scipy"] = paired(("plan", "re-solve"), ("scipy", "re-solve"))
    row["gradient plan / scipy"] = paired(("plan", "gradient"), ("scipy", "gradient"))
    row["gradient / re-solve, scipy"] = paired(("scipy", "gradient"), ("scipy", "re-solve"))
    row["gradient / re-solve, plan"] = paired(("plan", "gradient"), ("plan", "re-solve"))
    return row


def markdown(rows, runs) -> str:
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        lines.append("| " + " | ".join(f"{r[k]:.1f}" if k.endswith("(ms)") else
                                        f"{r[k]:.2f}" if isinstance(r[k], float) else str(r[k])
                                        for k in keys) + " |")
    return f"Medians of {runs} runs; ratios paired within a run.\n\n" + "\n".join(lines) + "\n"


def main(argv=None):
    ap = OneLineParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--shapes", nargs="+", default=["sphere", "spot", "bunny"],
                    choices=("sphere",) + examples.REAL_SHAPES)
    ap.add_argument("--out", type=Path, default=RESULTS)
    a = ap.parse_args(argv)
    rows = []
    for shape in a.shapes:
        try:
            with warnings.catch_warnings():  # folded patches: timed as they are
                warnings.simplefilter("ignore", UserWarning)
                rows.append(bench(shape, a.runs))
        except CurvejaxError as e:  # its data or pymeshlab missing
            print(f"skipped {shape}: {e}")
    md = markdown(rows, a.runs)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "bench_rounds.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
