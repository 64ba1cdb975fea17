"""Normals for a network that has none: from the curves alone, then by optimising the surface.

**Initial normals** (:func:`initial_normals`, curves only). At each node the unit tangents of
the curves leaving it span (nearly) a plane: the node's normal is its normal, the right
singular vector of the smallest singular value of the stacked tangents. Along each segment
between two nodes the start node's normal is carried by a rotation-minimising frame (RMF,
Wang, Jüttler, Zheng and Liu 2008, "Computation of rotation minimizing frames", the double
reflection method, their Algorithm 1); it arrives at the end node at some angle to that node's
normal, measured about the end tangent, and that angle is spread linearly in arc length over
the segment. Signs are made consistent over the network by a maximum spanning tree of the
node graph, each segment weighted by how well its transported normal agrees with the far
node's (``|cos|``): the orientation step of Hoppe et al. 1992, on nodes. The surface does not
depend on a global flip of all normals, so none is chosen beyond "away from the centroid".

A node whose tangents are nearly collinear (the one node of a closed curve that meets no other)
spans no plane: its normal is the direction away from the component's centroid, orthogonal to
its tangent.

**Parametrisation.** The same construction is a JAX function of ``(u, c)`` (:class:`Frames`):
``u (K,2)`` rotates the ``K`` node normals in their tangent planes (``sensitivity.rotate``),
``c (G,B)`` adds to each of the ``G`` segments a twist ``sum_k c_k sin(k pi w)`` about the
tangent (``w`` the arc-length fraction, so the twist vanishes at the nodes). Every normal stays
unit, and off the nodes orthogonal to its curve's tangent. ``(u, c) = 0`` gives the initial
normals.

**Optimisation** (:func:`infer_normals`). Downstream of the pipeline, like ``calibrate.py``:
minimise a fairness objective of the surface ``V = normals_to_vertices(...)(normals(u, c))``
over ``(u, c)`` with optimistix's L-BFGS (``calibrate.OPTIMIZERS``), the objective divided by its
value at the start, plus ``prior`` times the mean of ``(u, c)^2``: fairness alone has minima
far from the true normals, which the prior keeps the steps away from. The parameters of the
boundary curves stay zero: a rim's normals change the fairness of the surface inside little,
and the optimiser would turn them freely. Objectives (:data:`OBJECTIVES`), each on the non-rim vertices, with the
cotangent Laplacian ``L`` and mixed-Voronoi areas ``A`` (``operators.py``) and
``hvec = -L V / A`` (``curvature.cotan_mean_curvature_vectors``):

- ``"residual"``: energy (2) at the solution, ``sum A* |(-L* V)/A* - H|^2`` with ``V*``'s
  metric and formula (1)'s target ``H`` from the same normals: how far the curves and the
  normals disagree;
- ``"mvc"``: variation of mean curvature (Moreton and Séquin 1992), ``sum_edges w_ij (H_i -
  H_j)^2`` with ``H = hvec . n``, on the output's own metric;
- ``"curvature"``: total squared mean curvature ``sum A |hvec|^2`` on the output's metric;
- ``"normals"``: ``sum A* |n(V) - N*|^2``, the output's vertex normals against the
  propagated ones: the surface should have the normals that made it.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from .calibrate import OPTIMIZERS, TOL
from .curvature import targets_from_normals
from .errors import OptionError
from .geometry import dot, tangent_basis, vertex_normals_jax
from .network import CurveNetwork
from .operators import cotangents, voronoi_areas
from .model import Model, propagated_normals, vertices_from_normals
from .options import check_choice
from .pipeline import NormalsToVertices
from .jacobians import normals_map, rotate

#: The objectives :func:`infer_normals` can minimise (module docstring).
OBJECTIVES = ("residual", "mvc", "curvature", "normals")
#: L-BFGS steps of :func:`infer_normals` (and of ``curvejax surface --normals infer``).
INFER_STEPS = 40
#: Default weight of the prior that keeps the parameters near zero (:func:`infer_normals`).
PRIOR = 10.0
#: Sine modes of each segment's twist.
TWIST_MODES = 3
#: Below this ratio of the second to the largest singular value, a node's tangents span no plane.
COLLINEAR = 0.1


# -- curves alone ------------------------------------------------------------------------------


def rotation_minimising_frames(X: np.ndarray, T: np.ndarray, r0: np.ndarray) -> np.ndarray:
    """``R (m,3)``: the reference vectors of the rotation-minimising frame along the polyline
    ``X (m,3)`` with unit tangents ``T (m,3)``, starting from ``r0 (3,)`` (orthogonal to
    ``T[0]``): Wang et al. 2008's double reflection (Algorithm 1). Each step reflects the frame
    in the bisector plane of the chord ``x_{i+1} - x_i``, then in the plane that takes the
    reflected tangent onto ``t_{i+1}``; the result is orthogonal to ``t_{i+1}``, with error
    ``O(h^4)`` per unit length in the rotation angle (their Section 4)."""
    R = np.empty_like(np.asarray(X, float))
    r = np.asarray(r0, float)
    R[0] = r
    for i in range(len(X) - 1):
        v1 = X[i + 1] - X[i]
        c1 = v1 @ v1
        rL = r - (2 / c1) * (v1 @ r) * v1
        tL = T[i] - (2 / c1) * (v1 @ T[i]) * v1
        v2 = T[i + 1] - tL
        c2 = v2 @ v2
        r = rL - (2 / c2) * (v2 @ rL) * v2 if c2 > 1e-300 else rL
        R[i + 1] = r
    return R


def _skeleton(net) -> CurveNetwork:
    """``net`` (anything with ``points`` and ``curves``) as a validated network, for its nodes
    and errors; its normals are placeholders."""
    if isinstance(net, CurveNetwork):
        return net
    P = np.asarray(net.points, float)
    return CurveNetwork(P, np.tile([0.0, 0.0, 1.0], (len(P), 1)), net.curves,
                        getattr(net, "source", None), getattr(net, "lines", None))


def _segments(net: CurveNetwork) -> list[np.ndarray]:
    """``(segments, boundary)``: the curves cut at the nodes, point indices from a node to the
    next (closed curves rotated to start at a node), and whether each is on a boundary curve."""
    is_node = np.zeros(len(net.points), bool)
    is_node[net.nodes] = True
    out, boundary = [], []
    for c in net.curves:
        idx = c.indices
        if c.closed:
            body = idx[:-1]
            k = int(np.flatnonzero(is_node[body])[0])
            idx = np.r_[body[k:], body[:k], body[k]]
        cuts = np.flatnonzero(is_node[idx])
        out += [idx[a:b + 1] for a, b in zip(cuts[:-1], cuts[1:])]
        boundary += [c.boundary] * (len(cuts) - 1)
    return out, np.array(boundary, bool)


def _tangents(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(T (m,3), s (m,))``: unit tangents along the polyline ``X (m,3)`` from an interpolating
    spline in chord length (cubic where there are four points or more), and arc length."""
    from scipy.interpolate import make_interp_spline

    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(X, axis=0), axis=1))]
    D = make_interp_spline(s, X, k=min(3, len(X) - 1)).derivative()(s)
    return D / np.linalg.norm(D, axis=1, keepdims=True), s


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Frames:
    """The normals as a function of ``(u (K,2), c (G,B))`` (module docstring), as a pytree.

    ``nodes (K,)`` point indices with oriented initial normals ``n0 (K,3)`` and tangent frames
    ``e1, e2 (K,3)``; ``inner (I,)`` the other points, each on segment ``seg (I,)`` at
    arc-length fraction ``w (I,)`` with RMF vectors ``r, b (I,3)`` (``b = t x r``) and a fixed
    offset ``phi0 (I,)`` to its angle (zero for the initial normals; what a given start adds);
    ``free_node (K,)``, ``free_seg (G,)``: 1 where the parameters act, 0 on boundary curves
    (a rim's normals barely change the fairness of the surface inside, so they stay put);
    per segment its end nodes ``ka, kb (G,)`` (into ``nodes``) and the RMF frames ``(ra, ba)``
    at its start and ``(rb, bb)`` at its end, each ``(G,3)``. ``P``: the number of points.
    """

    nodes: jax.Array
    n0: jax.Array
    e1: jax.Array
    e2: jax.Array
    inner: jax.Array
    seg: jax.Array
    w: jax.Array
    r: jax.Array
    b: jax.Array
    ka: jax.Array
    kb: jax.Array
    ra: jax.Array
    ba: jax.Array
    rb: jax.Array
    bb: jax.Array
    phi0: jax.Array
    free_node: jax.Array
    free_seg: jax.Array
    P: int = field(metadata=dict(static=True))
    modes: int = field(default=TWIST_MODES, metadata=dict(static=True))

    def zeros(self):
        """``(u, c) = 0``: the initial normals."""
        return (jnp.zeros((self.nodes.shape[0], 2)), jnp.zeros((self.ka.shape[0], self.modes)))

    def normals(self, params) -> jax.Array:
        """``(P,3)`` unit normals of the parameters ``(u (K,2), c (G,B))``."""
        u, c = params
        u, c = u * self.free_node[:, None], c * self.free_seg[:, None]
        nn = rotate(self.n0, u[:, :1] * self.e1 + u[:, 1:] * self.e2)
        alpha_a = jnp.arctan2(dot(nn[self.ka], self.ba), dot(nn[self.ka], self.ra))
        alpha_b = jnp.arctan2(dot(nn[self.kb], self.bb), dot(nn[self.kb], self.rb))
        d = alpha_b - alpha_a
        turn = jnp.arctan2(jnp.sin(d), jnp.cos(d))  # the smaller way round
        k = jnp.arange(1, self.modes + 1)
        twist = jnp.sum(c[self.seg] * jnp.sin(jnp.pi * self.w[:, None] * k), -1)
        phi = alpha_a[self.seg] + self.w * turn[self.seg] + twist + self.phi0
        inner = jnp.cos(phi)[:, None] * self.r + jnp.sin(phi)[:, None] * self.b
        N = jnp.zeros((self.P, 3), nn.dtype).at[self.nodes].set(nn)
        return N.at[self.inner].set(inner)


