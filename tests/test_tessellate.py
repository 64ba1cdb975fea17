"""Per-patch Triangle meshes merged into one mesh (curvejax.tessellate, paper Section 3.3).

Table 1's sphere (spacing 0.0255) has 738 constrained vertices, as the paper's, and a free
count within 20% of the paper's 19545 (Table 1 gives ours); its mean free-to-free edge is about
h.

Triangle is given each polygon snapped to a grid of 2^-20 of its RMS radius (so that a rigid
motion of the input gives the same mesh): the curve vertices' ``uv`` are their projections to
that precision only, while free vertices sit at their ``uv`` exactly.
"""

import re

import numpy as np
import pytest
from helpers import band_with_close_nodes, bunny_five_planes, wrapped_band

from curvejax import examples as ex
from curvejax.cycles import find_cycles
from curvejax.errors import NetworkError, OptionError
from curvejax.network import Curve, CurveNetwork
from curvejax.model import discretize
from curvejax.resample import MAX_VERTICES, resample
from curvejax.tessellate import (_check_flat, _circle, _developed, _folds, _laid_flat, _project, _self_intersects,
                                 _signed_area, _squeezes, _triangulate, tessellate, _coinciding, _SNAP)

TABLE1_SPACING = 0.0255


@pytest.fixture(scope="module")
def sphere():
    return discretize(ex.sphere(), 0.08)


@pytest.fixture(scope="module")
def torus():
    return discretize(ex.torus(), 0.3)


@pytest.fixture(scope="module")
def torus63():
    return discretize(ex.torus(grid=(6, 3), spacing=0.3), 0.3)


@pytest.fixture(scope="module")
def lily(lilium):
    return discretize(lilium, 0.06)


@pytest.fixture(params=["sphere", "torus", "torus63", "lily"])
def disc(request):
    return request.getfixturevalue(request.param)


# -- helpers -------------------------------------------------------------------------------


#: The snapping grid of Triangle's input, relative to the polygon's RMS radius.
SNAP = 2.0**-20


def cross2(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def rms_radius(t, p):
    """The RMS radius of patch ``p``'s polygon in its plane (the snapping unit)."""
    loop = np.unique(t.F[(t.face_patch == p)])
    loop = loop[loop < t.n_constrained]
    q = t.patches[p]
    X = t.V0[loop] - q.origin
    return np.sqrt(np.mean((X @ q.e1) ** 2 + (X @ q.e2) ** 2))


def directed_edges(F):
    return np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])


def edge_counts(F):
    """``{(a, b): count}`` of the directed edges of ``F``."""
    e, k = np.unique(directed_edges(F), axis=0, return_counts=True)
    return {(int(a), int(b)): int(c) for (a, b), c in zip(e, k)}


def boundary_edges(F):
    """The directed edges whose twin is not in ``F``."""
    d = edge_counts(F)
    return {e for e in d if (e[1], e[0]) not in d}


def check_oriented_manifold(F, n_vertices):
    d = edge_counts(F)
    assert max(d.values()) == 1, "a directed edge used twice: faces disagree in orientation"
    und = np.unique(np.sort(directed_edges(F), axis=1), axis=0, return_counts=True)[1]
    assert und.max() <= 2, "an edge in three or more faces"
    assert np.all(F >= 0) and np.all(F < n_vertices)
    assert len(np.unique(F)) == n_vertices, "unused vertices"
    assert np.all((F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 2] != F[:, 0]))
    n_edges = len(und)
    return n_vertices - n_edges + len(F)  # Euler characteristic


def segment_edges(rs, boundary):
    out = set()
    for s in rs.segments:
        if s.boundary == boundary:
            v = s.vertices
            out |= {(int(a), int(b)) for a, b in zip(v[:-1], v[1:])}
    return out


def undirected(edges):
    return {tuple(sorted(e)) for e in edges}


# -- topology ------------------------------------------------------------------------------


@pytest.mark.parametrize("name, chi", [("sphere", 2), ("torus", 0), ("torus63", 0), ("lily", 1)])
def test_mesh_is_an_oriented_manifold(request, name, chi):
    d = request.getfixturevalue(name)
    t = d.tessellation
    assert check_oriented_manifold(t.F, len(t.V0)) == chi
    assert d.cycles.euler_characteristic == chi


@pytest.mark.parametrize("name", ["sphere", "torus", "torus63"])
def test_closed_examples_have_no_boundary_edges(request, name):
    assert boundary_edges(request.getfixturevalue(name).tessellation.F) == set()


