"""The cost of a gradient with respect to the input normals against a forward re-solve, and of
a batch of normal sets under ``jax.vmap`` against a loop.

    python benchmarks/bench_gradient.py [--quick] [--repeat R] [--csv PATH]

Every time is the best of ``R`` rounds (default 20) after a warm-up call that compiles, so that
other processes on a shared machine disturb it least; each gradient's ratio is printed twice,
as the ratio of best times ("best") and as the median over rounds of the ratio within a round
("paired": the two calls ran back to back, so a slow spell of the machine slows both; the
steadier of the two, which the README quotes). Cases:

- ``gradient``: ``jax.value_and_grad`` of ``sum(w * fn(n))`` with respect to the normals
  against one evaluation of that sum, a forward re-solve ``fn(n)`` (input normals -> vertices:
  two solves and formula (1)) and a dot product, each call with other normals than the call
  before, as in an optimisation (:data:`NORMAL_SETS` sets in turn, more than the refinement
  rounds keep factors for: a round's metric, and so its factor, is new for new normals); and
  ``value_and_grad`` of the calibration loss with respect to the tangent rotations
  (``calibrate.Fit.loss``: rotation, re-solve, point-to-triangle fit to 2000 targets) against
  one evaluation of that loss. The target is at
  most 2x. The forward re-solve alone is timed too, and for the direct solver the host solves
  in each compiled program are counted (``direct.host_calls``): a gradient has the two of the
  re-solve and one transposed solve for each.
- ``vmap``: 16 sets of 15-degree noisy normals through one ``jax.vmap`` of the map against a
  Python loop over them; the largest difference between the two results is printed too.

CG runs on a coarse sphere only: on a CPU it is far slower than the direct solver at full size
(README, "Speed": a whole re-solve at 10k vertices), which is why the direct solver is the CPU
default.
"""

from __future__ import annotations

import csv
import itertools
import time

import jax
import jax.numpy as jnp
import numpy as np

import curvejax
from curvejax import examples
from curvejax.cli import OneLineParser
from curvejax.calibrate import Fit
from curvejax.model import vertices_from_normals
from curvejax.refine import MetricSolves
from curvejax.solvers.direct import host_calls

BATCH = 16
#: How many sets of normals (and of calibration rotations) the calls take in turn: one more
#: than a round keeps factors for (``refine.MetricSolves.KEEP``), so that none is reused.
NORMAL_SETS = MetricSolves.KEEP + 1


def round_times(calls: dict, repeat: int) -> dict:
    """``repeat`` wall-clock times (s) of each zero-argument function in ``calls``, after one
    warm-up call each (which compiles). The calls take turns, round after round, so that a
    burst of load from other processes falls on all of them alike, in an order that reverses
    every round, so that neither call of a pair always runs first."""
    for f in calls.values():
        jax.block_until_ready(f())
    times = {name: [] for name in calls}
    for k in range(repeat):
        for name, f in list(calls.items())[::1 if k % 2 == 0 else -1]:
            t = time.perf_counter()
            jax.block_until_ready(f())
            times[name].append(time.perf_counter() - t)
    return {name: np.array(v) for name, v in times.items()}


def ratios(times: dict, num: str, den: str) -> tuple[float, float]:
    """``(best, paired)``: the ratio of the best times of ``num`` and ``den``, and the median
    over rounds of each round's ratio (the two calls ran back to back: a slow minute of the
    machine slows both)."""
    return float(times[num].min() / times[den].min()), float(np.median(times[num] / times[den]))


def _weighted_sum(model, normals, w):
    return jnp.sum(w * vertices_from_normals(model, normals))


def cases(quick: bool):
    """``(name, network, solver)`` triples."""
    coarse = ("sphere h=0.1", examples.sphere(spacing=0.1))
    full = [("sphere h=0.05", examples.sphere(spacing=0.05))] if quick else [
        ("sphere (Table 1)", examples.sphere()), ("torus 4x4", examples.torus())]
    return [(*coarse, "direct"), (*coarse, "cg")] + [(*c, "direct") for c in full]