def frames(net, start=None) -> Frames:
    """The :class:`Frames` of a network's points and curves (its normals, if any, unused).

    ``start (P,3)``: normals the parameters ``0`` should give instead of the initial ones
    (their nodes' as they are, the others' projected orthogonally to their tangents)."""
    net = _skeleton(net)
    X = net.points
    nodes = np.asarray(net.nodes)
    slot = np.full(len(X), -1)
    slot[nodes] = np.arange(len(nodes))
    segs, on_boundary = _segments(net)
    tans = [_tangents(X[s]) for s in segs]
    # node normals: the plane of the tangents leaving each node
    leaving = [[] for _ in nodes]
    for s, (T, _) in zip(segs, tans):
        leaving[slot[s[0]]].append(T[0])
        leaving[slot[s[-1]]].append(-T[-1])
    comp = _components(len(X), segs)
    centre = np.array([X[comp == k].mean(0) for k in range(comp.max() + 1)])
    n0 = np.empty((len(nodes), 3))
    for k, T in enumerate(leaving):
        _, sv, Vt = np.linalg.svd(np.asarray(T))
        out = X[nodes[k]] - centre[comp[nodes[k]]]
        if len(sv) < 2 or sv[1] < COLLINEAR * sv[0]:
            t = Vt[0]
            n = out - (out @ t) * t
            n0[k] = n / np.linalg.norm(n) if np.linalg.norm(n) > 1e-12 else Vt[-1]
        else:
            n0[k] = Vt[-1]
    # RMFs from each segment's start node, and the agreement with its end node's normal
    ra, rb, inner = [], [], []
    for g, (s, (T, arc)) in enumerate(zip(segs, tans)):
        r0 = n0[slot[s[0]]] - (n0[slot[s[0]]] @ T[0]) * T[0]
        if np.linalg.norm(r0) < 1e-9:  # a node normal along the tangent: any normal direction
            r0 = tangent_basis(T[0][None])[0][0]
        R = rotation_minimising_frames(X[s], T, r0 / np.linalg.norm(r0))
        R /= np.linalg.norm(R, axis=1, keepdims=True)
        ra.append((R[0], np.cross(T[0], R[0])))
        rb.append((R[-1], np.cross(T[-1], R[-1])))
        for j in range(1, len(s) - 1):
            inner.append((s[j], g, arc[j] / arc[-1], R[j], np.cross(T[j], R[j])))
    ka = np.array([slot[s[0]] for s in segs])
    kb = np.array([slot[s[-1]] for s in segs])
    agree = np.array([rb[g][0] @ n0[kb[g]] for g in range(len(segs))])
    n0 = n0 * _orientation(len(nodes), ka, kb, agree)[:, None]
    for k in range(comp.max() + 1):  # away from the centroid, per component
        on = comp[nodes] == k
        if np.sum(n0[on] * (X[nodes[on]] - centre[k])) < 0:
            n0[on] = -n0[on]
    if start is not None:
        start = np.asarray(start, float)
        n0 = start[nodes] / np.linalg.norm(start[nodes], axis=1, keepdims=True)
    # the RMF vectors stay those transported from the unflipped start normal: a flipped node
    # then has alpha_a = pi, which turns its segments' normals with it
    e1, e2 = tangent_basis(n0)
    if inner:
        idx, seg, w, r, b = (np.array(a) for a in zip(*inner))
    else:
        idx, seg, w = np.zeros(0, int), np.zeros(0, int), np.zeros(0)
        r, b = np.zeros((0, 3)), np.zeros((0, 3))
    as_j = partial(jnp.asarray, dtype=jnp.float64)
    phi0 = np.zeros(len(idx))
    free_node = np.ones(len(nodes), bool)
    free_node[ka[on_boundary]] = free_node[kb[on_boundary]] = False
    fr = Frames(jnp.asarray(nodes), as_j(n0), as_j(e1), as_j(e2), jnp.asarray(idx, jnp.int64),
                jnp.asarray(seg, jnp.int64), as_j(w), as_j(r.reshape(-1, 3)), as_j(b.reshape(-1, 3)),
                jnp.asarray(ka), jnp.asarray(kb),
                *(as_j(np.array([f[i] for f in ends])) for ends in (ra, rb) for i in (0, 1)),
                as_j(phi0), as_j(free_node), as_j(~on_boundary), P=len(X))
    if start is None or not len(idx):
        return fr
    # the offsets that turn the zero parameters' normals onto the start's, about the tangents
    base = np.asarray(fr.normals(fr.zeros()))[idx]
    target = start[idx]
    r, b = np.asarray(fr.r), np.asarray(fr.b)
    phi0 = (np.arctan2(np.sum(target * b, 1), np.sum(target * r, 1))
            - np.arctan2(np.sum(base * b, 1), np.sum(base * r, 1)))
    return dataclasses.replace(fr, phi0=as_j(phi0))


