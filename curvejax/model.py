"""The method's middle layer (paper Section 3.1): network -> mesh -> :class:`Problem` ->
:class:`Model` -> vertices, for research use; ``pipeline.py`` builds the user API on it.

- :func:`discretize` is the discrete part (resampling, cycles, Triangle; Sections 3.2, 3.3),
  done once per network and spacing: a :class:`Discretization`.
- :class:`Problem` is what the continuous part needs of it (or of a mesh the caller supplies):
  faces, the first Laplacian's geometry, the constrained vertices' positions and the linear map
  from input normals to theirs.
- :func:`build_model` makes the operators, ``V*``, the factorisations and the final system
  (Section 3.4, energy (2) under (3)): a :class:`Model`, a pytree of arrays that owns its
  factors. Everything after it is JAX: :func:`propagated_normals` (``N*``),
  :func:`target_curvature_vectors` (formula (1)'s ``H``), :func:`optimal_vertices` (energy (2)),
  and the three composed, :func:`vertices_from_normals`, jit-compiled and differentiable in the
  input normals.
- :func:`evaluate` runs a model once, checked, with the stages' timings, and
  :func:`solve_problem` adds the refinement rounds (``refine.py``) that
  ``Options.refine`` allows: what :func:`curvejax.surface` computes.

Options are :class:`~curvejax.options.Options`, checked where they are built.
"""

from __future__ import annotations

import re
import time
import warnings
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp

from . import require_x64
from .algebraic import PatchFits, fitted_normals, fitted_vertices, patch_fits
from .baselines import baseline_matrices, method4
from .curvature import opposite_edges, targets_from_normals
from .cycles import Cycles, find_cycles
from .energy import EnergySystem, energy_matrices, energy_system, soft_matrix, soft_weights, solve_positions
from .errors import NetworkError, OptionError, SolveError, SpacingError
from .geometry import normalize
from .network import CurveNetwork
from .operators import LaplacianPattern, cotangents, laplacian_and_areas, voronoi_areas
from .options import HOST_BASELINES, Options
from .propagate import FreeBlockPlan, biharmonic_matrix, planned_biharmonic_fixed, propagate, propagate_normals
from .refine import (ROUND_CURVATURE, Rounds, largest_move, may_go_on, network_size, round_update,
                     refined, taken, tangential_shares)
from .resample import Resampling, resample, round_up
from .solvers import (Direct, SolvedProduct, min_quad_with_fixed, raised_as_solve_error,
                      shared_analyses, solver_of)
from .sparse import SparseMap, to_jax
from .tessellate import MIN_ANGLE, Tessellation, least_spacing, patches_area, tessellate

# -- the discrete part ----------------------------------------------------------------------


@dataclass(frozen=True)
class Discretization:
    """The discrete stages' results for one network at one spacing, with their timings (s)."""

    network: CurveNetwork
    resampling: Resampling
    cycles: Cycles
    tessellation: Tessellation
    timings: dict = field(default_factory=dict)


