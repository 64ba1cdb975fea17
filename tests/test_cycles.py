"""Cycle tracing from the nodes' tangent planes (curvejax.cycles, paper Section 3.2)."""

import numpy as np
import pytest
from helpers import bridged_squares, bunny_five_planes, circle_net, grazing_sphere, lens

from curvejax import examples as ex
from curvejax.cycles import find_cycles
from curvejax.errors import NetworkError
from curvejax.network import Curve, CurveNetwork
from curvejax.resample import resample


def traced(net, spacing):
    rs = resample(net, spacing)
    return rs, find_cycles(rs)


def vector_area(X):
    return 0.5 * np.cross(X, np.roll(X, -1, axis=0)).sum(0)


def check_halfedge_usage(rs, cyc):
    """Interior segments: both half-edges once each; boundary segments: exactly one of them."""
    used = np.concatenate(cyc.halfedges)
    count = np.bincount(used, minlength=2 * len(rs.segments))
    for s, seg in enumerate(rs.segments):
        if seg.boundary:
            assert count[2 * s] + count[2 * s + 1] == 1, s
        else:
            assert count[2 * s] == 1 and count[2 * s + 1] == 1, s
    # Consecutive half-edges meet: each ends where the next starts.
    for he in cyc.halfedges:
        for a, b in zip(he, np.roll(he, -1)):
            sa, sb = rs.segments[a // 2], rs.segments[b // 2]
            end_a = sa.end if a % 2 == 0 else sa.start
            start_b = sb.start if b % 2 == 0 else sb.end
            assert end_a == start_b


def check_loops(rs, cyc):
    """Each loop lists the cycle's vertices in order, no repeat, and turns counter-clockwise
    around the normals (its vector area agrees with the mean normal)."""
    for he, loop in zip(cyc.halfedges, cyc.loops):
        assert len(loop) == sum(len(rs.segments[h // 2].vertices) - 1 for h in he)
        assert len(np.unique(loop)) == len(loop)
        steps = np.linalg.norm(rs.points[np.roll(loop, -1)] - rs.points[loop], axis=1)
        assert steps.max() < 1.5 * rs.spacing  # neighbours along the curves
        assert vector_area(rs.points[loop]) @ rs.normals[loop].mean(0) > 0


# -- the examples --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sphere():
    return traced(ex.sphere(), 0.1)


def test_sphere_has_8_triangular_cycles(sphere):
    rs, cyc = sphere
    assert len(cyc.halfedges) == len(cyc.loops) == 8
    assert [len(h) for h in cyc.halfedges] == [3] * 8
    assert (cyc.n_nodes, cyc.n_segments) == (6, 12)
    assert cyc.euler_characteristic == 2
    check_halfedge_usage(rs, cyc)
    check_loops(rs, cyc)


def test_sphere_cycles_are_the_octants_outward(sphere):
    rs, cyc = sphere
    octants = set()
    for he, loop in zip(cyc.halfedges, cyc.loops):
        corners = rs.points[[rs.segments[h // 2].start if h % 2 == 0 else rs.segments[h // 2].end for h in he]]
        # One node per axis: the corners are +-e_x, +-e_y, +-e_z in some order.
        axes = np.argmax(np.abs(corners), axis=1)
        assert sorted(axes.tolist()) == [0, 1, 2]
        signs = tuple(int(np.sign(corners[np.flatnonzero(axes == k)[0], k])) for k in range(3))
        octants.add(signs)
        # Counter-clockwise seen from outside: the vector area points out of the octant.
        X = rs.points[loop]
        assert vector_area(X) @ X.mean(0) > 0
        assert np.all(np.sign(X.mean(0)) == signs)
    assert len(octants) == 8


@pytest.mark.parametrize("grid, spacing", [((4, 4), ex.TORUS_SPACING), ((6, 3), 0.3), ((3, 5), 0.4)])
def test_torus_grid_cells(grid, spacing):
    net = ex.torus(grid=grid, spacing=spacing)
    rs, cyc = traced(net, spacing)
    nu, nv = grid
    assert len(cyc.loops) == nu * nv
    assert [len(h) for h in cyc.halfedges] == [4] * (nu * nv)
    assert (cyc.n_nodes, cyc.n_segments) == (nu * nv, 2 * nu * nv)
    assert cyc.euler_characteristic == 0
    check_halfedge_usage(rs, cyc)
    check_loops(rs, cyc)
    # Each cycle is one grid cell: its nodes span one step in u and one step in v.
    cells = set()
    for he in cyc.halfedges:
        nodes = [rs.segments[h // 2].start if h % 2 == 0 else rs.segments[h // 2].end for h in he]
        X = rs.points[nodes]
        u = np.round(np.arctan2(X[:, 1], X[:, 0]) / (2 * np.pi / nu)).astype(int) % nu
        v = np.round(np.arctan2(X[:, 2], np.hypot(X[:, 0], X[:, 1]) - 4.0) / (2 * np.pi / nv)).astype(int) % nv
        assert len(set(u.tolist())) == 2 and len(set(v.tolist())) == 2
        iu = min(u) if (max(u) - min(u)) == 1 else max(u)  # the cell's first meridian (wrapping)
        iv = min(v) if (max(v) - min(v)) == 1 else max(v)
        cells.add((int(iu), int(iv)))
    assert len(cells) == nu * nv


def test_lilium_is_a_disc_of_4_patches(lilium):
    rs, cyc = traced(lilium, 0.08)
    assert len(cyc.loops) == 4
    assert cyc.euler_characteristic == 1
    assert [len(h) for h in cyc.halfedges] == [3] * 4
    check_halfedge_usage(rs, cyc)
    check_loops(rs, cyc)
    boundary = [s for s, seg in enumerate(rs.segments) if seg.boundary]
    interior = [s for s, seg in enumerate(rs.segments) if not seg.boundary]
    assert len(boundary) == 4 and len(interior) == 4  # the loop cut at 4 nodes; 2 curves cut in 2
    # Every boundary segment is on exactly one cycle, every interior one on two.
    on = [set(np.asarray(h) // 2) for h in cyc.halfedges]
    assert all(sum(s in o for o in on) == 1 for s in boundary)
    assert all(sum(s in o for o in on) == 2 for s in interior)


def test_perturbed_normals_trace_the_same_cycles():
    net = ex.sphere(spacing=0.1)
    _, a = traced(net, 0.1)
    _, b = traced(ex.perturb_normals(net, 15, seed=1), 0.1)
    assert [h.tolist() for h in a.halfedges] == [h.tolist() for h in b.halfedges]


# -- a lone boundary circle: one node, one segment -----------------------------------------


@pytest.mark.parametrize("normal_sign", [1.0, -1.0])
def test_lone_boundary_circle_is_one_disc(normal_sign):
    rs, cyc = traced(circle_net(True, normal_sign=normal_sign), 0.1)
    assert len(cyc.loops) == 1 and cyc.euler_characteristic == 1
    check_halfedge_usage(rs, cyc)
    check_loops(rs, cyc)
    # Counter-clockwise around the normal: +z normals keep half-edge 0 (the curve's own
    # counter-clockwise direction), -z normals its twin.
    assert cyc.halfedges[0].tolist() == ([0] if normal_sign > 0 else [1])


def test_lone_interior_circle_is_two_discs():
    """Untagged, the circle bounds a patch on each side: two one-segment cycles, a sphere."""
    rs, cyc = traced(circle_net(False), 0.1)
    assert [h.tolist() for h in cyc.halfedges] == [[0], [1]]
    assert cyc.euler_characteristic == 2
    check_halfedge_usage(rs, cyc)


def test_untagged_lilium_boundary_closes_a_fifth_patch(lilium):
    """Without its boundary tag the lilium's rim is an interior curve: it then bounds a fifth
    patch (the lid), and the network is a sphere."""
    untagged = CurveNetwork(lilium.points, lilium.normals, [Curve(c.indices) for c in lilium.curves])
    rs, cyc = traced(untagged, 0.1)
    assert len(cyc.loops) == 5 and cyc.euler_characteristic == 2
    assert sorted(len(h) for h in cyc.halfedges) == [3, 3, 3, 3, 4]
    check_halfedge_usage(rs, cyc)


@pytest.mark.parametrize("curve", [1, 2])
def test_interior_curve_tagged_boundary_is_reported(lilium, curve):
    tagged = CurveNetwork(lilium.points, lilium.normals,
                          [Curve(c.indices, boundary=i in (0, curve)) for i, c in enumerate(lilium.curves)])
    with pytest.raises(NetworkError, match=rf"a boundary segment of curve {curve} .* borders 2 patch\(es\) "
                                           r"instead of 1; tag every curve"):
        traced(tagged, 0.1)


def test_bridge_between_two_loops_has_the_same_patch_on_both_sides():
    with pytest.raises(NetworkError, match=r"a segment of curve 2 .* has the same patch on both sides"):
        traced(bridged_squares(), 0.1)


# -- ambiguous nodes -----------------------------------------------------------------------


def test_curves_leaving_in_the_same_direction_are_ambiguous():
    """The lens's two curves leave A tangent to each other, along +x. Each leaves along its
    first edge, which the curve's curvature turns by about half the spacing in radians, the
    parabola's twice the circle's: at spacing 0.0012 the two are 0.0012 degrees apart, under
    ``MIN_NODE_ANGLE``; at 0.005, 0.11 degrees (measured), and it is traced as the lens, as it
    is at 0.05 (1.37 degrees, the lens's corner at this spacing). Turned 0.2 degrees apart they
    are 0.31 degrees apart at 0.005, refused until the bound was 0.5 degrees, and traced."""
    with pytest.raises(NetworkError, match=r"at node 0, curves [01] and [01] leave in the same direction .*ambiguous"):
        traced(lens(0.0), 0.0012)
    for tilt, spacing in ((0.0, 0.005), (0.0, 0.05), (0.2, 0.005)):
        rs, cyc = traced(lens(tilt), spacing)
        check_halfedge_usage(rs, cyc)
        assert [len(h) for h in cyc.halfedges] == [2, 2]


@pytest.mark.parametrize("degrees", [0.3, 0.03])
def test_curves_crossing_at_a_grazing_angle_surface_as_at_a_wide_one(degrees):
    """Two great circles of the sphere crossing at 0.3 and 0.03 degrees (under the 0.5 degrees
    that were refused until this bound) surface as closely as at 5 degrees: RMS distance from
    the sphere 3.2e-4 and 3.3e-4 against 3.1e-4 at spacing 0.05 (measured). The four slivers
    between the two are patches whose loops have that angle at their corner."""
    import curvejax

    def rms(degrees):
        s = curvejax.surface(grazing_sphere(degrees, 0.05), spacing=0.05)
        assert len(s.vertices) > 4000
        return float(np.sqrt(np.mean((np.linalg.norm(s.vertices, axis=1) - 1) ** 2)))

    rs, cyc = traced(grazing_sphere(degrees, 0.05), 0.05)
    check_halfedge_usage(rs, cyc)
    assert len(cyc.loops) == 8
    grazing, wide = rms(degrees), rms(5.0)
    assert grazing < 5e-4 and grazing < 1.2 * wide, (grazing, wide)


def test_curves_leaving_apart_make_a_lens_with_two_faces():
    """The same lens opened to 5 degrees at A: two cycles (its two sides), a sphere."""
    rs, cyc = traced(lens(5.0), 0.05)
    assert [len(h) for h in cyc.halfedges] == [2, 2]
    assert cyc.euler_characteristic == 2
    check_halfedge_usage(rs, cyc)
    # The first is the lens's inside, counter-clockwise around +z; the second its outside.
    areas = [vector_area(rs.points[loop])[2] for loop in cyc.loops]
    assert areas[0] > 0 > areas[1]
    assert areas[0] == pytest.approx(-areas[1], rel=1e-12)


def test_curve_along_the_node_normal():
    net = lens(5.0)
    rs = resample(net, 0.05)
    N = net.normals.copy()
    s = rs.segments[0]
    first_edge = rs.points[s.vertices[1]] - rs.points[s.start]
    N[0] = first_edge / np.linalg.norm(first_edge)  # curve 0 leaves A along A's normal; n.n' = 0 is no flip
    with pytest.raises(NetworkError, match=r"curve 0 leaves node 0 along the node's normal"):
        traced(net.with_normals(N), 0.05)


# -- coarse spacings -----------------------------------------------------------------------


@pytest.mark.parametrize("boundary", [True, False])
def test_a_loop_shorter_than_the_spacing_still_bounds_a_triangle(boundary):
    """A circle of length 2 pi at spacing 10 would be one vertex; its one segment gets
    ``MIN_LOOP_INTERVALS`` = 3 instead, equally spaced in arc length (a triangle inscribed in the
    unit circle, sides sqrt(3))."""
    net = circle_net(boundary)
    rs, cyc = traced(net, 10.0)
    assert [len(loop) for loop in cyc.loops] == [3] * len(cyc.loops)
    X = rs.points[cyc.loops[0]]
    np.testing.assert_allclose(np.linalg.norm(X, axis=1), 1.0, atol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(X - np.roll(X, 1, 0), axis=1), np.sqrt(3), atol=1e-3)


def test_short_segments_are_sampled_more_finely_locally():
    """At a spacing longer than the whole lens (two curves of length ~pi/2 and ~1.5 between two
    nodes), each segment gets ``MIN_INTERVALS`` = 2: two cycles of four vertices, the middle
    vertex of each curve half way along it. At a fine spacing the counts follow the spacing."""
    net = lens(5.0)
    rs, cyc = traced(net, 10.0)
    assert sorted(len(loop) for loop in cyc.loops) == [4, 4]
    for seg in rs.segments:
        assert len(seg.vertices) == 3
        a, m, b = rs.points[seg.vertices]
        # half the arc length on either side: for these gently bent curves, nearly equal chords
        assert abs(np.linalg.norm(m - a) - np.linalg.norm(b - m)) < 0.02
    fine, _ = traced(net, 0.01)
    assert [len(s.vertices) - 1 for s in fine.segments] == [round(s.length / 0.01) for s in fine.segments]


# -- canonical order -----------------------------------------------------------------------


@pytest.mark.parametrize("name", ["lilium", "torus"])
def test_cycles_do_not_depend_on_curve_order_or_direction(request, name):
    """Each cycle starts at the half-edge leaving its smallest node (by input point index), the
    cycles in that order: reordered and reversed curves give the same loops, point for point."""
    net = request.getfixturevalue("lilium") if name == "lilium" else ex.torus(grid=(3, 3), spacing=0.5)
    rs, cyc = traced(net, 0.1)
    order = np.roll(np.arange(len(net.curves)), 1)
    other = CurveNetwork(net.points, net.normals,
                         [c.reversed() if i % 2 == 0 else c for i, c in enumerate(net.curves[j] for j in order)])
    rs2, cyc2 = traced(other, 0.1)
    assert len(cyc2.loops) == len(cyc.loops)
    for a, b in zip(cyc.loops, cyc2.loops):
        np.testing.assert_allclose(rs2.points[b], rs.points[a], rtol=0, atol=1e-12)
    # Each starts at its smallest node, leaving it towards the smaller of its two neighbours.
    for he in cyc.halfedges:
        starts = [rs.node_points[rs.segments[h // 2].start if h % 2 == 0 else rs.segments[h // 2].end]
                  for h in he]
        assert starts[0] == min(starts)


def kinked_cross(after):
    """The square [0,2]^2 (a boundary loop, point 0 at the origin) split into four patches by
    the lines x = 1 (curve 1) and y = 1 (curve 2), which cross at node 89, (1, 1); curve 2's
    first sample after the node is ``after`` (2,) instead of (1.1, 1)."""
    s = np.linspace(0, 2, 21)[:-1]
    ring = np.concatenate([np.c_[s, 0 * s], np.c_[2 + 0 * s, s], np.c_[2 - s, 2 + 0 * s], np.c_[0 * s, 2 - s]])
    t = np.linspace(0, 2, 21)[1:-1]
    n = len(ring)  # 80; (1,0), (2,1), (1,2), (0,1) are ring points 10, 30, 50, 70
    horizontal = np.concatenate([np.c_[t[:9], 1 + 0 * t[:9]], [after], np.c_[t[11:], 1 + 0 * t[11:]]])
    P = np.concatenate([ring, np.c_[1 + 0 * t, t], horizontal])
    P = np.c_[P, 0 * P[:, 0]]
    centre, h = n + 9, n + 19
    curves = [Curve(np.r_[np.arange(n), 0], boundary=True), Curve(np.r_[10, np.arange(n, n + 19), 50]),
              Curve(np.r_[70, np.arange(h, h + 9), centre, np.arange(h + 9, h + 18), 30])]
    return CurveNetwork(P, np.tile([0.0, 0.0, 1.0], (len(P), 1)), curves)


def test_a_sample_just_past_a_crossing_does_not_turn_its_direction():
    """Curve 2's first sample after the node 0.001 from it and back over curve 1 (116 degrees
    from +x): a spline's derivative at the node follows that step, and curve 2 would leave on
    curve 1's far side, in the order of touching curves. Its first edge at the spacing does
    not, and the cycles are the straight cross's."""
    straight = traced(kinked_cross([1.05, 1.0]), 0.1)[1]
    for spacing in (0.1, 0.2):
        rs, cyc = traced(kinked_cross([0.9995, 1.001]), spacing)
        check_halfedge_usage(rs, cyc)
        assert cyc.euler_characteristic == 1 and len(cyc.loops) == 4
    rs, cyc = traced(kinked_cross([0.9995, 1.001]), 0.1)
    assert [h.tolist() for h in cyc.halfedges] == [h.tolist() for h in straight.halfedges]


def test_a_crossing_whose_order_says_the_curves_touch_is_named():
    """Curve 2 turned back over curve 1 for a whole spacing after the node (its sample there at
    (0.95, 1.2), 19 degrees past curve 1's direction): the order around the node is that of two
    curves that touch, the patches traced from it are not discs, and the error says where. At
    twice the spacing its first edge clears curve 1 again, for the fold (0.98, 1.1)."""
    with pytest.raises(NetworkError, match=r"has the same patch on both sides, so that patch is not a disc: "
                                           r"at node 89 curves 1 and 2 leave in the order of two curves that "
                                           r"touch, not cross .* 19 degrees from it.*at this spacing, 0\.1\)") as raised:
        traced(kinked_cross([0.95, 1.2]), 0.1)
    assert raised.value.point == 89
    with pytest.raises(NetworkError, match="touch, not cross"):
        traced(kinked_cross([0.98, 1.1]), 0.1)
    rs, cyc = traced(kinked_cross([0.98, 1.1]), 0.2)
    check_halfedge_usage(rs, cyc)
    assert len(cyc.loops) == 4


def test_the_bunny_cut_by_five_planes_a_side_is_traced():
    """The bunny cut by five evenly spaced planes a side: at node 80 section 11's spline leaves
    71 degrees off its first edge (a sample just past the node), which put it on the far side
    of section 6 until the first edges gave the order. Closed and of genus 0: V - E + F = 2."""
    net = bunny_five_planes()
    rs, cyc = traced(net, net.median_spacing())
    check_halfedge_usage(rs, cyc)
    assert cyc.euler_characteristic == 2


def _square_with_a_shared_span(own_samples: bool):
    """Curves 1 and 2 cross the square [0,2]^2 and both pass through P = (0.9, 1) and
    Q = (1.1, 1); with ``own_samples`` each has a sample of its own at (1, 1) between them,
    else none. Returns the network and the input points of P and Q."""
    s = np.linspace(0, 2, 21)[:-1]
    ring = np.concatenate([np.c_[s, 0 * s], np.c_[2 + 0 * s, s], np.c_[2 - s, 2 + 0 * s], np.c_[0 * s, 2 - s]])
    inner = np.array([[0.45, 1], [0.9, 1], [1.1, 1], [1.55, 1], [0.95, 0.5], [1.05, 1.5], [1, 1], [1, 1]])
    P = np.c_[np.concatenate([ring, inner]), np.zeros(len(ring) + len(inner))]
    n = len(ring)  # (1,0), (2,1), (1,2), (0,1) are ring points 10, 30, 50, 70
    p, q = n + 1, n + 2
    between = ([n + 6], [n + 7]) if own_samples else ([], [])
    curves = [Curve(np.r_[np.arange(n), 0], boundary=True), Curve([70, n, p, *between[0], q, n + 3, 30]),
              Curve([10, n + 4, p, *between[1], q, n + 5, 50])]
    return CurveNetwork(P, np.tile([0.0, 0.0, 1.0], (len(P), 1)), curves), p, q


def test_two_curves_on_one_straight_path_between_two_nodes_share_its_segment():
    """With no sample between P and Q, both curves are the same straight line there: one
    segment, kept once (resample's joined runs), so the four patches around it are traced and
    the flat square is surfaced as the plane, its area 4 (the ring's splines round its corners
    outwards, by up to 6e-4)."""
    import curvejax

    net, p, q = _square_with_a_shared_span(own_samples=False)
    rs, cyc = traced(net, 0.1)
    check_halfedge_usage(rs, cyc)
    between = [s for s in rs.segments if {int(s.samples[0]), int(s.samples[-1])} == {p, q}]
    assert len(between) == 1 and len(cyc.halfedges) == 4
    s = curvejax.surface(net, spacing=0.1)
    assert np.abs(s.vertices[:, 2]).max() == 0.0
    e1, e2 = (s.vertices[s.faces[:, k]] - s.vertices[s.faces[:, 0]] for k in (1, 2))
    assert np.isclose(np.abs(np.cross(e1, e2)[:, 2]).sum() / 2, 4.0, rtol=1e-4)


def test_two_curves_on_one_path_with_samples_of_their_own_are_named():
    """Each curve has its own sample at (1, 1) between P and Q: two segments on one path, not
    one shared, and the patch between them has no area; the error says so instead of calling
    them a crossing at too small an angle."""
    net, p, q = _square_with_a_shared_span(own_samples=True)
    with pytest.raises(NetworkError, match=rf"curves [12] and [12] both run from node {p} to node {q} "
                                           r"\(0\.2 long\) along the same path, so the patch between them "
                                           "has no area") as raised:
        traced(net, 0.1)
    assert raised.value.point == p


def test_a_bridge_is_not_taken_for_touching_curves():
    with pytest.raises(NetworkError, match=r"has the same patch on both sides") as raised:
        traced(bridged_squares(), 0.1)
    assert "touch" not in str(raised.value)