def test_lilium_boundary_edges_are_its_tagged_curve(lily):
    rs, t = lily.resampling, lily.tessellation
    b = boundary_edges(t.F)
    assert len(b) > 0
    assert undirected(b) == undirected(segment_edges(rs, boundary=True))
    # Only curve 0 is tagged as boundary.
    assert {s.curve for s in rs.segments if s.boundary} == {0}


def test_constrained_vertices_are_the_curve_points(disc):
    rs, t = disc.resampling, disc.tessellation
    assert t.n_constrained == len(rs.points)
    assert np.array_equal(t.V0[: t.n_constrained], rs.points)  # bitwise
    assert np.array_equal(t.constrained, np.arange(len(rs.points)))
    # Every curve edge is a mesh edge.
    mesh = undirected(directed_edges(t.F).tolist())
    assert undirected(segment_edges(rs, True) | segment_edges(rs, False)) <= mesh


def test_patches_share_exactly_the_curve_vertices(disc):
    rs, t = disc.resampling, disc.tessellation
    patches_of = [set() for _ in range(len(t.V0))]
    for f, p in zip(t.F, t.face_patch):
        for v in f:
            patches_of[v].add(int(p))
    shared = {v for v, s in enumerate(patches_of) if len(s) >= 2}
    interior_curve = set(np.concatenate([s.vertices for s in rs.segments if not s.boundary]).tolist())
    assert shared == interior_curve
    # Each patch's curve vertices are exactly its cycle's loop, the free ones its own.
    for p, loop in enumerate(disc.cycles.loops):
        used = np.unique(t.F[t.face_patch == p])
        assert np.array_equal(used[used < t.n_constrained], np.sort(loop))


def test_patch_boundaries_run_along_their_cycles(disc):
    """The faces of each patch are counter-clockwise as its loop is: the patch's boundary edges
    are the loop's edges in the loop's direction (so faces agree with the normals)."""
    for p, loop in enumerate(disc.cycles.loops):
        F = disc.tessellation.F[disc.tessellation.face_patch == p]
        want = {(int(a), int(b)) for a, b in zip(loop, np.roll(loop, -1))}
        assert boundary_edges(F) == want


def test_face_normals_agree_with_their_patch_plane(disc):
    t, rs = disc.tessellation, disc.resampling
    V = t.V0
    fn = np.cross(V[t.F[:, 1]] - V[t.F[:, 0]], V[t.F[:, 2]] - V[t.F[:, 0]])
    pn = np.array([p.normal for p in t.patches])[t.face_patch]
    assert np.all(np.einsum("ij,ij->i", fn, pn) > 0)
    # And the patch normal is the mean of its loop's resampled normals.
    for p, loop in zip(t.patches, disc.cycles.loops):
        m = rs.normals[loop].mean(0)
        np.testing.assert_allclose(p.normal, m / np.linalg.norm(m), rtol=0, atol=1e-14)
        np.testing.assert_allclose(p.origin, rs.points[loop].mean(0), rtol=0, atol=1e-14)
        frame = np.stack([p.e1, p.e2, p.normal])
        np.testing.assert_allclose(frame @ frame.T, np.eye(3), rtol=0, atol=1e-14)
        assert np.linalg.det(frame) > 0


def test_sphere_faces_point_outwards(sphere):
    t = sphere.tessellation
    U = t.V0 / np.linalg.norm(t.V0, axis=1, keepdims=True)
    fn = np.cross(U[t.F[:, 1]] - U[t.F[:, 0]], U[t.F[:, 2]] - U[t.F[:, 0]])
    assert np.all(np.einsum("ij,ij->i", fn, U[t.F].mean(1)) > 0)


def test_uv_corners_are_counter_clockwise(disc):
    uv = disc.tessellation.uv
    assert uv.shape == (len(disc.tessellation.F), 3, 2)
    a = cross2(uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0])
    assert np.all(a > 0)


def test_uv_are_the_plane_coordinates_of_the_vertices(disc):
    """Free vertices lie on their patch plane at their uv; curve vertices project to their uv."""
    t = disc.tessellation
    P = t.patches
    O, E1, E2, N = (np.array([getattr(p, a) for p in P])[t.face_patch][:, None] for a in ("origin", "e1", "e2", "normal"))
    X = t.V0[t.F]  # (m,3,3)
    local = np.stack([np.einsum("fkj,fkj->fk", X - O, E1), np.einsum("fkj,fkj->fk", X - O, E2)], -1)
    free = t.F >= t.n_constrained
    np.testing.assert_allclose(local[free], t.uv[free], rtol=0, atol=1e-12)
    if not t.fallback:
        # Curve vertices: to the snapping grid (half a step per coordinate), not better.
        tol = np.array([rms_radius(t, p) for p in range(len(P))])[t.face_patch][:, None, None] * SNAP / 2
        err = np.abs(local - t.uv)
        assert np.all(err[~free] <= tol.repeat(3, 1)[~free] * (1 + 1e-6))
    height = np.einsum("fkj,fkj->fk", X - O, N)
    assert np.abs(height[free]).max() < 1e-12


