"""Networks cut from meshes by planes (``examples.section_network``), against closed forms: a
sphere's sections are circles, a height field's boundary is the square it stands on."""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import ConvexHull

import curvejax
from curvejax import examples as ex
from curvejax import metrics
from curvejax.errors import OptionError

SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


def unit_sphere_mesh(n=3000, seed=1):
    """Random points on the unit sphere and their convex hull, faces turned outwards."""
    rng = np.random.default_rng(seed)
    V = rng.standard_normal((n, 3))
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    F = ConvexHull(V).simplices.astype(np.int64)
    normal = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    inward = np.einsum("ij,ij->i", normal, V[F].mean(1)) < 0
    F[inward] = F[inward][:, ::-1]
    return V, F


#: x = 0.5, y = 0.5, z = 0.15 cross pairwise twice each; z = -0.9 (a circle of radius 0.436
#: about the z axis) meets neither x = 0.5 nor y = 0.5.
SPHERE_PLANES = ex.axis_planes(x=[0.5], y=[0.5], z=[0.15, -0.9])


@pytest.fixture(scope="module")
def sphere_sections():
    V, F = unit_sphere_mesh()
    net, truth = ex.section_network(V, F, SPHERE_PLANES, normals=V)
    return V, F, net, truth


def which_planes(P, planes, tol=1e-12):
    """``(k, p)`` booleans: which planes each point lies on."""
    return np.abs(P @ planes[:, :3].T - planes[:, 3]) < tol


def test_sphere_sections_lie_on_the_mesh_and_their_planes(sphere_sections):
    V, F, net, truth = sphere_sections
    assert metrics.point_mesh_distance(net.points, V, F).max() < 1e-12
    on = which_planes(net.points, SPHERE_PLANES)
    assert on.sum(1).min() >= 1
    # Each curve lies on one plane; its points on a sphere's section: the circle of radius
    # sqrt(1 - d^2) about d u, up to the sagitta of the chords (faces inside the sphere).
    sag = 1 - np.abs(np.einsum("ij,ij->i", np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]),
                                V[F[:, 0]])
                     / np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)).min()
    assert 0 < sag < 0.01
    for c in net.curves:
        j = np.flatnonzero(on[c.indices].all(0))
        assert len(j) == 1
        u, d = SPHERE_PLANES[j[0], :3], SPHERE_PLANES[j[0], 3]
        P = net.points[c.indices]
        rho = np.linalg.norm(P - d * u, axis=1)
        assert np.all(rho <= np.sqrt(1 - d**2) + 1e-12)
        assert np.all(np.linalg.norm(P, axis=1) >= 1 - sag - 1e-12)


def test_sphere_nodes_are_shared_and_where_the_circles_cross(sphere_sections):
    _, _, net, truth = sphere_sections
    # three closed curves (the fourth plane's loop is left out); each pair crosses twice
    assert len(net.curves) == 3 and all(c.closed for c in net.curves)
    nodes = net.nodes
    assert len(nodes) == 6
    for i in nodes:
        assert sum(i in c.indices for c in net.curves) == 2  # one point, in both curves
    on = which_planes(net.points[nodes], SPHERE_PLANES)
    assert (on.sum(1) == 2).all()
    # x = 0.5 and y = 0.5 cross at (0.5, 0.5, +-sqrt(0.5)), x = 0.5 and z = 0.15 at
    # (0.5, +-sqrt(0.75 - 0.0225), 0.15), and so on: the nodes are those points pushed in by at
    # most the sagitta
    exact = np.array([[0.5, 0.5, s * np.sqrt(0.5)] for s in (1, -1)]
                     + [[0.5, s * np.sqrt(0.75 - 0.0225), 0.15] for s in (1, -1)]
                     + [[s * np.sqrt(0.75 - 0.0225), 0.5, 0.15] for s in (1, -1)])
    gap = np.linalg.norm(net.points[nodes][:, None] - exact[None], axis=2).min(0)
    assert gap.max() < 0.01
    assert truth.left_out == ("a section loop of plane 3 (z = -0.9) through "
                              + truth.left_out[0].split(" through ")[1],)
    assert "meets no other curve" in truth.left_out[0]


def test_sphere_section_normals_are_the_interpolated_vertex_normals(sphere_sections):
    """With the sphere's own normals at the vertices (n = v), the normal interpolated along an
    edge, or barycentrically inside a face, is the normalised point itself."""
    _, _, net, _ = sphere_sections
    P = net.points
    np.testing.assert_allclose(net.normals, P / np.linalg.norm(P, axis=1, keepdims=True), rtol=0, atol=1e-12)


def test_sphere_sections_are_sampled_at_every_third_edge_crossing():
    V, F = unit_sphere_mesh()
    planes = SPHERE_PLANES[:3]
    dense, _ = ex.section_network(V, F, planes, normals=V, every=1)
    sparse, _ = ex.section_network(V, F, planes, normals=V, every=3)
    samples = lambda net: len(net.points) - len(net.nodes)  # noqa: E731
    assert samples(sparse) == pytest.approx(samples(dense) / 3, abs=3 * len(sparse.nodes))
    gaps = np.concatenate([np.linalg.norm(np.diff(sparse.points[c.indices], axis=0), axis=1)
                           for c in sparse.curves])
    assert gaps.std() / gaps.mean() > 0.2  # irregular, as the mesh's edges are