def _components(P: int, segs) -> np.ndarray:
    """``(P,)``: the connected component of each point."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    a = np.concatenate([s[:-1] for s in segs])
    b = np.concatenate([s[1:] for s in segs])
    return connected_components(sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(P, P)), directed=False)[1]


def _orientation(K: int, ka, kb, agree) -> np.ndarray:
    """``(K,)`` signs ``±1`` for the node normals: over a maximum spanning tree of the node graph
    weighted by ``|agree|`` (segments between the same nodes summed), each node takes the sign
    that makes its tree edge agree."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree

    keep = ka != kb
    A = sp.coo_matrix((agree[keep], (ka[keep], kb[keep])), shape=(K, K)).tocsr()
    A = (A + A.T).tocoo()
    # minimum_spanning_tree drops zero weights: 2 - |a| > 0 for |a| <= 1 per segment pair
    W = sp.coo_matrix((2.0 * len(ka) - np.abs(A.data), (A.row, A.col)), shape=(K, K))
    tree = minimum_spanning_tree(W.tocsr())
    tree = (tree + tree.T).tocsr()
    sign = np.zeros(K)
    S = A.tocsr()
    for root in range(K):
        if sign[root]:
            continue
        order, parent = breadth_first_order(tree, root, directed=False)
        sign[root] = 1.0
        for v in order[1:]:
            sign[v] = sign[parent[v]] * (1.0 if S[parent[v], v] >= 0 else -1.0)
    return sign


