"""Biharmonic propagation (paper Section 3.4, "Initial vertices and propagated normals").

``L^2 X = 0`` on the free rows with the curve vertices as hard constraints. Since ``M`` is
diagonal, the free rows of ``L^2 X = M^-1 L_s M^-1 L_s X`` vanish exactly when those of
``Q X = L_s M^-1 L_s X`` do, and eliminating the constrained unknowns leaves the symmetric
positive definite system

    Q_ff X_f = -Q_fc X_c,

the paper's row elimination, and also the minimiser of ``sum_v A_v |Delta x_v|^2``
(``solvers.min_quad_with_fixed``). The vertex order puts the ``c`` constrained vertices first,
so ``X = [X_c; X_f]``, and ``X_f = Q_ff^-1 (-Q_fc) X_c`` is the map
``FixedQuadratic.interpolant``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp

from .geometry import normalize
from .operators import _unique_inverse, scale_rows, sorted_symmetric
from .solvers import Direct, FixedQuadratic, SolvedProduct


def biharmonic_matrix(L: sp.spmatrix, M: np.ndarray, power: int = 2) -> sp.csr_matrix:
    """``Q = (-1)^power L_s (M^-1 L_s)^(power-1)``, SPD on the free block; ``power`` 2 or 3.

    ``L (n,n)`` the cotangent matrix, ``M (n,)`` vertex areas. ``power=2`` is the bi-, 3 the
    triharmonic energy (libigl's ``harmonic(k)`` uses the same matrices).
    """
    L = -sp.csr_matrix(L)
    Q = L
    for _ in range(power - 1):
        Q = Q @ scale_rows(L, 1.0 / np.asarray(M))
    return sorted_symmetric(Q)


class FreeBlockPlan:
    """The upper triangle of ``Q_ff`` (diagonal included, canonical CSR), ``Q = L_s M^-1 L_s``
    as :func:`biharmonic_matrix` makes it, for new values of ``L_s`` on one pattern: the
    products of ``Q_ij = sum_k L_ki L_kj / M_k`` (``L_s`` symmetric) with ``i <= j`` both free,
    listed once per pattern (:meth:`of`), then summed for each new ``L_s`` and ``M``
    (:meth:`upper`). A direct factor of a propagation needs this block alone (a refinement
    round in the differentiable map makes its right-hand sides in JAX; on the host ``Q_fc``
    is taken beside it, :func:`planned_biharmonic_fixed`), where SciPy's product makes the
    whole of ``Q`` and then its blocks on every call. ``a, b (p,)``: the two entries of ``L_s`` of each product, ``k (p,)`` its middle
    vertex, ``target (p,)`` its entry of the upper triangle, whose pattern is ``indptr (u+1,)``
    and ``indices``, ``u = n - c`` free vertices."""

    def __init__(self, a, b, k, target, indptr, indices):
        self.a, self.b, self.k, self.target = a, b, k, target
        self.indptr, self.indices = indptr, indices

    @classmethod
    def of(cls, pattern, c: int) -> "FreeBlockPlan":
        """The plan for the cotangent pattern ``pattern`` (``operators.LaplacianPattern``: rows
        and columns of its entries, columns sorted within rows) with the first ``c`` vertices
        constrained."""
        rows, cols, n = pattern.rows, pattern.cols, pattern.n
        free = np.flatnonzero(cols >= c)  # the entries L_ki with i free, row by row
        k = rows[free]
        per_row = np.bincount(k, minlength=n)
        start = np.cumsum(per_row) - per_row
        after = per_row[k] - (np.arange(len(free)) - start[k])  # entries from this one to the row's end
        first = np.repeat(np.arange(len(free)), after)
        second = first + np.arange(len(first)) - np.repeat(np.cumsum(after) - after, after)
        a, b = free[first], free[second]
        u = n - c
        key, target = _unique_inverse((cols[a] - c).astype(np.int64) * u + (cols[b] - c))
        indptr = np.concatenate([[0], np.cumsum(np.bincount(key // u, minlength=u))])
        return cls(a, b, rows[a], target, indptr, (key % u).astype(cols.dtype))

    def upper(self, values: np.ndarray, M: np.ndarray) -> sp.csr_matrix:
        """The upper triangle of ``Q_ff (u,u)`` for ``L_s``'s entries ``values (nnz,)`` and the
        vertex areas ``M (n,)``."""
        data = np.bincount(self.target, values[self.a] * values[self.b] / M[self.k],
                           minlength=len(self.indices))
        U = sp.csr_matrix((data, self.indices, self.indptr), shape=(len(self.indptr) - 1,) * 2)
        U.has_canonical_format = True
        return U


def planned_biharmonic_fixed(plan: FreeBlockPlan, L: sp.spmatrix, M: np.ndarray, c: int,
                             solver: Direct, many_solves: bool = False) -> FixedQuadratic:
    """``min_quad_with_fixed(biharmonic_matrix(L, M), c, solver, many_solves=many_solves)``
    without SciPy's whole product: ``Q_ff``'s upper triangle summed from ``plan`` (made for
    ``L``'s pattern and ``c``; ``L (n,n)`` symmetric CSR in that pattern's order, ``M (n,)``),
    and ``Q_fc = L_f: M^-1 L_:c`` from two of ``L``'s row blocks. What the direct solver
    factorises for every propagation on the host (``model.build_model``)."""
    L, M = sp.csr_matrix(L), np.asarray(M)
    Q_fc = L[c:] @ scale_rows(L[:c].T.tocsr(), 1.0 / M)
    system = solver.system(plan.upper(L.data, M), many_solves=many_solves, upper=True)
    return FixedQuadratic(system, sp.csr_matrix(Q_fc), c)


@jax.jit
def propagate(interpolant: SolvedProduct, X_c: jax.Array) -> jax.Array:
    """``X (n,d)``: the biharmonic interpolant of the constraint values ``X_c (c,d)``;
    ``interpolant`` the map ``Q_ff^-1 (-Q_fc)``."""
    return jnp.concatenate([X_c, interpolant.apply(X_c)])


def propagate_normals(interpolant: SolvedProduct, N_c: jax.Array) -> jax.Array:
    """``N* (n,3)``: the biharmonic propagation of the unit curve normals ``N_c``, normalised."""
    return normalize(propagate(interpolant, N_c))