# -- sizes ---------------------------------------------------------------------------------


def test_table_1_sphere_sizes():
    d = discretize(ex.sphere(), TABLE1_SPACING)
    t = d.tessellation
    n_free = len(t.V0) - t.n_constrained
    assert abs(t.n_constrained - 738) <= 0.1 * 738  # exactly 738
    assert abs(n_free - 19545) <= 0.2 * 19545  # the paper's count; ours is in Table 1
    assert t.n_constrained == 738
    assert check_oriented_manifold(t.F, len(t.V0)) == 2
    assert t.fallback == ()
    # Triangle's area bound makes the free edges about h long.
    E = np.unique(np.sort(directed_edges(t.F), axis=1), axis=0)
    free = (E >= t.n_constrained).all(1)
    mean_edge = np.linalg.norm(t.V0[E[free, 0]] - t.V0[E[free, 1]], axis=1).mean()
    assert mean_edge == pytest.approx(TABLE1_SPACING, rel=0.05)  # measured 1.005 h


def test_face_count_from_euler(disc):
    """With V vertices, b boundary edges, chi: F = 2V - b - 2 chi (every face a triangle)."""
    t = disc.tessellation
    b = len(boundary_edges(t.F))
    chi = disc.cycles.euler_characteristic
    assert len(t.F) == 2 * len(t.V0) - b - 2 * chi


# -- flat patches --------------------------------------------------------------------------


def test_flat_patches_lie_on_their_planes(disc):
    t = disc.tessellation
    V, F = t.flat_patches()
    assert F.shape == t.F.shape
    # Every curve vertex is repeated once per patch that uses it, free vertices once.
    per_patch = sum(len(np.unique(t.F[t.face_patch == p])) for p in range(len(t.patches)))
    assert len(V) == per_patch
    O = np.array([p.origin for p in t.patches])[t.face_patch]
    N = np.array([p.normal for p in t.patches])[t.face_patch]
    dist = np.einsum("fkj,fj->fk", V[F] - O[:, None], N)
    assert np.abs(dist).max() < 1e-12
    # The flat faces are the uv triangles: same shape, same orientation as the plane frame.
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    area_uv = 0.5 * cross2(t.uv[:, 1] - t.uv[:, 0], t.uv[:, 2] - t.uv[:, 0])
    np.testing.assert_allclose(0.5 * np.einsum("ij,ij->i", fn, N), area_uv, rtol=1e-9, atol=1e-15)
    # Free vertices are where the merged mesh has them.
    free = t.F >= t.n_constrained
    np.testing.assert_allclose(V[F][free], t.V0[t.F][free], rtol=0, atol=1e-12)


def test_flat_curve_vertices_are_the_projections(sphere):
    t, rs = sphere.tessellation, sphere.resampling
    V, F = t.flat_patches()
    O = np.array([p.origin for p in t.patches])[t.face_patch][:, None]
    N = np.array([p.normal for p in t.patches])[t.face_patch][:, None]
    X = t.V0[t.F]
    proj = X - np.einsum("fkj,fkj->fk", X - O, N)[..., None] * N
    # Up to the snapping of Triangle's input (2^-20 of a patch's RMS radius, ~0.7 here).
    np.testing.assert_allclose(V[F], proj, rtol=0, atol=SNAP)


# -- folded patches: developed, or on a circle -------------------------------------------------


