"""The ellipsoid network, the analytic meshes (tube, irregular ellipsoid) and the noise model of
``curvejax.examples``, against their closed forms."""

import igl
import numpy as np
import pytest

from curvejax import examples as ex

AXES = (1.5, 1.0, 0.75)


def _implicit(P, axes):
    return np.sum(np.asarray(P) ** 2 / np.asarray(axes, float) ** 2, axis=1) - 1


def test_ellipsoid_network_lies_on_the_ellipsoid_with_exact_normals():
    net = ex.ellipsoid(AXES, spacing=0.05)
    np.testing.assert_allclose(_implicit(net.points, AXES), 0, atol=1e-14)
    grad = net.points / np.array(AXES) ** 2
    np.testing.assert_allclose(net.normals, grad / np.linalg.norm(grad, axis=1, keepdims=True), atol=1e-14)
    assert len(net.curves) == 3 and len(net.nodes) == 6
    np.testing.assert_allclose(np.sort(np.abs(net.points[net.nodes]).max(1)), np.repeat(np.sort(AXES), 2))
    # samples by arc length: the median gap is the requested spacing
    assert net.median_spacing() == pytest.approx(0.05, rel=0.05)


def test_sphere_is_three_great_circles_with_radial_normals():
    a = ex.sphere(radius=2.0, spacing=0.1)
    np.testing.assert_allclose(np.linalg.norm(a.points, axis=1), 2.0, rtol=1e-15)
    np.testing.assert_allclose(a.normals, a.points / 2.0, atol=1e-15)
    # each curve lies in a coordinate plane; the six nodes are the axes' ends
    assert len(a.curves) == 3 and len(a.nodes) == 6
    assert sorted(int(np.argmin(np.abs(a.points[c.indices]).max(0))) for c in a.curves) == [0, 1, 2]
    assert all(np.abs(a.points[c.indices]).min(0).min() < 1e-15 for c in a.curves)
    np.testing.assert_allclose(np.sort(np.abs(a.points[a.nodes]).max(1)), 2.0, rtol=1e-15)


def test_ellipsoid_mean_curvature_closed_forms():
    a, b, c = AXES
    P = np.array([[a, 0, 0], [0, b, 0], [0, 0, c]])
    # at the end of an axis the principal curvatures are a/b^2 and a/c^2 (and so on)
    expected = [(a / b**2 + a / c**2) / 2, (b / a**2 + b / c**2) / 2, (c / a**2 + c / b**2) / 2]
    np.testing.assert_allclose(ex.ellipsoid_mean_curvature(P, AXES), expected, rtol=1e-14)
    u = np.random.default_rng(0).standard_normal((50, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    np.testing.assert_allclose(ex.ellipsoid_mean_curvature(2.5 * u, (2.5,) * 3), 1 / 2.5, rtol=1e-14)


def test_ellipsoid_mean_curvature_matches_libigl_on_a_fine_mesh():
    import gpytoolbox as gp

    V, F = gp.icosphere(5)
    V = V * AXES
    _, _, k1, k2, _ = igl.principal_curvature(V, F)  # directions, values, bad vertices
    H = (k1 + k2) / 2
    np.testing.assert_allclose(np.abs(H), ex.ellipsoid_mean_curvature(V, AXES), rtol=0.02)


def _euler_and_loops(V, F):
    """Euler characteristic, boundary edges and directed half-edges of ``V, F``."""
    E = igl.edges(F)
    directed = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    und, count = np.unique(np.sort(directed, 1), axis=0, return_counts=True)
    return len(V) - len(E) + len(F), und[count == 1], directed


def test_tube_is_an_outward_annulus_with_the_circles_as_its_boundary():
    V, F, bottom, top = ex.tube(1.5, 3.0, 40)
    euler, boundary, directed = _euler_and_loops(V, F)
    assert euler == 0
    np.testing.assert_array_equal(np.unique(boundary), np.sort(np.concatenate([bottom, top])))
    assert len(np.unique(directed[:, 0] * len(V) + directed[:, 1])) == len(directed)  # oriented
    np.testing.assert_allclose(np.hypot(V[:, 0], V[:, 1]), 1.5)
    np.testing.assert_allclose(V[bottom, 2], -1.5)
    np.testing.assert_allclose(V[top, 2], 1.5)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    assert (np.einsum("ij,ij->i", n, V[F].mean(1) * [1, 1, 0]) > 0).all()
    rings = len(V) // 40
    assert rings % 2 == 1 and np.abs(V[(rings // 2) * 40:(rings // 2 + 1) * 40, 2]).max() < 1e-15
    # nearly equilateral: every edge within 15% of the circle's step
    E = igl.edges(F)
    length = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    assert length.max() / length.min() < 1.15


def test_irregular_ellipsoid_is_a_closed_outward_sphere_with_vertices_on_the_ellipsoid():
    V, F = ex.irregular_ellipsoid(AXES, 2000, seed=3)
    np.testing.assert_allclose(_implicit(V, AXES), 0, atol=1e-14)
    euler, boundary, _ = _euler_and_loops(V, F)
    assert euler == 2 and len(boundary) == 0
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    assert (np.einsum("ij,ij->i", n, V[F].mean(1)) > 0).all()
    area = np.linalg.norm(n, axis=1) / 2
    assert area.max() / area.min() > 100  # irregular: sizes differ by orders of magnitude
    assert (V[:, 0] > 0).mean() > 0.6  # and non-uniform: crowded towards +x


def test_add_noise_has_exactly_the_stated_size():
    net = ex.sphere(spacing=0.05)
    noisy = ex.add_noise(net, 0.05, seed=1)
    move = np.linalg.norm(noisy.points - net.points, axis=1)
    assert np.sqrt(np.mean(move**2)) == pytest.approx(0.05 * net.bounding_box_diagonal(), rel=1e-12)
    turn = np.arccos(np.clip(np.sum(noisy.normals * net.normals, 1), -1, 1))
    assert np.sqrt(np.mean(np.tan(turn) ** 2)) == pytest.approx(0.05, rel=1e-12)
    assert [len(c.indices) for c in noisy.curves] == [len(c.indices) for c in net.curves]
    np.testing.assert_array_equal(ex.add_noise(net, 0.05, seed=1).points, noisy.points)
    # correlated: neighbouring samples move alike; with correlation 0 they do not
    for correlation, lo, hi in ((0.1, 0.95, 1.0), (0.0, -0.2, 0.2)):
        d = ex.add_noise(net, 0.05, correlation, seed=2).points - net.points
        c = net.curves[0].indices
        r = np.sum(d[c[:-1]] * d[c[1:]]) / np.sqrt(np.sum(d[c[:-1]] ** 2) * np.sum(d[c[1:]] ** 2))
        assert lo < r < hi
