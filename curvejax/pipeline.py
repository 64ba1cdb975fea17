"""The whole method (paper Section 3.1): network -> mesh topology -> variational surface.

``discretize`` is the discrete part (resampling, cycles, Triangle), done once per network and
spacing; everything after it is continuous and lives in JAX.
"""

from __future__ import annotations

import inspect
import os
import re
import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp

from .baselines import BASELINES, HOST_BASELINES, PEERS, baseline_matrices, method4, poisson
from .curvature import CURVATURES, curvature_targets_on, opposite_edges
from .geometry import normalize
from .cycles import Cycles, find_cycles
from . import require_x64
from .errors import NetworkError, OptionError, SolveError, SpacingError
from .io import _mesh_format, read_network, write_mesh, write_npz
from .network import CurveNetwork
from .operators import LaplacianPattern, laplacian_and_areas, voronoi_areas
from .sparse import SparseMap
from .propagate import biharmonic_matrix, propagate, propagate_normals
from .resample import Resampling, resample, round_up
from .energy import (ENERGIES, EnergySystem, energy_matrices, energy_system, soft_matrix, soft_weights,
                     solve_positions)
from .solvers import (CG, Direct, SolvedProduct, known_first, min_quad_with_fixed, raised_as_solve_error,
                      solver_of)
