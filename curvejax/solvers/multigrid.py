"""A multilevel preconditioner for the biharmonic systems of the ``cg`` path, in pure JAX.

The systems are ``A = L^T D L`` restricted to the unknowns (``L`` the cotangent Laplacian, ``D``
a positive diagonal: ``M^-1`` for the area energy), plus a small part from the constrained
neighbours. Their condition number grows like ``h^-4``: Jacobi-preconditioned CG needs thousands
of iterations. We precondition instead with

    P = L_UU^-1  D^-1  L_UU^-1,

the inverse of the leading part, applying each ``L_UU^-1`` (a Poisson problem with Dirichlet
conditions: what algebraic multigrid is best at) as one smoothed-aggregation V-cycle. pyamg
builds the hierarchy on the host; the V-cycle itself (weighted-Jacobi smoothing, sparse
restriction and prolongation, a dense solve on the coarsest level) is pure JAX, so it runs on
accelerators and under ``vmap``. With symmetric smoothing the V-cycle is a symmetric positive
definite operator, so ``P`` is one too, as CG requires.

It takes far fewer CG iterations than Jacobi on Table 1's sphere (the counts:
``benchmarks/results/design_measurements.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import numpy as np
import scipy.sparse as sp
from jax.experimental import sparse as jsparse

from ..sparse import from_scipy, to_jax

#: weighted-Jacobi sweeps before and after each coarse correction, and the damping factor
#: (divided by the spectral radius of D^-1 A), pyamg's recommendation for smoothed aggregation.
SWEEPS = 2
OMEGA = 4.0 / 3.0
#: levels coarser than this many unknowns are solved densely.
MAX_COARSE = 500


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Level:
    """One level: its matrix ``A``, damped inverse diagonal ``omega_dinv`` and the prolongation
    ``P`` to it from the next coarser level (``R = P^T``)."""

    A: jsparse.BCSR
    omega_dinv: jax.Array
    P: jsparse.BCSR
    R: jsparse.BCSR


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Multigrid:
    """A V-cycle for an SPD matrix: ``levels`` fine to coarse, and the coarsest level's dense
    inverse ``coarse_inv``."""

    levels: tuple[Level, ...]
    coarse_inv: jax.Array
    sweeps: int = field(default=SWEEPS, metadata=dict(static=True))


def multigrid(A: sp.spmatrix) -> Multigrid:
    """Build the smoothed-aggregation hierarchy of the SPD matrix ``A`` (pyamg)."""
    import pyamg  # CG's alone: the direct solver's processes need not import it

    A = sp.csr_matrix(A)
    ml = pyamg.smoothed_aggregation_solver(A, symmetry="symmetric", max_coarse=MAX_COARSE)
    levels = []
    for lv in ml.levels[:-1]:
        Al = sp.csr_matrix(lv.A)
        dinv = 1.0 / Al.diagonal()
        rho = pyamg.util.linalg.approximate_spectral_radius(sp.diags(dinv) @ Al)
        P = sp.csr_matrix(lv.P)
        levels.append(Level(from_scipy(Al), to_jax(OMEGA / rho * dinv), from_scipy(P),
                            from_scipy(P.T)))
    coarse = np.linalg.pinv(sp.csr_matrix(ml.levels[-1].A).toarray())
    return Multigrid(tuple(levels), to_jax(coarse))


def vcycle(mg: Multigrid, b: jax.Array) -> jax.Array:
    """One V-cycle from a zero guess: ``~ A^-1 b`` for ``b (u,d)``."""
    return _vcycle(mg.levels, mg.coarse_inv, mg.sweeps, b)


def _vcycle(levels, coarse_inv, sweeps, b):
    if not levels:
        return coarse_inv @ b
    lv = levels[0]
    w = lv.omega_dinv[:, None]
    x = w * b  # the first sweep from x = 0
    for _ in range(sweeps - 1):
        x = x + w * (b - lv.A @ x)
    x = x + lv.P @ _vcycle(levels[1:], coarse_inv, sweeps, lv.R @ (b - lv.A @ x))
    for _ in range(sweeps):
        x = x + w * (b - lv.A @ x)
    return x