def initial_normals(net) -> np.ndarray:
    """``(P,3)``: unit normals from a network's points and curves alone (module docstring)."""
    fr = frames(net)
    return np.asarray(fr.normals(fr.zeros()))


# -- by optimisation ---------------------------------------------------------------------------


def _laplacian_times(V: jax.Array, F: jax.Array, X: jax.Array) -> jax.Array:
    """``L X (n,k)``: the cotangent Laplacian of the mesh ``V (n,3), F (m,3)`` applied to ``X
    (n,k)``, ``(L X)_i = sum_j w_ij (x_j - x_i)``, ``w_ij`` half the cotangent sum
    (``operators.cotangents``), from the faces without assembling ``L``."""
    w = 0.5 * cotangents(V[F])  # (m,3), weight of the edge opposite each corner
    i, j = F[:, [1, 2, 0]], F[:, [2, 0, 1]]
    d = w[..., None] * (X[j] - X[i])  # (m,3,k)
    return jnp.zeros_like(X).at[i].add(d).at[j].add(-d)



def objective_value(objective: str, model: Model, normals: jax.Array) -> jax.Array:
    """The fairness ``objective`` (module docstring; one of :data:`OBJECTIVES`) of the surface
    of the input normals ``normals (P,3)`` under ``model``; a scalar."""
    check_choice("objective", objective, OBJECTIVES)
    V = vertices_from_normals(model, normals)
    F = model.F
    n = V.shape[0]
    keep = (~model.rim).astype(V.dtype)
    if objective in ("residual", "normals"):
        N_star = propagated_normals(model, normals)
        if objective == "normals":
            d = vertex_normals_jax(V, F) - N_star
            return jnp.sum(keep * model.A_star * jnp.sum(d * d, -1))
        H = targets_from_normals(model.E_star, N_star, F, model.rim, model.curvature)
        r = -_laplacian_times(model.V_star, F, V) / model.A_star[:, None] - H
        return jnp.sum(keep * model.A_star * jnp.sum(r * r, -1))
    A = voronoi_areas(V[F], F, n)
    hvec = -_laplacian_times(V, F, V) / A[:, None]
    if objective == "curvature":
        return jnp.sum(keep * A * jnp.sum(hvec * hvec, -1))
    # "mvc"
    h = jnp.sum(hvec * vertex_normals_jax(V, F), -1)
    w = 0.5 * cotangents(V[F])
    i, j = F[:, [1, 2, 0]], F[:, [2, 0, 1]]
    return jnp.sum(w * keep[i] * keep[j] * (h[i] - h[j]) ** 2)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Inference:
    """The problem as a pytree: the surface map's ``model``, the normals' :class:`Frames`."""

    model: Model
    frames: Frames

    def loss(self, params, objective: str) -> jax.Array:
        return objective_value(objective, self.model, self.frames.normals(params))