def discretize(net: CurveNetwork, spacing: float | None = None, layout=None) -> Discretization:
    """Resample ``net`` at ``spacing`` (default: its median sample spacing), find its cycles and
    tessellate them (Sections 3.2, 3.3; ``layout``: :func:`~curvejax.tessellate.tessellate`'s
    hook, for experiments with the patches' planar domain).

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
        tess = tessellate(rs, cyc, layout)
        timings["tessellate"] = time.perf_counter() - t
    except NetworkError as e:
        raise net.locate(e) from None
    except SpacingError as e:
        # each size guard knows its own bound only: suggest a spacing that passes them all
        try:
            ok = max(e.least, least_spacing(patches_area(*_coarse_cycles(net, e.least))))
        except NetworkError as coarse:  # the network does not trace at the spacing it would need
            raise net.locate(coarse) from None
        raise SpacingError(_SUGGESTED.sub(f"use a spacing of {round_up(ok)} or more", e.message),
                           ok) from None
    except OptionError as e:  # too coarse for a patch
        if spacing is not None:
            raise
        # the user gave none: say which spacing this was
        raise OptionError(e.message.replace(f"spacing {h:.4g}", f"the default spacing {h:.4g} (the input's "
                                            "median sample spacing)", 1)) from None
    # a patch whose projection folds is often a symptom of bad input (a file cut short, a curve
    # missing): say so, whatever is made of the result; one warning, naming the cut if any
    where = f"{net.source}: " if net.source else ""
    cut = net.lines.cut_short() if net.lines is not None else ""
    if tess.fallback:
        warnings.warn(f"{where}patches {list(tess.fallback)} folded when projected on their planes "
                      f"and were {tess.how_laid()}; the surface there may be poor"
                      + (f" ({cut})" if cut else ""), stacklevel=2)
    elif cut:
        warnings.warn(where + cut, stacklevel=2)
    return Discretization(net, rs, cyc, tess, timings)


_SUGGESTED = re.compile(r"use a spacing of \S+ or more")


def _coarse_cycles(net: CurveNetwork, spacing: float) -> tuple[Resampling, Cycles]:
    """The network's cycles at ``spacing`` or its median sample spacing, whichever is coarser
    (cheap, and their area hardly depends on it)."""
    rs = resample(net, max(spacing, net.median_spacing()))
    return rs, find_cycles(rs)


@dataclass(frozen=True)
class Problem:
    """The continuous stage's input: a mesh with its constrained vertices first.

    ``F (m,3)`` faces over ``n`` vertices; ``corners (m,3,d)`` the geometry the first Laplacian
    takes its weights from (per-patch planar coordinates, or a given 3D mesh); ``X_c (c,3)``
    the positions of the constrained vertices ``0..c-1``; ``S (c,P)`` the linear map from
    input normals to their (unnormalised) normals; ``n_hard`` how many of them stay hard under
    soft constraints; ``constraint_edges (e,2)`` the edges between constrained vertices along
    which soft constraints are measured; ``face_patch (m,)`` each face's patch (None for a
    given mesh), where the refinement rounds fit their normal field (``algebraic.py``).
    """

    F: np.ndarray
    corners: np.ndarray
    n: int
    X_c: np.ndarray
    S: sp.spmatrix
    n_hard: int
    constraint_edges: np.ndarray
    face_patch: np.ndarray | None = None

    @classmethod
    def of(cls, disc: Discretization) -> "Problem":
        """The problem of a network's :class:`Discretization`: its tessellation, with the
        per-patch planar coordinates as the first Laplacian's geometry, and the nodes hard."""
        tess, rs = disc.tessellation, disc.resampling
        edges = np.concatenate([np.stack([g.vertices[:-1], g.vertices[1:]], 1) for g in rs.segments])
        return cls(tess.F, planar_corners(tess, rs.points), len(tess.V0), rs.points, rs.S, rs.n_nodes, edges,
                   tess.face_patch)

    @cached_property
    def pattern(self) -> LaplacianPattern:
        """The sparsity of the Laplacian of ``F``, made once: every model built on this problem
        (the paper's and each refinement round's) shares it."""
        return LaplacianPattern.of(self.F, self.n)

    @cached_property
    def normal_map(self) -> SparseMap:
        """:attr:`S` as a JAX linear map, made once: every model built on this problem (the
        paper's and each refinement round's) resamples the input normals with it."""
        return SparseMap.of(self.S)

    @cached_property
    def free_block_plan(self) -> FreeBlockPlan:
        """The products of ``(L_s M^-1 L_s)_ff``'s upper triangle on :attr:`pattern`, made once:
        every direct factor of a propagation (``V*``'s, ``N*``'s, each refinement round's, on
        the host and in the differentiable map) is summed from it (``propagate.FreeBlockPlan``)."""
        return FreeBlockPlan.of(self.pattern, len(self.X_c))


