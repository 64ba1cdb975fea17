"""The differentiable map's refinement rounds: this version against the previous one.

    python benchmarks/bench_rounds.py [--runs N] [--shapes sphere spot bunny] [--out DIR]

Each round of ``normals_to_vertices``'s map multiplies by its own Laplacian in JAX
(``sparse.symmetric_product``) and factorises its metric's matrix on the host, keeping the
factor while the same matrix comes back (``refine.MetricSolves.factor``). The previous version
(:func:`previous_product`, :func:`previous_factor`) summed the products by row with
``segment_sum`` (a scatter on the CPU) and found a kept factor by hashing the matrix's entries;
this one sums each row's slots with gathers (``sparse.RowSlots``) and compares the entries
whole. In one process, for Table 1's sphere (one fitted round) and the real shapes spot and the
bunny at their default spacings (five and four rounds; skipped with a line where their data or
pymeshlab is missing): a re-solve (the map with new normals, as an optimisation loop calls it:
more normal sets than a round keeps factors for) and a gradient of a scalar of the vertices,
each version in turn, ``--runs`` times. Each ratio is the median over the runs of the ratio
within a run. Writes DIR/bench_rounds.md (default benchmarks/results/).
"""

from __future__ import annotations

import hashlib
import itertools
import statistics
import time
import warnings
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp

import curvejax
from curvejax import examples, refine
from curvejax.autodiff import linear_map
from curvejax.cli import OneLineParser
from curvejax.errors import CurvejaxError
from curvejax.model import vertices_from_normals
from curvejax.refine import MetricSolves

RESULTS = Path(__file__).resolve().parent / "results"


def previous_factor(self: MetricSolves, values, M):
    """``MetricSolves.factor`` as it was: a kept factor found by a hash of the entries."""
    key = hashlib.blake2b(values.tobytes() + M.tobytes(), digest_size=16).digest()
    kept = self.__dict__.setdefault("_by_hash", {})
    if key not in kept:
        kept[key] = self._make(values, M)
        for old in list(kept)[:-self.keep]:
            del kept[old]
    return kept[key]


def previous_product(values, slots, X):
    """``sparse.symmetric_product`` as it was: the products summed by row index."""
    return _segment_product(values, slots.rows, slots.cols, X)


@jax.custom_jvp
def _segment_product(values, rows, cols, X):
    return jax.ops.segment_sum(values[:, None] * X[cols], rows, num_segments=X.shape[0],
                               indices_are_sorted=True)


@partial(_segment_product.defjvp, symbolic_zeros=True)
def _segment_product_jvp(primals, tangents):
    values, rows, cols, X = primals
    d_values, _, _, d_X = tangents
    out = _segment_product(values, rows, cols, X)
    d_out = jnp.zeros_like(out)
    if not isinstance(d_values, jax.custom_derivatives.SymbolicZero):
        Xc = X[cols]
        d_out = d_out + jnp.stack([jax.ops.segment_sum(d_values * Xc[:, k], rows, num_segments=X.shape[0],
                                                       indices_are_sorted=True)
                                   for k in range(X.shape[1])], 1)
    if not isinstance(d_X, jax.custom_derivatives.SymbolicZero):
        product = lambda W: _segment_product(values, rows, cols, W)  # noqa: E731
        d_out = d_out + linear_map(product, product, d_X, X.shape[0])
    return out, d_out


VERSIONS = {"previous": (previous_factor, previous_product),
            "this": (MetricSolves.factor, refine.symmetric_product)}


def network(shape: str):
    return examples.sphere() if shape == "sphere" else examples.real_shape(shape)[0]


def bench(shape: str, runs: int) -> dict:
    net = network(shape)
    fn, n0 = curvejax.normals_to_vertices(net)
    model = fn.model
    rounds = model.rounds.rounds if model.rounds is not None else 0
    # more sets than a round keeps factors for: each call meets new metrics
    sets = [jnp.asarray(examples.perturb_normals(net, 5.0, seed=k).normals)
            for k in range(1, max(MetricSolves.KEEP, rounds) + 4)]
    traced = vertices_from_normals.__wrapped__  # traced anew by each version's jit, not shared
    jobs = {}
    try:
        for version, (factor, product) in VERSIONS.items():
            MetricSolves.factor, refine.symmetric_product = factor, product
            f = jax.jit(lambda n, m: traced(m, n))
            g = jax.jit(jax.grad(lambda n, m: jnp.sum(traced(m, n)[:, 2] ** 2)))
            jax.block_until_ready((f(n0, model), g(n0, model)))  # traced with this version's product
            jobs[version] = {"re-solve": f, "gradient": g}
        normals = itertools.cycle(sets)
        times = {(v, job): [] for v in VERSIONS for job in ("re-solve", "gradient")}
        for _ in range(runs):
            for version, (factor, _) in VERSIONS.items():
                MetricSolves.factor = factor
                for job, f in jobs[version].items():
                    t = time.perf_counter()
                    jax.block_until_ready(f(next(normals), model))
                    times[version, job].append(time.perf_counter() - t)
    finally:
        MetricSolves.factor, refine.symmetric_product = VERSIONS["this"]

    def paired(a, b):
        return statistics.median(x / y for x, y in zip(times[a], times[b]))

    row = dict(shape=shape, vertices=len(model.V_star), rounds=rounds)
    for (version, job), v in times.items():
        row[f"{job} {version} (ms)"] = 1000 * statistics.median(v)
    for job in ("re-solve", "gradient"):
        row[f"{job} this / previous"] = paired(("this", job), ("previous", job))
    for version in VERSIONS:
        row[f"gradient / re-solve, {version}"] = paired((version, "gradient"), (version, "re-solve"))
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
