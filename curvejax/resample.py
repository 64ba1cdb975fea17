"""Resampling of the network (paper Section 3.3): segments, cubic splines, uniform arc length.

Each curve is split at its nodes into *segments*. Along each segment, positions and normals are
fitted with cubic splines over the chord-length parameter of the input samples and evaluated at
points uniformly spaced in the spline's arc length. Nodes stay exactly where they were and are
shared by all their segments. A cluster of consecutive samples far tighter than the steps
beside it (:data:`SAMPLE_MERGE`) is fitted as one sample, their mean (:func:`_sample_groups`):
a spline through them would overshoot beside them.

Two kinds of segment bound no patch that a mesh at the spacing could have, and are joined before
resampling (:func:`_joined_runs`): one with no sample between its nodes and shorter than
:data:`NODE_MERGE` of the spacing (three curves that cross near one point, two curves that touch)
is contracted, its nodes one node; and two curves that run between the same two nodes with no
sample between them, one straight line, share that segment.

For fixed positions the evaluation is linear in the sample values, so the whole stage is one
sparse matrix ``S (R,P)``: resampled positions are ``S @ points`` and resampled normals
``normalize(S @ normals)``. Later stages differentiate through ``S`` with respect to the normals.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
from scipy.interpolate import BSpline, CubicSpline, make_interp_spline

from .errors import NetworkError, OptionError, SpacingError
from .network import CurveNetwork

#: arc length is integrated with this many sub-steps per input interval.
_ARC_SUBSTEPS = 16
#: The largest mesh curvejax agrees to build (curve vertices here, all vertices in tessellate).
MAX_VERTICES = 4_000_000
#: A segment's spline may be at most this many times as long as its samples' polyline.
MAX_STRETCH = 2.0
#: The fewest intervals a segment gets, whatever the spacing: 2 between two different nodes,
#: 3 on a loop from a node back to itself. Every cycle then has at least three vertices (a
#: cycle runs along one loop segment or along two or more segments), so a patch shorter than the
#: spacing is sampled more finely, locally, instead of stopping the run.
MIN_INTERVALS, MIN_LOOP_INTERVALS = 2, 3
#: Two nodes joined by a segment with no sample between them and shorter than this fraction of
#: the spacing are one node (at the input point of the smaller index): the patch between curves
#: that meet there is far below what the mesh resolves, and laid flat its boundary is a straight
#: line.
NODE_MERGE = 0.01
#: Consecutive samples of a segment that lie within this fraction of the steps beside them are
#: fitted as one, their mean (:func:`_sample_groups`): the spline through them would overshoot
#: (``experiments/fig6.py``, the lilium).
SAMPLE_MERGE = 0.2


@dataclass(frozen=True)
class Segment:
    """A piece of curve ``curve`` between two adjacent nodes.

    ``samples (k,)`` are the input point indices from the start node to the end node, both
    included (a node joined into another, :data:`NODE_MERGE`, is given as that one; samples
    fitted as their node, :data:`SAMPLE_MERGE`, left out);
    ``vertices (r,)`` the resampled vertex ids, likewise from node to node; ``length`` its arc
    length.
    """

    curve: int
    samples: np.ndarray
    vertices: np.ndarray
    boundary: bool
    length: float

    @property
    def start(self) -> int:
        """Resampled vertex id of the start node."""
        return int(self.vertices[0])

    @property
    def end(self) -> int:
        return int(self.vertices[-1])


@dataclass(frozen=True)
class Resampling:
    """The resampled network.

    ``points (R,3)`` and ``normals (R,3)`` (unit) are the curve vertices: the ``k`` nodes first
    (in the order of ``node_points``, the nodes' input point indices), then the interior samples
    of each segment in turn. ``S (R,P)`` maps input values to resampled ones (see module doc).
    """

    points: np.ndarray
    normals: np.ndarray
    S: sp.csr_matrix
    node_points: np.ndarray
    segments: tuple[Segment, ...]
    spacing: float

    @property
    def n_nodes(self) -> int:
        return len(self.node_points)


def resample(net: CurveNetwork, spacing: float) -> Resampling:
    """Split ``net`` into segments and resample each uniformly in arc length at ``spacing``.

    A segment of arc length ``l`` gets ``max(m, round(l / spacing))`` equal intervals, with
    ``m`` = :data:`MIN_INTERVALS` (:data:`MIN_LOOP_INTERVALS` for a loop from a node back to
    itself): segments shorter than about ``1.5 spacing`` are sampled more finely, so that every
    cycle of the network bounds at least three vertices at any spacing. Segments that bound no
    patch at ``spacing`` are joined first (:func:`_joined_runs`), so ``node_points`` may hold
    fewer nodes than ``net.nodes``.
    """
    if not (np.isfinite(spacing) and spacing > 0):
        raise OptionError(f"spacing must be a positive number; got {spacing}. Leave it out for the "
                          f"default, the median input sample spacing ({net.median_spacing():.3g} "
                          "for this network)")
    is_node = np.zeros(len(net.points), dtype=bool)
    is_node[net.nodes] = True
    runs = [(ci, curve, samples, _is_loop(samples)) for ci, curve in enumerate(net.curves)
            for samples in _split_at_nodes(curve.indices, curve.closed, is_node)]
    # the samples beside a node that are fitted as the node: a segment left with none between its
    # nodes is one that _joined_runs may join
    runs = [(ci, curve, samples[_sample_groups(net.points[samples]) >= 0], loop)
            for ci, curve, samples, loop in runs]
    runs = _joined_runs(runs, net.points, spacing)
    ends = np.zeros(len(net.points), dtype=bool)
    ends[[r[2][k] for r in runs for k in (0, -1)]] = True
    nodes = net.nodes[ends[net.nodes]]  # those joined into another are gone
    node_vid = np.full(len(net.points), -1, dtype=np.int64)
    node_vid[nodes] = np.arange(len(nodes))
    # The splines first (their cost does not depend on the spacing): the size guard needs their
    # arc length, which an outlying sample can make far longer than the samples' polyline.
    merged = [_merged_samples(net.points[samples]) for _, _, samples, _ in runs]
    splines = [_segment_spline(_fitted(A, net.points[samples]), loop)
               for (_, _, samples, loop), A in zip(runs, merged)]
    for (ci, _, samples, _), spline, A in zip(runs, splines, merged):
        _check_stretch(ci, samples[np.argmax(A > 0, axis=1)], spline)  # each fitted sample's first
    length = sum(s.arc[-1] for s in splines)
    if length / spacing > MAX_VERTICES / 8:
        raise SpacingError(
            f"spacing {spacing:.4g} would put about {length / spacing:.3g} vertices on the curves "
            f"alone; use a spacing of {round_up(8 * length / MAX_VERTICES)} or more",
            8 * length / MAX_VERTICES)

    rows, cols, vals = [np.arange(len(nodes))], [nodes], [np.ones(len(nodes))]
    count = len(nodes)
    segments = []
    for (ci, curve, samples, _), spline, A in zip(runs, splines, merged):
        # a segment whose two nodes were joined is a loop now, and gets a loop's intervals
        W = _segment_resampling(spline, spacing, _is_loop(samples)) @ A
        inner = np.arange(count, count + len(W) - 2)
        count += len(inner)
        r, c = np.nonzero(W[1:-1])
        rows.append(inner[r])
        cols.append(samples[c])
        vals.append(W[1:-1][r, c])
        vertices = np.concatenate([[node_vid[samples[0]]], inner, [node_vid[samples[-1]]]])
        segments.append(Segment(ci, samples, vertices, curve.boundary, float(spline.arc[-1])))
    S = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(count, len(net.points)),
    )
    points = S @ net.points
    normals = S @ net.normals
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return Resampling(points, normals, S, nodes, tuple(segments), float(spacing))


def _is_loop(samples) -> bool:
    return samples[0] == samples[-1]


def _joined_runs(runs, points: np.ndarray, spacing: float) -> list:
    """``runs`` (``(curve index, curve, samples (k,), loop)``, the segments' input) with the
    segments that bound no patch at ``spacing`` joined: a segment with no sample between two
    nodes closer than :data:`NODE_MERGE` of it is contracted (its nodes, and any chained so, are
    the smallest input point index among them, in every segment that ends there); then of two
    such straight segments between the same two nodes, both boundary or both not, the first is
    kept. ``loop``: whether the segment's own samples close on themselves, its spline's end
    condition, which a contraction does not change."""
    from scipy.cluster.hierarchy import DisjointSet

    joined = DisjointSet()
    for _, _, s, _ in runs:
        a, b = int(s[0]), int(s[-1])
        if len(s) == 2 and a != b and np.linalg.norm(points[a] - points[b]) < NODE_MERGE * spacing:
            joined.add(a)
            joined.add(b)
            joined.merge(a, b)
    node = {i: min(group) for group in joined.subsets() for i in group}
    out, straight = [], set()
    for ci, curve, s, loop in runs:
        if node:
            s = s.copy()
            s[0], s[-1] = node.get(int(s[0]), s[0]), node.get(int(s[-1]), s[-1])
        if len(s) == 2:
            key = (min(s), max(s), curve.boundary)
            if s[0] == s[1] or key in straight:
                continue
            straight.add(key)
        out.append((ci, curve, s, loop))
    return out


def _split_at_nodes(indices: np.ndarray, closed: bool, is_node: np.ndarray) -> list[np.ndarray]:
    """The sample index runs of a curve between consecutive nodes, node to node inclusive."""
    if closed:
        # Rotate the loop so that it starts (and ends) at a node.
        body = indices[:-1]
        first = int(np.flatnonzero(is_node[body])[0])
        indices = np.concatenate([body[first:], body[:first], body[first : first + 1]])
    cuts = np.flatnonzero(is_node[indices])
    return [indices[a : b + 1] for a, b in zip(cuts[:-1], cuts[1:])]


class _Spline(NamedTuple):
    """A segment's cubic spline: chord-length parameters ``t (k,)`` of its samples, ``basis``
    the spline of each sample's indicator (the curve's spline is ``basis @ X``), and arc length
    ``arc (f,)`` at the parameters ``fine``."""

    t: np.ndarray
    basis: CubicSpline | BSpline
    fine: np.ndarray
    arc: np.ndarray


def _sample_groups(X: np.ndarray) -> np.ndarray:
    """``(k,)``: the group of each of the samples ``X (k,3)`` of one segment that its splines are
    fitted to (0, 1, ... in order), -1 for a sample left out. A group is a cluster of
    consecutive samples whose polyline is shorter than :data:`SAMPLE_MERGE` times the shorter
    of the two steps beside it (at an end of the segment: the one step beside it and the
    segment's median step): far tighter than the sampling around it, unlike a run of evenly
    close samples. The clusters are those of single linkage (the shortest steps joined first),
    the largest that pass. A group that holds an end of the segment (a node) is that end alone,
    its other samples left out, so that the node stays exact. Reversing the samples reverses
    the groups (ties in length are broken by the steps' midpoints): the fit does not depend on
    the curve's direction."""
    k = len(X)
    step = np.linalg.norm(np.diff(X, axis=0), axis=1)
    # a cluster is at least as long as the step that joins it, and its bound is at most the
    # longest step: from the first step that long on (in the order below), none passes
    reach = SAMPLE_MERGE * step.max(initial=0.0)
    group = np.arange(k)  # the first sample of the largest cluster that passed, for each sample
    if not step.min(initial=np.inf) < reach:  # evenly sampled: every sample its own group
        return group
    arc = np.concatenate([[0.0], np.cumsum(step)])
    beside = np.concatenate([[np.inf], step, [np.inf]])  # beside[j]: the step that ends at sample j
    typical = np.median(step)
    first, last = np.arange(k), np.arange(k)  # each cluster's first and last sample, at its ends
    mid = 0.5 * (X[1:] + X[:-1])
    for i in np.lexsort((mid[:, 2], mid[:, 1], mid[:, 0], step)):
        if not step[i] < reach:
            break
        a, b = first[i], last[i + 1]
        first[b], last[a] = a, b
        # a cluster at an end of the segment has one neighbour, and the segment's typical step
        # besides (else the samples after a node far off the curve would be one cluster); the
        # whole segment has none and stays as it is
        bound = min(beside[a], beside[b + 1], typical if a == 0 or b == k - 1 else np.inf)
        if arc[b] - arc[a] < SAMPLE_MERGE * bound < np.inf:
            group[a:b + 1] = a
    label = np.concatenate([[0], np.cumsum(group[1:] != group[:-1])])
    ends = label[[0, -1]]
    label[(label == ends[0]) | (label == ends[1])] = -1  # an end's group is that end alone
    label[[0, -1]] = ends
    return label


def _merged_samples(X: np.ndarray) -> np.ndarray:
    """``A (k',k)``, dense as the resampling weights it multiplies: the samples ``X (k,3)`` of one
    segment as its splines are fitted to them (``A @ X``, and ``A @ normals`` alike), each of
    :func:`_sample_groups` the mean of its samples. Rows sum to one, so the fit stays linear in the
    samples' values. A cubic spline through two samples far closer together than their neighbours
    turns the difference of their values into a slope that it carries over the neighbouring
    intervals: a sensor that pauses while it turns records samples a few hundredths of a spacing
    apart with normals degrees apart, and the normals' spline then swings by tens of degrees beside
    them."""
    label = _sample_groups(X)
    kept = np.flatnonzero(label >= 0)
    rows = label[kept]
    A = np.zeros((label.max() + 1, len(X)))
    A[rows, kept] = 1.0 / np.bincount(rows)[rows]
    return A


def _fitted(A: np.ndarray, X: np.ndarray) -> np.ndarray:
    """``A @ X (k',3)``: the samples ``X (k,3)`` as the splines are fitted to them
    (:func:`_merged_samples`). A sparse product where a group has several samples (the
    sum of a dense one may round otherwise), else the samples kept, as it would give them."""
    rows, cols = np.nonzero(A)
    return X[cols] if len(rows) == len(A) else sp.csr_matrix(A) @ X


def _segment_spline(X: np.ndarray, loop: bool) -> _Spline:
    """The cubic spline through the samples ``X (k,3)`` of one segment, with its arc length."""
    t = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(X, axis=0), axis=1))])
    Y = np.eye(len(t))
    # A cubic spline is linear in its data: the curve's is the basis times the samples. The
    # not-a-knot one from make_interp_spline where it applies (at least four samples): half
    # CubicSpline's time, which is mostly its checks of the input, for the same spline
    if loop:
        Y[-1] = Y[0]  # the closing sample is the first one again
        basis = CubicSpline(t, Y, bc_type="periodic")
    elif len(t) < 4:
        basis = CubicSpline(t, Y, bc_type="not-a-knot")
    else:
        basis = make_interp_spline(t, Y, k=3)
    steps = np.arange(_ARC_SUBSTEPS) / _ARC_SUBSTEPS
    fine = np.append((t[:-1, None] + np.diff(t)[:, None] * steps).ravel(), t[-1])
    # Arc length of the spline itself (not the chord lengths), on the fine grid.
    v = np.linalg.norm(basis(fine, 1) @ X, axis=1)
    arc = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(fine))])
    return _Spline(t, basis, fine, arc)


