"""Quadratic energies with fixed values: libigl's ``min_quad_with_fixed`` (gpytoolbox's
``fixed_dof_solve``) for an energy positive definite on its unknowns, with no other constraint.

Minimising ``E(x) = 1/2 tr(x^T A x) + tr(x^T c)`` over ``x (n,d)`` with the known rows ``x_K = y``
held, the gradient vanishes on the unknowns ``U`` where

    A_UU x_U = -c_U - A_UK y,

a symmetric positive definite system. The known rows come first, ``K = 0..k-1``: the method's
vertex order puts the curve vertices there (``tessellate.py``), and :func:`known_first` orders
any other set so. The blocks are then slices, and ``x = [y; x_U]`` is a concatenation, which
traced code does cheaply where a scatter would not.

Every solve of the method has this form: the biharmonic propagation of ``V*`` and ``N*``
(Section 3.4: ``c = 0``, ``y`` the curve values; :meth:`FixedQuadratic.interpolant`), energy (2)
under the constraints (3) (``y`` the curve positions, ``c`` linear in the curvature target;
:meth:`FixedQuadratic.solution`), and the k-harmonic baselines (:meth:`FixedQuadratic.solve`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..sparse import to_jax


def known_first(known: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(order, rank)``: the order ``(n,)`` of ``n`` rows that puts the rows ``known (k,)``
    first (as given) and the others after them (ascending), and its inverse ``rank (n,)``
    (``rank[order] = 0..n-1``): row ``i`` of the original is row ``rank[i]`` of the reordered."""
    known = np.asarray(known, np.int64)
    order = np.concatenate([known, np.setdiff1d(np.arange(n), known)])
    rank = np.empty(n, np.int64)
    rank[order] = np.arange(n)
    return order, rank


def fixed_blocks(A: sp.spmatrix, k: int) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """``(A_UU (u,u), A_UK (u,k))`` of ``A (n,n)`` with its first ``k`` rows known, ``u = n - k``."""
    A = sp.csr_matrix(A)
    return A[k:, k:].tocsr(), A[k:, :k].tocsr()


@dataclass(frozen=True)
class FixedQuadratic:
    """The energy ``1/2 tr(x^T A x) + tr(x^T c)`` with its first ``k`` rows known (module
    docstring), made by :func:`min_quad_with_fixed`: ``system`` the solver's system of
    ``A_UU (u,u)`` (which owns its factor), ``A_UK (u,k)`` (SciPy)."""

    system: object  # solvers.System
    A_UK: sp.csr_matrix
    k: int

    def interpolant(self):
        """The map ``y (k,d) -> x_U = A_UU^-1 (-A_UK y) (u,d)``: the minimiser's unknowns for
        the known values ``y`` and ``c = 0`` (a ``solvers.SolvedProduct``)."""
        return self.system.product(-self.A_UK)

    def solution(self, G: sp.spmatrix, y: np.ndarray, c0: np.ndarray | None = None):
        """The map ``z (q,d) -> x_U = A_UU^-1 (r - G_U z) (u,d)``, ``r = -c0_U - A_UK y``: the
        minimiser's unknowns for the linear term ``c = c0 + G z`` (``G (n,q)`` SciPy,
        ``c0 (n,d)`` or None for zero) and the known values ``y (k,d)``, both held (a
        ``solvers.SolvedProduct``)."""
        r = np.zeros((self.A_UK.shape[0], np.shape(y)[1]))
        if c0 is not None:
            r -= np.asarray(c0)[self.k:]
        r -= self.A_UK @ y
        return self.system.product(-sp.csr_matrix(G)[self.k:], r)

    def solve(self, y: np.ndarray) -> np.ndarray:
        """``x_U (u,d)``, the minimiser's unknowns for the known values ``y (k,d)`` and
        ``c = 0``, solved once."""
        return np.asarray(self.system.solve(to_jax(-(self.A_UK @ y))))


def min_quad_with_fixed(A: sp.spmatrix, k: int, solver, factors=None,
                        many_solves: bool = False) -> FixedQuadratic:
    """Prepare the minimisation of ``1/2 tr(x^T A x) + tr(x^T c)`` over ``x (n,d)`` with its
    first ``k`` rows known (module docstring) for ``A (n,n)`` (SciPy, positive definite on the
    unknowns) with ``solver``, a ``solvers.Direct`` or ``solvers.CG``: ``A_UU`` is factored here.

    ``factors = (L, d)``: ``A = L diag(d) L`` with ``L (n,n)`` negative definite on the unknowns
    (a cotangent matrix) and ``d (n,)``, for CG's multilevel preconditioner (``-L_UU``,
    ``d_U``); ``many_solves`` as for ``Direct.system``.
    """
    A_UU, A_UK = fixed_blocks(A, k)
    if factors is not None:
        L, d = factors
        factors = -sp.csr_matrix(L)[k:, k:], np.asarray(d)[k:]
    return FixedQuadratic(solver.system(A_UU, factors, many_solves), A_UK, k)
