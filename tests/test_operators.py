"""Cotangent Laplacian and mixed-Voronoi mass against libigl, and their closed-form behaviour."""

import gpytoolbox as gp
import igl
import jax.numpy as jnp
import numpy as np
import pytest

import curvejax  # noqa: F401  (float64)
from curvejax.operators import LaplacianPattern, cotangent_laplacian, laplacian_and_areas, voronoi_areas
from curvejax.sparse import to_scipy


@pytest.fixture(scope="module")
def jittered_sphere():
    V, F = gp.icosphere(3)
    rng = np.random.default_rng(0)
    return V + 0.03 * rng.standard_normal(V.shape), F.astype(np.int64)


def test_laplacian_matches_igl(jittered_sphere):
    V, F = jittered_sphere
    L = to_scipy(cotangent_laplacian(V[F], LaplacianPattern.of(F, len(V))))
    Li = igl.cotmatrix(V, F)
    assert abs(L - Li).max() <= 1e-12 * abs(Li).max()
    assert abs(L - L.T).max() == 0  # symmetric by construction
    assert np.abs(L @ np.ones(len(V))).max() < 1e-12  # rows sum to zero


def test_mass_matches_igl_voronoi(jittered_sphere):
    V, F = jittered_sphere
    M = np.asarray(voronoi_areas(jnp.asarray(V[F]), jnp.asarray(F), len(V)))
    Mi = igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_VORONOI).diagonal()
    np.testing.assert_allclose(M, Mi, rtol=1e-12)
    # mixed Voronoi areas tile the surface exactly
    area = 0.5 * np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    assert M.sum() == pytest.approx(area.sum(), rel=1e-12)


def test_planar_corners_give_same_weights_as_3d():
    # Weights depend only on the triangles' shapes: 2D corner coordinates of a planar mesh
    # and the same mesh embedded (rotated) in 3D give the same L and M.
    rng = np.random.default_rng(1)
    P = rng.uniform(size=(60, 2))
    import scipy.spatial

    F = scipy.spatial.Delaunay(P).simplices.astype(np.int64)
    R, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    V = np.c_[P, np.zeros(len(P))] @ R.T
    pat = LaplacianPattern.of(F, len(P))
    L2, L3 = (to_scipy(cotangent_laplacian(C, pat)) for C in (P[F], V[F]))
    assert abs(L2 - L3).max() < 1e-12
    M2, M3 = (np.asarray(voronoi_areas(jnp.asarray(C), jnp.asarray(F), len(P))) for C in (P[F], V[F]))
    np.testing.assert_allclose(M2, M3, rtol=1e-12)


def test_laplacian_of_position_on_sphere_is_minus_two_normal():
    # L x ~ -2 H n with H = 1/r: on a sphere of radius 2, M^-1 L_s x . n ~ -1.
    V, F = gp.icosphere(4)
    V = 2 * V
    L, M = laplacian_and_areas(V[F], F, len(V))
    lap_n = np.einsum("ij,ij->i", (L @ V) / M[:, None], V / 2)
    assert np.median(lap_n) == pytest.approx(-1.0, rel=1e-3)


def test_pattern_finds_the_open_boundary_and_the_components():
    from curvejax import examples

    V, F, bottom, top = examples.tube()
    n = len(V)
    pattern = LaplacianPattern.of(np.concatenate([F, F + n]), 2 * n)  # two tubes, apart
    rim = np.zeros(n, dtype=bool)
    rim[bottom] = rim[top] = True
    np.testing.assert_array_equal(pattern.open_boundary(), np.concatenate([rim, rim]))
    labels = pattern.components
    assert len(set(labels[:n])) == len(set(labels[n:])) == 1 and labels[0] != labels[n]


@pytest.mark.parametrize("F, n", [
    ([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]], 4),  # closed: no boundary
    ([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2], [0, 1, 4]], 5),  # a fin: edge 0-1 has 3 faces
    ([[0, 1, 2], [1, 0, 3], [0, 1, 4]], 5),  # three faces on one edge, nothing else
    ([[0, 1, 2], [0, 3, 4]], 5),  # a bowtie: vertex 0 is non-manifold
    ([[0, 2, 3], [2, 4, 3]], 7),  # vertices 1, 5 and 6 unreferenced
    ([[0, 1, 2], [0, 2, 1]], 3),  # the same face twice, flipped
])
def test_open_boundary_is_libigls_border(F, n):
    """open_boundary, which metrics and baselines.method4 use, flags what igl.is_border_vertex
    flags, on non-manifold meshes and with unreferenced vertices too (igl's list stops at the
    largest index used; the pattern's has all ``n``)."""
    F = np.array(F, np.int64)
    border = np.zeros(n, bool)
    flags = np.asarray(igl.is_border_vertex(F), bool)
    border[: len(flags)] = flags
    np.testing.assert_array_equal(LaplacianPattern.of(F, n).open_boundary(), border)
