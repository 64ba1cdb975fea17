"""The user API (paper Section 3.1): :func:`surface` of a curve network, :func:`surface_mesh`
of a mesh the caller supplies, and :func:`normals_to_vertices`, the jit-compiled,
differentiable map from input normals to output vertices; their results :class:`Surface` and
:class:`NormalsToVertices`.

The method itself, stage by stage, is ``model.py`` (:func:`~curvejax.model.discretize`,
:class:`~curvejax.model.Problem`, :func:`~curvejax.model.build_model`, ...); the options are
:class:`~curvejax.options.Options`, checked once when built.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path

import jax
import numpy as np
import scipy.sparse as sp

from .baselines import poisson
from .errors import OptionError, SolveError
from .io import _mesh_format, read_network, write_mesh, write_npz
from .model import (Discretization, Model, Problem, build_model, discretize, evaluate, solve_problem,
                    vertices_from_normals, with_rounds)
from .network import CurveNetwork
from .options import PEERS, Options
from .solvers import CG, Direct, known_first
from .sparse import to_jax


@dataclass(frozen=True)
class Surface:
    """The result of :func:`surface` (numpy arrays).

    ``vertices (n,3)``, ``faces (m,3)`` (counter-clockwise seen from the normals' side),
    ``constrained (c,)`` the curve vertex ids, ``normals (n,3)`` the propagated ``N*``,
    ``initial_vertices (n,3)`` ``V*``, ``mean_curvature (n,)`` the ``h`` of formula (1) that
    guided the solve, ``timings`` seconds per stage, ``options`` the options used,
    ``fallback`` the patches whose projection folded (laid flat otherwise: ``Tessellation.how_laid``).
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
    rounds: tuple = ()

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
            refinement_moves=[[round(m, 6) for m in moves] for moves in self.refinement],
            refinement_rounds=list(self.rounds),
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
            figures.append(f"patches {list(self.fallback)} laid flat otherwise (folded on their planes)")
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
    and None (the default) ``options.ROUNDS`` rounds where they apply, none elsewhere.
    ``Surface.refinement`` records, for each connected component of the mesh, the largest vertex
    move of the paper's solve from ``V*`` and of each round tried, in units of the component's
    size (``refine.network_size``, ``refine.taken``), and ``Surface.rounds`` how many rounds it
    took; ``Surface.options["refine"]`` the rounds allowed.

    The defaults are :class:`~curvejax.options.Options`'s (``tests/test_cli_help.py`` checks
    that they agree), which checks the values.
    """
    net = as_network(net)
    options = Options(method=method, solver=solver, soft_weight=soft_weight, laplacian=laplacian,
                      curvature=curvature, energy=energy, refine=refine)
    if method in PEERS:
        if spacing is not None:
            raise OptionError(f"method {method!r} makes its own mesh from the input samples and takes "
                              "no spacing; leave it out")
        return _peer_surface(net, options)
    disc = discretize(net, spacing)
    tess = disc.tessellation
    s = solve_problem(Problem.of(disc), net.normals, options)
    return Surface(s.vertices, tess.F, tess.constrained, s.normals, s.initial_vertices, s.mean_curvature,
                   {**disc.timings, **s.timings}, _as_used(options), tess.fallback,
                   disc.resampling.spacing, s.moves, s.rounds)


def _as_used(options: Options, differentiable: bool = False) -> dict:
    """``Surface.options``: the options by name, ``refine`` the number of rounds allowed."""
    return {**options.as_dict(), "refine": options.rounds(differentiable)}


def _peer_surface(net: CurveNetwork, options: Options) -> Surface:
    """A peer's surface of the network's input samples (``baselines.poisson``): its own mesh,
    no constrained vertices; ``normals`` its vertex normals, ``mean_curvature`` NaN. (The
    options of ours and of the Laplacian baselines do not apply to it: ``Options`` refuses
    them.)"""
    t = time.perf_counter()
    m = poisson(net.points, net.normals)
    timings = {"poisson": time.perf_counter() - t}
    return Surface(m.vertices, m.faces, np.zeros(0, np.int64), m.normals, m.vertices,
                   np.full(len(m.vertices), np.nan), timings, options.as_dict())


def surface_mesh(V0: np.ndarray, F: np.ndarray, b: np.ndarray, positions: np.ndarray,
                 normals: np.ndarray, **options) -> Surface:
    """Surface a mesh the caller supplies: the optimisation needs no curve network, only an
    initial mesh (paper Section 5).

    ``V0 (n,3)`` and ``F (m,3)`` the mesh (faces counter-clockwise seen from the normals' side),
    ``b (c,)`` the constrained vertices, ``positions (c,3)`` and unit ``normals (c,3)`` their
    constraints. The first Laplacian takes its weights from ``V0``; propagation, curvature and
    the solve then run as in :func:`surface` (same options, :class:`~curvejax.options.Options`;
    under ``soft_weight`` every constrained vertex is soft). Returns the :class:`Surface` in the
    caller's vertex order.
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
    options = Options(**options)
    s = solve_problem(problem, normals / lengths, options)
    return Surface(s.vertices[rank], F, b, s.normals[rank], s.initial_vertices[rank],
                   s.mean_curvature[rank], s.timings, _as_used(options), refinement=s.moves,
                   rounds=s.rounds)


class NormalsToVertices:
    """``fn(normals (P,3)) -> vertices (n,3)``: the jit-compiled, differentiable map.

    A pure JAX function of the input normals for a fixed network topology (all discrete work
    and factorisations done once); it holds its model, which owns the factors. Attributes:
    ``model`` (a :class:`~curvejax.model.Model`), ``discretization``, ``options`` (a dict, as
    ``Surface.options``).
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
        e = evaluate(self.model, to_jax(normals), dict(timings or {}))
        return Surface(e.vertices, tess.F, tess.constrained, e.normals, e.initial_vertices,
                       e.mean_curvature, e.timings, self.options, tess.fallback, disc.resampling.spacing)


def normals_to_vertices(net: CurveNetwork, spacing: float | None = None, **options):
    """``(fn, n0)``: ``fn`` maps input normals ``(P,3)`` to output vertices ``(n,3)`` (see
    :class:`NormalsToVertices`); ``n0 (P,3)`` are the network's own normals.

    Options as for :func:`surface`. With ``refine``, the rounds that :func:`surface` takes for
    the network's own normals are fixed and differentiated through (``refine.refined``; hard
    constraints and the area energy only).
    """
    net = as_network(net)
    options = Options(**options)
    rounds = options.rounds(differentiable=True)
    disc = discretize(net, spacing)
    problem = Problem.of(disc)
    model, _ = build_model(problem, options, many_solves=True)
    if rounds:
        model = with_rounds(model, problem, net.normals, options, rounds)
    return NormalsToVertices(model, disc, _as_used(options, differentiable=True)), to_jax(net.normals)
