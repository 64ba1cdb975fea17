"""Sensor data to a curve network: ``.rawnet`` and positions from tangents (upstream of
resampling; DESIGN.md, "Real input").

Sensors such as the Morphorider of the paper's Figure 2 (Section 1) measure, along each curve,
the arc length ``s``, the unit tangent ``t`` and the surface normal ``n`` at every sample, not
positions. ``.rawnet`` (``net-format.md``) holds these per curve, with the samples where the
curve meets others (the nodes) and the nodes' global ids.

**Points.** The network's points are the distinct node ids first (sorted), then the samples of
each curve that are not nodes, in file order: for ``lilium.rawnet`` this is exactly the point
order of ``lilium.net``. A node's normal is the normalised mean of the normals that its curves
measured there.

**Chords.** Consecutive samples ``i, j`` of a curve, ``ds = s_j - s_i`` apart, are joined by a
chord ``d_ij`` estimated from their tangents (``rule``):

- ``"arc"``: ``d = ds (t_i + t_j) / 2 * tan(a) / a`` with ``a`` half the angle between ``t_i``
  and ``t_j``: the chord of the circular arc of length ``ds`` that leaves along ``t_i`` and
  arrives along ``t_j``, exact on circles (great circles of a sphere) for point tangents;
- ``"forward"``: ``d = ds t_i``: the tangent stands for the step after its sample (the
  tangents of ``lilium.rawnet`` are its chords' directions to 1e-4);
- ``"auto"``: the one of the two whose loops close best (smallest total squared misclosure
  over the cycle basis below, each cycle over its length); ``"arc"`` when the network has no loop.

**Positions.** All curves are integrated at once: the positions ``X (P,3)`` minimise

    sum over chords  |x_j - x_i - d_ij|^2 / ds_ij ,

the discretisation of ``int |x'(s) - t(s)|^2 ds`` (and the maximum-likelihood estimate when
the tangent errors integrate to a random walk, whose variance grows with ``ds``). A curve on
its own would be integrated exactly and drift; the nodes that several curves share tie them,
and the misclosure of every loop is spread along it in proportion to arc length. The matrix
``B^T W B`` (a weighted graph Laplacian) depends on the arc lengths only, never on the
tangents: it is factorised once (``solvers``) and the positions are a linear map of the chords,
so :class:`TangentIntegration` is a differentiable JAX map of the tangents. The translation
(which tangents do not see) is fixed by putting the first point of each connected component at
``origin``.

**Loop closure.** Between two nodes a curve's chords add up to a segment's displacement; around
a cycle of segments they should add up to zero. :attr:`Integration.closure` gives, for each
cycle of a minimum cycle basis of the segment graph (by arc length), that sum: the
misclosure, the measure of how inconsistent the sensors are.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .errors import FormatError, NetworkError, OptionError
from .geometry import dot, normalize
from .io import _block, _counts, _numbers, _read_rows, _show
from .network import NORMAL_LENGTH_WARN, Curve, CurveNetwork, SourceLines
from .solvers import CG, Direct, solver_of

RULES = ("auto", "arc", "forward")
#: degrees between the normals that two samples measure at one node above which a warning says
#: so (their mean is the node's normal; beyond 90 degrees they are refused).
NODE_NORMALS_WARN = 30.0
#: the least angle, in degrees, between a sample's normal and its tangent: a surface normal is
#: perpendicular to the curve, and one closer to the tangent than this is refused.
MIN_NORMAL_TANGENT_ANGLE = 45.0
#: below this squared tangent of the half angle, ``tan(a)/a`` takes its Taylor series.
_SMALL_SQ = 1e-8


# -- the sensor data -------------------------------------------------------------------------


@dataclass(frozen=True)
class SensorCurve:
    """One curve's samples: arc length ``s (m,)``, tangents ``tangents (m,3)``, normals
    ``normals (m,3)``; ``node_at (k,)`` the 0-based samples that are nodes and ``node_ids
    (k,)`` their global ids; ``lines (m,)`` the 1-based file line of each sample (or None) and
    ``line`` that of the curve's first line."""

    s: np.ndarray
    tangents: np.ndarray
    normals: np.ndarray
    node_at: np.ndarray
    node_ids: np.ndarray
    boundary: bool = False
    closed: bool = False
    lines: np.ndarray | None = field(default=None, repr=False)
    line: int | None = None

    def __post_init__(self):
        put = object.__setattr__
        for name in ("s", "tangents", "normals"):
            put(self, name, np.asarray(getattr(self, name), np.float64))
        for name in ("node_at", "node_ids"):
            put(self, name, np.asarray(getattr(self, name), np.int64).reshape(-1))
        put(self, "boundary", bool(self.boundary))
        put(self, "closed", bool(self.closed))


