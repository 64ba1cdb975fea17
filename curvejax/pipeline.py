"""The whole method (paper Section 3.1): network -> mesh topology -> variational surface.

``discretize`` is the discrete part (resampling, cycles, Triangle), done once per network and
spacing; everything after it is continuous and lives in JAX.
"""

from __future__ import annotations

import inspect
import time
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp

from .baselines import BASELINES, HOST_BASELINES, baseline_matrices, method4
from .curvature import CURVATURES, curvature_targets_on, opposite_edges
from .geometry import normalize
from .cycles import Cycles, find_cycles
from .errors import NetworkError, OptionError, SolveError
from .network import CurveNetwork
from .operators import LaplacianPattern, SparseMap, laplacian_and_areas, voronoi_areas
from .propagate import biharmonic_matrix, propagate, propagate_normals, split
from .resample import Resampling, resample
from .solve import ENERGIES, EnergySystem, energy_matrices, energy_system, soft_weights, solve_positions
from .solvers import (BACKENDS, SolvedProduct, default_backend, residual_check, solved_product, spd_system,
                      unknown_factors)
from .tessellate import Tessellation, tessellate


@dataclass(frozen=True)
class Discretization:
    """The discrete stages' results for one network at one spacing, with their timings (s)."""

    network: CurveNetwork
    resampling: Resampling
    cycles: Cycles
    tessellation: Tessellation
    timings: dict = field(default_factory=dict)


def discretize(net: CurveNetwork, spacing: float | None = None) -> Discretization:
    """Resample ``net`` at ``spacing`` (default: its median sample spacing), find its cycles and
    tessellate them (Sections 3.2, 3.3).

    The stages' :class:`NetworkError` name input points and curves; they leave here naming the
    network's file and line too (:meth:`CurveNetwork.locate`).
    """
    h = net.median_spacing() if spacing is None else spacing
    timings = {}
    try:
        t = time.perf_counter()
        rs = resample(net, h)
        timings["resample"] = time.perf_counter() - t
        t = time.perf_counter()
        cyc = find_cycles(rs)
        timings["cycles"] = time.perf_counter() - t
        t = time.perf_counter()
        tess = tessellate(rs, cyc)
        timings["tessellate"] = time.perf_counter() - t
    except NetworkError as e:
        raise net.locate(e) from None
    return Discretization(net, rs, cyc, tess, timings)


# -- the continuous part --------------------------------------------------------------------

METHODS = ("ours",) + BASELINES
LAPLACIANS = ("initial", "planar")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Model:
    """Everything the map from input normals to output vertices needs, as a pytree of arrays.

    ``S (c,P)`` resamples input normals onto the ``c`` curve vertices at positions
    ``X_c (c,3)``; ``V_star (n,3)`` the propagated positions; ``A_star (n,)`` their Voronoi
    areas; ``E_star (m,3,3)`` the faces' edges that formula (1) takes from them
    (``curvature.opposite_edges``); ``rim (n,)`` marks the vertices on the mesh's open boundary;
    ``normals`` the propagation of ``N*`` (``propagate.propagate``); ``energy`` the final solve.
    """

    S: SparseMap
    X_c: jax.Array
    V_star: jax.Array
    A_star: jax.Array
    E_star: jax.Array
    rim: jax.Array
    F: jax.Array
    normals: SolvedProduct
    energy: EnergySystem
    curvature: str = field(metadata=dict(static=True))
    method: str = field(metadata=dict(static=True))


@jax.jit
def propagated_normals(model: Model, normals_in: jax.Array) -> jax.Array:
    """``N* (n,3)`` from the input normals ``(P,3)``: resampled, normalised, propagated."""
    N_c = normalize(model.S @ normals_in)
    return propagate_normals(model.normals, N_c)


@jax.jit
def curvature_target(model: Model, N_star: jax.Array) -> jax.Array:
    """``H (n,3)``: the mean curvature vectors of formula (1) on ``V*`` with normals ``N*`` that
    energy (2) aims for (``curvature.curvature_targets_on``)."""
    return curvature_targets_on(model.E_star, N_star, model.F, model.rim, model.curvature)