@pytest.mark.parametrize("reverse", [False, True])
def test_folded_patch_on_a_cylinder_is_laid_flat_as_the_unrolled_loop(reverse):
    """The wrapped band's loop lies on the unit cylinder, which is developable: its boundary's
    turning in the tangent planes sums to 2 pi and developing it gives the loop unrolled, the
    points ``(theta, z)``, up to a rigid motion (measured: RMS 1.2e-4 of a loop of RMS radius
    1.8, the chords' turning against the arcs'). The circle would not be."""
    d = discretize(wrapped_band(reverse=reverse), 0.05)
    t, rs = d.tessellation, d.resampling
    assert len(d.cycles.loops) == 1
    loop = d.cycles.loops[0]
    # The projection on the mean plane does cross itself (so the fallback is needed) ...
    _, uv = _project(rs.points[loop], rs.normals[loop])
    assert _self_intersects(uv)
    # ... and the patch is flagged and developed.
    assert t.fallback == (0,)
    assert t.patches[0].fallback and t.patches[0].laid == "developed"
    X = rs.points[loop]
    unrolled = np.stack([np.unwrap(np.arctan2(X[:, 1], X[:, 0])), X[:, 2]], 1)
    flat = np.zeros((len(t.V0), 2))
    flat[t.F.ravel()] = t.uv.reshape(-1, 2)
    a, b = flat[loop] - flat[loop].mean(0), unrolled - unrolled.mean(0)
    u, _, vt = np.linalg.svd(a.T @ b)
    assert np.linalg.det(u @ vt) > 0  # a rotation: the orientation is kept
    residual = np.sqrt(np.mean(np.sum((a @ (u @ vt) - b) ** 2, 1)))
    assert residual < 5e-4 * np.sqrt(np.mean(np.sum(b**2, 1)))
    # Still a valid oriented disc bounded by the loop.
    assert check_oriented_manifold(t.F, len(t.V0)) == 1
    assert undirected(boundary_edges(t.F)) == undirected(segment_edges(rs, True))
    assert boundary_edges(t.F) == {(int(a), int(b)) for a, b in zip(loop, np.roll(loop, -1))}
    c = cross2(t.uv[:, 1] - t.uv[:, 0], t.uv[:, 2] - t.uv[:, 0])
    assert np.all(c > 0)
    assert np.array_equal(t.V0[: t.n_constrained], rs.points)


def test_developing_a_planar_polygon_gives_it_back():
    """In the plane the turning is the polygon's own and sums to 2 pi: nothing to spread or
    close, and the polygon comes back to rounding."""
    k = 7
    angle = np.sort(np.random.default_rng(0).uniform(0, 2 * np.pi, k))
    P = np.stack([2 * np.cos(angle), np.sin(angle), 0 * angle], 1)
    uv = _developed(P, np.tile([0, 0, 1.0], (k, 1)))
    a, b = uv - uv.mean(0), P[:, :2] - P[:, :2].mean(0)
    u, _, vt = np.linalg.svd(a.T @ b)
    np.testing.assert_allclose(a @ (u @ vt), b, atol=1e-12)


def test_a_loop_that_cannot_be_developed_goes_on_the_circle():
    """A figure eight in the plane turns by 0 in all: spreading 2 pi over it and closing it would
    shorten edges to nothing, so it is not developed, and :func:`_laid_flat` puts it on the
    circle of its length."""
    s = 2 * np.pi * np.arange(64) / 64
    eight = np.stack([np.sin(s), np.sin(s) * np.cos(s), 0 * s], 1)
    normals = np.tile([0, 0, 1.0], (64, 1))
    assert _developed(eight, normals) is None
    patch, _ = _project(eight, normals)
    patch, uv, points, faces = _laid_flat(eight, normals, patch, 0.01, "patch 0", str)
    assert patch.fallback and patch.laid == "circle"
    np.testing.assert_array_equal(uv, _circle(eight))
    # Triangle's input is snapped to 2^-20 of the polygon's RMS radius
    np.testing.assert_allclose(points[:64], uv, rtol=0, atol=2.0**-20 * np.abs(uv).max())
    assert len(faces) > 62


def test_folded_patch_whose_circle_fails_names_its_cycle(monkeypatch):
    """On the fallback circle, the 1e-8 curve is shorter than Triangle's snapping grid: its two
    nodes would be one vertex. The error names the patch by its nodes and curves. Resampling
    now makes them one node (closer than ``resample.NODE_MERGE`` of the spacing), and the band
    is one boundary loop, developed flat; with the joining switched off the error is met."""
    from curvejax import resample

    with pytest.warns(UserWarning, match="folded"):
        assert discretize(band_with_close_nodes(), 0.05).tessellation.fallback == (0,)
    monkeypatch.setattr(resample, "NODE_MERGE", 0.0)
    with pytest.raises(NetworkError) as e:
        discretize(band_with_close_nodes(), 0.05)
    assert str(e.value).startswith(
        "patch 0 (the cycle through nodes 0, 200 along curves 0, 1): laid flat on a circle (its "
        "projection on its plane folds), its boundary vertices node 0 and node 200 coincide")
    assert "merge nodes that nearly coincide" in str(e.value)
    # 1e-4 apart they are distinct vertices, and the circle works.
    assert discretize(band_with_close_nodes(1e-4), 0.05).tessellation.fallback == (0,)