def round_up(x: float, digits: int = 3) -> str:
    """``x`` rounded up to ``digits`` significant digits, as text: a bound that, as printed,
    still passes the check it comes from."""
    e = int(np.floor(np.log10(x))) - digits + 1
    return f"{np.ceil(x / 10.0**e) * 10.0**e:.{digits}g}"


def _check_stretch(ci: int, samples: np.ndarray, spline: _Spline):
    """A spline much longer than its samples' polyline does not follow them: it overshoots
    around a sample far off the curve, or samples that double back."""
    stretch = spline.arc[-1] / spline.t[-1]
    if not stretch <= MAX_STRETCH:  # also NaN, from overflowing coordinates
        k = int(np.argmax(np.diff(spline.t)))
        raise NetworkError(
            f"curve {ci} between nodes {samples[0]} and {samples[-1]}: the spline through its samples "
            f"is {stretch:.3g} times as long as they are, so it cannot follow them; a sample is far "
            f"off the curve or they double back. Its longest step is from point {samples[k]} to "
            f"point {samples[k + 1]}: check those", curve=ci
        )


def _segment_resampling(spline: _Spline, spacing: float, loop: bool):
    """Resampling weights ``W (r,k)`` of one segment with ``k`` input samples ``X (k,3)``.

    ``W @ X`` are the resampled points, first and last rows exactly the end nodes.
    """
    t, arc = spline.t, spline.arc
    n_int = max(MIN_LOOP_INTERVALS if loop else MIN_INTERVALS, int(round(arc[-1] / spacing)))
    # Points uniformly spaced in arc length: the arc length inverted on the fine grid.
    t_out = np.interp(np.linspace(0, arc[-1], n_int + 1), arc, spline.fine)
    t_out[0], t_out[-1] = t[0], t[-1]

    W = spline.basis(t_out)
    W[0], W[-1] = 0.0, 0.0
    W[0, 0] = W[-1, -1] = 1.0  # the nodes exactly, not to rounding
    return W