@jax.jit
def optimal_vertices(model: Model, H: jax.Array) -> jax.Array:
    """``V (n,3)`` minimising energy (2) under the constraints (3) for the target ``H (n,3)``
    (or solving the baseline ``model.method``, see ``baselines.py``)."""
    return solve_positions(model.energy, model.X_c, H)


@jax.jit
def vertices_from_normals(model: Model, normals_in: jax.Array) -> jax.Array:
    """The whole continuous pipeline: input normals ``(P,3)`` -> output vertices ``(n,3)``."""
    return optimal_vertices(model, curvature_target(model, propagated_normals(model, normals_in)))


@dataclass(frozen=True)
class Problem:
    """The continuous stage's input: a mesh with its constrained vertices first.

    ``F (m,3)`` faces over ``n`` vertices; ``corners (m,3,d)`` the geometry the first Laplacian
    takes its weights from (per-patch planar coordinates, or a given 3D mesh); ``X_c (c,3)``
    the positions of the constrained vertices ``0..c-1``; ``S (c,P)`` the linear map from
    input normals to their (unnormalised) normals; ``n_hard`` how many of them stay hard under
    soft constraints; ``constraint_edges (e,2)`` the edges between constrained vertices along
    which soft constraints are measured.
    """

    F: np.ndarray
    corners: np.ndarray
    n: int
    X_c: np.ndarray
    S: sp.spmatrix
    n_hard: int
    constraint_edges: np.ndarray

    @classmethod
    def of(cls, disc: Discretization) -> "Problem":
        tess, rs = disc.tessellation, disc.resampling
        edges = np.concatenate([np.stack([g.vertices[:-1], g.vertices[1:]], 1) for g in rs.segments])
        return cls(tess.F, tess.uv, len(tess.V0), rs.points, rs.S, rs.n_nodes, edges)


def build_model(problem: Problem, method: str = "ours", solver: str = "auto",
                soft_weight: float | None = None, laplacian: str = "initial",
                curvature: str = "signed", energy: str = "area", many_solves: bool = False):
    """Operators, propagation of ``V*``, factorisations and the final system for ``problem``.

    ``many_solves``: whether the model will be evaluated many times (``normals_to_vertices``),
    which makes faster back-substitution worth a costlier factorisation (``solvers.direct``).
    Returns ``(model, keep, timings)``: ``keep`` holds the host-side factors, which must stay
    alive while ``model`` is used.
    """
    _check_option("method", method, METHODS)
    _check_option("laplacian", laplacian, LAPLACIANS)
    _check_option("curvature", curvature, CURVATURES)
    _check_option("energy", energy, ENERGIES)
    if method != "ours" and soft_weight is not None:
        raise OptionError(f"soft constraints (soft_weight) apply to method 'ours' only, not {method!r}")
    backend = default_backend() if solver == "auto" else solver
    _check_option("solver", backend, BACKENDS + ("auto",))
    keep: list = []
    make = lambda A, factors: spd_system(A, backend, keep, factors=factors,  # noqa: E731
                                         many_solves=many_solves)
    cg = backend == "cg"  # only cg's preconditioner needs the factors (L, d) of Q = L diag(d) L
    timings = {}
    c, n = len(problem.X_c), problem.n
    F = jnp.asarray(problem.F)
    X_c = jnp.asarray(problem.X_c)

    clock = _Clock(timings)
    pattern = LaplacianPattern.of(problem.F, n)
    L1, M1 = laplacian_and_areas(problem.corners, problem.F, n, pattern)
    Q1 = biharmonic_matrix(L1, M1)
    Q1_ff, Q1_fc = split(Q1, c)
    clock("operators")
    sys1 = make(Q1_ff, unknown_factors(L1, 1.0 / M1, c) if cg else None)
    clock("factorize")
    interpolant1 = solved_product(sys1, -Q1_fc, keep)
    V_star = propagate(interpolant1, X_c)
    residual_check(interpolant1, X_c, V_star[c:], "position propagation")
    clock("propagate")

    if laplacian == "initial":
        L2, M2 = laplacian_and_areas(np.asarray(V_star)[problem.F], problem.F, n, pattern)
        Q2 = biharmonic_matrix(L2, M2)
        Q2_ff, Q2_fc = split(Q2, c)
        clock("operators")
        sys2 = make(Q2_ff, unknown_factors(L2, 1.0 / M2, c) if cg else None)
        interpolant2 = solved_product(sys2, -Q2_fc, keep)
        clock("factorize")
    else:
        M2 = np.asarray(voronoi_areas(V_star[F], F, n))
        L2, Q2, sys2, interpolant2 = L1, Q1, sys1, interpolant1
    A_star = jnp.asarray(M2)

    # Each connected component is surfaced as it would be alone: scales are per component.
    components = pattern.components()
    if method == "ours":
        Q, G, d = energy_matrices(L2, M2, energy, components, biharmonic=Q2)
        factors = (L2, d) if cg else None  # Q = L2 diag(d) L2
        # with area weights the energy's matrix is the propagation matrix Q2, and with hard
        # constraints so is the final system
        same = sys2 if energy == "area" and soft_weight is None else None
    else:
        # the baselines take the first (planar) weights, like V*, which "biharmonic" then is
        Q, G = baseline_matrices(method, L1, M1, biharmonic=Q1)
        factors = (L1, 1.0 / M1) if cg and method == "biharmonic" else None
        same = sys1 if method in ("biharmonic",) + HOST_BASELINES else None
    if soft_weight is None:
        k, w = c, None
    else:
        k = problem.n_hard
        area = np.bincount(components, np.asarray(A_star))[components[:c]]
        w = soft_weights(problem.X_c, problem.constraint_edges, k, soft_weight, area)
    es = energy_system(Q, G, problem.X_c, k, w, make, factors, keep, system=same)
    clock("factorize")
    model = Model(SparseMap.of(problem.S), X_c, V_star, A_star, opposite_edges(V_star, F, A_star),
                  jnp.asarray(pattern.open_boundary()), F, interpolant2, es, curvature, method)
    return model, keep, timings


