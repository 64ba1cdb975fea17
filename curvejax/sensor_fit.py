"""The surface as a function of sensor data, and calibration of the sensors (downstream of the
pipeline: it differentiates the surface in the tangents and normals that ``sensors.py`` reads).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from scipy.spatial.transform import Rotation

from .calibrate import TOL, fit_loss, nearest_faces
from .curvature import mean_curvature_vectors_on, opposite_edges, targets_from_hvec
from .errors import OptionError
from .operators import laplacian_and_areas
from .sparse import SparseMap
from .network import CurveNetwork
from .model import Problem, propagated_normals
from .options import Options
from .pipeline import Surface, normals_to_vertices, surface
from .propagate import biharmonic_matrix, propagate
from .jacobians import rotate
from .sensors import SensorCurve, Sensors, TangentIntegration, integrate
from .solvers import min_quad_with_fixed, solver_of


class SensorsToVertices:
    """``fn(tangents (M,3), normals (M,3)) -> vertices (n,3)``: the surface of sensor data.

    Positions from :class:`TangentIntegration`, the network's normals from the sensors'
    (:meth:`Sensors.network_normals`), then the pipeline for a fixed discretisation of the
    reference network (that of the sensors' own tangents): the curve vertices are the
    resampling ``S @ X`` (``resample.py``, its spline parameters frozen), ``V*`` their
    biharmonic interpolant (Section 3.4), formula (1) takes its edges from that ``V*``, and the
    final solve (2)-(3) takes the curve vertices as constraints. What stays fixed is the metric: the
    cotangent weights and areas of the reference ``V*``, the mesh and the factorisations. At
    the reference data it equals the pipeline's surface; its derivative in the tangents is that
    of the surface with the metric held, the one an optimisation of sensor data can use without
    re-meshing. Hard constraints and ``energy="area"`` only (one factorisation serves ``N*`` and
    the final solve, whose right-hand side is then a solve of the same matrix). The surface is
    the paper's one-shot one (``refine=0``, whatever ``options`` say): a refinement round's
    metric moves with the surface, which this map holds fixed.

    Attributes: ``integration``, ``normals_map`` (the pipeline's
    :class:`~curvejax.pipeline.NormalsToVertices`), ``t0``, ``n0`` the measured data.
    """

    def __init__(self, sensors: Sensors, spacing: float | None = None, rule: str = "auto",
                 origin=(0.0, 0.0, 0.0), **options):
        checked = Options(**options)
        if checked.method != "ours" or checked.energy != "area" or checked.soft_weight is not None:
            raise OptionError("the surface as a function of sensor data needs method='ours', "
                              "energy='area' and hard constraints (soft_weight=None)")
        if rule == "auto":
            rule = integrate(sensors, "auto").rule
        self.integration = TangentIntegration(sensors, rule, origin, solver=checked.solver)
        self.sensors = sensors
        self.t0, self.n0 = jnp.asarray(sensors.tangents), jnp.asarray(sensors.normals)
        X0 = np.asarray(self.integration.positions(self.t0))
        net = sensors.network(X0)
        self.normals_map, _ = normals_to_vertices(net, spacing, **{**options, "refine": 0})
        disc = self.normals_map.discretization
        problem = Problem.of(disc)
        # V*'s interpolant (planar weights), as build_model made it; it is not in the model
        c = len(problem.X_c)
        L1, M1 = laplacian_and_areas(problem.corners, problem.F, problem.n, problem.pattern)
        self._interpolant = min_quad_with_fixed(biharmonic_matrix(L1, M1), c, solver_of(checked.solver),
                                                many_solves=True).interpolant()
        self._S = SparseMap.of(disc.resampling.S)

    def vertices(self, tangents, normals=None, ds=None) -> jax.Array:
        """``V (n,3)`` for sensor ``tangents (M,3)`` and ``normals (M,3)`` (default: the
        measured ones) and arc-length steps ``ds (E,)`` (default: the measured ones)."""
        model = self.normals_map.model
        normals = self.n0 if normals is None else normals
        X = self.integration.positions(tangents, ds)
        X_c = self._S @ X
        V_star = propagate(self._interpolant, X_c)
        N_star = propagated_normals(model, self.sensors.network_normals(jnp.asarray(normals)))
        E = opposite_edges(V_star, model.F, model.A_star)
        hvec = mean_curvature_vectors_on(E, N_star, model.F, N_star.shape[0])
        H = targets_from_hvec(hvec, N_star, model.curvature, model.rim)
        # hard constraints, area energy: V_U = A^-1 (-Q_UK X_c - G_U H) with A = Q_UU, and the
        # model's solve holds -Q_UK X_c0; the normals' interpolant is A^-1 (-Q_UK) itself
        V_U = model.energy.solution.apply(H) + model.normals.apply(X_c - model.X_c)
        return jnp.concatenate([X_c, V_U])

    __call__ = vertices


# -- calibration of the sensors -----------------------------------------------------------------


@dataclass(frozen=True)
class SensorCalibration:
    """The result of :func:`calibrate_sensors`.

    ``sensors``: the corrected :class:`~curvejax.sensors.Sensors`; ``rates (C,3)`` the fitted
    frame rotation rate of each curve (radians per unit arc length) and ``scales (C,)`` its
    arc-length factor; ``loss0``, ``loss`` the mean squared distance from the targets to the
    surface before and after (the frozen-metric map's, length units squared); ``steps`` the
    optimiser's steps; ``seconds`` its time (compilation included); ``network`` the corrected
    network and ``surface`` its surface from the full pipeline.
    """

    sensors: Sensors
    rates: np.ndarray
    scales: np.ndarray
    loss0: float
    loss: float
    steps: int
    seconds: float
    network: CurveNetwork
    surface: Surface


def _corrected(fit_data, y):
    """Tangents ``(M,3)``, normals ``(M,3)`` and arc-length steps ``(E,)`` corrected by the
    per-curve rates ``y[:, :3]`` and log-scales ``y[:, 3]`` (``y (C,4)``)."""
    T0, N0, s0, curve, ds0, edge_curve = fit_data
    omega = s0[:, None] * y[curve, :3]
    return rotate(T0, omega), rotate(N0, omega), ds0 * jnp.exp(y[edge_curve, 3])


def correct_sensors(sensors: Sensors, rates, scales) -> Sensors:
    """``sensors`` with each curve's frames turned by ``s r_c`` (``s`` the arc length from the
    curve's first sample, ``rates (C,3)``) and its arc lengths scaled by ``scales (C,)``."""
    out = []
    for c, r, k in zip(sensors.curves, np.asarray(rates), np.asarray(scales)):
        R = Rotation.from_rotvec((c.s - c.s[0])[:, None] * r)
        out.append(SensorCurve(c.s[0] + k * (c.s - c.s[0]), R.apply(c.tangents), R.apply(c.normals),
                               c.node_at, c.node_ids, c.boundary, c.closed, c.lines, c.line))
    return Sensors(tuple(out), sensors.source)


def calibrate_sensors(sensors: Sensors, target_points, spacing: float | None = None,
                      steps: int = 100, rule: str = "auto", origin=(0.0, 0.0, 0.0),
                      **options) -> SensorCalibration:
    """Sensor corrections whose surface best fits measured ``target_points (T,3)``: the sibling
    of :func:`~curvejax.calibrate.calibrate_normals` for raw sensor data.

    The unknowns are a sensor error model, four numbers per curve: a rotation rate ``r_c (3,)``
    (gyroscope drift; the frame at arc length ``s`` from the curve's start turns by ``s r_c``)
    and an arc-length factor ``exp(k_c)`` (odometer scale), so that a few targets determine
    them. The loss is the mean squared point-to-triangle distance from the targets to the
    surface of :class:`SensorsToVertices` (metric frozen at the measured data,
    ``calibrate.fit_loss``), minimised by optimistix's L-BFGS for at most ``steps`` steps. The
    targets are in the frame of the integration: the first point of the network at ``origin``,
    the sensors' own axes. ``spacing``, ``options`` as for :func:`curvejax.surface` (hard
    constraints, area energy).
    """
    targets = np.asarray(target_points, float)
    if targets.ndim != 2 or targets.shape[1] != 3 or len(targets) == 0 or not np.isfinite(targets).all():
        raise OptionError(f"target_points must be a finite, non-empty (T,3) array; got shape {targets.shape}")
    if not (isinstance(steps, (int, np.integer)) and steps >= 1):
        raise OptionError(f"steps must be a positive integer; got {steps!r}")
    fn = SensorsToVertices(sensors, spacing, rule, origin, **options)
    F = fn.normals_map.model.F
    V0 = np.asarray(fn(fn.t0, fn.n0))
    candidates = jnp.asarray(nearest_faces(V0, np.asarray(F), targets))
    T_ = jnp.asarray(targets)
    first = np.array([np.flatnonzero(sensors.curve == c)[0] for c in range(len(sensors.curves))])
    s0 = sensors.s - sensors.s[first[sensors.curve]]
    data = (fn.t0, fn.n0, jnp.asarray(s0), jnp.asarray(sensors.curve), jnp.asarray(sensors.ds),
            jnp.asarray(sensors.curve[sensors.edges[:, 0]]))
    scale = fn.normals_map.discretization.resampling.spacing ** 2

    def loss(y, _):
        T, N, ds = _corrected(data, y)
        return fit_loss(fn(T, N, ds), F, T_, candidates) / scale

    y0 = jnp.zeros((len(sensors.curves), 4))
    loss0 = float(loss(y0, None)) * scale
    t = time.perf_counter()
    sol = optx.minimise(loss, optx.LBFGS(rtol=TOL, atol=TOL), y0, max_steps=int(steps), throw=False)
    y = np.asarray(jax.block_until_ready(sol.value))
    seconds = time.perf_counter() - t
    fixed = correct_sensors(sensors, y[:, :3], np.exp(y[:, 3]))
    net = fixed.network(integrate(fixed, fn.integration.rule, origin).positions)
    loss1 = float(loss(jnp.asarray(y), None)) * scale
    return SensorCalibration(fixed, y[:, :3], np.exp(y[:, 3]), loss0, loss1, int(sol.stats["num_steps"]),
                             seconds, net, surface(net, spacing, **options))
