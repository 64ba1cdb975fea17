"""The baselines of Section 4.2 (biharmonic, triharmonic, method (4)) against closed forms:
a plane patch, a paraboloid, a sphere cap against libigl, and the constrained minimiser."""

import gpytoolbox as gp
import igl
import numpy as np
import pytest
import scipy.linalg
import scipy.sparse
import scipy.sparse.csgraph
import scipy.sparse.linalg

import curvejax
from curvejax import baselines, examples
from curvejax.errors import OptionError
from curvejax.operators import laplacian_and_areas
from curvejax.propagate import biharmonic_matrix

METHODS = ("ours", "biharmonic", "triharmonic", "method4")


def _rings(F, seed, k):
    """Vertices within ``k`` edges of ``seed`` (bool mask)."""
    A = igl.adjacency_matrix(F)
    mask = np.asarray(seed, bool).copy()
    for _ in range(k - 1):
        mask |= (A @ mask.astype(float)) > 0
    return mask


def _grid(n=17, jitter=0.0, seed=0):
    """A flat square grid on [0,1]^2 (n x n vertices), each square cut along the same diagonal
    (right triangles, counter-clockwise seen from +z); interior vertices moved by ``jitter``
    times the grid step at most, except on the line x = 1/2."""
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    P = np.c_[x.ravel(), y.ravel()]
    inner = (P > 0).all(1) & (P < 1).all(1) & (P[:, 0] != 0.5)  # keep the line x = 1/2
    P[inner] += jitter / n * np.random.default_rng(seed).uniform(-1, 1, (inner.sum(), 2))
    i, j = np.meshgrid(np.arange(n - 1), np.arange(n - 1))
    a = (j * n + i).ravel()  # lower-left corner of each square
    F = np.r_[np.c_[a, a + 1, a + n + 1], np.c_[a, a + n + 1, a + n]]
    return np.c_[P, np.zeros(len(P))], F


def _constraints(V, F, rings):
    """``rings`` rings of the boundary plus the line x = 1/2 (the "curves")."""
    border = np.zeros(len(V), bool)
    border[np.asarray(igl.boundary_loop(F))] = True
    return np.flatnonzero(_rings(F, border, rings) | (np.abs(V[:, 0] - 0.5) < 1e-9))


def test_plane_patch_every_method():
    # A flat irregular patch, constrained on three boundary rings and an interior line: each
    # method reproduces the plane exactly (linear precision of the cotangent Laplacian on flat
    # meshes; formula (1) vanishes there, so method (4)'s b1 = 0).
    V, F = _grid(jitter=0.3)
    b = _constraints(V, F, 3)
    up = np.tile([0.0, 0.0, 1.0], (len(b), 1))
    for method in METHODS:
        s = curvejax.surface_mesh(V, F, b, V[b], up, method=method)
        assert np.abs(s.vertices - V).max() < 1e-9, method


def test_paraboloid_with_planar_weights():
    # z = x^2 + y^2 over a regular right-triangle grid: the planar cotangent Laplacian of the
    # paraboloid is exactly (0, 0, 4) at every interior vertex, so it is biharmonic and
    # triharmonic; each baseline rebuilds it from its constraints on the planar weights.
    V0, F = _grid()
    P = V0.copy()
    P[:, 2] = P[:, 0] ** 2 + P[:, 1] ** 2
    up = np.tile([0.0, 0.0, 1.0], (len(V0), 1))
    for method, rings in (("biharmonic", 2), ("triharmonic", 3)):
        b = _constraints(V0, F, rings)
        s = curvejax.surface_mesh(V0, F, b, P[b], up[b], method=method)
        assert np.abs(s.vertices - P).max() < 1e-10, method
    # method (4) with b1 = Delta v = (0, 0, 4) on the curve vertices, curves first
    b = _constraints(V0, F, 2)
    order = np.r_[b, np.setdiff1d(np.arange(len(V0)), b)]
    rank = np.argsort(order)
    L, M = laplacian_and_areas(V0[order][rank[F]], rank[F], len(V0))
    b1 = np.tile([0.0, 0.0, 4.0], (len(b), 1))
    V = baselines.method4(L, M, rank[F], P[b], b1)
    assert np.abs(V - P[order]).max() < 1e-10
    # a wrong curvature is met exactly where imposed (the interior line, whose vertices have
    # four free neighbours each): the constraints bite
    V = baselines.method4(L, M, rank[F], P[b], 2 * b1)
    line = np.flatnonzero((np.abs(P[b, 0] - 0.5) < 1e-9) & (P[b, 1] > 0.2) & (P[b, 1] < 0.8))
    assert len(line) >= 8
    np.testing.assert_allclose((L @ V)[line] / M[line, None], 2 * b1[line], atol=1e-8)
    assert np.abs(V - P[order]).max() > 1e-3


@pytest.fixture(scope="module")
def cap():
    """The upper half of an icosphere, constrained on the two rings at its boundary and on an
    edge path from it to the pole (curve vertices first)."""
    V, F = gp.icosphere(3)
    keep_faces = (V[F][:, :, 2] > -0.05).all(1)
    used = np.unique(F[keep_faces])
    rank = np.full(len(V), -1)
    rank[used] = np.arange(len(used))
    V, F = V[used], rank[F[keep_faces]]
    border = np.zeros(len(V), bool)
    border[np.asarray(igl.boundary_loop(F))] = True
    curve = _rings(F, border, 2)
    ends = [np.argmax(np.where(curve, V[:, 0], -np.inf)), np.argmax(V[:, 2])]  # ring to pole
    _, pred = scipy.sparse.csgraph.dijkstra(igl.adjacency_matrix(F), indices=ends[0],
                                            return_predecessors=True)
    v = ends[1]
    while v != ends[0]:
        curve[v] = True
        v = pred[v]
    curve[v] = True
    order = np.r_[np.flatnonzero(curve), np.flatnonzero(~curve)]
    rank = np.argsort(order)
    return V[order], rank[F], int(curve.sum())


