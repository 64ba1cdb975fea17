"""Refinement beyond ``V*``: rounds of energy (2) whose metric, ``N*`` and formula (1) are
taken from the current surface instead of the biharmonic ``V*`` (Section 5 names the planar
weights as the method's weakness; ``V*`` inherits them).

A round is the paper's whole continuous stage (Section 3.4) with ``V*`` replaced by the current
surface ``V``: cotangent weights and areas of ``V``, ``N*`` propagated with them, formula (1) on
``V`` and ``N*``, then the constrained solve (3). Two measured facts shape it
(``experiments/refinement.py``):

- The round's map moves vertices along the surface as well as across it, and repeated rounds
  let that tangential drift grow until triangles degenerate: only the part of each update along
  the current surface's normals is kept (:func:`normal_update`), which leaves the sampling
  that the planar triangulation gave.
- Where ``V*`` is close to the shape (analytic networks), a first round moves the surface by
  less than an eighth of what the paper's solve moved ``V*`` by, and leaves it no better, often
  slightly worse; where ``V*`` is far off (real shapes), it moves it by a quarter or more and
  brings it closer. Those ratios hold at every spacing (a move measured in edge lengths would
  grow as the spacing shrinks). A round is therefore taken only while the steps shrink
  steadily, not abruptly: each at least :data:`STEP_RATIO` times the one before and no larger,
  and at least :data:`MIN_FRACTION` of the paper's own step (:func:`taken`); the first refused
  round stops them, keeping the previous surface.
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import sparse as jsparse

from .curvature import mean_curvature_vectors_on, opposite_edges, targets_from_hvec
from .errors import SolveError
from .geometry import dot, normalize, vertex_normals, vertex_normals_jax
from .operators import _laplacian_values, voronoi_areas

#: A round whose step (largest vertex move) is below this fraction of the step before it is not
#: taken: the iteration was already at its fixed point to the method's accuracy (the ratios that
#: set it: ``experiments/refinement.py``, ``paper_figs/refinement.md``).
STEP_RATIO = 0.2
#: Nor a round whose step is below this fraction of the paper's own (``V*`` to the solve).
MIN_FRACTION = 0.05


def taken(moves) -> bool:
    """Whether the last round is taken, ``moves`` the largest vertex moves (:func:`largest_move`)
    of the paper's solve from ``V*`` and then of each round so far: its step is no larger than
    the one before, at least :data:`STEP_RATIO` of it and at least :data:`MIN_FRACTION` of the
    paper's."""
    last, before = moves[-1], moves[-2]
    return STEP_RATIO * before <= last <= before and last >= MIN_FRACTION * moves[0]


def rounds_taken(moves) -> int:
    """How many rounds were taken, ``moves`` as for :func:`taken` (the paper's step first, then
    one per round tried; rounds stop at the first refusal)."""
    tried = max(len(moves) - 1, 0)
    return tried if tried == 0 or taken(moves) else tried - 1