def test_coinciding_points_are_the_smallest_repeated_ones_first_as_rows_compared():
    """``_coinciding`` packs each snapped point into one integer: it names the same two points
    as comparing the rows (``np.unique`` over rows, the smallest repeated point first, its
    first two indices), with and without repeats, and for points too far out to pack."""
    rng = np.random.default_rng(3)

    def by_rows(unit):
        _, first, count = np.unique(unit, axis=0, return_index=True, return_counts=True)
        if not (count > 1).any():
            return None
        i, j = np.flatnonzero(np.all(unit == unit[first[count > 1][0]], axis=1))[:2]
        return int(i), int(j)

    for scale in (1.0, 3000.0):  # 3000 radii: past 2^31 grid steps, compared as rows
        for repeats in (0, 1, 3):
            unit = np.round(rng.uniform(-scale, scale, (200, 2)) * _SNAP) / _SNAP
            for _ in range(repeats):
                a, b = rng.choice(200, 2, replace=False)
                unit[a] = unit[b]
            assert _coinciding(unit) == by_rows(unit)
            assert (_coinciding(unit) is None) == (repeats == 0)
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    assert _signed_area(square) == 2.0 and _signed_area(square[::-1]) == -2.0


def test_a_chord_of_no_length_in_a_face_with_a_free_vertex_squeezes_the_patch():
    """A hexagon laid flat pinched at its waist: loop vertices 1 and 4, 2 apart in space, lie
    ``2 delta`` apart in the plane, and two faces join them to a free vertex. Under
    ``MIN_CHORD_RATIO`` (0.005) of their distance that is a squeeze; at 0.1 it is not. The same
    chord in faces of three curve vertices only is left to ``model.planar_corners``, and a
    short edge between neighbours along the loop is no chord."""
    def pinched(delta):
        return np.array([[-2, -1], [0, -delta], [2, -1], [2, 1], [0, delta], [-2, 1], [-1, 0], [1, 0]])

    X = np.array([[-2, 0, -1], [0, 0, -1], [2, 0, -1], [2, 0, 1], [0, 0, 1], [-2, 0, 1.0]])
    faces = np.array([[0, 1, 6], [1, 4, 6], [4, 5, 6], [5, 0, 6], [1, 2, 7], [2, 3, 7], [3, 4, 7], [4, 1, 7]])
    for delta, squeezed in ((1e-4, True), (0.1, False)):
        assert _squeezes(pinched(delta), faces, X) is squeezed
    uv = pinched(1e-4)
    curve_faces = np.array([[0, 1, 4], [4, 5, 0], [1, 2, 3], [3, 4, 1]])
    assert not _squeezes(uv, curve_faces, X)
    # vertices 0 and 1 nearly coincide in the plane, but they are neighbours along the loop
    uv_short = uv.copy()
    uv_short[0] = uv[1] + [-1e-4, 0]
    assert not _squeezes(uv_short, np.array([[0, 1, 6]]), X)


def chord_ratios(d) -> dict:
    """Per patch of the discretisation ``d``, the least ratio of an edge's planar length to
    its length in space, over the edges that join two curve vertices not neighbours along the
    patch's loop in a face with a free vertex."""
    t, rs = d.tessellation, d.resampling
    least = {}
    for p, loop in enumerate(d.cycles.loops):
        at = {int(v): i for i, v in enumerate(loop)}
        mine = t.face_patch == p
        for f, uv in zip(t.F[mine], t.uv[mine]):
            if (f < t.n_constrained).all():
                continue
            for c in range(3):
                a, b = int(f[c]), int(f[(c + 1) % 3])
                if a in at and b in at and (at[a] - at[b]) % len(loop) not in (1, len(loop) - 1):
                    ratio = np.linalg.norm(uv[c] - uv[(c + 1) % 3]) / np.linalg.norm(rs.points[a] - rs.points[b])
                    least[p] = min(least.get(p, np.inf), ratio)
    return least