@dataclass(frozen=True, eq=False)
class Sensors:
    """Sensor curves, checked on construction, with the network's point numbering.

    Stacked over the curves in order (``M`` samples in all): ``s (M,)``, ``tangents (M,3)``,
    ``normals (M,3)``, ``point (M,)`` the network point of each sample, ``curve (M,)`` its
    curve; ``edges (E,2)`` the consecutive sample pairs (indices into the ``M`` samples) and
    ``ds (E,)`` their arc-length steps. ``n_points`` the network's ``P``.
    """

    curves: tuple[SensorCurve, ...]
    source: str | None = None

    def __post_init__(self):
        if not self.curves:
            raise self._error("the network has no curves; give at least one")
        ids = np.unique(np.concatenate([c.node_ids for c in self.curves]))
        point_of_id = {int(i): k for k, i in enumerate(ids)}
        points, edges, curve_of, count, start = [], [], [], len(ids), 0
        for ci, c in enumerate(self.curves):
            self._check_curve(ci, c)
            m = len(c.s)
            p = np.full(m, -1, np.int64)
            p[c.node_at] = [point_of_id[int(i)] for i in c.node_ids]
            free = np.flatnonzero(p < 0)
            p[free] = count + np.arange(len(free))
            count += len(free)
            points.append(p)
            curve_of.append(np.full(m, ci))
            edges.append(start + np.stack([np.arange(m - 1), np.arange(1, m)], 1))
            start += m
        put = object.__setattr__
        put(self, "point", np.concatenate(points))
        put(self, "curve", np.concatenate(curve_of))
        put(self, "edges", np.concatenate(edges))
        put(self, "n_points", count)
        for name in ("s", "tangents", "normals"):
            put(self, name, np.concatenate([getattr(c, name) for c in self.curves]))
        put(self, "ds", self.s[self.edges[:, 1]] - self.s[self.edges[:, 0]])
        self._check_node_normals()

    def _check_node_normals(self):
        """The samples that measure one node agree on its side of the surface: readings more
        than 90 degrees apart are refused (their mean would not be a normal), more than
        :data:`NODE_NORMALS_WARN` degrees apart warned of (their mean is taken)."""
        N = self.normals / np.linalg.norm(self.normals, axis=1, keepdims=True)
        order = np.argsort(self.point, kind="stable")
        starts = np.flatnonzero(np.diff(self.point[order], prepend=-1))
        first = self.curve_starts

        def sample(j):
            ci = int(self.curve[j])
            c = self.curves[ci]
            return f"curve {ci}, sample {j - first[ci] + 1}", (None if c.lines is None else int(c.lines[j - first[ci]]))

        ends = np.r_[starts[1:], len(order)]
        shared = np.flatnonzero(ends - starts >= 2)  # the points that several samples measure
        worst = (0.0, None)
        for a, b in zip(starts[shared], ends[shared]):
            k = order[a:b]
            cos = N[k] @ N[k].T
            i, j = np.unravel_index(np.argmin(cos), cos.shape)
            angle = float(np.degrees(np.arccos(np.clip(cos[i, j], -1.0, 1.0))))
            if cos[i, j] < 0:
                (wi, li), (wj, lj) = sample(k[i]), sample(k[j])
                raise self._error(
                    f"{wi} and {wj} measure one node with normals {angle:.0f} degrees apart, on "
                    f"opposite sides of the surface{f' (line {lj})' if lj else ''}; flip the wrong one",
                    li)
            if angle > worst[0]:
                worst = (angle, k[[i, j]])
        if worst[0] > NODE_NORMALS_WARN:
            (wi, li), (wj, _) = sample(worst[1][0]), sample(worst[1][1])
            warnings.warn(f"{self.source + ': ' if self.source else ''}{wi}"
                          f"{f' (line {li})' if li else ''} and {wj} measure one node with normals "
                          f"{worst[0]:.0f} degrees apart; their mean is taken", stacklevel=3)

    @property
    def curve_starts(self) -> np.ndarray:
        """``(C+1,)``: the index of each curve's first sample among the ``M``, then ``M``."""
        return np.cumsum([0] + [len(c.s) for c in self.curves])

    def _error(self, message, line=None):
        return NetworkError(message, self.source, line if self.source else None)

    def _check_curve(self, ci, c: SensorCurve):
        m = len(c.s)
        where = lambda k: None if c.lines is None else int(c.lines[k])  # noqa: E731
        if c.tangents.shape != (m, 3) or c.normals.shape != (m, 3):
            raise self._error(f"curve {ci}: give one tangent and one normal (3 numbers each) per "
                              "arc length", c.line)
        if m < 2:
            raise self._error(f"curve {ci} has {m} sample(s); a curve needs at least two. Add "
                              "samples or remove it", c.line)
        for what, X in (("arc length", c.s[:, None]), ("tangent", c.tangents), ("normal", c.normals)):
            bad = np.flatnonzero(~np.isfinite(X).all(1))
            if bad.size:
                raise self._error(f"curve {ci}, sample {bad[0] + 1}: the {what} is not finite; "
                                  "repair or remove the sample", where(bad[0]))
        lengths = {"tangent": np.linalg.norm(c.tangents, axis=1),
                   "normal": np.linalg.norm(c.normals, axis=1)}
        for what, length in lengths.items():  # every zero is an error before any warning
            bad = np.flatnonzero(length < 1e-12)
            if bad.size:
                raise self._error(f"curve {ci}, sample {bad[0] + 1}: the {what} is zero; every "
                                  f"sample needs a unit {what}", where(bad[0]))
        for what, length in lengths.items():
            off = np.abs(length - 1.0)
            if off.max() > NORMAL_LENGTH_WARN:
                k = int(off.argmax())
                warnings.warn(f"{self.source + ': ' if self.source else ''}curve {ci}: {what}s are "
                              f"not unit (sample {k + 1} has length {length[k]:.6g}); "
                              "normalising them", stacklevel=4)
        cos = np.abs(np.einsum("ij,ij->i", c.tangents, c.normals)) / (lengths["tangent"] * lengths["normal"])
        bad = np.flatnonzero(cos > np.cos(np.radians(MIN_NORMAL_TANGENT_ANGLE)))
        if bad.size:
            k = int(bad[0])
            raise self._error(
                f"curve {ci}, sample {k + 1}: the normal is {np.degrees(np.arccos(min(cos[k], 1.0))):.0f} "
                f"degrees from the tangent; a surface normal is perpendicular to the curve "
                f"(within {90 - MIN_NORMAL_TANGENT_ANGLE:.0f} degrees here). Fix the normal or the tangent",
                where(k))
        step = np.diff(c.s)
        bad = np.flatnonzero(step <= 0)
        if bad.size:
            k = int(bad[0])
            raise self._error(
                f"curve {ci}: the arc length does not increase from sample {k + 1} to {k + 2} "
                f"(s = {c.s[k]:.9g}, then {c.s[k + 1]:.9g}); arc lengths must grow along the "
                "curve: remove the repeated sample or fix its arc length", where(k + 1))
        turn = np.einsum("ij,ij->i", c.tangents[:-1], c.tangents[1:])
        bad = np.flatnonzero(turn <= 0)
        if bad.size:
            k = int(bad[0])
            raise self._error(
                f"curve {ci}: the tangent turns by 90 degrees or more from sample {k + 1} to "
                f"{k + 2}; no chord can be integrated across that: the samples are too far apart "
                "or a tangent is reversed. Sample more densely or fix the tangent", where(k + 1))
        at = np.asarray(c.node_at)
        if len(at) != len(c.node_ids):
            raise self._error(f"curve {ci}: {len(at)} node positions but {len(c.node_ids)} node "
                              "ids; give one id per node", c.line)
        if at.size and (at.min() < 0 or at.max() >= m):
            k = at.max() if at.max() >= m else at.min()
            raise self._error(f"curve {ci}: a node is at sample {k + 1}, outside the curve's "
                              f"samples 1..{m}; fix the node positions", c.line)
        if at.size and (np.diff(at) <= 0).any():
            raise self._error(f"curve {ci}: the node positions must increase along the curve; "
                              "fix their order", c.line)
        if c.closed and not (at.size >= 2 and at[0] == 0 and at[-1] == m - 1
                             and c.node_ids[0] == c.node_ids[-1]):
            raise self._error(
                f"curve {ci} is closed: its first and last samples must both be the same node "
                "(node positions starting at 1 and ending at the sample count, with equal ids "
                "first and last); add the closing sample or set the closed flag to 0", c.line)
        if c.closed and m < 4:
            raise self._error(f"curve {ci} is closed but has {m - 1} distinct sample(s); a closed "
                              "curve needs at least three. Add samples or remove it", c.line)
        ids = c.node_ids[:-1] if c.closed else c.node_ids
        if len(np.unique(ids)) != len(ids):
            raise self._error(f"curve {ci} passes twice through one node; split it into two "
                              "curves", c.line)

    # -- the network -------------------------------------------------------------------------

    def network_normals(self, normals=None) -> np.ndarray:
        """``(P,3)``: each point's unit normal, the mean over its samples at the nodes, from
        ``normals (M,3)`` (default: the measured ones); numpy or JAX as given."""
        normals = self.normals if normals is None else normals
        xp = jnp if isinstance(normals, jax.Array) else np
        N = normals / xp.linalg.norm(normals, axis=1, keepdims=True)
        if xp is np:
            out = np.zeros((self.n_points, 3))
            np.add.at(out, self.point, N)
            return out / np.linalg.norm(out, axis=1, keepdims=True)
        return normalize(jax.ops.segment_sum(N, jnp.asarray(self.point), self.n_points))

    def network_curves(self) -> tuple[Curve, ...]:
        """The network's curves: each curve's point indices, in order."""
        out, start = [], 0
        for c in self.curves:
            out.append(Curve(self.point[start:start + len(c.s)], c.boundary))
            start += len(c.s)
        return tuple(out)

    def network(self, positions, normals=None) -> CurveNetwork:
        """The :class:`CurveNetwork` with ``positions (P,3)`` (e.g. :func:`integrate`'s) and
        the measured normals (or ``normals (M,3)``), with this file's lines for its errors."""
        lines = None
        if all(c.lines is not None for c in self.curves):
            sample_lines = np.concatenate([c.lines for c in self.curves])
            point_lines = np.zeros(self.n_points, np.int64)
            point_lines[self.point[::-1]] = sample_lines[::-1]  # each point's first sample
            lines = SourceLines(point_lines, np.array([c.line for c in self.curves], np.int64))
        return CurveNetwork(np.asarray(positions, float), self.network_normals(normals),
                            self.network_curves(), source=self.source, lines=lines)

    # -- segments and cycles -----------------------------------------------------------------

    def segments(self) -> list[np.ndarray]:
        """The chords (indices into :attr:`edges`) of each segment: a run of a curve between
        two consecutive points that are nodes of the network (points on two curves or more)."""
        use = np.bincount(self.point, minlength=self.n_points)
        for c, start in zip(self.curves, self.curve_starts):
            if c.closed:
                use[self.point[start]] -= 1  # the closing repeat is not a second use
        is_node = use >= 2
        for c, start in zip(self.curves, self.curve_starts):
            if c.closed and not is_node[self.point[start:start + len(c.s)]].any():
                is_node[self.point[start]] = True
        out = []
        # chords in order, cut at node samples (a curve's first chord starts at its first sample)
        edge_start = 0
        for ci, c in enumerate(self.curves):
            m = len(c.s)
            first = int(np.flatnonzero(self.curve == ci)[0])
            pts = self.point[first:first + m]
            chords = edge_start + np.arange(m - 1)
            cuts = np.flatnonzero(is_node[pts])
            if c.closed:
                # start the loop at a node: rotate the chords
                k = int(cuts[0])
                chords = np.roll(chords, -k)
                pts = np.concatenate([np.roll(pts[:-1], -k), [pts[:-1][k]]])
                cuts = np.flatnonzero(is_node[pts])
            elif cuts.size == 0 or cuts[0] != 0 or cuts[-1] != m - 1:
                cuts = np.unique(np.concatenate([[0], cuts, [m - 1]]))
            out += [chords[a:b] for a, b in zip(cuts[:-1], cuts[1:])]
            edge_start += m - 1
        return out

    def cycles(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """A minimum cycle basis of the segment graph, weighted by arc length: per cycle, the
        segments (indices into :meth:`segments`) and their directions (+1 or -1) around it."""
        import networkx as nx  # its minimum cycle basis (de Pina / Horton); a dependency only here

        segs = self.segments()
        G = nx.Graph()
        for k, chords in enumerate(segs):
            a = int(self.point[self.edges[chords[0], 0]])
            b = int(self.point[self.edges[chords[-1], 1]])
            third = float(self.ds[chords].sum()) / 3
            # two vertices inside every segment keep the graph simple (parallel segments, a
            # loop from a node back to itself) without changing its cycles
            nx.add_path(G, [("p", a), ("s", k, 0), ("s", k, 1), ("p", b)], weight=third)
        out = []
        for cyc in nx.minimum_cycle_basis(G, weight="weight"):
            # networkx returns the cycle's vertices unordered: walk it
            walk = [v for v, _ in nx.find_cycle(G.subgraph(cyc))]
            seg, sign = [], []
            for i, v in enumerate(walk):
                if v[0] == "s" and v[2] == 0:
                    seg.append(v[1])
                    sign.append(-1 if walk[i - 1] == ("s", v[1], 1) else 1)
            out.append((np.array(seg), np.array(sign)))
        return out


# -- chords and the integration ---------------------------------------------------------------


def _tan_over_angle(q):
    """``tan(a) / a`` as a function of ``q = tan(a)^2``, smooth at ``q = 0``."""
    small = q < _SMALL_SQ
    r = jnp.sqrt(jnp.where(small, 1.0, q))
    return jnp.where(small, 1.0 + q / 3.0 - 4.0 * q * q / 45.0, r / jnp.arctan(jnp.where(small, 1.0, r)))


def chords(tangents, ds, edges, rule: str):
    """``d (E,3)``: the chord of each consecutive pair ``edges (E,2)`` of samples with
    tangents ``tangents (M,3)`` (any non-zero length) and arc-length steps ``ds (E,)``, by
    ``rule`` ``"arc"`` or ``"forward"`` (module docstring). JAX, differentiable in the
    tangents."""
    T = normalize(jnp.asarray(tangents))
    a, b = T[edges[:, 0]], T[edges[:, 1]]
    ds = jnp.asarray(ds)[:, None]
    if rule == "forward":
        return ds * a
    if rule != "arc":
        raise OptionError(f"unknown rule {rule!r}; choose one of {', '.join(map(repr, RULES))}")
    plus, minus = a + b, a - b
    q = dot(minus, minus) / dot(plus, plus)  # tan(half the angle)^2
    return ds * 0.5 * plus * _tan_over_angle(q)[:, None]


@dataclass(frozen=True)
class Closure:
    """One cycle's loop closure: its ``segments (k,)`` and directions ``signs (k,)``, its arc
    ``length``, and ``misclosure (3,)``, the sum of its chords (zero for consistent sensors)."""

    segments: np.ndarray
    signs: np.ndarray
    length: float
    misclosure: np.ndarray

    @property
    def relative(self) -> float:
        """``|misclosure| / length``."""
        return float(np.linalg.norm(self.misclosure) / self.length)


@dataclass(frozen=True)
class Integration:
    """The result of :func:`integrate`: ``positions (P,3)``, the ``rule`` used, ``residuals
    (E,3)`` of the fit ``x_j - x_i - d_ij`` per chord, and ``closure``, one :class:`Closure`
    per cycle of :meth:`Sensors.cycles`."""

    positions: np.ndarray
    rule: str
    residuals: np.ndarray
    closure: tuple[Closure, ...]


class TangentIntegration:
    """The differentiable map ``tangents (M,3) -> positions (P,3)`` of ``sensors`` (module
    docstring), with the Laplacian ``B^T W B`` factorised once (``solvers``, direct or cg).

    ``positions(tangents)`` is JAX (jit, grad, vmap); ``chords(tangents)`` the ``d (E,3)`` it
    fits. ``rule`` ``"arc"`` or ``"forward"``; ``origin (3,)`` where the first point of each
    connected component goes.
    """

    def __init__(self, sensors: Sensors, rule: str = "arc", origin=(0.0, 0.0, 0.0),
                 solver: str | Direct | CG = "auto"):
        if rule not in RULES[1:]:
            raise OptionError(f"unknown rule {rule!r}; choose 'arc' or 'forward' (or 'auto' in "
                              "integrate)")
        self.sensors, self.rule = sensors, rule
        P, E = sensors.n_points, len(sensors.edges)
        pa, pb = sensors.point[sensors.edges[:, 0]], sensors.point[sensors.edges[:, 1]]
        B = sp.csr_matrix((np.r_[-np.ones(E), np.ones(E)], (np.r_[np.arange(E), np.arange(E)],
                                                               np.r_[pa, pb])), shape=(E, P))
        BtW = (B.T @ sp.diags(1.0 / sensors.ds)).tocsr()
        Lap = (BtW @ B).tocsr()
        _, label = connected_components(Lap, directed=False)
        anchors = np.unique(label, return_index=True)[1]
        free = np.setdiff1d(np.arange(P), anchors)
        self.anchors, self.free = anchors, free
        system = solver_of(solver).system(Lap[free][:, free], many_solves=True)
        # the anchors sit at the origin and the Laplacian kills constants, so the free points'
        # right-hand side is B^T W d alone and the origin is added after
        self._map = system.product(BtW[free])
        self._edges = jnp.asarray(sensors.edges)
        self._ds = jnp.asarray(sensors.ds)
        self._free = jnp.asarray(free)
        self.origin = jnp.asarray(np.asarray(origin, float))

    def chords(self, tangents, ds=None) -> jax.Array:
        """``d (E,3)`` for ``tangents (M,3)``; ``ds (E,)`` other arc-length steps than the
        measured ones (the weights of the fit stay the measured ones)."""
        return chords(tangents, self._ds if ds is None else ds, self._edges, self.rule)

    def positions(self, tangents, ds=None) -> jax.Array:
        """``X (P,3)`` minimising the weighted chord misfit for ``tangents (M,3)`` (and arc-length
        steps ``ds (E,)``, default the measured ones)."""
        X_free = self._map.apply(self.chords(tangents, ds))
        X = jnp.zeros((self.sensors.n_points, 3), X_free.dtype).at[self._free].set(X_free)
        return X + self.origin

    __call__ = positions


def closure(sensors: Sensors, d: np.ndarray) -> tuple[Closure, ...]:
    """The :class:`Closure` of every cycle of ``sensors`` for chords ``d (E,3)``."""
    d = np.asarray(d)
    segs = sensors.segments()
    disp = np.array([d[c].sum(0) for c in segs])
    length = np.array([sensors.ds[c].sum() for c in segs])
    return tuple(Closure(s, g, float(length[s].sum()), (g[:, None] * disp[s]).sum(0))
                 for s, g in sensors.cycles())


def integrate(sensors: Sensors, rule: str = "auto", origin=(0.0, 0.0, 0.0),
              solver: str | Direct | CG = "auto") -> Integration:
    """Positions from tangents over the whole network at once (module docstring): an
    :class:`Integration` with ``positions (P,3)``, the fit's residuals and the loop closure.

    ``rule``: ``"auto"`` (the chord rule whose loops close best), ``"arc"`` or ``"forward"``.
    """
    if rule not in RULES:
        raise OptionError(f"unknown rule {rule!r}; choose one of {', '.join(map(repr, RULES))}")
    if rule == "auto":
        scores = {}
        for r in RULES[1:]:
            cl = closure(sensors, np.asarray(chords(sensors.tangents, sensors.ds, sensors.edges, r)))
            scores[r] = sum(float(c.misclosure @ c.misclosure) / c.length for c in cl)
        rule = min(scores, key=scores.get) if scores["arc"] != scores["forward"] else "arc"
    integ = TangentIntegration(sensors, rule, origin, solver)
    X = np.asarray(integ.positions(jnp.asarray(sensors.tangents)))
    d = np.asarray(integ.chords(jnp.asarray(sensors.tangents)))
    res = X[sensors.point[sensors.edges[:, 1]]] - X[sensors.point[sensors.edges[:, 0]]] - d
    return Integration(X, rule, res, closure(sensors, d))


# -- reading -----------------------------------------------------------------------------------


def read_sensors(path) -> Sensors:
    """Read a ``.rawnet`` file (``net-format.md``) as :class:`Sensors`.

    Per curve: a boundary flag (0/1), a closed flag (0/1), the node count ``k``, ``k`` node
    positions (1-based samples), ``k`` global node ids, the sample count ``m``, then ``m`` rows
    ``s tx ty tz nx ny nz``. Malformed files raise :class:`~curvejax.errors.FormatError` and
    unusable values :class:`~curvejax.errors.NetworkError`, both naming the file and line.
    """
    name = str(path)
    rows = _read_rows(path, "a .rawnet sensor network")
    (n_curves,) = _counts(rows[0], 1, "the first line is the number of curves, one non-negative "
                          "integer", name)
    curves_line = rows[0][0]
    at = 1
    curves = []

    def need(k, what):
        if at + k > len(rows):
            raise FormatError(
                f"the file ends inside curve {len(curves)} of the {n_curves} announced on line "
                f"{curves_line}: its {what} is missing (a curve is: boundary flag, closed flag, node "
                "count, node positions, node ids, sample count, sample rows). Add it or fix the "
                "curve count", name, rows[-1][0])

    for c in range(n_curves):
        need(1, "boundary flag")
        first = rows[at][0]
        flags = []
        for what in ("boundary", "closed"):
            need(1, f"{what} flag")
            ln, t = rows[at]
            if t not in (["0"], ["1"]):
                hint = (" (a row of seven numbers here means the previous curve has more sample "
                        "rows than its count says)" if len(t) == 7 else "")
                raise FormatError(f"the {what} flag of curve {c} must be 0 or 1, found {_show(t)}"
                                  f"{hint}; fix it", name, ln)
            flags.append(t == ["1"])
            at += 1
        need(1, "node count")
        (k,) = _counts(rows[at], 1, f"the node count of curve {c} must be one non-negative integer",
                       name)
        count_line = rows[at][0]
        at += 1
        node_rows = []
        for what in ("node positions", "node ids"):
            need(1, what)
            ln, t = rows[at] if k else (rows[at - 1][0], [])
            if k == 0:
                node_rows.append(np.zeros(0, np.int64))
                continue
            if len(t) != k:
                raise FormatError(f"curve {c}: line {count_line} announces {k} nodes but this line "
                                  f"of {what} has {len(t)}; give {k} or fix the node count",
                                  name, ln)
            v = _numbers([(ln, t)], np.int64, "an integer", name)[0]
            if what == "node positions" and v.min() < 1:
                raise FormatError(f"curve {c}: node positions are 1-based sample numbers, found "
                                  f"{v.min()}; fix it", name, ln)
            if what == "node ids" and v.min() < 0:
                raise FormatError(f"curve {c}: node ids are non-negative, found {v.min()}; fix it",
                                  name, ln)
            node_rows.append(v)
            at += 1
        positions_line = rows[at - 2][0] if k else count_line
        need(1, "sample count")
        if len(rows[at][1]) == 7:
            raise FormatError(f"expected the sample count of curve {c} (one integer) but found a "
                              "sample row; add the count", name, rows[at][0])
        (m,) = _counts(rows[at], 1, f"the sample count of curve {c} must be one non-negative integer",
                       name)
        sample_count_line = rows[at][0]
        at += 1

        def check_sample(j, row):
            ln, t = row
            if len(t) != 7:
                more = (" (a short row here likely starts the next curve: the sample count on "
                        f"line {sample_count_line} is too large)" if len(t) == 1 else "")
                raise FormatError(
                    f"curve {c}: a sample row has seven numbers (s tx ty tz nx ny nz) but this one "
                    f"has {len(t)}{more}; fix it", name, ln)

        block = _block(rows, at, m, f"sample rows of curve {c}", sample_count_line, name, check_sample)
        at += m
        data = _numbers(block, np.float64, "a number", name).reshape(-1, 7)
        if k and node_rows[0].max() > m:
            raise FormatError(f"curve {c}: a node is at sample {node_rows[0].max()} but the curve has "
                              f"{m} samples (line {sample_count_line}); fix the node positions or the sample "
                              "count",
                              name, positions_line)
        curves.append(SensorCurve(data[:, 0], data[:, 1:4], data[:, 4:], node_rows[0] - 1,
                                  node_rows[1], flags[0], flags[1],
                                  np.array([ln for ln, _ in block], np.int64), first))
    if at < len(rows):
        ln = rows[at][0]
        raise FormatError(f"unexpected data from line {ln} on, after the last of the {n_curves} "
                          f"curves announced on line {curves_line}; remove it or fix the curve count",
                          name, ln)
    return Sensors(tuple(curves), name)


def write_rawnet(path, sensors: Sensors, digits: int = 17) -> None:
    """Write ``sensors`` as a ``.rawnet`` file, atomically (``io.py``); ``digits`` significant
    digits per number (17: :func:`read_sensors` gets back the same bits)."""
    from .io import _atomic_write

    num = f"%.{int(digits)}g"

    def lines():
        yield f"{len(sensors.curves)}\n"
        for c in sensors.curves:
            yield f"{int(c.boundary)}\n{int(c.closed)}\n{len(c.node_at)}\n"
            yield " ".join(str(int(k) + 1) for k in c.node_at) + "\n"
            yield " ".join(str(int(k)) for k in c.node_ids) + "\n"
            yield f"{len(c.s)}\n"
            fmt = " " + "  ".join([num] * 7) + "\n"
            for row in np.column_stack([c.s, c.tangents, c.normals]).tolist():
                yield fmt % tuple(row)

    _atomic_write(path, lines())


def read_rawnet(path, rule: str = "auto") -> CurveNetwork:
    """Read a ``.rawnet`` file and integrate its tangents (:func:`integrate`): the
    :class:`CurveNetwork` ``(P,3)`` positions and normals, whose errors name the file and line."""
    sensors = read_sensors(path)
    return sensors.network(integrate(sensors, rule).positions)


def sensors_from_network(net: CurveNetwork) -> Sensors:
    """The sensor data a network's polylines imply: per curve, arc length the cumulative chord
    length, each sample's tangent the direction of the chord after it (the last sample's, of
    the chord before), the network's normals; nodes are the network's (ids: their rank in
    ``net.nodes``). With rule ``"forward"`` its integration gives back ``net.points`` up to a
    translation (the convention of ``lilium.rawnet``)."""
    rank = np.full(len(net.points), -1, np.int64)
    rank[net.nodes] = np.arange(len(net.nodes))
    out = []
    for c in net.curves:
        X = net.points[c.indices]
        step = np.diff(X, axis=0)
        length = np.linalg.norm(step, axis=1)
        T = step / length[:, None]
        at = np.flatnonzero(rank[c.indices] >= 0)
        out.append(SensorCurve(np.concatenate([[0.0], np.cumsum(length)]), np.vstack([T, T[-1:]]),
                               net.normals[c.indices], at, rank[c.indices][at], c.boundary, c.closed))
    return Sensors(tuple(out), net.source)


# -- simulated sensors -------------------------------------------------------------------------------


@dataclass(frozen=True)
class SensorNoise:
    """A sensor-like noise model for :func:`simulate` (a Morphorider rolling along a curve
    measures its orientation, the frame of tangent and normal, and its odometer the arc length).

    - ``angle``: white orientation noise: every sample's frame turns by its own random rotation
      vector, ``angle`` radians RMS (each component ``N(0, angle^2 / 3)``);
    - ``drift``: gyroscope drift: per curve a random rate vector ``r`` (``drift`` radians per unit
      arc length RMS, components ``N(0, drift^2 / 3)``) turns the frame at arc length ``s`` by
      ``s r``, zero at the curve's first sample;
    - ``scale``: odometer scale error: per curve a factor ``1 + k``, ``k ~ N(0, scale^2)``,
      multiplies every arc length.

    Tangent and normal turn together (one rotation per sample), so they stay orthonormal.
    """

    angle: float = 0.0
    drift: float = 0.0
    scale: float = 0.0

    def scaled(self, level: float) -> "SensorNoise":
        return SensorNoise(level * self.angle, level * self.drift, level * self.scale)


def simulate(truth: Sensors, noise: SensorNoise, seed: int = 0) -> Sensors:
    """The measurements of the exact sensor data ``truth`` under ``noise`` (:class:`SensorNoise`):
    new :class:`Sensors` with the same curves and nodes, noisy ``s``, tangents and normals."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    out = []
    for c in truth.curves:
        m = len(c.s)
        s0 = c.s - c.s[0]
        rate = rng.normal(0.0, noise.drift / np.sqrt(3), 3)
        white = rng.normal(0.0, noise.angle / np.sqrt(3), (m, 3))
        k = rng.normal(0.0, noise.scale)
        R = Rotation.from_rotvec(s0[:, None] * rate) * Rotation.from_rotvec(white)
        out.append(SensorCurve(c.s[0] + (1 + k) * s0, R.apply(c.tangents), R.apply(c.normals),
                               c.node_at, c.node_ids, c.boundary, c.closed))
    return Sensors(tuple(out), truth.source)
