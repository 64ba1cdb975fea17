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
from .operators import scale_rows, sorted_symmetric
from .solvers import SolvedProduct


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


@jax.jit
def propagate(interpolant: SolvedProduct, X_c: jax.Array) -> jax.Array:
    """``X (n,d)``: the biharmonic interpolant of the constraint values ``X_c (c,d)``;
    ``interpolant`` the map ``Q_ff^-1 (-Q_fc)``."""
    return jnp.concatenate([X_c, interpolant.apply(X_c)])


def propagate_normals(interpolant: SolvedProduct, N_c: jax.Array) -> jax.Array:
    """``N* (n,3)``: the biharmonic propagation of the unit curve normals ``N_c``, normalised."""
    return normalize(propagate(interpolant, N_c))
