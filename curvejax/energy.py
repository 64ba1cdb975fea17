"""The constrained optimisation, energy (2) under the constraints (3), with Section 4.5's soft
constraints.

**Energy.** With ``H = h N*`` (``n,3``, see ``curvature.py`` for ``h``):

- ``energy="area"``: ``E = sum_v A_v |Delta v + h_v n*_v|^2 = (L V + M H)^T M^-1 (L V + M H)``,
  the natural discretisation of ``int |Delta x + h n|^2 dA``. Its matrix ``L M^-1 L`` is the
  propagation matrix, so with hard constraints one factorisation serves every solve.
- ``energy="uniform"``: ``E = abar sum_v |Delta v + h_v n*_v|^2`` as printed in (2) (``abar``
  the mean vertex area, a constant that does not move the minimiser but keeps ``soft_weight``
  comparable between the two); matrix ``abar L M^-2 L``.

A mesh of several connected components is surfaced as each component on its own would be:
``abar`` and ``S`` below are taken per component.

**Constraints.** Hard constraints are eliminated: the unknowns ``U`` are the free vertices.
With ``soft_weight = w`` (Section 4.5) the curve vertices other than the nodes join the
unknowns and the energy gains ``(w / S^1.5) sum_s l_s |v_s - v*_s|^2``: ``l_s`` the curve
length a vertex stands for (half its two curve edges) and ``S`` the area of the propagated
surface ``V*`` (its component's), so that ``w`` is dimensionless, independent of the
resolution, and the result moves and scales with the input (a bounding box would not turn
with it). The nodes stay hard: they are where several curves agree.

Setting the gradient to zero on ``U`` (known vertices ``K`` first in the vertex order):

    (Q_UU + w' W) V_U = -Q_UK V_K - (G H)_U + w' W V*_U

with ``Q = L M^-1 L`` and ``G = L`` (area) or ``Q = abar L M^-2 L`` and ``G = abar L M^-1``
(uniform), ``W = diag(l_s)`` on the soft vertices: ``solvers.min_quad_with_fixed`` of
``A = Q + w' W`` with the linear term ``c = G H - w' W V*``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp

from .operators import scale_rows, sorted_symmetric
from .options import ENERGIES, check_choice
from .solvers import FixedQuadratic, SolvedProduct


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class EnergySystem:
    """The final solve: ``solution`` maps the target ``H (n,3)`` to the unknowns
    ``V_U = (Q_UU + w' W)^-1 (rhs0 - G_U H) (u,3)``, ``rhs0 = w' W V*_U - Q_UK V_K``
    (``solvers.FixedQuadratic.solution``); the first ``k`` vertices are known."""

    solution: SolvedProduct
    k: int = field(metadata=dict(static=True))


def energy_matrices(L: sp.spmatrix, M: np.ndarray, energy: str, components: np.ndarray | None = None,
                    biharmonic: sp.spmatrix | None = None):
    """``(Q (n,n), G (n,n), d (n,))`` of the energy (see the module docstring), ``Q = L diag(d) L``;
    ``components (n,)`` labels the mesh's connected components (None: one); ``biharmonic``:
    ``L M^-1 L`` (``propagate.biharmonic_matrix``) when the caller has it, the area energy's ``Q``."""
    check_choice("energy", energy, ENERGIES)
    L = sp.csr_matrix(L)
    if energy == "area" and biharmonic is not None:
        return biharmonic, L, 1.0 / M
    if energy == "area":
        d = 1.0 / M
    else:  # "uniform"
        labels = np.zeros(len(M), np.int64) if components is None else components
        # abar is constant on each component, where L is a block: Q stays symmetric.
        d = (np.bincount(labels, M) / np.bincount(labels))[labels] / M**2
    # L is symmetric: G = L diag(d M) = (diag(d M) L)^T, L for the area energy, abar L M^-1 else
    G = scale_rows(L, d * M).T.tocsr()
    return sorted_symmetric(G @ scale_rows(L, 1.0 / M)), G, d


def soft_weights(X_c: np.ndarray, curve_edges: np.ndarray, k: int, soft_weight: float,
                 area: float | np.ndarray) -> np.ndarray:
    """``w' l (c,)``: the soft penalty of each curve vertex (0 for the ``k`` hard nodes).

    ``curve_edges (e,2)`` are the edges along the resampled curves between vertices of ``X_c``;
    ``area``: the area ``S`` of ``V*``, or ``(c,)`` that of each curve vertex's component;
    ``soft_weight`` the dimensionless ``w > 0`` (``options.Options`` checks it).
    """
    length = np.linalg.norm(X_c[curve_edges[:, 0]] - X_c[curve_edges[:, 1]], axis=1)
    l = 0.5 * (np.bincount(curve_edges[:, 0], length, len(X_c))
               + np.bincount(curve_edges[:, 1], length, len(X_c)))
    w = soft_weight / area**1.5 * l
    w[:k] = 0.0
    return w


def soft_matrix(Q: sp.spmatrix, w: np.ndarray | None) -> sp.spmatrix:
    """``Q + diag(w') (n,n)``: the energy's matrix ``Q (n,n)`` with the soft penalties
    ``w (c,)`` of the curve vertices (:func:`soft_weights`; None: hard constraints, ``Q``)."""
    return Q if w is None else Q + sp.diags(np.pad(w, (0, Q.shape[0] - len(w))))


def energy_system(quadratic: FixedQuadratic, G: sp.spmatrix, X_c: np.ndarray,
                  w: np.ndarray | None) -> EnergySystem:
    """The final solve of the energy ``Q, G (n,n)`` (module docstring): ``quadratic`` is
    :func:`soft_matrix` of ``Q`` and ``w`` prepared with its first ``k`` vertices known
    (``solvers.min_quad_with_fixed``), at ``X_c[:k]``. ``w (c,)``: the soft penalties of the
    curve vertices at ``X_c (c,3)``, whose linear term is ``-w' V*`` (None for hard
    constraints, ``k = c``).
    """
    c0 = None
    if w is not None:
        c0 = np.zeros((G.shape[0], 3))
        c0[: len(w)] = -(w[:, None] * X_c)
    k = quadratic.k
    return EnergySystem(quadratic.solution(G, X_c[:k], c0), k)


def solve_positions(es: EnergySystem, X_c: jax.Array, H: jax.Array) -> jax.Array:
    """``V (n,3)`` minimising the energy with target ``H (n,3)`` and curve positions ``X_c``."""
    return jnp.concatenate([X_c[: es.k], es.solution.apply(H)])