def _check_option(name, value, allowed):
    if value not in allowed:
        raise OptionError(f"unknown {name} {value!r}; choose one of {', '.join(map(repr, allowed))}")


class _Clock:
    """Adds the seconds since the previous call to ``timings[stage]``."""

    def __init__(self, timings):
        self.timings = timings
        self.t = time.perf_counter()

    def __call__(self, stage, result=None):
        if result is not None:
            jax.block_until_ready(result)
        t = time.perf_counter()
        self.timings[stage] = self.timings.get(stage, 0.0) + t - self.t
        self.t = t
        return result


@dataclass(frozen=True)
class Surface:
    """The result of :func:`surface` (numpy arrays).

    ``vertices (n,3)``, ``faces (m,3)`` (counter-clockwise seen from the normals' side),
    ``constrained (c,)`` the curve vertex ids, ``normals (n,3)`` the propagated ``N*``,
    ``initial_vertices (n,3)`` ``V*``, ``mean_curvature (n,)`` the ``h`` of formula (1) that
    guided the solve, ``timings`` seconds per stage, ``options`` the options used,
    ``fallback`` the patches whose projection folded (embedded on a circle instead).
    """

    vertices: np.ndarray
    faces: np.ndarray
    constrained: np.ndarray
    normals: np.ndarray
    initial_vertices: np.ndarray
    mean_curvature: np.ndarray
    timings: dict
    options: dict
    fallback: tuple = ()
    spacing: float = 0.0

    @property
    def n_free(self) -> int:
        return len(self.vertices) - len(self.constrained)

    def stats(self) -> dict:
        """Sizes, timings and options, JSON-ready."""
        return dict(
            n_vertices=len(self.vertices), n_faces=len(self.faces), n_constrained=len(self.constrained),
            n_free=self.n_free, spacing=self.spacing, fallback_patches=list(self.fallback),
            timings={k: round(v, 6) for k, v in self.timings.items()},
            total_seconds=round(sum(self.timings.values()), 6), options=self.options,
        )