def normal_update(V: np.ndarray, X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``V + ((X - V) . n) n (n,3)``: the update from ``V`` to ``X (n,3)`` along the unit vertex
    normals ``n`` of the mesh ``V, F``; the tangential part is dropped."""
    N = vertex_normals(V, F)
    return V + np.sum((X - V) * N, axis=1, keepdims=True) * N


def mean_edge_length(V: np.ndarray, F: np.ndarray) -> float:
    """The mean length of the faces' edges of the mesh ``V (n,3), F (m,3)`` (an inner edge
    counted once per face): the unit of :func:`largest_move`."""
    return float(np.linalg.norm(V[F] - V[np.roll(F, 1, axis=1)], axis=2).mean())


def largest_move(V: np.ndarray, X: np.ndarray, F: np.ndarray) -> float:
    """The largest distance between a vertex of ``V`` and of ``X (n,3)``, in units of the mean
    edge length of the mesh ``V, F (m,3)`` (about the spacing of the network's mesh)."""
    return float(np.linalg.norm(X - V, axis=1).max()) / mean_edge_length(V, F)


# -- the rounds as a differentiable JAX map ------------------------------------------------------
#
# A round's matrices depend on the surface, and so on the input normals: its derivative needs
# the metric's. Each solve is ``jax.lax.custom_linear_solve`` with a JAX matrix-vector product
# built from the surface (which it differentiates with respect to, by ``dx = A^-1 (db - dA x)``)
# and a host back-substitution with a factor of the same matrix, made on first use and kept
# while the same matrix comes back (a round's two solves, a gradient's transposed ones).


class MetricSolves:
    """``(L_s values (nnz,), M (n,), b (u,d)) -> (L_s M^-1 L_s)_ff^-1 b`` on the host, ``f`` the
    vertices after the first ``c``: a factor per matrix, the last few kept."""

    KEEP = 4

    def __init__(self, pattern, c: int):
        self.pattern, self.c = pattern, c
        self._factors: OrderedDict = OrderedDict()

    def factor(self, values: np.ndarray, M: np.ndarray):
        from .propagate import biharmonic_matrix
        from .solvers import Direct, min_quad_with_fixed

        key = hashlib.blake2b(values.tobytes() + M.tobytes(), digest_size=16).digest()
        if key in self._factors:
            self._factors.move_to_end(key)
            return self._factors[key]
        Q = biharmonic_matrix(self.pattern.csr(values), M)
        factor = self._factors[key] = min_quad_with_fixed(Q, self.c, Direct()).system.factor
        if len(self._factors) > self.KEEP:
            self._factors.popitem(last=False)
        return factor

    def __call__(self, values, M, b):
        x = self.factor(np.asarray(values), np.asarray(M)).solve(np.asarray(b))
        if not np.isfinite(x).all():
            raise SolveError("a refinement round's solve gave non-finite values: its surface has "
                             "degenerate triangles; use fewer rounds (refine)")
        return x.astype(b.dtype)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Rounds:
    """What :func:`refined` needs: the faces ``F (m,3)``, ``slot (m,12)`` and ``index (nnz,2)``
    of the Laplacian's pattern (``operators.LaplacianPattern``), the open-boundary vertices
    ``rim (n,)``, the curve positions ``X_c (c,3)``; static: the host solves, how many rounds and
    formula (1)'s ``curvature``. Hard constraints and the area energy (the defaults) only."""

    F: jax.Array
    slot: jax.Array
    index: jax.Array
    rim: jax.Array
    X_c: jax.Array
    solves: MetricSolves = field(metadata=dict(static=True))
    rounds: int = field(metadata=dict(static=True))
    curvature: str = field(metadata=dict(static=True))

    @classmethod
    def of(cls, F, pattern, X_c, rounds: int, curvature: str) -> "Rounds":
        if rounds < 1:
            raise ValueError(f"Rounds needs at least one round, got {rounds}")
        return cls(jnp.asarray(F), jnp.asarray(pattern.slot),
                   jnp.asarray(np.stack([pattern.rows, pattern.cols], 1)),
                   jnp.asarray(pattern.open_boundary()), jnp.asarray(X_c),
                   MetricSolves(pattern, len(X_c)), int(rounds), curvature)


def refined(r: Rounds, V: jax.Array, N_c: jax.Array):
    """``(V (n,3), N* (n,3), h (n,))`` after ``r.rounds >= 1`` rounds (:func:`refine_round`)
    from ``V`` with the curves' unit normals ``N_c (c,3)``; ``N*`` and ``h`` the last round's."""
    for _ in range(r.rounds):
        V, N, h = refine_round(r, V, N_c)
    return V, N, h


def refine_round(r: Rounds, V: jax.Array, N_c: jax.Array):
    """One round from the surface ``V (n,3)``, differentiable in ``V`` and ``N_c (c,3)``: the
    metric of ``V``, ``N*`` propagated with it, formula (1) on ``V`` and ``N*``, the solve of
    (3) with energy (2) (area weights: ``L_s M^-1 L_s V_f = -L_s M^-1 L_s V_c - L_s H``), and
    the normal part of the update: ``(V', N* (n,3), h (n,))``, ``h = H . N*``."""
    n, c = V.shape[0], r.X_c.shape[0]
    C = V[r.F]
    values = _laplacian_values(C, r.slot, r.index.shape[0])
    M = voronoi_areas(C, r.F, n)
    L = jsparse.BCOO((values, r.index), shape=(n, n), indices_sorted=True, unique_indices=True)

    def Q(X):  # L_s M^-1 L_s X for X (n,d)
        return L @ (L @ X / M[:, None])

    def free(Y):
        return jnp.concatenate([jnp.zeros((c, Y.shape[1]), Y.dtype), Y])

    def host(b):
        out = jax.ShapeDtypeStruct(b.shape, b.dtype)
        return jax.pure_callback(r.solves, out, values, M, b, vmap_method="sequential")

    def solve(b):
        return jax.lax.custom_linear_solve(lambda y: Q(free(y))[c:], b, lambda _, rhs: host(rhs),
                                           symmetric=True)

    def known(X_c):
        return jnp.concatenate([X_c, jnp.zeros((n - c, X_c.shape[1]), X_c.dtype)])

    N = normalize(jnp.concatenate([N_c, solve(-Q(known(N_c))[c:])]))
    hvec = mean_curvature_vectors_on(opposite_edges(V, r.F, M), N, r.F, n)
    H = targets_from_hvec(hvec, N, r.curvature, r.rim)
    X = jnp.concatenate([r.X_c, solve(-Q(known(r.X_c))[c:] - (L @ H)[c:])])
    nv = vertex_normals_jax(V, r.F)
    return V + dot(X - V, nv)[:, None] * nv, N, dot(H, N)

