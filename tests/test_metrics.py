"""Distances to analytic surfaces and the Hausdorff distance, against closed forms."""

import gpytoolbox as gp
import numpy as np
import pytest

from curvejax import metrics


def test_sphere_and_torus_distances():
    rng = np.random.default_rng(0)
    d = rng.standard_normal((100, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t = rng.uniform(-0.5, 0.5, 100)
    np.testing.assert_allclose(metrics.sphere_distance((2 + t[:, None]) * d + 1.0, 2.0, 1.0), np.abs(t))
    u, v = rng.uniform(0, 2 * np.pi, (2, 100))
    n = np.c_[np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)]
    p = np.c_[4 * np.cos(u), 4 * np.sin(u), np.zeros(100)] + (2 + t[:, None]) * n
    np.testing.assert_allclose(metrics.torus_distance(p, 4, 2), np.abs(t), atol=1e-12)
    s = metrics.summary(np.array([3.0, 4.0]))
    assert s == {"min": 3.0, "max": 4.0, "mean": 3.5, "rms": pytest.approx(np.sqrt(12.5))}


def test_hausdorff_of_a_known_offset():
    V, F = gp.icosphere(3)
    # concentric icospheres: each vertex is nearest to its own copy, 0.05 away (the faces of the
    # inner one fall away below its vertices, and the outer's lie beyond the inner vertices)
    assert metrics.hausdorff(V, F, 1.05 * V, F) == pytest.approx(0.05, rel=1e-12)
    # a point just above a face's centre: its distance is to the face's plane, not a corner
    T = V[F[0]]
    n = np.cross(T[1] - T[0], T[2] - T[0])
    n /= np.linalg.norm(n)
    p = T.mean(0) + 0.01 * n
    assert metrics.point_mesh_distance(p[None], V, F)[0] == pytest.approx(0.01, rel=1e-9)
    # a translated plane: distance exactly the offset, symmetric
    x, y = np.meshgrid(np.linspace(0, 1, 8), np.linspace(0, 1, 8))
    P = np.c_[x.ravel(), y.ravel(), np.zeros(64)]
    import scipy.spatial

    Fp = scipy.spatial.Delaunay(P[:, :2]).simplices
    Q = P + [0, 0, 0.3]
    assert metrics.hausdorff(P, Fp, Q, Fp) == pytest.approx(0.3, abs=1e-12)
    # zero to rounding: a vertex's distance to its own triangles goes through its projection
    assert metrics.hausdorff(P, Fp, P, Fp) <= 4 * np.finfo(float).eps


def test_hausdorff_is_point_to_triangle():
    # the same square cut along either diagonal, and finer: every vertex of one lies on the
    # other, so the distance is 0, where a vertex-to-vertex distance would not be
    P = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    Q = np.r_[P, [[0.5, 0.5, 0.0], [0.5, 0, 0]]]
    F1 = np.array([[0, 1, 2], [0, 2, 3]])
    F2 = np.array([[0, 5, 4], [5, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]])
    assert metrics.hausdorff(P, F1, Q, F2) < 1e-15
    # lifting the centre of the second by 0.2: the farthest point is that vertex, 0.2 above
    Q[4, 2] = 0.2
    assert metrics.hausdorff(P, F1, Q, F2) == pytest.approx(0.2, rel=1e-12)


def test_mean_curvature_and_normal_angle_on_a_sphere():
    V, F = gp.icosphere(4)
    H = metrics.mean_curvature(2.0 * V, F)
    assert np.abs(H - 0.5).max() < 1e-4  # H = 1/r, the cotan formula is accurate on icospheres
    assert np.abs(metrics.mean_curvature(V, F[:, ::-1]) + 1).max() < 1e-4  # inward faces: H < 0
    # a cap: boundary vertices get no curvature
    cap = F[(V[F][:, :, 2] > 0).all(1)]
    Hc = metrics.mean_curvature(V, cap)
    border = np.asarray(__import__("igl").boundary_loop(cap))
    assert np.isnan(Hc[border]).all()
    inner = np.setdiff1d(np.unique(cap), border)
    assert np.abs(Hc[inner] - 1).max() < 1e-4
    # the exact normals deviate from the mesh's by the discretisation only; a rotation of the
    # normals by 10 degrees about the x axis shows up as 10 degrees at the poles
    assert metrics.normal_angle(V, V, F).max() < 0.5
    t = np.radians(10)
    R = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
    a = metrics.normal_angle(V @ R.T, V, F)
    pole = np.argmax(V[:, 2])
    assert a[pole] == pytest.approx(10, abs=0.5)


def _cylinder(k: int, rows: int):
    """A k-sided prism's side, ``rows`` rows of quads each split by a diagonal."""
    t = 2 * np.pi * np.arange(k) / k
    V = np.array([[np.cos(a), np.sin(a), z] for z in range(rows + 1) for a in t])
    F = []
    for z in range(rows):
        for i in range(k):
            a, b, c, d = z * k + i, z * k + (i + 1) % k, (z + 1) * k + (i + 1) % k, (z + 1) * k + i
            F += [[a, b, c], [a, c, d]]
    return V, np.array(F)


def test_adjacent_face_angles_on_a_prism():
    k, rows = 12, 4
    V, F = _cylinder(k, rows)
    a = metrics.adjacent_face_angles(V, F)
    # interior edges: k * rows vertical (between sides, 360/k apart), k * rows diagonals and
    # k * (rows - 1) horizontal ones (flat); the two rims are left out
    assert len(a) == k * rows * 2 + k * (rows - 1)
    assert np.sum(np.abs(a - 360 / k) < 1e-9) == k * rows
    assert np.sum(np.abs(a) < 1e-9) == len(a) - k * rows
    # a mesh moved onto itself keeps its angles; a bump pushed outwards is flattened back
    np.testing.assert_allclose(metrics.projected_face_angles(V, F, V, F), a, atol=1e-9)
    bumped = V.copy()
    bumped[2 * k + 3, :2] *= 1.2
    assert np.abs(metrics.adjacent_face_angles(bumped, F) - a).max() > 1.0
    np.testing.assert_allclose(metrics.projected_face_angles(bumped, F, V, F), a, atol=1e-9)