def surface(net: CurveNetwork, spacing: float | None = None, method: str = "ours",
            solver: str = "auto", soft_weight: float | None = None, laplacian: str = "initial",
            curvature: str = "signed", energy: str = "area") -> Surface:
    """Surface the curve network ``net`` (the paper's whole pipeline, Section 3.1).

    ``spacing``: resampling distance (default: the median input sample spacing). ``method``:
    ``"ours"`` (energy (2)), or a baseline of Section 4.2 on the same mesh and constraints
    (``baselines.py``): ``"biharmonic"`` (``V*`` itself), ``"triharmonic"``, ``"method4"``
    (equation (4), k = 2). ``solver``: ``"direct"``, ``"cg"`` or ``"auto"``. ``soft_weight``:
    None for hard constraints, else the dimensionless weight of Section 4.5's soft constraints
    (see ``solve.py``; ours only). ``laplacian``: cotangent weights of ours from the propagated
    positions ``V*`` (``"initial"``) or the per-patch planar triangulations (``"planar"``, the
    paper's; the baselines always take these, as ``V*`` does). ``curvature``: ``"signed"`` or
    ``"norm"`` (``curvature.py``; method4's ``b1`` too). ``energy``: ``"area"`` or ``"uniform"``
    (``solve.py``; ours only).
    """
    options = dict(method=method, solver=solver, soft_weight=soft_weight, laplacian=laplacian,
                   curvature=curvature, energy=energy)
    disc = discretize(net, spacing)
    tess = disc.tessellation
    V, N_star, V_star, h, timings = _solve(Problem.of(disc), net.normals, options)
    return Surface(V, tess.F, tess.constrained, N_star, V_star, h, {**disc.timings, **timings},
                   options, tess.fallback, disc.resampling.spacing)


def surface_mesh(V0: np.ndarray, F: np.ndarray, b: np.ndarray, positions: np.ndarray,
                 normals: np.ndarray, **options) -> Surface:
    """Surface a mesh the caller supplies: the optimisation needs no curve network, only an
    initial mesh (paper Section 5).

    ``V0 (n,3)`` and ``F (m,3)`` the mesh (faces counter-clockwise seen from the normals' side),
    ``b (c,)`` the constrained vertices, ``positions (c,3)`` and unit ``normals (c,3)`` their
    constraints. The first Laplacian takes its weights from ``V0``; propagation, curvature and
    the solve then run as in :func:`surface` (same options; under ``soft_weight`` every
    constrained vertex is soft). Returns the :class:`Surface` in the caller's vertex order.
    """
    V0, F = np.asarray(V0, float), np.asarray(F, np.int64)
    b = np.asarray(b, np.int64)
    positions, normals = np.asarray(positions, float), np.asarray(normals, float)
    n = len(V0)
    if V0.ndim != 2 or V0.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
        raise OptionError(f"V0 must be (n,3) and F (m,3); got {V0.shape} and {F.shape}")
    if F.size and (F.min() < 0 or F.max() >= n):
        raise OptionError(f"F refers to vertices outside 0..{n - 1}")
    if len(np.unique(b)) != len(b) or (b.size and (b.min() < 0 or b.max() >= n)):
        raise OptionError("b must list distinct vertex indices of V0")
    if positions.shape != (len(b), 3) or normals.shape != (len(b), 3):
        raise OptionError(f"positions and normals must be ({len(b)},3), one row per entry of b")
    if len(b) == 0:
        raise SolveError("surface_mesh needs constrained vertices: b is empty")
    lengths = np.linalg.norm(normals, axis=1, keepdims=True)
    if not np.isfinite(normals).all() or (lengths < 1e-12).any():
        raise OptionError("normals must be finite and non-zero")
    # Constrained vertices first, as the continuous stage expects.
    order = np.concatenate([b, np.setdiff1d(np.arange(n), b)])
    rank = np.empty(n, np.int64)
    rank[order] = np.arange(n)
    Fp = rank[F]
    edges = np.concatenate([Fp[:, [0, 1]], Fp[:, [1, 2]], Fp[:, [2, 0]]])
    edges = np.unique(np.sort(edges[(edges < len(b)).all(1)], 1), axis=0)
    problem = Problem(Fp, V0[order][Fp], n, positions, sp.identity(len(b), format="csr"), 0, edges)
    options = {**DEFAULTS, **options}
    V, N_star, V_star, h, timings = _solve(problem, normals / lengths, options)
    return Surface(V[rank], F, b, N_star[rank], V_star[rank], h[rank], timings, options)