def test_patches_whose_projection_squeezes_a_chord_are_laid_flat_otherwise(monkeypatch, torus):
    """The torus's patches on the inside of the tube turn away from their planes: their
    projected meshes shorten chords to 0.576 of their length in space (measured), the outer
    ones to none or to 1. With ``MIN_CHORD_RATIO`` raised past that, exactly those patches are
    laid flat otherwise (the default's 0.005 leaves every torus patch on its plane)."""
    from curvejax import tessellate as tess_module

    assert torus.tessellation.fallback == ()
    least = chord_ratios(torus)
    inner = sorted(p for p, r in least.items() if r < 0.7)
    assert len(inner) == 8 and min(least.values()) > 0.5
    with pytest.warns(UserWarning, match="folded"):
        monkeypatch.setattr(tess_module, "MIN_CHORD_RATIO", 0.7)
        t = discretize(ex.torus(), 0.3).tessellation
    assert t.fallback == tuple(inner)
    assert {t.patches[p].laid for p in inner} <= {"developed", "circle"}
    monkeypatch.setattr(tess_module, "MIN_CHORD_RATIO", 0.5)
    assert discretize(ex.torus(), 0.3).tessellation.fallback == ()


@pytest.mark.slow
def test_bored_bunny_with_inferred_normals_is_not_thrown_off_by_a_squeezed_patch(monkeypatch):
    """The case that found the squeeze (``experiments/nonormals.py``): the bored bunny's normals
    inferred from its curves with the ``residual`` objective, surfaced at twice its median
    spacing. Patch 21's projection does not fold, but it brings two of its curve vertices, 0.026
    apart on the bunny, within 1.4e-5 of each other, and Triangle joins them to a free vertex;
    ``V*`` went 130% of the diagonal off and the paper's surface had an RMS error of 8.22% and a
    largest of 129%. Developed, the patch gives 0.384% and 2.86% (measured). Laid on its plane
    as before, ``V*`` is refused (``model.MAX_OVERSHOOT``), not returned, and the error names
    patch 21, whose planar triangle across the squeezed edge is the narrowest."""
    pytest.importorskip("pymeshlab")
    import warnings

    import curvejax
    from curvejax import metrics
    from curvejax.normal_inference import infer_normals

    net, truth = ex.real_shape("bunny-bored")
    h = 2.0 * net.median_spacing()
    fn, _ = curvejax.normals_to_vertices(net, spacing=h)
    given = net.with_normals(infer_normals(net, "residual", steps=40, fn=fn).normals)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        s = curvejax.surface(given, spacing=h, refine=0)
    assert 21 in s.fallback
    d = metrics.percent_distance(s.vertices, truth.vertices, truth.faces)
    assert np.sqrt(np.mean(d**2)) < 0.5 and d.max() < 4.0
    from curvejax import tessellate as tess_module
    from curvejax.errors import SolveError

    monkeypatch.setattr(tess_module, "MIN_CHORD_RATIO", 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        with pytest.raises(SolveError, match=r"V\* leaves the curves' bounding box by 1\.\d+ of its diagonal "
                                             r"at a free vertex of patch \d+, .* the narrowest triangle laid "
                                             r"flat, 0\.\d+ degrees, is in patch 21:"):
            curvejax.surface(given, spacing=h, refine=0)


def test_triangle_splitting_a_crossing_boundary_is_an_error():
    """Triangle meshes a bow tie by inserting the crossing: that mesh's boundary is not the
    polygon's, which must not pass as a patch."""
    bow = np.array([[0, 0], [1, 1], [1, 0], [0, 1.0]])
    with pytest.raises(NetworkError, match=r"^patch 7 could not be triangulated laid flat on its plane: "
                                           r"its boundary overlaps itself"):
        _triangulate(bow, 0.01, "patch 7", "plane")
    P, t = _triangulate(bow[[0, 2, 1, 3]], 0.01, "patch 7", "plane")
    assert len(P) > 4 and np.array_equal(P[:4], bow[[0, 2, 1, 3]])


@pytest.mark.parametrize("net, spacing, suggested", [(ex.sphere(spacing=0.3), 100.0, 0.34),
                                                     (ex.torus(spacing=0.5), 100.0, 1.73)])
def test_spacing_leaving_no_free_vertex_suggests_one(net, spacing, suggested):
    """Every vertex on a curve: nothing to solve for. The suggestion aims at 100 free vertices from
    the patches' flat areas at the coarse spacing, where each segment has its two intervals
    (resample.MIN_INTERVALS; measured: sphere 65, torus 48)."""
    with pytest.raises(OptionError, match=rf"spacing 100 leaves no vertex inside the patches.*use a "
                                          rf"spacing of {suggested} or less"):
        discretize(net, spacing)
    t = discretize(net, suggested).tessellation
    assert 40 < len(t.V0) - t.n_constrained < 200


def test_unsheared_band_folds_but_needs_no_fallback():
    d = discretize(wrapped_band(shear=0.0), 0.05)
    assert d.tessellation.fallback == ()
    assert check_oriented_manifold(d.tessellation.F, len(d.tessellation.V0)) == 1


def test_lone_interior_circle_back_side_falls_back():
    """An untagged planar circle bounds two discs; the one traced clockwise around the normals
    projects with negative area and is embedded on the circle instead."""
    k = 40
    t = 2 * np.pi * np.arange(k) / k
    net = CurveNetwork(np.stack([np.cos(t), np.sin(t), 0 * t], 1), np.tile([0, 0, 1.0], (k, 1)),
                       [Curve(np.r_[np.arange(k), 0])])
    d = discretize(net, 0.1)
    assert d.tessellation.fallback == (1,)
    assert check_oriented_manifold(d.tessellation.F, len(d.tessellation.V0)) == 2


def test_circle_helper_and_self_intersection_on_a_figure_eight():
    """The helpers on their own: a lemniscate crosses itself; its circle embedding is convex,
    counter-clockwise, spaced by arc length and of the same perimeter."""
    s = 2 * np.pi * np.arange(64) / 64
    eight = np.stack([np.sin(s), np.sin(s) * np.cos(s), 0.1 * np.cos(s)], 1)
    assert _self_intersects(eight[:, :2])
    assert not _self_intersects(np.stack([np.cos(s), np.sin(s)], 1))
    c = _circle(eight)
    step = np.linalg.norm(np.roll(eight, -1, axis=0) - eight, axis=1)
    r = step.sum() / (2 * np.pi)
    np.testing.assert_allclose(np.linalg.norm(c, axis=1), r, rtol=1e-14)
    np.testing.assert_allclose(c[0], [r, 0], atol=1e-14)
    ang = np.unwrap(np.arctan2(c[:, 1], c[:, 0]))
    np.testing.assert_allclose(np.diff(ang), 2 * np.pi * step[:-1] / step.sum(), rtol=0, atol=1e-12)
    assert not _self_intersects(c) and _signed_area(c) > 0
    # The figure eight's projection folds; the circle does not.
    _, uv = _project(eight, np.tile([0, 0, 1.0], (64, 1)))
    assert _folds(uv) and not _folds(c)


# -- the oversize guard --------------------------------------------------------------------


@pytest.fixture
def oversize(monkeypatch):
    """Tessellate the sphere at h = 1.7e-3: its curves are few (about 1.1e4 vertices, well within
    resample's guard) but its patches would need about 4.4e6 free vertices, more than
    MAX_VERTICES. The O(k^2) fold test must not run before the guard refuses: it raises here."""
    import curvejax.tessellate as ts

    rs = resample(ex.sphere(), 1.7e-3)
    cyc = find_cycles(rs)

    def fold_test_ran(uv):
        raise AssertionError("the fold test ran before the size guard")

    monkeypatch.setattr(ts, "_self_intersects", fold_test_ran)
    with pytest.raises(OptionError) as e:
        tessellate(rs, cyc)
    return e.value


def test_tessellate_oversize_guard_suggests_a_spacing(oversize):
    err = oversize
    m = re.search(r"would make about ([0-9.e+-]+) vertices.*use a spacing of ([0-9.e+-]+) or more", str(err))
    assert m, str(err)
    n, suggested = float(m.group(1)), float(m.group(2))
    assert MAX_VERTICES < n < 1.5 * MAX_VERTICES
    # The suggestion makes about 1e6 vertices on the sphere's 4 pi of area.
    n_ok = 4 * np.pi / (0.85 * suggested**2)
    assert 0.5e6 < n_ok < 2e6 and n_ok < MAX_VERTICES
    assert suggested > 1.7e-3


def test_discretize_at_a_tiny_spacing_is_refused_before_resampling(monkeypatch):
    import curvejax.resample as rsm

    original = rsm._segment_resampling

    def resampled(spline, spacing, *a, **k):
        # the suggestion that follows may resample at a coarse spacing, never at the refused one
        if spacing < 1e-3:
            raise AssertionError("a segment was resampled before the size guard")
        return original(spline, spacing, *a, **k)

    monkeypatch.setattr(rsm, "_segment_resampling", resampled)
    with pytest.raises(OptionError, match=r"use a spacing of [0-9.e+-]+ or more"):
        discretize(ex.sphere(), 1e-5)


def test_a_given_layout_is_triangulated_as_given_and_a_folding_one_left_to_the_rule(sphere):
    rs, cycles = sphere.resampling, sphere.cycles

    def layout(i, X, N):  # patch 0 on a circle twice its length; patch 1 clockwise (folds)
        return 2 * _circle(X) if i == 0 else (_circle(X) * [1, -1] if i == 1 else None)

    t = tessellate(rs, cycles, layout)
    assert [p.laid for p in t.patches[:3]] == ["given", "plane", "plane"]
    assert t.fallback == ()
    given = 2 * _circle(rs.points[cycles.loops[0]])
    mine = t.face_patch == 0
    corners, uv = t.F[mine].ravel(), t.uv[mine].reshape(-1, 2)
    for k, v in enumerate(cycles.loops[0]):
        np.testing.assert_allclose(uv[corners == v], given[k][None].repeat((corners == v).sum(), 0),
                                   atol=1e-5 * np.abs(given).max())
    # the rest is the rule's: patch 2's mesh as without the hook
    plain = tessellate(rs, cycles)
    np.testing.assert_array_equal(t.uv[t.face_patch == 2], plain.uv[plain.face_patch == 2])


def test_developing_every_sphere_patch_brings_the_paper_surface_closer_to_the_sphere():
    """The projection's bias does not fall with the spacing (``experiments/layouts.py``): at
    spacing 0.05 developing the octants (``layout``) more than halves the RMS distance to the
    unit sphere (closed form)."""
    from curvejax import metrics
    from curvejax.model import Problem, solve_problem
    from curvejax.options import Options

    projected = discretize(ex.sphere(), 0.05)
    developed = discretize(ex.sphere(), 0.05, layout=lambda i, X, N: _developed(X, N))
    assert {p.laid for p in developed.tessellation.patches} == {"given"}
    rms = []
    for disc in (projected, developed):
        V = solve_problem(Problem.of(disc), disc.network.normals, Options(refine=0)).vertices
        rms.append(np.sqrt(np.mean(metrics.sphere_distance(V) ** 2)))
    assert rms[1] < 0.5 * rms[0]


# -- flat faces of curve vertices ------------------------------------------------------------


def test_a_face_of_three_collinear_curve_vertices_is_refused():
    """Cotangents 1/0 on any layout: a face whose corners are boundary vertices on one line
    (the middle one off it by 1e-12 of the length, far under FLAT_ANGLE) is refused, naming
    them; lifted off the line by 1e-3 of the length, it passes."""
    t = np.array([[0, 1, 2], [0, 2, 3]])
    X = np.array([[0.0, 0, 0], [1e-3, 1e-15, 0], [2e-3, 0, 0], [1e-3, -1e-3, 0]])
    with pytest.raises(NetworkError, match=r"patch 7: its boundary vertices v0, v1, v2 lie on one straight "
                                           r"line 0\.002 long \(the spacing is 0\.01\)") as raised:
        _check_flat(t, X, "patch 7", lambda i: f"v{i}", 0.01, {1: 12, 2: 30}.get)
    assert raised.value.point == 12  # the first node among the corners, for the file's line
    X[1, 1] = 1e-6
    _check_flat(t, X, "patch 7", lambda i: f"v{i}", 0.01)
    X[1, 1] = 1e-15
    _check_flat(np.array([[0, 1, 4]]), X, "patch 7", str, 0.01)  # a free corner: not the curves' face


def test_three_sections_meeting_far_closer_than_the_spacing_are_one_node():
    """The bunny cut by five evenly spaced planes a side (offset -0.011): three sections cross
    within 3e-5 of one point. At four times the default spacing (0.031) Triangle joined nodes
    56 and 54 (2.9e-5 apart on a straight segment) and the vertex next to them in a face with no
    shape, whose cotangents made the solve's matrix non-finite ('the matrix may be singular');
    until this version that was refused, naming the nodes. Closer than ``NODE_MERGE`` of the
    spacing, they are now one node (54, the smaller input point), and the surface at four times
    the spacing is as close to the bunny as at the default: RMS 0.250% of the diagonal there
    (the paper's one-shot 0.282%), 0.248% at the default spacing."""
    import curvejax
    from curvejax import examples as ex
    from curvejax.metrics import percent_distance

    net = bunny_five_planes()
    h = net.median_spacing()
    assert np.linalg.norm(net.points[54] - net.points[56]) < 1e-2 * 4 * h
    with pytest.warns(UserWarning, match="folded"):
        s = curvejax.surface(net, spacing=4 * h)
        nodes = discretize(net, 4 * h).resampling.node_points
    assert 54 in nodes and 56 not in nodes
    V, F = ex.sample_mesh("bunny")
    d = percent_distance(s.vertices, V, F)
    assert np.sqrt(np.mean(d**2)) < 0.27