def test_sections_do_not_depend_on_the_order_of_the_faces(sphere_sections):
    V, F, net, _ = sphere_sections
    rng = np.random.default_rng(3)
    G = np.roll(F[rng.permutation(len(F))], 1, axis=1)  # shuffled, each face's corners turned
    other, _ = ex.section_network(V, G, SPHERE_PLANES, normals=V)
    np.testing.assert_array_equal(other.points, net.points)
    assert [c.indices.tolist() for c in other.curves] == [c.indices.tolist() for c in net.curves]


def test_sphere_network_surfaces_as_a_sphere(sphere_sections):
    V, F, net, _ = sphere_sections
    s = curvejax.surface(net)
    d = metrics.sphere_distance(s.vertices)
    assert np.sqrt(np.mean(d**2)) < 0.01


# -- an open mesh -------------------------------------------------------------------------------


def paraboloid_grid(k=20):
    """The height field z = 0.2 (x^2 + y^2) over [-1,1]^2 on a k x k grid, two triangles a cell."""
    x = np.linspace(-1, 1, k + 1)
    X, Y = np.meshgrid(x, x, indexing="ij")
    V = np.stack([X.ravel(), Y.ravel(), 0.2 * (X**2 + Y**2).ravel()], 1)
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    a = (i * (k + 1) + j).ravel()
    b, c, d = a + (k + 1), a + 1, a + k + 2
    F = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return V, F


OPEN_X, OPEN_Y = (-0.47, 0.03, 0.52), (-0.33, 0.41)


@pytest.fixture(scope="module")
def open_sections():
    V, F = paraboloid_grid()
    net, truth = ex.section_network(V, F, ex.axis_planes(x=OPEN_X, y=OPEN_Y))
    return V, F, net, truth


def test_open_mesh_boundary_is_a_tagged_curve_with_nodes_where_sections_end(open_sections):
    V, F, net, truth = open_sections
    boundary = [c for c in net.curves if c.boundary]
    assert len(boundary) == 1 and boundary[0].closed
    sections = [c for c in net.curves if not c.boundary]
    assert len(sections) == 5 and not any(c.closed for c in sections)
    B = net.points[boundary[0].indices]
    assert np.all(np.isclose(np.abs(B[:, :2]), 1.0, atol=1e-12).any(1))  # on the square's sides
    # Each section ends on the boundary at nodes shared with it, on the plane and on the side:
    # x = c meets y = +-1 (y = c meets x = +-1) at z interpolated linearly along the boundary edge.
    h = 0.1
    found = []
    for c in sections:
        ends = net.points[[c.indices[0], c.indices[-1]]]
        for e in (c.indices[0], c.indices[-1]):
            assert e in boundary[0].indices
        const = [a for a in (0, 1) if np.allclose(ends[:, a], ends[0, a], atol=1e-12)]
        assert len(const) == 1
        a = const[0]
        found.append((a, round(float(ends[0, a]), 12)))
        x = ends[0, a]
        xa = np.floor(x / h + 10) * h - 1
        xb = xa + h
        z = 0.2 * (xa**2 + 1) + (x - xa) / h * 0.2 * (xb**2 - xa**2)
        np.testing.assert_allclose(np.sort(ends[:, 1 - a]), [-1, 1], atol=1e-12)
        np.testing.assert_allclose(ends[:, 2], z, atol=1e-12)
    assert sorted(found) == sorted([(0, x) for x in OPEN_X] + [(1, y) for y in OPEN_Y])
    # nodes: 5 sections x 2 ends on the boundary, and 3 x 2 crossings inside
    assert len(net.nodes) == 10 + 6
    assert truth.left_out == ()


def test_open_mesh_network_surfaces_as_the_height_field(open_sections):
    V, F, net, _ = open_sections
    disc = curvejax.discretize(net)
    assert disc.cycles.euler_characteristic == 1  # a disc
    s = curvejax.surface(net)
    err = np.abs(s.vertices[:, 2] - 0.2 * (s.vertices[:, 0] ** 2 + s.vertices[:, 1] ** 2))
    assert err.max() < 0.01


# -- bad input ---------------------------------------------------------------------------------


@pytest.mark.parametrize("planes, match", [
    (np.zeros((1, 4)), "non-zero normal"),
    (ex.axis_planes(x=[5.0]), "no two sections cross"),
])
def test_bad_planes_are_refused(planes, match):
    V, F = unit_sphere_mesh(400)
    with pytest.raises(OptionError, match=match):
        ex.section_network(V, F, planes)


def test_non_manifold_mesh_is_refused():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.raises(OptionError, match="not a manifold: its edge between vertices 0 and 1 has 3 faces"):
        ex.section_network(V, F, ex.axis_planes(x=[0.5]))


# -- the shared real network -------------------------------------------------------------------