@pytest.mark.parametrize("method,k", [("biharmonic", 2), ("triharmonic", 3)])
def test_sphere_cap_matches_libigl(cap, method, k):
    V, F, c = cap
    b = np.arange(c)
    s = curvejax.surface_mesh(V, F, b, V[b], V[b], method=method)
    W = igl.harmonic(V, F, b, V[b], k)
    assert np.abs(s.vertices - W).max() < 1e-8


def test_method4_is_the_constrained_minimiser(cap):
    # On the sphere cap with the exact mean curvature normal b1 = -2 n: the KKT solution equals
    # the minimiser of V^T Q V over the affine set of the constraints, computed independently
    # with a dense null-space basis.
    V, F, c = cap
    n = len(V)
    L, M = laplacian_and_areas(V[F], F, n)
    b1 = -2 * V[:c]
    W = baselines.method4(L, M, F, V[:c], b1)
    Q = biharmonic_matrix(L, M).toarray()
    Ld = L.toarray()
    border = np.asarray(igl.is_border_vertex(F), bool)
    rows = [i for i in range(c) if np.count_nonzero(Ld[i, c:]) >= baselines.MIN_FREE_NEIGHBOURS
            and not border[i]]
    assert len(rows) >= 8  # the path's vertices, which have free neighbours on both sides
    C = Ld[rows][:, c:]
    d = M[rows, None] * b1[rows] - Ld[rows][:, :c] @ V[:c]
    Z = scipy.linalg.null_space(C)
    Vp = np.linalg.lstsq(C, d, rcond=None)[0]
    Qff, Qfc = Q[c:, c:], Q[c:, :c]
    y = -np.linalg.solve(Z.T @ Qff @ Z, Z.T @ (Qff @ Vp + Qfc @ V[:c]))
    np.testing.assert_allclose(W[c:], Vp + Z @ y, atol=1e-8)
    np.testing.assert_allclose((Ld @ W)[rows] / M[rows, None], b1[rows], atol=1e-7)


def _planar_harmonic(tess, X_c, k):
    """libigl's ``k``-harmonic interpolant of ``X_c`` on the tessellation's merged mesh, with
    the cotangent weights and Voronoi areas of each patch's own planar triangulation (libigl's
    ``cotmatrix`` and ``massmatrix`` on ``flat_patches``, each face summed into the merged
    vertices it stands for)."""
    Vf, Ff = tess.flat_patches()
    n, c = len(tess.V0), len(X_c)
    merged = np.zeros(len(Vf), np.int64)
    merged[Ff.ravel()] = tess.F.ravel()  # flat face f is merged face f
    P = scipy.sparse.csr_matrix((np.ones(len(Vf)), (merged, np.arange(len(Vf)))), shape=(n, len(Vf)))
    L = P @ igl.cotmatrix(Vf, Ff) @ P.T
    M = P @ igl.massmatrix(Vf, Ff, igl.MASSMATRIX_TYPE_VORONOI).diagonal()
    Q = L
    for _ in range(k - 1):
        Q = Q @ scipy.sparse.diags(1.0 / M) @ L
    Q = scipy.sparse.csr_matrix(Q)
    X_f = scipy.sparse.linalg.spsolve(Q[c:, c:].tocsc(), -(Q[c:, :c] @ X_c))
    return np.r_[X_c, X_f]


def test_baselines_through_surface():
    # Same mesh and constraints as ours; the biharmonic and triharmonic baselines are libigl's
    # interpolants with the planar triangulations' weights (biharmonic: V* itself); method4
    # differs from both.
    net = examples.sphere(spacing=0.1)
    out = {m: curvejax.surface(net, method=m) for m in METHODS}
    for m, s in out.items():
        np.testing.assert_array_equal(s.faces, out["ours"].faces)
        np.testing.assert_array_equal(s.vertices[: len(s.constrained)], out["ours"].vertices[: len(s.constrained)])
    np.testing.assert_array_equal(out["biharmonic"].vertices, out["ours"].initial_vertices)
    tess = curvejax.discretize(net).tessellation
    X_c = out["ours"].vertices[: len(out["ours"].constrained)]
    for m, k in (("biharmonic", 2), ("triharmonic", 3)):
        assert np.abs(out[m].vertices - _planar_harmonic(tess, X_c, k)).max() < 1e-9, m
    assert np.abs(out["triharmonic"].vertices - out["biharmonic"].vertices).max() > 1e-3
    assert np.abs(out["method4"].vertices - out["biharmonic"].vertices).max() > 1e-3


def test_baseline_options_are_checked():
    net = examples.sphere(spacing=0.2)
    with pytest.raises(OptionError, match="differentiable"):
        curvejax.normals_to_vertices(net, method="method4")
    with pytest.raises(OptionError, match="soft"):
        curvejax.surface(net, method="triharmonic", soft_weight=1.0)
    with pytest.raises(OptionError, match="unknown"):
        baselines.baseline_matrices("quadharmonic", *laplacian_and_areas(
            np.eye(3)[None], np.array([[0, 1, 2]]), 3))