def _solve(problem: Problem, normals_in: np.ndarray, options: dict):
    """Build the model and run the continuous stages once: ``(V, N*, V*, h, timings)``."""
    model, keep, timings = build_model(problem, **options)
    out = _evaluate(model, normals_in, timings, problem)
    del keep
    return out


def _evaluate(model: Model, normals_in, timings: dict, problem: Problem | None = None):
    """Run the continuous stages of ``model`` once, checked: ``(V, N*, V*, h, timings)``;
    the host-side baselines (method4) also need the ``problem``."""
    clock = _Clock(timings)
    N_star = clock("normals", propagated_normals(model, jnp.asarray(normals_in)))
    H = clock("curvature", curvature_target(model, N_star))
    if model.method in HOST_BASELINES:
        c = len(problem.X_c)
        L, M = laplacian_and_areas(problem.corners, problem.F, problem.n)
        V = clock("solve", method4(L, M, problem.F, problem.X_c, -np.asarray(H[:c])))
    else:
        V = clock("solve", optimal_vertices(model, H))
        _check_final(model, H, V)
    h = jnp.sum(H * N_star, -1)
    return np.asarray(V), np.asarray(N_star), np.asarray(model.V_star), np.asarray(h), timings


def _check_final(model: Model, H, V):
    es = model.energy
    residual_check(es.solution, H, V[es.k:], "final")
    if not np.isfinite(np.asarray(V)).all():
        raise SolveError("the surface has non-finite vertices; the mesh may have degenerate triangles")


class NormalsToVertices:
    """``fn(normals (P,3)) -> vertices (n,3)``: the jit-compiled, differentiable map.

    A pure JAX function of the input normals for a fixed network topology (all discrete work
    and factorisations done once); it holds its model and factors. Attributes: ``model``,
    ``discretization``, ``options``.
    """

    def __init__(self, model: Model, keep: list, disc: Discretization, options: dict):
        self.model, self._keep, self.discretization, self.options = model, keep, disc, options

    def __call__(self, normals: jax.Array) -> jax.Array:
        return vertices_from_normals(self.model, normals)

    def surface(self, normals, timings: dict | None = None) -> Surface:
        """The :class:`Surface` of the input normals ``normals (P,3)``, as :func:`surface`
        would make it for this network with these normals, from this map's factors; the
        stages' seconds are added to ``timings``."""
        disc = self.discretization
        tess = disc.tessellation
        V, N_star, V_star, h, timings = _evaluate(self.model, jnp.asarray(normals), dict(timings or {}))
        return Surface(V, tess.F, tess.constrained, N_star, V_star, h, timings, self.options,
                       tess.fallback, disc.resampling.spacing)


def normals_to_vertices(net: CurveNetwork, spacing: float | None = None, **options):
    """``(fn, n0)``: ``fn`` maps input normals ``(P,3)`` to output vertices ``(n,3)`` (see
    :class:`NormalsToVertices`); ``n0 (P,3)`` are the network's own normals.

    Options as for :func:`surface`.
    """
    options = {**DEFAULTS, **options}
    if options["method"] in HOST_BASELINES:
        raise OptionError(f"method {options['method']!r} is solved with SciPy outside JAX and has no "
                          "differentiable map; use surface() for it")
    disc = discretize(net, spacing)
    model, keep, _ = build_model(Problem.of(disc), **options, many_solves=True)
    return NormalsToVertices(model, keep, disc, options), jnp.asarray(net.normals)


#: The default options of :func:`surface` (and of the CLI), read off its signature.
DEFAULTS = {k: p.default for k, p in inspect.signature(surface).parameters.items()
            if k not in ("net", "spacing")}