@pytest.mark.skipif(not (SHARED / "spot").is_dir(), reason="needs ../shared/data/spot")
def test_spot_lies_on_its_truth_and_surfaces_at_the_default_spacing():
    """The issue's small cycles: spot.net used to stop at its default spacing with a two-vertex
    cycle; short segments are now sampled more finely (resample.MIN_INTERVALS)."""
    net, truth = ex.real_shape("spot", SHARED)
    assert len(net.curves) == 13 and len(net.points) == 2386
    assert metrics.percent_distance(net.points, truth.vertices, truth.faces).max() < 1e-6
    assert truth.diagonal == pytest.approx(2.5756, abs=1e-4)  # data/spot/README.md
    s = curvejax.surface(net)
    assert s.spacing == pytest.approx(net.median_spacing())
    d = metrics.percent_distance(s.vertices, truth.vertices, truth.faces)
    assert np.sqrt(np.mean(d**2)) < 0.5


def test_cow_front_is_an_open_network_on_its_truth():
    """A real shape cut here (pymeshlab's cow, split along z = 0.3): one boundary curve on the
    split plane, every sample on the mesh, the patches a disc's."""
    pytest.importorskip("pymeshlab")
    net, truth = ex.real_shape("cow-front")
    boundary = [c for c in net.curves if c.boundary]
    assert len(boundary) == 1
    np.testing.assert_allclose(net.points[boundary[0].indices][:, 2], 0.3, atol=1e-9)
    assert metrics.point_mesh_distance(net.points, truth.vertices, truth.faces).max() < 1e-12
    assert curvejax.discretize(net).cycles.euler_characteristic == 1
    assert all("meets no other curve" in line for line in truth.left_out)


def test_bored_bunny_stays_on_its_truth_where_a_curve_triangle_lies_flat_as_a_sliver():
    """At 1.5x its spacing the bored bunny's tessellation has a face of three curve vertices
    that its patch's plane flattens to a 0.16-degree sliver (its own triangle is not one). Its
    planar cotangent, in the Laplacian of the node it shares with the next patch, threw that
    patch's ``V*`` up to 18% of the diagonal off the shape; with the face's own geometry
    (``model.planar_corners``: it is under Triangle's bound) every vertex of the paper's surface stays within 3.5%."""
    pytest.importorskip("pymeshlab")
    from curvejax.model import Problem

    net, truth = ex.real_shape("bunny-bored")
    h = 1.5 * net.median_spacing()
    disc = curvejax.discretize(net, h)
    uv, F, c = disc.tessellation.uv, disc.tessellation.F, len(disc.resampling.points)
    a, b = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    twice_area = np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    sides = np.linalg.norm(uv - np.roll(uv, 1, axis=1), axis=2)
    # the sine of each face's smallest planar angle: 2 A / (longest side * the next one)
    s = twice_area / np.sort(sides, 1)[:, 1:].prod(1)
    sliver = (s < np.sin(np.radians(0.5))) & (F < c).all(1)
    assert sliver.any()  # the case this test is for
    corners = Problem.of(disc).corners
    np.testing.assert_array_equal(corners[sliver], disc.resampling.points[F[sliver]])
    with pytest.warns(UserWarning, match="folded"):
        s = curvejax.surface(net, spacing=h, refine=0)
    d = metrics.percent_distance(s.vertices, truth.vertices, truth.faces)
    assert d.max() < 3.5


def test_even_planes_are_evenly_spaced_in_the_box_and_shifted_by_the_offset():
    V = np.array([[0.0, -1.0, 2.0], [2.0, 1.0, 6.0]])
    P = ex.even_planes(V, 4)
    assert P.shape == (12, 4)
    np.testing.assert_array_equal(P[:, :3], np.repeat(np.eye(3), 4, axis=0))
    np.testing.assert_allclose(P[:4, 3], [0.25, 0.75, 1.25, 1.75])
    np.testing.assert_allclose(P[4:8, 3], [-0.75, -0.25, 0.25, 0.75])
    np.testing.assert_allclose(ex.even_planes(V, 4, 0.01)[8:, 3], [2.54, 3.54, 4.54, 5.54])


@pytest.mark.parametrize("name, vertices", [("bone", 24178), ("airplane", 21594)])
def test_the_bone_and_the_airplane_are_closed_meshes_of_genus_zero(name, vertices):
    """Without the vertices that no face of the files uses, Loop-subdivided (the bone twice,
    the airplane once): every edge between two faces, V - E + F = 2, every vertex on a face."""
    pytest.importorskip("pymeshlab")
    V, F = ex.sample_mesh(name)
    assert len(V) == vertices and np.array_equal(np.unique(F), np.arange(len(V)))
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    _, count = np.unique(E, axis=0, return_counts=True)
    assert (count == 2).all() and len(V) - len(count) + len(F) == 2


def test_an_unknown_sample_shape_is_refused_with_the_names():
    with pytest.raises(OptionError, match="unknown sample shape 'teapot'; choose one of 'bunny'"):
        ex.sample_mesh("teapot")