@partial(jax.jit, static_argnames=("objective",))
def _loss(problem: Inference, params, objective: str):
    return problem.loss(params, objective)


@partial(jax.jit, static_argnames=("objective", "steps", "optimizer"))
def _minimise(problem: Inference, scale, prior, objective: str, steps: int, optimizer: str):
    """``(params, loss, steps taken)``: at most ``steps`` optimiser steps on the loss over
    ``scale`` plus ``prior`` times the mean squared parameter, from zero."""
    solver = OPTIMIZERS[optimizer](rtol=TOL, atol=TOL)

    def total(p, _):
        size = sum(x.size for x in p)
        return problem.loss(p, objective) / scale + prior * sum(jnp.sum(x * x) for x in p) / size

    sol = optx.minimise(total, solver,
                        problem.frames.zeros(), max_steps=steps, throw=False)
    return sol.value, problem.loss(sol.value, objective), sol.stats["num_steps"]


@dataclass(frozen=True)
class InferenceResult:
    """The result of :func:`infer_normals` (numpy arrays): ``normals (P,3)`` after the
    optimisation, ``initial (P,3)`` from the curves alone, the ``objective`` and its value
    before (``loss0``) and after (``loss``), the optimiser's ``steps`` and the ``seconds`` of
    the optimisation (compilation included), and ``network``: the input with ``normals``."""

    normals: np.ndarray
    initial: np.ndarray
    objective: str
    loss0: float
    loss: float
    steps: int
    seconds: float
    network: CurveNetwork

    def describe(self) -> str:
        """One line: how the normals were inferred."""
        if self.steps == 0:
            return "normals inferred from the curves alone (node planes, rotation-minimising frames)"
        return (f"normals inferred: node planes and rotation-minimising frames, then {self.steps} "
                f"L-BFGS steps on the {self.objective} objective ({self.loss0:.3g} -> {self.loss:.3g}, "
                f"{self.seconds:.1f} s)")


