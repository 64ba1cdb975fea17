"""Calibration of the input normals: the normals whose surface best fits measured points.

For a sensor whose normals are biased or noisy, but whose surface was also sampled (a scan,
a touch probe), :func:`calibrate_normals` minimises over the input normals ``n (P,3)``

    E(n) = (1/T) sum_t d(p_t, surface(n))^2,

the mean squared distance from the target points ``p (T,3)`` to the output triangle mesh
(point-to-triangle, not point-to-vertex: the nearest vertex is up to half an edge away even on
the exact surface, a floor far above the errors being corrected; on Table 1's sphere with exact
normals the nearest-vertex RMS is ~20x the point-to-triangle RMS).

**Normals stay unit**: each one is rotated, ``n_i = R(ω_i) n_i^0`` (``sensitivity.rotate``),
by a rotation vector in its tangent plane, ``ω_i = θ_i1 e1_i + θ_i2 e2_i`` (``e1, e2`` a
tangent frame of the starting normal): ``θ (P,2)`` are the unknowns, two per normal, with
``|θ_i|`` the angle turned; no projection, no constraint.

**Nearest triangles.** The distance to the mesh is the minimum over its triangles; each target
considers only the ``CANDIDATES`` triangles whose centroids were nearest on the starting
surface (a k-d tree, once), so the minimum is taken inside the compiled loop with fixed shapes
and switches triangle as the surface moves. :attr:`CalibrationResult.fit_rms` is re-measured
exactly (libigl, every triangle) on the result, which checks that the candidates sufficed.

The optimiser is optimistix's L-BFGS (or BFGS), stepped by ``solver.step`` inside one
``jax.lax.scan`` compiled once per mesh size: each step is one evaluation of the loss and, when
the line search accepts, its gradient; every solve reuses the factorisations made once when
the map was built.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import partial

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from scipy.spatial import cKDTree

from .errors import OptionError
from .geometry import cross, dot, scale, tangent_basis
from .metrics import point_mesh_distance
from .network import CurveNetwork
from .model import Model, vertices_from_normals
from .options import check_choice
from .pipeline import NormalsToVertices, Surface
from .jacobians import normals_map, rotate
from .solvers import raised_as_solve_error

#: Optimisers by name: optimistix's minimisers (``rtol``, ``atol`` on the step and the loss).
OPTIMIZERS = {"lbfgs": optx.LBFGS, "bfgs": optx.BFGS}

#: Triangles each target point may be nearest to (see the module docstring).
CANDIDATES = 8
#: Stop when a step changes the unknowns (radians) and the loss (in units of the spacing
#: squared) by less than this, relative and absolute; otherwise ``steps`` is the budget.
TOL = 1e-9


@dataclass(frozen=True)
class CalibrationResult:
    """The result of :func:`calibrate_normals` (numpy arrays).

    ``normals (P,3)``: the calibrated unit input normals. ``history (s,)``: the loss ``E``
    (mean squared point-to-triangle distance, length units squared) of the accepted iterate
    after each of the ``s`` steps taken; ``history[0]`` is the starting loss. ``trajectory
    (s,P,3)``: the accepted normals after each step. ``surface``: the surface of ``normals``.
    ``fit_rms``: ``sqrt(E)`` at the result measured exactly over every triangle (libigl);
    ``seconds``: the time of the optimisation loop (compilation included on a first call).
    """

    normals: np.ndarray
    history: np.ndarray
    surface: Surface
    trajectory: np.ndarray
    fit_rms: float
    seconds: float

    @property
    def steps(self) -> int:
        return len(self.history)


def _features(p, a, b, c):
    """What the distance from ``p`` to triangle ``(a, b, c)`` (all ``(...,3)``, broadcast) is
    made of, each ``(...)``: whether ``p`` projects inside, the projection's barycentric
    ``beta, gamma`` and squared plane distance, and for each edge ``ab, ac, bc`` the pair
    ``(t, d2)``: the parameter of its point nearest to ``p`` and the squared distance to it. A
    zero-length edge counts as its first point (``t = 0``), a degenerate triangle as outside."""
    ab, ac, ap = b - a, c - a, p - a
    n = cross(ab, ac)
    nn = dot(n, n)
    beta = dot(cross(ap, ac), n) / nn
    gamma = dot(cross(ab, ap), n) / nn
    inside = (beta >= 0) & (gamma >= 0) & (beta + gamma <= 1)

    def along(q, e):  # the point of the segment q + [0,1] e nearest to p
        ee = dot(e, e)
        t = jnp.clip(dot(p - q, e) / jnp.where(ee > 0, ee, 1.0), 0.0, 1.0)
        d = p - q - scale(t, e)
        return t, dot(d, d)

    return inside, beta, gamma, dot(ap, n) ** 2 / nn, (along(a, ab), along(a, ac), along(b, c - b))


def point_triangle_squared_distance(p: jax.Array, a: jax.Array, b: jax.Array, c: jax.Array) -> jax.Array:
    """``d^2 (...)``: squared distance from points ``p (...,3)`` to triangles ``(a, b, c)``
    (each ``(...,3)``, broadcast).

    The plane distance where the projection of ``p`` falls inside the triangle, else the
    nearest of the three edges. Squared throughout: differentiable wherever the nearest
    feature is unique, with no square root at zero distance.
    """
    inside, _, _, plane, ((_, d_ab), (_, d_ac), (_, d_bc)) = _features(p, a, b, c)
    return jnp.where(inside, plane, jnp.minimum(jnp.minimum(d_ab, d_ac), d_bc))


def nearest_point_weights(p: jax.Array, a: jax.Array, b: jax.Array, c: jax.Array) -> jax.Array:
    """``w (...,3)``: barycentric weights of the point ``w_a a + w_b b + w_c c`` of triangle
    ``(a, b, c)`` nearest to ``p`` (all ``(...,3)``, broadcast): the projection where it falls
    inside, else the nearest point of the nearest edge (unique: the triangle is convex)."""
    inside, beta, gamma, _, ((t_ab, d_ab), (t_ac, d_ac), (t_bc, d_bc)) = _features(p, a, b, c)
    zero = jnp.zeros_like(t_ab)
    edge = jnp.where((d_ab <= jnp.minimum(d_ac, d_bc))[..., None], jnp.stack([1 - t_ab, t_ab, zero], -1),
                     jnp.where((d_ac <= d_bc)[..., None], jnp.stack([1 - t_ac, zero, t_ac], -1),
                               jnp.stack([zero, 1 - t_bc, t_bc], -1)))
    return jnp.where(inside[..., None], jnp.stack([1 - beta - gamma, beta, gamma], -1), edge)


def _combine(w, a, b, c):
    """``w_a a + w_b b + w_c c (...,3)`` for weights ``w (...,3)`` and points ``a, b, c (...,3)``."""
    return scale(w[..., 0], a) + scale(w[..., 1], b) + scale(w[..., 2], c)


def _corners(V, F, targets, faces):
    """``(p, a, b, c)``: ``targets (T,3)`` shaped to broadcast against the corners ``(T,...,3)``
    of the faces ``faces (T,...)`` of the mesh ``V (n,3)``, ``F (m,3)``."""
    X = V[F[faces]]  # (T,...,3,3)
    return (targets.reshape(targets.shape[:1] + (1,) * (faces.ndim - 1) + (3,)),
            X[..., 0, :], X[..., 1, :], X[..., 2, :])


@jax.custom_jvp
def fit_loss(V: jax.Array, F: jax.Array, targets: jax.Array, candidates: jax.Array) -> jax.Array:
    """``E``: the mean over ``targets (T,3)`` of the squared distance to the nearest of their
    ``candidates (T,K)`` faces of the mesh ``V (n,3)``, ``F (m,3)``.

    Its derivative (in ``V`` and ``targets``) is written out: with ``q = sum_i w_i v_i`` the
    nearest point of a target ``p``'s nearest face, ``d(d^2) = 2 (p - q) . (dp - sum_i w_i dv_i)``
    (the weights' own change moves ``q`` within the face, edge or vertex it lies on,
    orthogonally to ``p - q``). JAX's rules would carry zeros through all ``K`` candidates
    and every branch of the distance, then scatter them back into ``V``.
    """
    return jnp.mean(jnp.min(point_triangle_squared_distance(*_corners(V, F, targets, candidates)), -1))


@fit_loss.defjvp
def _fit_loss_jvp(primals, tangents):
    V, F, targets, candidates = primals
    dV, _, dtargets, _ = tangents
    p, a, b, c = _corners(V, F, targets, candidates)  # p (T,1,3), corners (T,K,3)
    d2 = point_triangle_squared_distance(p, a, b, c)  # (T,K)
    k = jnp.argmin(d2, -1)[:, None]
    a, b, c = (jnp.take_along_axis(x, k[..., None], 1)[:, 0] for x in (a, b, c))  # nearest (T,3)
    w = nearest_point_weights(targets, a, b, c)
    dX = dV[F[jnp.take_along_axis(candidates, k, 1)[:, 0]]]  # (T,3 corners,3)
    dq = _combine(w, dX[:, 0], dX[:, 1], dX[:, 2])
    r = targets - _combine(w, a, b, c)
    return jnp.mean(jnp.min(d2, -1)), 2.0 * jnp.mean(dot(r, dtargets - dq))


def nearest_faces(V: np.ndarray, F: np.ndarray, targets: np.ndarray, count: int = CANDIDATES) -> np.ndarray:
    """``(T,count)``: the faces of ``V (n,3)``, ``F (m,3)`` whose centroids are nearest to each
    of ``targets (T,3)``."""
    count = min(count, len(F))
    _, idx = cKDTree(np.asarray(V)[F].mean(1)).query(targets, k=count)
    return np.asarray(idx, np.int64).reshape(len(targets), count)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Fit:
    """The calibration problem as a pytree: the map's ``model``, the starting unit normals
    ``start (P,3)`` with their tangent frames ``e1, e2 (P,3)``, the ``targets (T,3)`` and
    their ``candidates (T,K)`` faces (module docstring)."""

    model: Model
    start: jax.Array
    e1: jax.Array
    e2: jax.Array
    targets: jax.Array
    candidates: jax.Array

    @classmethod
    def of(cls, fn: NormalsToVertices, start, targets) -> "Fit":
        """The problem of fitting ``fn``'s surface to ``targets (T,3)`` from the normals
        ``start (P,3)``; candidate faces from the surface of ``start``."""
        start = np.asarray(start, dtype=float)
        e1, e2 = tangent_basis(start)
        candidates = nearest_faces(np.asarray(fn(jnp.asarray(start))), np.asarray(fn.model.F), targets)
        return cls(fn.model, *map(jnp.asarray, (start, e1, e2, targets, candidates)))

    def normals(self, theta: jax.Array) -> jax.Array:
        """``(P,3)``: the starting normals rotated by the tangent rotation vectors
        ``θ_1 e1 + θ_2 e2``, ``theta (P,2)``; ``|θ_i|`` is the angle normal ``i`` turns."""
        return rotate(self.start, theta[:, :1] * self.e1 + theta[:, 1:] * self.e2)

    def loss(self, theta: jax.Array) -> jax.Array:
        """``E``: the mean squared distance from the targets to the surface of
        ``normals(theta)`` (over each target's candidate faces)."""
        V = vertices_from_normals(self.model, self.normals(theta))
        return fit_loss(V, self.model.F, self.targets, self.candidates)


#: Where the compiled loop's per-step reports go (:func:`_reporting`): a stack of
#: ``callback(step, loss)``. The loop calls one fixed function, so a new callback needs no
#: recompilation.
_LISTENERS: list = []


def _report_step(step, loss, done):
    if _LISTENERS and not bool(done):
        _LISTENERS[-1](int(step), float(loss))


class _reporting:
    """``with _reporting(callback, verbose, steps):`` the compiled loop's reports go to
    ``callback(step, loss)`` and, if ``verbose``, to a tqdm bar of ``steps`` steps."""

    def __init__(self, callback, verbose: bool, steps: int):
        self.callback, self.verbose, self.steps, self.bar = callback, verbose, steps, None

    def __call__(self, step, loss):
        if self.bar is not None:
            self.bar.update(step - self.bar.n)
            self.bar.set_postfix(loss=f"{loss:.4g}", refresh=False)
        if self.callback is not None:
            self.callback(step, loss)

    def __enter__(self):
        if self.verbose:
            self.bar = _progress_bar()(total=self.steps, desc="calibrate_normals", unit="step")
        _LISTENERS.append(self)
        return self

    def __exit__(self, *exc):
        _LISTENERS.remove(self)
        if self.bar is not None:
            self.bar.close()


def _progress_bar():
    """tqdm's bar, for ``verbose=True``: tqdm is an optional extra (``curvejax[experiments]``),
    which the rest of the package does not need."""
    try:
        from tqdm.auto import tqdm
    except ImportError as e:
        raise OptionError("verbose=True draws a tqdm progress bar, and tqdm is not installed: "
                          "pip install tqdm (or 'curvejax[experiments]'), or pass callback=f, "
                          "which gets every step's loss") from e
    return tqdm


@partial(jax.jit, static_argnames=("steps", "optimizer", "report"))
def _minimise(fit: Fit, scale, steps: int, optimizer: str, report: bool = False):
    """``(θ (steps,P,2), E (steps,), taken)``: ``steps`` optimiser steps on ``fit.loss / scale``
    from ``θ = 0``; after the solver stops, the remaining steps repeat its result. ``report``:
    each step taken calls the host with its number and loss (:func:`_report_step`)."""

    def objective(theta, _):
        return fit.loss(theta) / scale, None

    solver = OPTIMIZERS[optimizer](rtol=TOL, atol=TOL)
    y0 = jnp.zeros((fit.start.shape[0], 2), fit.start.dtype)
    tags = frozenset()
    f_struct = jax.ShapeDtypeStruct((), fit.start.dtype)
    state = solver.init(objective, y0, None, {}, f_struct, None, tags)
    # The scan carries the state's arrays; its static part (jaxprs of operators) stays fixed.
    dynamic, static = eqx.partition(state, eqx.is_array)

    def advance(y, dynamic):
        y, state, _ = solver.step(objective, y, None, {}, eqx.combine(static, dynamic), tags)
        return y, eqx.partition(state, eqx.is_array)[0]

    def body(carry, _):
        y, dynamic, done, taken = carry
        y, dynamic = jax.lax.cond(done, lambda y, d: (y, d), advance, y, dynamic)
        state = eqx.combine(static, dynamic)
        stop, result = solver.terminate(objective, y, None, {}, state, tags)
        stopped = done | stop | (result != optx.RESULTS.successful)
        taken = taken + jnp.where(done, 0, 1)
        if report:
            jax.debug.callback(_report_step, taken, state.f_info.f * scale, done, ordered=True)
        # f_info.f: the loss of the accepted iterate y (quasi-Newton solvers' state)
        return (y, dynamic, stopped, taken), (y, state.f_info.f)

    carry = (y0, dynamic, jnp.array(False), jnp.array(0))
    (_, _, _, taken), (thetas, losses) = jax.lax.scan(body, carry, length=steps)
    return thetas, losses * scale, taken


@raised_as_solve_error()
def calibrate_normals(net: CurveNetwork, target_points, spacing: float | None = None,
                      steps: int = 100, optimizer: str = "lbfgs", *, fn: NormalsToVertices | None = None,
                      verbose: bool = False, callback=None, **options) -> CalibrationResult:
    """Input normals whose surface best fits ``target_points (T,3)``, starting from ``net``'s.

    Minimises the mean squared point-to-triangle distance from the targets to the surface over
    unit input normals (module docstring) with ``steps`` steps of ``optimizer`` (``"lbfgs"`` or
    ``"bfgs"``); it stops earlier once a step changes nothing. ``spacing`` and ``options`` as
    for :func:`curvejax.surface`; ``fn`` (from :func:`curvejax.normals_to_vertices` on a
    network with the same points and curves) reuses its factorisations.

    Progress: ``verbose=True`` shows a tqdm bar with the loss (tqdm is the optional extra
    ``curvejax[experiments]``; without it, an OptionError before any work);
    ``callback(step, loss)`` is called after every step taken (``step`` from 1, ``loss`` the
    ``E`` of ``history[step - 1]``). Either makes the compiled loop call the host once a step.
    """
    check_choice("optimizer", optimizer, OPTIMIZERS)
    if not (isinstance(steps, (int, np.integer)) and steps >= 1):
        raise OptionError(f"steps must be a positive integer; got {steps!r}")
    if verbose:
        _progress_bar()  # a missing tqdm is said before any work
    targets = np.asarray(target_points, dtype=float)
    if targets.ndim != 2 or targets.shape[1] != 3 or len(targets) == 0 or not np.isfinite(targets).all():
        raise OptionError(f"target_points must be a finite, non-empty (T,3) array; got shape {targets.shape}")
    fn = normals_map(net, spacing, fn, options)
    fit = Fit.of(fn, net.normals, targets)
    # The loss in units of the spacing squared: dimensionless, so the tolerances and the
    # optimiser's first (unit) step mean the same at every scale.
    scale = fn.discretization.resampling.spacing ** 2
    t = time.perf_counter()
    report = bool(verbose) or callback is not None
    with _reporting(callback, bool(verbose), int(steps)):
        thetas, losses, taken = jax.block_until_ready(
            _minimise(fit, scale, int(steps), optimizer, report=report))
    seconds = time.perf_counter() - t
    taken = int(taken)
    trajectory = np.asarray(jax.vmap(fit.normals)(thetas[:taken]))
    surface = fn.surface(trajectory[-1])
    fit_rms = float(np.sqrt(np.mean(point_mesh_distance(targets, surface.vertices, surface.faces) ** 2)))
    return CalibrationResult(trajectory[-1], np.asarray(losses[:taken]), surface, trajectory,
                             fit_rms, seconds)