def bench(quick: bool = False, repeat: int = 20) -> list[dict]:
    rows = []
    rng = np.random.default_rng(0)
    for name, net, solver in cases(quick):
        fn, n0 = curvejax.normals_to_vertices(net, solver=solver)
        n = len(fn.model.V_star)
        model = fn.model
        sets = [jnp.asarray(examples.perturb_normals(net, 15.0, seed=k).normals) for k in range(NORMAL_SETS)]
        noisy = sets[0]
        targets = np.asarray(fn(n0))[rng.choice(n, 2000)] + 0.01 * rng.standard_normal((2000, 3))
        fit = Fit.of(fn, noisy, targets)  # the calibration loss, near the surface
        thetas = [jnp.asarray(np.radians(1.0) * rng.standard_normal((len(net.points), 2)))
                  for _ in range(NORMAL_SETS)]
        normals, rotations = itertools.cycle(sets), itertools.cycle(thetas)
        w = jnp.asarray(rng.standard_normal((n, 3)))
        # Models and data enter as arguments, as in calibrate_normals: closed over, they would
        # be baked into the program as constants (slow to compile, not what the library does).
        loss, grad_fit = jax.jit(Fit.loss), jax.jit(jax.value_and_grad(Fit.loss, argnums=1))
        weighted_sum, grad_sum = jax.jit(_weighted_sum), jax.jit(jax.value_and_grad(_weighted_sum, argnums=1))
        # each ratio's two calls next to each other in a round
        t = round_times(dict(forward=lambda: vertices_from_normals(model, next(normals)),
                             sum=lambda: weighted_sum(model, next(normals), w),
                             grad_sum=lambda: grad_sum(model, next(normals), w),
                             loss=lambda: loss(fit, next(rotations)),
                             grad_fit=lambda: grad_fit(fit, next(rotations))), repeat)
        base = dict(case=name, solver=solver, n_vertices=n)
        (ratio_sum, paired_sum), (ratio_fit, paired_fit) = ratios(t, "grad_sum", "sum"), ratios(t, "grad_fit", "loss")
        solves = {}
        if solver == "direct":
            solves = dict(solves_forward=host_calls(vertices_from_normals, model, noisy),
                          solves_grad_sum=host_calls(grad_sum, model, noisy, w),
                          solves_grad_fit=host_calls(grad_fit, fit, thetas[0]))
        rows.append(dict(base, bench="gradient", forward_s=t["forward"].min(), sum_s=t["sum"].min(),
                         loss_s=t["loss"].min(), grad_sum_s=t["grad_sum"].min(), grad_fit_s=t["grad_fit"].min(),
                         ratio_sum=ratio_sum, ratio_fit=ratio_fit, paired_sum=paired_sum, paired_fit=paired_fit,
                         **solves))

        batch = jnp.stack([jnp.asarray(examples.perturb_normals(net, 15.0, seed=s).normals)
                           for s in range(BATCH)])
        batched = jax.jit(jax.vmap(vertices_from_normals, in_axes=(None, 0)))
        loop = lambda: [vertices_from_normals(model, x) for x in batch]  # noqa: E731
        t = round_times(dict(vmap=lambda: batched(model, batch), loop=loop), repeat)
        diff = float(jnp.abs(batched(model, batch) - jnp.stack(loop())).max())
        rows.append(dict(base, bench="vmap", batch=BATCH, loop_s=t["loop"].min(), vmap_s=t["vmap"].min(),
                         speedup=ratios(t, "loop", "vmap")[0], max_difference=diff))
    return rows


if __name__ == "__main__":
    ap = OneLineParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a 0.05 sphere instead of Table 1's and the torus")
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--csv", default=None, help="also write the rows to this CSV file")
    a = ap.parse_args()
    rows = bench(a.quick, a.repeat)
    print(f"{'case':17} {'solver':6} {'n':>6} | {'forward':>8} | {'sum':>8} {'grad sum':>8} {'best':>5} {'paired':>6} | "
          f"{'fit loss':>8} {'grad fit':>8} {'best':>5} {'paired':>6} | host solves")
    for r in (r for r in rows if r["bench"] == "gradient"):
        count = (f"{r['solves_forward']} / {r['solves_grad_sum']} / {r['solves_grad_fit']}"
                 if "solves_forward" in r else "-")
        print(f"{r['case']:17} {r['solver']:6} {r['n_vertices']:6d} | {r['forward_s'] * 1e3:6.1f}ms | "
              f"{r['sum_s'] * 1e3:6.1f}ms {r['grad_sum_s'] * 1e3:6.1f}ms {r['ratio_sum']:5.2f} {r['paired_sum']:6.2f} | "
              f"{r['loss_s'] * 1e3:6.1f}ms {r['grad_fit_s'] * 1e3:6.1f}ms {r['ratio_fit']:5.2f} {r['paired_fit']:6.2f} | {count}")
    print("(host solves: forward / grad sum / grad fit)")
    print(f"\n{'case':17} {'solver':6} {'n':>6} | {'loop of 16':>10} {'vmap of 16':>10} {'speedup':>7} {'max diff':>9}")
    for r in (r for r in rows if r["bench"] == "vmap"):
        print(f"{r['case']:17} {r['solver']:6} {r['n_vertices']:6d} | {r['loop_s'] * 1e3:8.1f}ms "
              f"{r['vmap_s'] * 1e3:8.1f}ms {r['speedup']:7.2f} {r['max_difference']:9.1e}")
    if a.csv:
        keys = list(dict.fromkeys(k for r in rows for k in r))
        with open(a.csv, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            w.writerows(rows)
