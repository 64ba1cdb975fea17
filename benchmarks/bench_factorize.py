"""Sparse factorisers on the biharmonic systems of the sphere network, in one process.

    python benchmarks/bench_factorize.py [--runs N] [--spacings H ...] [--out DIR]

For the propagation matrix ``Q_ff = (L_s M^-1 L_s)_ff`` (planar weights) at several sizes:
factorisation and back-substitution of three right-hand sides with cholespy, PARDISO (MKL, with
curvejax's settings: the classic factorisation, and the two-level one that ``many_solves``
picks) and SciPy's SuperLU, next to libigl's whole ``harmonic(k=2)`` on the same mesh; for the
second matrix (weights from ``V*``, same pattern) a PARDISO factor sharing the first's analysis,
classic and two-level (what a refinement round pays for its matrix, ``refine.py``), against
conjugate gradients preconditioned by the first matrix's factor; and what a round of the
differentiable map pays for that factor from new cotangent values (``refine.MetricSolves``):
assembled by SciPy's product and blocks, or summed from ``propagate.FreeBlockPlan`` (``plan``:
making it, once per map).
The medians of ``--runs`` runs go to DIR/bench_factorize.md (default benchmarks/results/).
This is the measurement behind ``solvers/direct.py``'s choice of factoriser.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import igl
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

import curvejax
from curvejax import examples
from curvejax.cli import OneLineParser
from curvejax.operators import laplacian_and_areas
from curvejax.model import Problem
from curvejax.propagate import FreeBlockPlan, biharmonic_matrix
from curvejax.solvers import direct, fixed_blocks


def _median(f, runs):
    times, out = [], None
    for _ in range(runs):
        t = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def _operators(problem, corners):
    F, n = problem.F, problem.n
    return laplacian_and_areas(corners, F, n)


def bench(h: float, runs: int) -> dict:
    disc = curvejax.discretize(examples.sphere(spacing=h))
    problem = Problem.of(disc)
    c = len(problem.X_c)
    A, B = fixed_blocks(biharmonic_matrix(*_operators(problem, problem.corners)), c)
    b = np.ascontiguousarray(-(B @ problem.X_c))
    row = dict(unknowns=A.shape[0])
    configs = [("cholespy", "cholespy", False)]
    if direct.HAVE_PARDISO:
        configs += [("pardiso", "pardiso", False), ("pardiso many", "pardiso", True)]
    for label, name, many in configs:
        direct.CholeskyFactor(A, name, many)  # warm: libraries loaded
        # each factor freed at once, so that none shares a live one's analysis
        row[f"{label} factor"], _ = _median(lambda: direct.CholeskyFactor(A, name, many) and None, runs)
        f = direct.CholeskyFactor(A, name, many)
        row[f"{label} solve3"], _ = _median(lambda: f.solve(b), runs)
        del f
    row["splu factor"], lu = _median(lambda: sla.splu(A.tocsc()), runs)
    row["splu solve3"], _ = _median(lambda: lu.solve(b), runs)
    V0 = disc.tessellation.V0
    row["igl.harmonic"], _ = _median(lambda: igl.harmonic(V0, problem.F, np.arange(c), problem.X_c, 2), runs)

    # The second matrix, with weights from V*: factorise it, or CG preconditioned by the first.
    first = direct.CholeskyFactor(A)
    V_star = np.vstack([problem.X_c, first.solve(b)])
    A2, B2 = fixed_blocks(biharmonic_matrix(*_operators(problem, V_star[problem.F])), c)
    b2 = -(B2 @ problem.X_c)
    # (first alive: the second shares its analysis)
    row["second: factor"], _ = _median(lambda: direct.CholeskyFactor(A2) and None, runs)
    if direct.HAVE_PARDISO:  # the same with the two-level analysis, and its solve
        first_many = direct.CholeskyFactor(A, many_solves=True)
        row["second: many factor"], _ = _median(lambda: direct.CholeskyFactor(A2, many_solves=True) and None,
                                                runs)
        second = direct.CholeskyFactor(A2, many_solves=True)
        row["second: many solve3"], _ = _median(lambda: second.solve(b2), runs)
        # What a round of the differentiable map pays for its factor from new cotangent values:
        # SciPy's whole product, its free block and its upper triangle, against the sums of
        # FreeBlockPlan (made once per map: "plan"), each with its two-level factor.
        L2, M2 = _operators(problem, V_star[problem.F])
        pattern = problem.pattern
        values = sp.csr_matrix(L2)[pattern.rows, pattern.cols].A1
        scipy_round = lambda: direct.CholeskyFactor(  # noqa: E731
            fixed_blocks(biharmonic_matrix(pattern.csr(values), M2), c)[0], many_solves=True) and None
        row["round: SciPy + factor"], _ = _median(scipy_round, runs)
        row["plan"], plan = _median(lambda: FreeBlockPlan.of(pattern, c), runs)
        plan_round = lambda: direct.CholeskyFactor(plan.upper(values, M2), many_solves=True,  # noqa: E731
                                                   upper=True) and None
        row["round: plan + factor"], _ = _median(plan_round, runs)
        del first_many, second
    steps = []
    P = sla.LinearOperator(A2.shape, matvec=first.solve)

    def pcg():
        steps.append(0)
        return sla.cg(A2, b2[:, 0], rtol=1e-12, maxiter=1000, M=P,
                      callback=lambda x: steps.__setitem__(-1, steps[-1] + 1))

    t, _ = _median(pcg, runs)
    row["second: PCG per column"], row["second: PCG iterations"] = t, steps[-1]
    return row


def main(argv=None):
    ap = OneLineParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--spacings", type=float, nargs="+", default=[0.0363, 0.0255, 0.01817])
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results"))
    a = ap.parse_args(argv)
    rows = [bench(h, a.runs) for h in a.spacings]
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        lines.append("| " + " | ".join(f"{r[k]:.4f}" if isinstance(r[k], float) else str(r[k])
                                          for k in keys) + " |")
    md = "Seconds, medians of %d runs.\n\n" % a.runs + "\n".join(lines) + "\n"
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "bench_factorize.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