from .refine import ROUNDS, Rounds, largest_move, normal_update, refined, rounds_taken, taken
from .tessellate import Tessellation, least_spacing, patches_area, tessellate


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
    except SpacingError as e:
        # each size guard knows its own bound only: suggest a spacing that passes them all
        ok = max(e.least, least_spacing(patches_area(*_coarse_cycles(net, e.least))))
        raise SpacingError(_SUGGESTED.sub(f"use a spacing of {round_up(ok)} or more", e.message),
                           ok) from None
    # a patch whose projection folds is often a symptom of bad input (a file cut short, a curve
    # missing): say so, whatever is made of the result; one warning, naming the cut if any
    where = f"{net.source}: " if net.source else ""
    cut = net.lines.cut_short() if net.lines is not None else ""
    if tess.fallback:
        warnings.warn(f"{where}patches {list(tess.fallback)} folded when projected on their planes "
                      "and were embedded on a circle instead; the surface there may be poor"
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


# -- the continuous part --------------------------------------------------------------------

METHODS = ("ours",) + BASELINES + PEERS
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
    rounds: Rounds | None = None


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
    """The whole continuous pipeline: input normals ``(P,3)`` -> output vertices ``(n,3)``,
    refined by ``model.rounds`` when it has them (``refine.refined``)."""
    V = optimal_vertices(model, curvature_target(model, propagated_normals(model, normals_in)))
    if model.rounds is not None:
        V = refined(model.rounds, V, normalize(model.S @ normals_in))[0]
    return V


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


@raised_as_solve_error()
def build_model(problem: Problem, method: str = "ours", solver: str | Direct | CG = "auto",
                soft_weight: float | None = None, laplacian: str = "initial",
                curvature: str = "signed", energy: str = "area", many_solves: bool = False,
                initial: np.ndarray | None = None) -> tuple[Model, dict]:
    """Operators, propagation of ``V*``, factorisations and the final system for ``problem``:
    ``(model, timings)``. The model owns its factors (``solvers``).

    ``solver``: a ``solvers.Direct`` or ``solvers.CG``, or its name (``solvers.solver_of``).
    ``many_solves``: whether the model will be evaluated many times (``normals_to_vertices``),
    which makes faster back-substitution worth a costlier factorisation (``solvers.direct``).
    ``initial (n,3)``: the surface to take the metric, ``N*`` and formula (1) from instead of
    the biharmonic ``V*`` (a refinement round, ``refine.py``; method ``"ours"`` with
    ``laplacian="initial"``, which the caller checks).
    """
    require_x64()
    _check_option("method", method, METHODS)
    _check_option("laplacian", laplacian, LAPLACIANS)
    _check_option("curvature", curvature, CURVATURES)
    _check_option("energy", energy, ENERGIES)
    if method != "ours" and soft_weight is not None:
        raise OptionError(f"soft constraints (soft_weight) apply to method 'ours' only, not {method!r}")
    solver = solver_of(solver)

    def fixed(Q, k, factors):
        # factors = (L, d) with Q = L diag(d) L: CG's multilevel preconditioner
        return min_quad_with_fixed(Q, k, solver, factors, many_solves)

    timings = {}
    c, n = len(problem.X_c), problem.n
    F = jnp.asarray(problem.F)
    X_c = jnp.asarray(problem.X_c)

    clock = _Clock(timings)
    pattern = LaplacianPattern.of(problem.F, n)
    if initial is None:
        L1, M1 = laplacian_and_areas(problem.corners, problem.F, n, pattern)
        Q1 = biharmonic_matrix(L1, M1)
        clock("operators")
        propagation1 = fixed(Q1, c, (L1, 1.0 / M1))
        clock("factorize")
        interpolant1 = propagation1.interpolant()
        V_star = propagate(interpolant1, X_c)
        interpolant1.check(X_c, V_star[c:], "position propagation")
        clock("propagate")
    else:  # a refinement round (refine.py): the current surface stands for V*
        V_star = jnp.asarray(initial, dtype=jnp.float64)

    if laplacian == "initial":
        L2, M2 = laplacian_and_areas(np.asarray(V_star)[problem.F], problem.F, n, pattern)
        Q2 = biharmonic_matrix(L2, M2)
        clock("operators")
        propagation2 = fixed(Q2, c, (L2, 1.0 / M2))
        interpolant2 = propagation2.interpolant()
        clock("factorize")
    else:
        M2 = np.asarray(voronoi_areas(V_star[F], F, n))
        L2, Q2, propagation2, interpolant2 = L1, Q1, propagation1, interpolant1
    A_star = jnp.asarray(M2)

    # Each connected component is surfaced as it would be alone: scales are per component.
    components = pattern.components()
    if soft_weight is None:
        k, w = c, None
    else:
        k = problem.n_hard
        area = np.bincount(components, np.asarray(A_star))[components[:c]]
        w = soft_weights(problem.X_c, problem.constraint_edges, k, soft_weight, area)
    if method == "ours":
        Q, G, d = energy_matrices(L2, M2, energy, components, biharmonic=Q2)
        # with area weights the energy's matrix is the propagation matrix Q2, and with hard
        # constraints so is the final system
        same = propagation2 if energy == "area" and w is None else None
        factors = (L2, d)  # Q = L2 diag(d) L2
    else:
        # the baselines take the first (planar) weights, like V*, which "biharmonic" then is
        Q, G = baseline_matrices(method, L1, M1, biharmonic=Q1)
        same = propagation1 if method in ("biharmonic",) + HOST_BASELINES else None
        factors = None
    es = energy_system(same or fixed(soft_matrix(Q, w), k, factors), G, problem.X_c, w)
    clock("factorize")
    model = Model(SparseMap.of(problem.S), X_c, V_star, A_star, opposite_edges(V_star, F, A_star),
                  jnp.asarray(pattern.open_boundary()), F, interpolant2, es, curvature, method)
    return model, timings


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
    :meth:`save` writes the mesh with its per-vertex data; ``repr`` shows sizes and key
    figures, not the arrays.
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
    refinement: tuple = ()

    @property
    def n_free(self) -> int:
        return len(self.vertices) - len(self.constrained)

    def stats(self) -> dict:
        """Sizes, timings and options, JSON-ready."""
        return dict(
            n_vertices=len(self.vertices), n_faces=len(self.faces), n_constrained=len(self.constrained),
            n_free=self.n_free, spacing=self.spacing, fallback_patches=list(self.fallback),
            timings={k: round(v, 6) for k, v in self.timings.items()},
            total_seconds=round(sum(self.timings.values()), 6),
            # a solver given as an object (solvers.CG(...)) as its repr
            options={k: v if isinstance(v, (str, int, float, bool, type(None))) else repr(v)
                     for k, v in self.options.items()},
            refinement_moves=[round(m, 6) for m in self.refinement],
        )

    def vertex_data(self) -> dict[str, np.ndarray]:
        """The per-vertex data :meth:`save` writes, each ``(n,)``: ``constrained`` (1 on the
        curves, else 0), ``nx, ny, nz`` the propagated normals ``N*``, ``mean_curvature`` the
        ``h`` of formula (1)."""
        flag = np.zeros(len(self.vertices), np.uint8)
        flag[np.asarray(self.constrained, np.int64)] = 1
        N = np.asarray(self.normals, float).reshape(len(self.vertices), 3)
        return dict(constrained=flag, nx=N[:, 0], ny=N[:, 1], nz=N[:, 2],
                    mean_curvature=np.asarray(self.mean_curvature, float).reshape(-1))

    def save(self, path) -> list:
        """Write the mesh with its per-vertex data (:meth:`vertex_data`) and return the paths
        written. ``.ply``: one file, the data as ``double`` vertex properties after ``x y z``
        (``constrained`` 0 or 1; one type for all, which libigl's reader requires). ``.obj`` or
        ``.off``: the mesh, and the data in a side file beside it with the suffix ``.npz``
        (``numpy.load``; arrays as in :meth:`vertex_data`). Atomic, as every writer here.
        """
        path = Path(path)
        data = self.vertex_data()
        if _mesh_format(path) == ".ply":
            # all double: libigl's PLY reader aborts the process on extra vertex properties of
            # different types (uchar and double)
            write_mesh(path, self.vertices, self.faces,
                       vertex_data={k: v.astype(np.float64) for k, v in data.items()})
            return [path]
        side = path.with_suffix(".npz")
        write_mesh(path, self.vertices, self.faces)
        write_npz(side, data)
        return [path, side]

    def __repr__(self) -> str:
        n, c = len(self.vertices), len(self.constrained)
        opts = ", ".join(f"{k} {v!r}" for k, v in self.options.items()
                         if k != "method" and not (k == "soft_weight" and v is None))
        h = np.asarray(self.mean_curvature, float)
        h = h[np.isfinite(h)]
        move = (np.linalg.norm(np.asarray(self.vertices) - np.asarray(self.initial_vertices), axis=1)
                if n and np.shape(self.initial_vertices) == np.shape(self.vertices) else np.zeros(0))
        figures = [f"spacing {self.spacing:.4g}"] if self.spacing else []
        if h.size:
            figures.append(f"mean curvature h {np.min(h):.4g} to {np.max(h):.4g} "
                           f"(median {np.median(h):.4g})")
        if move.size:
            figures.append(f"|V - V*| max {move.max():.3g}")
        figures.append(f"{sum(self.timings.values()):.2f} s")
        if self.fallback:
            figures.append(f"patches {list(self.fallback)} embedded on a circle")
        arrays = " ".join(f"{k} {tuple(np.shape(getattr(self, k)))}" for k in
                          ("vertices", "faces", "constrained", "normals", "initial_vertices",
                           "mean_curvature"))
        return (f"Surface({n} vertices ({c} on the curves, {n - c} free), {len(self.faces)} faces, "
                f"method {self.options.get('method', '?')!r} ({opts})\n"
                f"        {', '.join(figures)}\n        arrays: {arrays})")



def as_network(net) -> CurveNetwork:
    """``net`` itself, or the network read from ``net`` when it is a path (``io.read_network``)."""
    if isinstance(net, CurveNetwork):
        return net
    if isinstance(net, (str, os.PathLike)):
        return read_network(net)
    raise OptionError(f"a curve network must be a CurveNetwork (curvejax.read_net, curvejax.examples) "
                      f"or the path of a .net file; got {type(net).__name__}")


def surface(net: CurveNetwork | str | os.PathLike, spacing: float | None = None, method: str = "ours",
            solver: str | Direct | CG = "auto", soft_weight: float | None = None,
            laplacian: str = "initial", curvature: str = "signed", energy: str = "area",
            refine: int | None = None) -> Surface:
    """Surface the curve network ``net`` (the paper's whole pipeline, Section 3.1), or the one
    in the file ``net`` names.

    ``spacing``: resampling distance (default: the median input sample spacing). ``method``:
    ``"ours"`` (energy (2)), or a baseline of Section 4.2 on the same mesh and constraints
    (``baselines.py``): ``"biharmonic"`` (``V*`` itself), ``"triharmonic"``, ``"method4"``
    (equation (4), k = 2); or the peer ``"poisson"``, screened Poisson of the input samples,
    its own mesh (``baselines.poisson``; pymeshlab). ``solver``: a ``solvers.Direct`` or
    ``solvers.CG`` (``solver=CG(rtol=1e-10)``), or ``"direct"``, ``"cg"`` or ``"auto"`` for one
    with its defaults (``solvers.solver_of``). ``soft_weight``:
    None for hard constraints, else the dimensionless weight of Section 4.5's soft constraints
    (see ``energy.py``; ours only). ``laplacian``: cotangent weights of ours from the propagated
    positions ``V*`` (``"initial"``) or the per-patch planar triangulations (``"planar"``, the
    paper's; the baselines always take these, as ``V*`` does). ``curvature``: ``"signed"`` or
    ``"norm"`` (``curvature.py``; method4's ``b1`` too). ``energy``: ``"area"`` or ``"uniform"``
    (``energy.py``; ours only). ``refine``: at most this many refinement rounds after the paper's
    solve (``refine.py``; ours with ``laplacian="initial"`` only); 0 gives the paper's surface,
    and None (the default) ``refine.ROUNDS`` rounds where they apply, none elsewhere.
    ``Surface.refinement`` records the largest vertex move of the paper's solve from ``V*`` and
    of each round tried (``refine.taken``); ``Surface.options["refine"]`` the rounds allowed.
    """
    net = as_network(net)
    options = dict(method=method, solver=solver, soft_weight=soft_weight, laplacian=laplacian,
                   curvature=curvature, energy=energy, refine=refine)
    if method in PEERS:
        if spacing is not None:
            raise OptionError(f"method {method!r} makes its own mesh from the input samples and takes "
                              "no spacing; leave it out")
        return _peer_surface(net, options)
    disc = discretize(net, spacing)
    tess = disc.tessellation
    options["refine"] = _refine_option(options)[1]
    V, N_star, V_star, h, timings, moves = _solve(Problem.of(disc), net.normals, options)
    return Surface(V, tess.F, tess.constrained, N_star, V_star, h, {**disc.timings, **timings},
                   options, tess.fallback, disc.resampling.spacing, moves)


def _peer_surface(net: CurveNetwork, options: dict) -> Surface:
    """A peer's surface of the network's input samples (``baselines.poisson``): its own mesh,
    no constrained vertices; ``normals`` its vertex normals, ``mean_curvature`` NaN. The
    options of ours and of the Laplacian baselines do not apply to it."""
    other = {k: v for k, v in options.items() if k != "method" and v != DEFAULTS[k]}
    if other:
        raise OptionError(f"method {options['method']!r} takes none of the options "
                          f"{', '.join(f'{k}={v!r}' for k, v in other.items())}; leave them at their defaults")
    t = time.perf_counter()
    m = poisson(net.points, net.normals)
    timings = {"poisson": time.perf_counter() - t}
    return Surface(m.vertices, m.faces, np.zeros(0, np.int64), m.normals, m.vertices,
                   np.full(len(m.vertices), np.nan), timings, options)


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
    order, rank = known_first(b, n)
    Fp = rank[F]
    edges = np.concatenate([Fp[:, [0, 1]], Fp[:, [1, 2]], Fp[:, [2, 0]]])
    edges = np.unique(np.sort(edges[(edges < len(b)).all(1)], 1), axis=0)
    problem = Problem(Fp, V0[order][Fp], n, positions, sp.identity(len(b), format="csr"), 0, edges)
    options = {**DEFAULTS, **options}
    options["refine"] = _refine_option(options)[1]
    V, N_star, V_star, h, timings, moves = _solve(problem, normals / lengths, options)
    return Surface(V[rank], F, b, N_star[rank], V_star[rank], h[rank], timings, options,
                   refinement=moves)


def _solve(problem: Problem, normals_in: np.ndarray, options: dict):
    """Build the model and run the continuous stages, then up to ``options["refine"]``
    refinement rounds (``refine.py``): ``(V, N*, V*, h, timings, moves)``, ``moves`` as for
    ``refine.taken``: the paper's step, then one per round tried, the last refused if
    ``refine.taken`` says so."""
    options, rounds = _refine_option(options)
    model, timings = build_model(problem, **options)
    V, N_star, V_star, h, timings = _evaluate(model, normals_in, timings, problem)
    del model  # its factors, before the rounds make theirs
    V, N_star, h, moves = _refine_on_host(problem, normals_in, options, rounds, V_star, V, N_star, h,
                                          timings)
    return V, N_star, V_star, h, timings, moves


def _refine_option(options: dict, differentiable: bool = False) -> tuple[dict, int]:
    """``(options without "refine", its number of rounds)``, checked; ``refine=None`` is
    ``refine.ROUNDS`` where the options allow rounds (method ``"ours"`` with ``laplacian
    "initial"``, and for the ``differentiable`` map hard constraints and the area energy),
    else 0."""
    options = dict(options)
    rounds = options.pop("refine", None)
    if rounds is None:
        allowed = options["method"] == "ours" and options["laplacian"] == "initial"
        if differentiable:
            allowed &= options["soft_weight"] is None and options["energy"] == "area"
        rounds = ROUNDS if allowed else 0
    if not (isinstance(rounds, (int, np.integer)) and not isinstance(rounds, bool) and rounds >= 0):
        raise OptionError(f"refine must be a number of rounds, an integer >= 0; got {rounds!r}")
    if rounds and (options["method"] != "ours" or options["laplacian"] != "initial"):
        raise OptionError("refinement applies to method 'ours' with laplacian 'initial' only")
    return options, int(rounds)


def _refine_on_host(problem: Problem, normals_in, options: dict, rounds: int, V_star, V, N_star, h,
                    timings: dict):
    """Up to ``rounds`` refinement rounds from the paper's surface ``V (n,3)`` (with its ``N*``
    and ``h``; ``V*`` the biharmonic surface it was solved from), each a model built on the
    current surface: ``(V, N*, h, moves)``, ``moves`` as for ``refine.taken`` (empty without
    rounds). They stop at the first round ``refine.taken`` refuses."""
    moves = [largest_move(V_star, V, problem.F)] if rounds else []
    for _ in range(rounds):
        t = time.perf_counter()
        model, _ = build_model(problem, **options, initial=V)
        X, N_round, _, h_round, _ = _evaluate(model, normals_in, {}, problem)
        del model
        X = normal_update(V, X, problem.F)
        moves.append(largest_move(V, X, problem.F))
        timings["refine"] = timings.get("refine", 0.0) + time.perf_counter() - t
        if not taken(moves):
            break
        V, N_star, h = X, N_round, h_round
    return V, N_star, h, tuple(moves)


@raised_as_solve_error()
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
    if model.rounds is not None:
        V, N_star, h = clock("refine", _refined(model, jnp.asarray(normals_in), V))
    return np.asarray(V), np.asarray(N_star), np.asarray(model.V_star), np.asarray(h), timings


@jax.jit
def _refined(model: Model, normals_in: jax.Array, V: jax.Array):
    """``model.rounds`` from the surface ``V (n,3)``: ``(V, N*, h)`` (``refine.refined``)."""
    return refined(model.rounds, V, normalize(model.S @ normals_in))


def _check_final(model: Model, H, V):
    es = model.energy
    es.solution.check(H, V[es.k:], "final")
    if not np.isfinite(np.asarray(V)).all():
        raise SolveError("the surface has non-finite vertices; the mesh may have degenerate triangles")


class NormalsToVertices:
    """``fn(normals (P,3)) -> vertices (n,3)``: the jit-compiled, differentiable map.

    A pure JAX function of the input normals for a fixed network topology (all discrete work
    and factorisations done once); it holds its model, which owns the factors. Attributes:
    ``model``, ``discretization``, ``options``.
    """

    def __init__(self, model: Model, disc: Discretization, options: dict):
        self.model, self.discretization, self.options = model, disc, options

    def __repr__(self) -> str:
        disc = self.discretization
        tess = disc.tessellation
        P, n = len(disc.network.points), len(tess.V0)
        opts = ", ".join(f"{k} {v!r}" for k, v in self.options.items()
                         if not (k == "soft_weight" and v is None))
        return (f"NormalsToVertices(normals ({P},3) -> vertices ({n},3); {tess.n_constrained} on "
                f"the curves, {len(tess.F)} faces, spacing {disc.resampling.spacing:.4g}; {opts})")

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

    Options as for :func:`surface`. With ``refine``, the rounds that :func:`surface` takes for
    the network's own normals are fixed and differentiated through (``refine.refined``; hard
    constraints and the area energy only).
    """
    net = as_network(net)
    options, rounds = _refine_option({**DEFAULTS, **options}, differentiable=True)
    if options["method"] in HOST_BASELINES + PEERS:
        raise OptionError(f"method {options['method']!r} is solved outside JAX (SciPy or pymeshlab) and "
                          "has no differentiable map; use surface() for it")
    if rounds and (options["soft_weight"] is not None or options["energy"] != "area"):
        raise OptionError("the differentiable refinement takes hard constraints and the area energy "
                          "(the defaults); use surface() for refine with other options")
    disc = discretize(net, spacing)
    problem = Problem.of(disc)
    model, _ = build_model(problem, **options, many_solves=True)
    if rounds:
        # the rounds taken for the network's own normals, then fixed: the map is smooth
        V, N_star, V_star, h, _ = _evaluate(model, net.normals, {}, problem)
        moves = _refine_on_host(problem, net.normals, options, rounds, V_star, V, N_star, h, {})[-1]
        taken_ = rounds_taken(moves)
        if taken_:
            model = replace(model, rounds=Rounds.of(problem.F, LaplacianPattern.of(problem.F, problem.n),
                                                    problem.X_c, taken_, options["curvature"]))
    return NormalsToVertices(model, disc, {**options, "refine": rounds}), jnp.asarray(net.normals)


#: The default options of :func:`surface` (and of the CLI), read off its signature.
DEFAULTS = {k: p.default for k, p in inspect.signature(surface).parameters.items()
            if k not in ("net", "spacing")}