def planar_corners(tess: Tessellation, X_c: np.ndarray) -> np.ndarray:
    """``(m,3,3)``: the geometry the first (planar) Laplacian takes its weights from, each
    face's corners in its patch's plane (``tess.uv``, padded with a zero third coordinate),
    except the faces whose three corners are curve vertices (at ``X_c (c,3)``) and whose
    smallest planar angle is under Triangle's bound (``tessellate.MIN_ANGLE``, less a degree
    for rounding): those take their own triangle, which the curves give exactly.

    Triangle meets its bound wherever it may add points; a face of three curve vertices it
    cannot split, so where the projection squeezes the boundary it stays a sliver that the
    surface's triangle is not (0.1 degrees laid flat on the bored bunny, more than 2 in 3D).
    Its huge cotangent enters the Laplacian of the curve vertex it shares with the next patch,
    and the biharmonic energy throws that patch's ``V*`` off the shape to cancel it. Faces
    that meet the bound keep their planar shape, which the rest of their patch is consistent
    with (taking every curve face's own triangle changed the torus's triharmonic baseline).
    """
    C = np.concatenate([tess.uv, np.zeros(tess.uv.shape[:2] + (1,))], axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        squeezed = cotangents(C, np).max(axis=1) > 1.0 / np.tan(np.radians(MIN_ANGLE - 1.0))
    known = squeezed & (tess.F < len(X_c)).all(axis=1)
    C[known] = X_c[tess.F[known]]
    return C


# -- the continuous part --------------------------------------------------------------------


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Model:
    """Everything the map from input normals to output vertices needs, as a pytree of arrays.

    ``S (c,P)`` resamples input normals onto the ``c`` curve vertices at positions
    ``X_c (c,3)``; ``V_star (n,3)`` the propagated positions; ``A_star (n,)`` their Voronoi
    areas; ``E_star (m,3,3)`` the faces' edges that formula (1) takes from them
    (``curvature.opposite_edges``); ``rim (n,)`` marks the vertices on the mesh's open boundary;
    ``normals`` the propagation of ``N*`` (``propagate.propagate``); ``energy`` the final solve;
    ``rounds`` the refinement rounds the map takes after it, if any (``refine.Rounds``);
    ``fits`` the patches whose ``N*`` is a fitted polynomial's gradient at ``V_star``
    (``algebraic.py``; a refinement round's model only).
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
    rounds: Rounds | None = None
    fits: tuple[PatchFits, ...] = ()


@jax.jit
def propagated_normals(model: Model, normals_in: jax.Array) -> jax.Array:
    """``N* (n,3)`` from the input normals ``(P,3)``: resampled, normalised, propagated, and
    on ``model.fits``' patches the fitted gradients at ``V_star`` (``algebraic.fitted_normals``)."""
    N_c = normalize(model.S @ normals_in)
    return fitted_normals(model.fits, model.V_star, N_c, propagate_normals(model.normals, N_c))


@jax.jit
def target_curvature_vectors(model: Model, N_star: jax.Array) -> jax.Array:
    """``H (n,3)``: the mean curvature vectors that energy (2) aims for, formula (1) on ``V*``
    with the normals ``N* (n,3)`` (``curvature.targets_from_normals``)."""
    return targets_from_normals(model.E_star, N_star, model.F, model.rim, model.curvature)


@jax.jit
def optimal_vertices(model: Model, H: jax.Array) -> jax.Array:
    """``V (n,3)`` minimising energy (2) under the constraints (3) for the target ``H (n,3)``
    (or solving the baseline ``model.method``, see ``baselines.py``)."""
    return solve_positions(model.energy, model.X_c, H)


@jax.jit
def vertices_from_normals(model: Model, normals_in: jax.Array) -> jax.Array:
    """The whole continuous pipeline: input normals ``(P,3)`` -> output vertices ``(n,3)``,
    refined by ``model.rounds`` when it has them (``refine.refined``)."""
    N_star = propagated_normals(model, normals_in)
    H = target_curvature_vectors(model, N_star)
    V = optimal_vertices(model, H)
    if model.rounds is not None:
        V = refined(model.rounds, V, normalize(model.S @ normals_in), N_star, jnp.sum(H * N_star, -1))[0]
    return V


@raised_as_solve_error()
def build_model(problem: Problem, options: Options = Options(), many_solves: bool = False,
                initial: np.ndarray | None = None, fits: tuple[PatchFits, ...] = ()) -> tuple[Model, dict]:
    """Operators, propagation of ``V*``, factorisations and the final system for ``problem``:
    ``(model, timings)``. The model owns its factors (``solvers``).

    ``options``: the method, solver, soft constraints, Laplacian, curvature and energy
    (``options.refine`` is :func:`solve_problem`'s: one model is one solve).
    ``many_solves``: whether the model's factors' pattern will be solved with or factorised
    again many times (``normals_to_vertices``; :func:`solve_problem`, whose rounds factorise it
    again), which makes a costlier analysis with faster numeric factorisations and
    back-substitutions worth it (``solvers.direct``).
    ``initial (n,3)``: the surface to take the metric, ``N*`` and formula (1) from instead of
    the biharmonic ``V*`` (a refinement round, ``refine.py``; method ``"ours"`` with
    ``laplacian="initial"``, which the caller checks), whose target is then formula (1)'s vector
    whatever ``options.curvature`` (``refine.ROUND_CURVATURE``); ``fits`` the patches whose
    ``N*`` is then a fitted gradient's (``algebraic.patch_fits``).
    """
    require_x64()
    method, energy, soft_weight = options.method, options.energy, options.soft_weight
    solver = solver_of(options.solver)

    def fixed(Q, k, factors):
        # factors = (L, d) with Q = L diag(d) L: CG's multilevel preconditioner
        return min_quad_with_fixed(Q, k, solver, factors, many_solves)

    timings = {}
    c, n = len(problem.X_c), problem.n
    F = to_jax(problem.F)
    X_c = to_jax(problem.X_c)

    def propagation(L, M):
        # The direct solver factorises the free block of L_s M^-1 L_s alone, summed from the
        # problem's plan (``propagate.FreeBlockPlan``); SciPy's whole product Q is made only for
        # CG, and where the energy's own matrix is not the propagation's (None: not made)
        if isinstance(solver, Direct):
            return planned_biharmonic_fixed(problem.free_block_plan, L, M, c, solver, many_solves), None
        Q = biharmonic_matrix(L, M)
        return fixed(Q, c, (L, 1.0 / M)), Q

    clock = _Clock(timings)
    pattern = problem.pattern
    if initial is None:
        L1, M1 = laplacian_and_areas(problem.corners, problem.F, n, pattern)
        clock("operators")
        propagation1, Q1 = propagation(L1, M1)
        clock("factorize")
        interpolant1 = propagation1.interpolant()
        V_star = propagate(interpolant1, X_c)
        V_host = np.asarray(V_star)  # checked on the host: an eager slice is one more program to compile
        interpolant1.check(X_c, V_host[c:], "position propagation")
        _check_overshoot(problem, V_host)
        clock("propagate")
    else:  # a refinement round (refine.py): the current surface stands for V*
        V_star = to_jax(initial, np.float64)

    if options.laplacian == "initial":
        L2, M2 = laplacian_and_areas(np.asarray(V_star)[problem.F], problem.F, n, pattern)
        clock("operators")
        propagation2, Q2 = propagation(L2, M2)
        interpolant2 = propagation2.interpolant()
        clock("factorize")
    else:
        M2 = np.asarray(voronoi_areas(V_star[F], F, n))
        L2, Q2, propagation2, interpolant2 = L1, Q1, propagation1, interpolant1
    A_star = to_jax(M2)

    # Each connected component is surfaced as it would be alone: scales are per component.
    components = pattern.components
    if soft_weight is None:
        k, w = c, None
    else:
        k = problem.n_hard
        area = np.bincount(components, np.asarray(A_star))[components[:c]]
        w = soft_weights(problem.X_c, problem.constraint_edges, k, soft_weight, area)
    if method == "ours":
        # with area weights the energy's matrix is the propagation matrix Q2, and with hard
        # constraints so is the final system
        same = propagation2 if energy == "area" and w is None else None
        Q, G, d = ((None, sp.csr_matrix(L2), 1.0 / M2) if same is not None else
                   energy_matrices(L2, M2, energy, components, biharmonic=Q2))
        factors = (L2, d)  # Q = L2 diag(d) L2
    else:
        # the baselines take the first (planar) weights, like V*, which "biharmonic" then is
        same = propagation1 if method in ("biharmonic",) + HOST_BASELINES else None
        Q, G = (baseline_matrices(method, L1, M1, biharmonic=Q1) if same is None else
                (None, sp.csr_matrix((n, n))))
        factors = None
    es = energy_system(same or fixed(soft_matrix(Q, w), k, factors), G, problem.X_c, w)
    clock("factorize")
    model = Model(problem.normal_map, X_c, V_star, A_star, opposite_edges(V_star, F, A_star),
                  to_jax(pattern.open_boundary()), F, interpolant2, es,
                  options.curvature if initial is None else ROUND_CURVATURE, method,
                  fits=fits)
    return model, timings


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


# -- evaluation and the refinement rounds -----------------------------------------------------


class Evaluation(NamedTuple):
    """One run of a model (numpy arrays): ``vertices (n,3)`` ``V``, ``normals (n,3)`` ``N*``,
    ``initial_vertices (n,3)`` ``V*``, ``mean_curvature (n,)`` the ``h`` of formula (1) that
    guided the solve, ``timings`` seconds per stage."""

    vertices: np.ndarray
    normals: np.ndarray
    initial_vertices: np.ndarray
    mean_curvature: np.ndarray
    timings: dict


@raised_as_solve_error()
def evaluate(model: Model, normals_in, timings: dict | None = None,
             problem: Problem | None = None) -> Evaluation:
    """Run the continuous stages of ``model`` once on the input normals ``normals_in (P,3)``,
    checked (a solve that failed, non-finite vertices: :class:`SolveError`); the stages'
    seconds are added to ``timings``. The host-side baselines (method4) also need the
    ``problem``."""
    timings = {} if timings is None else timings
    clock = _Clock(timings)
    N_star = clock("normals", propagated_normals(model, to_jax(normals_in)))
    H = clock("curvature", target_curvature_vectors(model, N_star))
    if model.method in HOST_BASELINES:
        c = len(problem.X_c)
        L, M = laplacian_and_areas(problem.corners, problem.F, problem.n, problem.pattern)
        V = clock("solve", method4(L, M, problem.F, problem.X_c, -np.asarray(H)[:c]))
    else:
        V = clock("solve", optimal_vertices(model, H))
        _check_final(model, H, V)
    N_star, H = np.asarray(N_star), np.asarray(H)
    h = np.sum(H * N_star, -1)  # on the host, as the result is: eager JAX would compile two programs
    if model.rounds is not None:
        V, N_star, h = clock("refine", _refined(model, to_jax(normals_in), V, N_star, h))
    return Evaluation(np.asarray(V), np.asarray(N_star), np.asarray(model.V_star), np.asarray(h), timings)


@jax.jit
def _refined(model: Model, normals_in: jax.Array, V: jax.Array, N_star: jax.Array, h: jax.Array):
    """``model.rounds`` from the paper's surface ``V (n,3)``, ``N* (n,3)`` and ``h (n,)``:
    ``(V, N*, h)`` (``refine.refined``)."""
    return refined(model.rounds, V, normalize(model.S @ normals_in), N_star, h)


#: ``V*`` may leave the curve vertices' bounding box by at most this fraction of its diagonal
#: (:func:`_check_overshoot`).
MAX_OVERSHOOT = 0.25


def _check_overshoot(problem: Problem, V_star: np.ndarray):
    """Refuse a ``V* (n,3)`` that leaves the bounding box of the curve vertices by more than
    :data:`MAX_OVERSHOOT` of its diagonal. ``V*`` interpolates the curves alone, whatever the
    normals, and the biharmonic energy overshoots them by little (README, "Squeezed
    projections", for the figures). Far further out, the planar Laplacian is degenerate (as a
    squeezed projection's was, ``tessellate._squeezes``), and no surface made from ``V*`` is
    right. The error names the patch of the vertex furthest out and that of the narrowest
    planar triangle, which may be its neighbour's: the biharmonic energy carries a huge weight
    across the curves between them."""
    lo, hi = problem.X_c.min(axis=0), problem.X_c.max(axis=0)
    diag = float(np.linalg.norm(hi - lo))
    out = np.linalg.norm(np.maximum(0.0, np.maximum(lo - V_star, V_star - hi)), axis=1)
    v = int(np.argmax(out))
    if out[v] <= MAX_OVERSHOOT * diag:
        return
    with np.errstate(divide="ignore", invalid="ignore"):
        cot = np.nan_to_num(np.abs(cotangents(problem.corners, np)), nan=np.inf).max(axis=1)
    f = int(np.argmax(cot))
    narrowest = np.degrees(np.arctan2(1.0, cot[f]))
    if problem.face_patch is None:
        where, culprit = f"vertex {v}", f"face {f}"
    else:
        patches = np.unique(problem.face_patch[(problem.F == v).any(axis=1)])
        where = f"a free vertex of patch {', '.join(map(str, patches))}"
        culprit = f"patch {problem.face_patch[f]}"
    raise SolveError(
        f"the biharmonic surface V* leaves the curves' bounding box by {out[v] / diag:.3g} of its "
        f"diagonal at {where}, so no surface made from it would be right; the narrowest triangle "
        f"laid flat, {narrowest:.2g} degrees, is in {culprit}: check the curves and the normals "
        "around it (a patch that all but folds when projected), or try another spacing"
    )


def _check_final(model: Model, H, V):
    es, V = model.energy, np.asarray(V)
    es.solution.check(H, V[es.k:], "final")
    if not np.isfinite(V).all():
        raise SolveError("the surface has non-finite vertices; the mesh may have degenerate triangles")


class Solution(NamedTuple):
    """:func:`solve_problem`'s result: the :class:`Evaluation`'s fields after the rounds taken
    (``initial_vertices`` still ``V*``), and ``moves``: for each connected component of the mesh
    (``LaplacianPattern.components``' labels), as for ``refine.taken``, the largest vertex move
    (``refine.largest_move``) of the paper's solve from ``V*``, then one per round tried, the
    last refused if ``refine.taken`` says so (none is tried after a round that
    ``refine.may_go_on`` ends; empty without rounds); ``rounds`` the number of
    rounds each component took."""

    vertices: np.ndarray
    normals: np.ndarray
    initial_vertices: np.ndarray
    mean_curvature: np.ndarray
    timings: dict
    moves: tuple
    rounds: tuple


def solve_problem(problem: Problem, normals_in: np.ndarray, options: Options) -> Solution:
    """Build the model of ``problem`` and run it on the input normals ``normals_in (P,3)``, then
    up to ``options.rounds()`` refinement rounds (``refine.py``): the surface
    :func:`curvejax.surface` returns, as arrays."""
    rounds = options.rounds()
    with shared_analyses():  # the rounds' factors reuse the paper's model's analysis
        # the rounds make more factors of the paper's pattern: the costlier analysis that makes
        # numeric factors and solves faster pays for itself by the first round
        # (``solvers.direct``). Every method and ``refine=0`` take it too, so that a refused
        # round leaves the paper's surface, and the biharmonic baseline ours' V*, to the bit.
        model, timings = build_model(problem, options, many_solves=True)
        first = evaluate(model, normals_in, timings, problem)
        del model  # its factors, before the rounds make theirs
        fits = round_fits(problem, normals_in) if rounds else ()
        V, N_star, h, moves, counts = refine_on_host(problem, normals_in, options, rounds, first, fits)
    return Solution(V, N_star, first.initial_vertices, h, timings, moves, counts)


def refine_on_host(problem: Problem, normals_in, options: Options, rounds: int, first: Evaluation,
                   fits: tuple[PatchFits, ...]):
    """Up to ``rounds`` refinement rounds from the paper's surface ``first`` (its ``V``, ``N*``
    and ``h``; ``V*`` the biharmonic surface it was solved from), each a model built on the
    current surface, its ``N*`` fitted on the patches of ``fits`` (:func:`round_fits`):
    ``(V (n,3), N* (n,3), h (n,), moves, counts)``, ``moves`` and the rounds
    ``counts`` taken as in :class:`Solution`. Each connected component stops at the first of
    its rounds that ``refine.taken`` refuses, keeping its surface while the others go on (the
    components are independent blocks of every matrix, so each is surfaced as it would be
    alone); their seconds are added to ``first.timings["refine"]``."""
    V, N_star, h = (np.array(a) for a in (first.vertices, first.normals, first.mean_curvature))
    timings, labels, c = first.timings, problem.pattern.components, len(problem.X_c)
    parts = [np.flatnonzero(labels == k) for k in range(labels.max() + 1)] if rounds else []
    sizes = [network_size(problem.X_c[p[p < c]]) for p in parts]  # the curve vertices come first
    moves = [[largest_move(first.initial_vertices[p], V[p], size)] for p, size in zip(parts, sizes)]
    on = fitted_vertices(fits, problem.n)
    fitted, share = [bool(on[p[p >= c]].all()) for p in parts], tangential_shares(on)
    counts, going = [0] * len(parts), list(range(len(parts)))
    for _ in range(rounds):
        if not going:
            break
        t = time.perf_counter()
        X, across, N_round, h_round = host_round(problem, normals_in, options, V, fits, share)
        for k in list(going):
            p = parts[k]
            moves[k].append(largest_move(V[p], across[p], sizes[k]))
            if taken(moves[k], fitted[k]):
                V[p], N_star[p], h[p] = X[p], N_round[p], h_round[p]
                counts[k] += 1
                if not may_go_on(moves[k]):  # no need to try a round that cannot be taken
                    going.remove(k)
            else:
                going.remove(k)
        timings["refine"] = timings.get("refine", 0.0) + time.perf_counter() - t
    return V, N_star, h, tuple(map(tuple, moves)), tuple(counts)


def host_round(problem: Problem, normals_in, options: Options, V: np.ndarray,
               fits: tuple[PatchFits, ...], share) -> tuple[np.ndarray, ...]:
    """One refinement round on the host from the surface ``V (n,3)`` (``refine.py``): a model
    built on ``V``, its ``N*`` fitted on the patches of ``fits`` (:func:`round_fits`), run on
    the input normals ``normals_in (P,3)``, and the update kept (``refine.round_update``, with
    ``share`` of its tangential part, ``refine.tangential_shares``): ``(update (n,3), across
    (n,3), N* (n,3), h (n,))``, ``across`` the update's normal part, whose largest move is the
    round's step."""
    model, _ = build_model(problem, options, many_solves=True, initial=V, fits=fits)
    X, N_round, _, h_round, _ = evaluate(model, normals_in, {}, problem)
    del model  # its factors, before the next round makes its own
    X, across = round_update(V, X, problem.F, share)
    return X, across, N_round, h_round


def round_fits(problem: Problem, normals_in) -> tuple[PatchFits, ...]:
    """The patches of ``problem`` whose ``N*`` the rounds fit (``algebraic.patch_fits``), for the
    input normals ``normals_in (P,3)``."""
    N_c = np.asarray(problem.S @ np.asarray(normals_in))
    N_c = N_c / np.linalg.norm(N_c, axis=1, keepdims=True)
    return patch_fits(problem.X_c, N_c, problem.F, problem.face_patch, problem.n)


def with_rounds(model: Model, problem: Problem, normals_in, options: Options, rounds: int) -> Model:
    """``model`` with the refinement rounds that :func:`solve_problem` takes (of at most
    ``rounds``) for the input normals ``normals_in (P,3)``, fixed, as a differentiable JAX map
    (``refine.Rounds``): the map is then smooth in the normals. ``model`` itself when none is
    taken."""
    fits = round_fits(problem, normals_in)
    with shared_analyses():  # one analysis for every trial round's factor
        counts = refine_on_host(problem, normals_in, options, rounds,
                                evaluate(model, normals_in, {}, problem), fits)[-1]
    if not any(counts):
        return model
    return replace(model, rounds=Rounds.of(problem.F, problem.pattern, problem.X_c, counts, fits,
                                           problem.free_block_plan))