def infer_normals(net, objective: str = "normals", steps: int = INFER_STEPS, spacing: float | None = None,
                  optimizer: str = "lbfgs", *, start=None, prior: float = PRIOR,
                  fn: NormalsToVertices | None = None, **options) -> InferenceResult:
    """Normals for the points and curves of ``net`` (a :class:`CurveNetwork`, whose normals
    are ignored, or :class:`curvejax.polylines.Polylines`): the initial normals (module
    docstring), then ``steps`` steps of ``optimizer`` minimising ``objective`` of the surface
    (``steps=0``: the initial normals alone). ``start (P,3)``: start from these normals instead
    (``frames``). ``prior``: the weight of ``mean((u, c)^2)`` added to the objective (over its
    starting value), which keeps the normals near the start. ``spacing`` and ``options`` as for
    :func:`curvejax.surface`; ``fn`` reuses a map built on the same points and curves."""
    check_choice("objective", objective, OBJECTIVES)
    check_choice("optimizer", optimizer, OPTIMIZERS)
    if not (isinstance(steps, (int, np.integer)) and steps >= 0):
        raise OptionError(f"steps must be a non-negative integer; got {steps!r}")
    fr = frames(net, start)
    N0 = np.asarray(fr.normals(fr.zeros()))
    skeleton = _skeleton(net)
    start = skeleton.with_normals(N0)
    if steps == 0:
        return InferenceResult(N0, N0, objective, float("nan"), float("nan"), 0, 0.0, start)
    fn = normals_map(start, spacing, fn, options)
    problem = Inference(fn.model, fr)
    t = time.perf_counter()
    loss0 = float(_loss(problem, fr.zeros(), objective))
    params, loss, taken = jax.block_until_ready(
        _minimise(problem, jnp.asarray(loss0), jnp.asarray(float(prior)), objective, int(steps), optimizer))
    N = np.asarray(fr.normals(params))
    return InferenceResult(N, N0, objective, loss0, float(loss), int(taken),
                           time.perf_counter() - t, start.with_normals(N))
