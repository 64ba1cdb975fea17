"""Cycle detection from the local tangent space at the nodes (paper Section 3.2).

Every segment gives two *half-edges*, one each way; half-edge ``2s`` runs along segment ``s``
from its start node to its end node, ``2s + 1`` back. At each node the outgoing half-edges are
sorted counter-clockwise around the node's normal, each by the direction of its first edge. A
cycle is traced with its patch on the left, seen from the normals: arriving at a node along
``h``, the next half-edge is the one just before ``twin(h)`` in that counter-clockwise order.
Each half-edge lies on exactly one cycle, so every interior segment is used twice, once each
way.

A boundary segment has surface on one side only. Its outer half-edges close up into cycles made
of boundary half-edges alone that run clockwise around the normals; those cycles are dropped.

The cycles do not depend on the order of the curves or on their directions: each starts at its
half-edge that leaves the node of smallest input point index (ties broken by the input point
that follows along the half-edge), and they are listed in that order. So the loops that the
tessellation triangulates, and hence the mesh, are the same for a reordered or reversed input.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import NetworkError, OptionError
from .geometry import tangent_basis
from .resample import Resampling

#: Two segments leaving a node closer than this angle (radians) make the order ambiguous. Their
#: order is their first edges' (:func:`find_cycles`), the same polylines that the patches' loops
#: run along, so any angle that the input resolves will do: positions rounded to six decimals of
#: a shape of unit size move a first edge by 1e-6 over a spacing of 1/200, about 0.01 degrees.
#: Sections of a real surface meet at a fraction of a degree where they graze (README "Order at
#: a node").
MIN_NODE_ANGLE = np.deg2rad(0.01)


@dataclass(frozen=True)
class Cycles:
    """The patches' boundaries.

    ``halfedges[c] (k,)`` are the half-edge ids of cycle ``c`` in order; ``loops[c] (r,)`` the
    resampled vertex ids around it (counter-clockwise seen from the normals, no repeat).
    """

    halfedges: tuple[np.ndarray, ...]
    loops: tuple[np.ndarray, ...]
    n_nodes: int
    n_segments: int

    @property
    def euler_characteristic(self) -> int:
        return self.n_nodes - self.n_segments + len(self.loops)


def find_cycles(rs: Resampling) -> Cycles:
    """Trace the cycles of the resampled network ``rs`` (see the module docstring)."""
    segs = rs.segments
    n_he = 2 * len(segs)
    origin = np.array([[s.start, s.end] for s in segs]).ravel()
    # A half-edge leaves its node along its first edge, the side of the patches' loops there. The
    # spline's derivative at the node can point elsewhere: where an input sample sits just off
    # the node, it follows that one short step (far from the first edge on the bunny's plane
    # sections, README "Order at a node"), and crossing curves come out in the order of curves
    # that touch.
    leaving = np.array([[rs.points[s.vertices[1]] - rs.points[s.start],
                         rs.points[s.vertices[-2]] - rs.points[s.end]] for s in segs]).reshape(n_he, 3)
    leaving /= np.linalg.norm(leaving, axis=1, keepdims=True)

    # Counter-clockwise order of the outgoing half-edges around each node's normal.
    n = rs.normals[origin]
    e1, e2 = tangent_basis(n)
    x, y = np.einsum("ij,ij->i", leaving, e1), np.einsum("ij,ij->i", leaving, e2)
    flat = np.hypot(x, y) < 1e-6
    if flat.any():
        h = int(np.flatnonzero(flat)[0])
        raise NetworkError(
            f"curve {segs[h // 2].curve} leaves node {rs.node_points[origin[h]]} along the "
            "node's normal, so it has no direction in the tangent plane; check the normal there",
            curve=segs[h // 2].curve, point=rs.node_points[origin[h]]
        )
    angle = np.arctan2(y, x)
    order = np.lexsort((angle, origin))  # grouped by node, counter-clockwise within
    node_of = origin[order]
    first = np.searchsorted(node_of, node_of, side="left")
    degree = np.bincount(node_of, minlength=rs.n_nodes)[node_of]
    rank = np.arange(n_he) - first
    _check_unambiguous(rs, segs, order, angle[order], node_of, first, degree, rank)
    touching = _touching_crossing(segs, order, angle[order], node_of, degree, rank)

    # prev_ccw[h]: the outgoing half-edge just before h around h's origin.
    prev_ccw = np.empty(n_he, dtype=np.int64)
    prev_ccw[order] = order[first + (rank - 1) % degree]
    twin = np.arange(n_he) ^ 1
    nxt = prev_ccw[twin]

    halfedges = _orbits(nxt, _canonical_order(segs))
    _check_spacing(rs, segs, halfedges)
    halfedges = _drop_outer_boundary(rs, segs, halfedges)
    _check_usage(rs, segs, halfedges, touching)
    loops = tuple(_loop_vertices(segs, c) for c in halfedges)
    _check_simple(rs, halfedges, loops)
    return Cycles(tuple(halfedges), loops, rs.n_nodes, len(segs))


def _check_unambiguous(rs, segs, order, angle, node_of, first, degree, rank):
    last = first + degree - 1
    gap = np.where(rank < degree - 1, angle[np.minimum(np.arange(len(order)) + 1, last)] - angle,
                   angle[first] + 2 * np.pi - angle)
    bad = np.flatnonzero((gap < MIN_NODE_ANGLE) & (degree > 1))
    if bad.size:
        i = int(bad[0])
        j = int(first[i] + (rank[i] + 1) % degree[i])
        a, b = segs[order[i] // 2], segs[order[j] // 2]
        node = rs.node_points[node_of[i]]
        pa, pb = (rs.points[_directed(segs, order[k])] for k in (i, j))
        if len(pa) == len(pb) and np.abs(pa - pb).max() <= 1e-6 * rs.spacing:
            # each with samples of its own on one path (with none between, the two are one
            # segment: resample's joined runs)
            raise NetworkError(
                f"curves {a.curve} and {b.curve} both run from node {node} to node "
                f"{rs.node_points[_directed(segs, order[i])[-1]]} ({a.length:.2g} long) along the same "
                "path, so the patch between them has no area; where two curves run along one span, "
                "give both the same points there (one segment, which they share), or move them apart",
                point=node
            )
        raise NetworkError(
            f"at node {node}, curves {a.curve} and {b.curve} leave in the same "
            f"direction ({np.degrees(gap[i]):.2g} degrees apart), so their order around the node is "
            "ambiguous; make the curves cross at an angle, or check the node's normal", point=node
        )


def _touching_crossing(segs, order, angle, node_of, degree, rank):
    """The first node where exactly two curves meet, each passing through it (two half-edges
    each), whose half-edges do not alternate between the curves counter-clockwise, as two
    crossing curves' do: ``(node, curve, other curve, degrees)``, the last the smallest angle
    between a half-edge of one and the next of the other; None if there is none. Two curves
    that touch without crossing leave a node so, and so do crossing curves whose first edges
    there turn off their course by more than the angle between them."""
    curve = np.array([segs[h // 2].curve for h in order])
    for i in np.flatnonzero((rank == 0) & (degree == 4)):
        at = curve[i:i + 4]
        names = np.unique(at)
        if len(names) != 2 or (at == names[0]).sum() != 2 or (at != np.roll(at, 1)).all():
            continue
        a = angle[i:i + 4]
        gaps = np.diff(np.append(a, a[0] + 2 * np.pi))
        between = gaps[at != np.roll(at, -1)]
        return int(node_of[i]), int(names[0]), int(names[1]), float(np.degrees(between.min()))
    return None


def _canonical_order(segs) -> np.ndarray:
    """The half-edges sorted by the input point of the node they leave, then by the input point
    that follows it along them: an order that the curves' order and directions do not change."""
    start = np.array([[s.samples[0], s.samples[-1]] for s in segs]).ravel()
    second = np.array([[s.samples[1], s.samples[-2]] for s in segs]).ravel()
    return np.lexsort((second, start))


