"""Refinement beyond ``V*``: rounds of energy (2) whose metric, ``N*`` and formula (1) are
taken from the current surface instead of the biharmonic ``V*`` (Section 5 names the planar
weights as the method's weakness; ``V*`` inherits them).

A round is the paper's whole continuous stage (Section 3.4) with ``V*`` replaced by the current
surface ``V``: cotangent weights and areas of ``V``, ``N*`` propagated with them, formula (1) on
``V`` and ``N*``, then the constrained solve (3). Its target is formula (1)'s vector, not
``h n*`` (:data:`ROUND_CURVATURE`). Two measured facts shape it
(``experiments/refinement.py``):

- The round's map moves vertices along the surface as well as across it, and repeated rounds
  let that tangential drift grow until triangles degenerate: only the part of each update along
  the current surface's normals is kept (:func:`normal_update`), which leaves the sampling
  that the planar triangulation gave (:data:`TANGENTIAL` keeps a share of the rest, a lead
  measured in ``experiments/tangential.py`` and off by default).
- Where ``V*`` is close to the shape (analytic networks), a first round moves the surface by
  little and leaves it no better, often slightly worse; where ``V*`` is far off (real shapes),
  it moves it by much more and brings it closer. Measured against the network's size (the RMS
  distance of its curve vertices from their centroid, :func:`network_size`), the two sets of
  first moves lie well apart at every spacing (a move in edge lengths would grow as the
  spacing shrinks, and one relative to the paper's own step from ``V*`` barely separates
  them, since a far-off ``V*`` makes that step large too). The first round
  is therefore taken only if it moves the surface by at least :data:`FIRST_STEP` of the
  network's size, and later ones while the steps shrink: each no larger than the one before
  and at least :data:`MIN_FRACTION` of the paper's step (:func:`taken`). The first refused
  round stops them, keeping the previous surface; so does a round after which no later one
  could be taken (:func:`may_go_on`), without trying one.

Where a polynomial fits a patch's boundary normals (``algebraic.py``), a round's ``N*`` there is
its gradient; where every free vertex's is, the first round is taken whatever its step, since
that ``N*`` has none of the bias that :data:`FIRST_STEP` guards against.

Each connected component of the mesh takes its own rounds, by its own steps and size, so that
a mesh of several is surfaced as each would be alone (as ``energy.py``'s scales are).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from .algebraic import PatchFits, fitted_normals, fitted_vertices
from .curvature import mean_curvature_vectors_on, opposite_edges, targets_from_hvec
from .errors import SolveError
from .geometry import dot, normalize, vertex_normals, vertex_normals_jax
from .operators import _laplacian_values, voronoi_areas
from .sparse import RowSlots, symmetric_product, to_jax

#: The first round is taken only if its step (largest vertex move) is at least this fraction of
#: the network's size (:func:`network_size`): between the first steps of the analytic networks,
#: where rounds do not help, and of the real shapes, where they do (``experiments/refinement.py``,
#: ``paper_figs/refinement.md``).
FIRST_STEP = 0.006
#: A later round whose step is below this fraction of the paper's own (``V*`` to the solve) is
#: not taken: the iteration was already at its fixed point to the method's accuracy
#: (``paper_figs/refinement.md``: where the fitted ``N*`` makes one round enough, the second
#: step is far below it; where rounds keep gaining, as on the tilted ellipsoid, above it).
MIN_FRACTION = 0.01
#: A round's energy (2) target, whatever the paper's surface took (``options.CURVATURES``):
#: formula (1)'s vector, its tangential part kept. With ``h n*``, a surface with its own exact
#: normals is not a fixed point (its cotangent Laplacian is not normal to it where it is
#: irregularly sampled) and the rounds stop well short of it (``experiments/refinement_normals.py``).
ROUND_CURVATURE = "vector"
#: The share of a round's tangential update that is kept where ``N*`` is propagated
#: (:func:`tangential_shares`, :func:`round_update`): 0, only the part along the current
#: surface's normals. A round's step (:func:`taken`) is its normal part whatever this is, since
#: a move along the surface does not change it. Larger shares gain on the airplane's sparse
#: plane sets and lose on others (``experiments/tangential.py``). Read when a round runs on the
#: host, and when a differentiable map is built.
TANGENTIAL = 0.0


def taken(moves, fitted: bool = False) -> bool:
    """Whether the last round is taken, ``moves`` the largest vertex moves (:func:`largest_move`,
    in units of the network's size) of the paper's solve from ``V*`` and then of each round so
    far: the first round's step at least :data:`FIRST_STEP`, a later one's no larger than the
    one before and at least :data:`MIN_FRACTION` of the paper's. ``fitted``: every free
    vertex's ``N*`` is a fitted polynomial's gradient (``algebraic.py``), which has none of the
    biharmonic propagation's bias that :data:`FIRST_STEP` guards against, so a first round
    needs no least step. The first round's step is not compared with the paper's, a move of
    another kind: on spot it is the larger, and the rounds still bring spot closer to its mesh
    (``paper_figs/refinement.md``)."""
    last, before = moves[-1], moves[-2]
    if len(moves) == 2:
        return fitted or FIRST_STEP <= last
    return MIN_FRACTION * moves[0] <= last <= before


def may_go_on(moves) -> bool:
    """Whether a round after those of ``moves`` (as for :func:`taken`, every round taken) could
    be taken at all: a later step must be no larger than the last and at least
    :data:`MIN_FRACTION` of the paper's, so none can once the last is under that."""
    return moves[-1] >= MIN_FRACTION * moves[0]


def rounds_taken(moves, fitted: bool = False) -> int:
    """How many rounds were taken, ``moves`` and ``fitted`` as for :func:`taken` (the paper's
    step first, then one per round tried; rounds stop at the first refusal)."""
    tried = max(len(moves) - 1, 0)
    return tried if tried == 0 or taken(moves, fitted) else tried - 1


def normal_update(V: np.ndarray, X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``V + ((X - V) . n) n (n,3)``: the update from ``V`` to ``X (n,3)`` along the unit vertex
    normals ``n`` of the mesh ``V, F``; the tangential part is dropped."""
    N = vertex_normals(V, F)
    return V + np.sum((X - V) * N, axis=1, keepdims=True) * N


def tangential_shares(fitted: np.ndarray) -> np.ndarray:
    """``(n,)``: the share of the tangential update each vertex keeps, :data:`TANGENTIAL` where
    its ``N*`` is propagated and 0 where it is a fit's (``fitted (n,)``, as
    ``algebraic.fitted_vertices``): a fitted field has no bias for the rounds to make up for,
    and its rounds reach the exact normals' surface; keeping half the tangential part there left
    the tilted ellipsoid 1.4-2.3% further off (``experiments/tangential.py``)."""
    return np.where(np.asarray(fitted, bool), 0.0, TANGENTIAL)


def round_update(V: np.ndarray, X: np.ndarray, F: np.ndarray, share):
    """``(update (n,3), across (n,3))``: the round's update from ``V`` to its solve ``X (n,3)``,
    ``across`` its part along ``V``'s vertex normals (:func:`normal_update`) plus ``share``
    (a number or ``(n,)``, :func:`tangential_shares`) of the rest, and ``across`` itself, whose
    largest move is the round's step."""
    P = normal_update(V, X, F)
    share = np.reshape(np.asarray(share, float), (-1, 1))  # a number or one per vertex
    return (P + share * (X - P) if share.any() else P), P


def network_size(X_c: np.ndarray) -> float:
    """The RMS distance of the curve vertices ``X_c (c,3)`` from their centroid: the unit of
    :func:`largest_move`, unchanged by a rigid motion (unlike an axis-aligned bounding box) and
    by the spacing, up to the resampling of the curves."""
    X_c = np.asarray(X_c)
    return float(np.sqrt(np.mean(np.sum((X_c - X_c.mean(axis=0)) ** 2, axis=1))))


def largest_move(V: np.ndarray, X: np.ndarray, size: float) -> float:
    """The largest distance between a vertex of ``V (n,3)`` and of ``X (n,3)``, in units of
    ``size`` (:func:`network_size`)."""
    return float(np.linalg.norm(np.asarray(X) - np.asarray(V), axis=1).max()) / size


# -- the rounds as a differentiable JAX map ------------------------------------------------------
#
# A round's matrices depend on the surface, and so on the input normals: its derivative needs
# the metric's. Each solve is ``jax.lax.custom_linear_solve`` with a JAX matrix-vector product
# built from the surface (which it differentiates with respect to, by ``dx = A^-1 (db - dA x)``)
# and a host back-substitution with a factor of the same matrix, made on first use and kept
# while the same matrix comes back (a round's two solves, a gradient's transposed ones).


class MetricSolves:
    """``(L_s values (nnz,), M (n,), b (u,d)) -> (L_s M^-1 L_s)_ff^-1 b`` on the host, ``f`` the
    vertices after the first ``c``: a factor per matrix, the last ``keep`` kept, at least
    :attr:`KEEP` and one per round the map takes (``rounds``), so that a gradient's transposed
    solves, which come back through the rounds in reverse, find every round's factor. The
    factors are made for many solves (``solvers.direct``: faster back-substitution, and the
    analysis of the paper's own final system, which has their pattern, serves them: a new
    matrix costs a numeric factorisation only), of the matrix's free block alone, summed from
    a plan of its products (``propagate.FreeBlockPlan``: ``plan``, or made on the first
    call)."""

    KEEP = 4

    def __init__(self, pattern, c: int, rounds: int = 0, plan=None):
        self.pattern, self.c, self.keep = pattern, c, max(self.KEEP, rounds)
        self._factors: list = []  # (values, M, factor), the latest last
        self._plan = plan  # made on the first factor where not given

    def factor(self, values: np.ndarray, M: np.ndarray):
        """The factor of the matrix of ``values (nnz,)`` and ``M (n,)``, made where none kept
        is of the same arrays: found by comparing them whole, a fiftieth of the time that
        hashing them took (a round's matrix comes back once in a re-solve, three times in a
        gradient)."""
        for i, (v, m, factor) in enumerate(self._factors):
            if np.array_equal(v, values) and np.array_equal(m, M):
                self._factors.append(self._factors.pop(i))
                return factor
        factor = self._make(values, M)
        # copies: a host callback's arguments are the runtime's buffers, reused after it returns
        self._factors.append((values.copy(), M.copy(), factor))
        del self._factors[:-self.keep]
        return factor

    def _make(self, values: np.ndarray, M: np.ndarray):
        from .propagate import FreeBlockPlan
        from .solvers import Direct

        if self._plan is None:  # one plan for every round and call of the map
            self._plan = FreeBlockPlan.of(self.pattern, self.c)
        return Direct().system(self._plan.upper(values, M), many_solves=True, upper=True).factor

    def __call__(self, values, M, b):
        x = self.factor(np.asarray(values), np.asarray(M)).solve(np.asarray(b))
        if not np.isfinite(x).all():
            raise SolveError("a refinement round's solve gave non-finite values: its surface has "
                             "degenerate triangles; use fewer rounds (refine)")
        return x.astype(b.dtype)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Rounds:
    """What :func:`refined` needs: the faces ``F (m,3)``, ``slot (m,12)`` and ``slots``
    (``sparse.RowSlots``) of the Laplacian's pattern (``operators.LaplacianPattern``), the
    open-boundary vertices ``rim (n,)``, the curve positions ``X_c (c,3)``, the rounds ``count
    (n,)`` that each vertex's component takes, the patches whose ``N*`` is fitted
    (``algebraic.PatchFits``), each vertex's share of the tangential update ``share (n,)`` (:func:`tangential_shares`);
    static: the host solves, the most rounds any component takes, whether any free vertex's
    ``N*`` is propagated (else every one is fitted, and a round makes one solve, not two) and
    whether any share is not 0. Hard constraints and the area energy (the defaults) only."""

    F: jax.Array
    slot: jax.Array
    slots: RowSlots
    rim: jax.Array
    X_c: jax.Array
    count: jax.Array
    fits: tuple[PatchFits, ...]
    share: jax.Array
    solves: MetricSolves = field(metadata=dict(static=True))
    rounds: int = field(metadata=dict(static=True))
    propagate: bool = field(default=True, metadata=dict(static=True))
    tangential: bool = field(default=False, metadata=dict(static=True))

    @classmethod
    def of(cls, F, pattern, X_c, counts, fits: tuple[PatchFits, ...] = (), plan=None) -> "Rounds":
        """``counts (K,)``: the rounds of each connected component (``pattern.components``'
        labels), at least one of them one or more; ``fits`` as :func:`algebraic.patch_fits`;
        ``plan`` the ``propagate.FreeBlockPlan`` of ``pattern`` and ``len(X_c)`` where the
        caller has it (``model.Problem.free_block_plan``; else the first factor makes one)."""
        counts = np.asarray(counts, np.int64)
        if counts.max(initial=0) < 1:
            raise ValueError(f"Rounds needs at least one round, got {counts.tolist()}")
        c, fitted = len(X_c), fitted_vertices(fits, pattern.n)
        share, rounds = tangential_shares(fitted), int(counts.max())
        return cls(to_jax(F), to_jax(pattern.slot),
                   RowSlots.of(pattern.rows, pattern.cols, pattern.n),
                   to_jax(pattern.open_boundary()), to_jax(X_c),
                   to_jax(counts[pattern.components]), tuple(fits), to_jax(share),
                   MetricSolves(pattern, c, rounds, plan), rounds, not fitted[c:].all(), bool(share.any()))


def refined(r: Rounds, V: jax.Array, N_c: jax.Array, N: jax.Array, h: jax.Array):
    """``(V (n,3), N* (n,3), h (n,))`` after ``r.rounds >= 1`` rounds (:func:`refine_round`)
    from ``V`` with the curves' unit normals ``N_c (c,3)``, each vertex's after the rounds of its
    component (``r.count``): ``N* (n,3)`` and ``h (n,)`` of the paper's solve where it takes
    none, else of its last round."""
    for i in range(r.rounds):
        V_i, N_i, h_i = refine_round(r, V, N_c)
        # the components are independent blocks of every matrix: one that has stopped keeps
        # its surface while the others go on
        on = r.count > i
        V, N, h = jnp.where(on[:, None], V_i, V), jnp.where(on[:, None], N_i, N), jnp.where(on, h_i, h)
    return V, N, h


def refine_round(r: Rounds, V: jax.Array, N_c: jax.Array):
    """One round from the surface ``V (n,3)``, differentiable in ``V`` and ``N_c (c,3)``: the
    metric of ``V``, ``N*`` propagated with it (fitted on ``r.fits``' patches; not propagated
    where they hold every free vertex), formula (1)'s vector ``H`` on ``V`` and ``N*``
    (:data:`ROUND_CURVATURE`), the solve of (3) with energy (2) (area weights:
    ``L_s M^-1 L_s V_f = -L_s M^-1 L_s V_c - L_s H``), and the normal part of the update
    (with ``r.share`` of the rest, as :func:`round_update`): ``(V', N* (n,3), h (n,))``,
    ``h = H . N*``."""
    n, c = V.shape[0], r.X_c.shape[0]
    C = V[r.F]
    values = _laplacian_values(C, r.slot, r.slots.rows.shape[0])
    M = voronoi_areas(C, r.F, n)

    def L(X):  # L_s X for X (n,d)
        return symmetric_product(values, r.slots, X)

    def Q(X):  # L_s M^-1 L_s X
        return L(L(X) / M[:, None])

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

    # a placeholder where every free vertex's N* is a fit's (replaced below, whatever it is)
    N_f = solve(-Q(known(N_c))[c:]) if r.propagate else jnp.ones((n - c, 3), V.dtype)
    N = fitted_normals(r.fits, V, N_c, normalize(jnp.concatenate([N_c, N_f])))
    hvec = mean_curvature_vectors_on(opposite_edges(V, r.F, M), N, r.F, n)
    H = targets_from_hvec(hvec, N, ROUND_CURVATURE, r.rim)
    X = jnp.concatenate([r.X_c, solve(-Q(known(r.X_c))[c:] - L(H)[c:])])
    nv = vertex_normals_jax(V, r.F)
    P = V + dot(X - V, nv)[:, None] * nv  # as round_update
    return (P + r.share[:, None] * (X - P) if r.tangential else P), N, dot(H, N)