def _orbits(nxt: np.ndarray, order: np.ndarray) -> list[np.ndarray]:
    """The cycles of the permutation ``nxt``, each starting at its element that comes first in
    ``order`` (a permutation of its elements), listed in that order."""
    seen = np.zeros(len(nxt), dtype=bool)
    out = []
    for h0 in order.tolist():
        if seen[h0]:
            continue
        cyc = [h0]
        seen[h0] = True
        h = nxt[h0]
        while h != h0:
            cyc.append(int(h))
            seen[h] = True
            h = nxt[h]
        out.append(np.array(cyc))
    return out


def describe_cycle(rs: Resampling, cycle: np.ndarray) -> str:
    """The cycle of half-edges ``cycle`` in the input's terms: its nodes (input point indices) in
    order and the curves it runs along."""
    nodes = [int(rs.node_points[_directed(rs.segments, h)[0]]) for h in cycle]
    curves = list(dict.fromkeys(rs.segments[h // 2].curve for h in cycle))
    return (f"the cycle through node{'s' * (len(nodes) > 1)} {', '.join(map(str, nodes))} along "
            f"curve{'s' * (len(curves) > 1)} {', '.join(map(str, curves))}")


def _check_spacing(rs, segs, cycles):
    """A cycle needs three vertices to bound a patch; a spacing longer than its curves leaves it
    fewer."""
    for c in cycles:
        k = sum(len(segs[h // 2].vertices) - 1 for h in c)
        if k < 3:
            length = sum(segs[h // 2].length for h in c)
            raise OptionError(
                f"spacing {rs.spacing:.4g} leaves {describe_cycle(rs, c)} with {k} vertex(es), and "
                f"a patch needs at least three; use a spacing of {length / 4:.3g} or less"
            )


def _loop_vertices(segs, cycle) -> np.ndarray:
    return np.concatenate([_directed(segs, h)[:-1] for h in cycle])


def _directed(segs, h) -> np.ndarray:
    v = segs[h // 2].vertices
    return v if h % 2 == 0 else v[::-1]


def _drop_outer_boundary(rs, segs, cycles):
    """Drop the cycles of boundary half-edges alone that run clockwise around the normals."""
    keep = []
    for c in cycles:
        if all(segs[h // 2].boundary for h in c):
            loop = _loop_vertices(segs, c)
            X = rs.points[loop]
            area = 0.5 * np.cross(X, np.roll(X, -1, axis=0)).sum(0)
            if area @ rs.normals[loop].mean(0) < 0:
                continue
        keep.append(c)
    return keep


def _check_simple(rs, cycles, loops):
    """A patch is a disc whose boundary passes through each of its vertices once. A cycle that
    comes back to a node it has left bounds a disc pinched there: laid on its plane it cannot be
    triangulated (the two visits coincide), and laid flat otherwise (``tessellate``'s fallbacks)
    its mesh would be wrong without a word. A closed curve hanging from one node traces one, and
    so do curves that cross several times within a spacing or two at grazing angles (measured on
    a bone's plane sections, README "A patch's boundary passes through each node once")."""
    for c, loop in zip(cycles, loops):
        v, count = np.unique(loop, return_counts=True)
        if (count > 1).any():
            node = int(rs.node_points[v[count > 1][0]])
            raise NetworkError(
                f"{describe_cycle(rs, c)} passes through node {node} more than once, so the patch it "
                "bounds is not a disc: its boundary touches itself there. A closed curve that meets "
                "the others at that node alone, or curves that cross again within a spacing or two "
                "at a grazing angle, trace such a cycle; connect the curve elsewhere too, check the "
                "curves near that node, or try another spacing", point=node
            )


def _check_usage(rs, segs, cycles, touching=None):
    """Every interior segment on two patches, a boundary one on one; ``touching``
    (:func:`_touching_crossing`), where two curves' order around a node says they touch, is
    named as the likely cause when a segment has the same patch on both sides."""
    uses = np.zeros(len(segs), dtype=np.int64)
    for ci, c in enumerate(cycles):
        s, k = np.unique(np.asarray(c) // 2, return_counts=True)
        if (k > 1).any():
            bad = segs[s[k > 1][0]]
            what = (f"a segment of curve {bad.curve} (between nodes {rs.node_points[bad.start]} and "
                    f"{rs.node_points[bad.end]}) has the same patch on both sides, so that patch is not "
                    "a disc")
            if touching is not None:
                node, a, b, gap = touching
                raise NetworkError(
                    f"{what}: at node {rs.node_points[node]} curves {a} and {b} leave in the order of "
                    "two curves that touch, not cross (one's two directions there lie on the same side "
                    f"of the other's, {gap:.2g} degrees from it). If they cross there, check their "
                    "samples near the node (each leaves it along its first edge at this spacing, "
                    f"{rs.spacing:.3g}), use a larger spacing, or make them cross at a wider angle",
                    curve=bad.curve, point=int(rs.node_points[node])
                )
            raise NetworkError(f"{what}; the curve dangles into a patch or bridges two parts: connect or "
                               "remove it", curve=bad.curve)
        uses[s] += 1
    for s, seg in enumerate(segs):
        want = 1 if seg.boundary else 2
        if uses[s] != want:
            kind = "a boundary" if seg.boundary else "an interior"
            raise NetworkError(
                f"{kind} segment of curve {seg.curve} (between nodes {rs.node_points[seg.start]} and "
                f"{rs.node_points[seg.end]}) borders {uses[s]} patch(es) instead of {want}; tag every "
                "curve on the surface's boundary as boundary (flag 1) and no other",
                curve=seg.curve
            )
