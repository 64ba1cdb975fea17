"""curvejax.baselines.harmonic against libigl's igl.harmonic on the same mesh."""

import gpytoolbox as gp
import igl
import numpy as np
import pytest

from curvejax.baselines import harmonic
from curvejax.errors import OptionError


@pytest.fixture(scope="module")
def mesh():
    V, F = gp.icosphere(4)
    rng = np.random.default_rng(0)
    V = V * (1 + 0.05 * rng.standard_normal((len(V), 1)))
    b = np.flatnonzero(np.abs(V[:, 2]) < 0.15)
    return V, F.astype(np.int64), b, np.c_[V[b], np.sin(3 * V[b, 0])]


@pytest.mark.parametrize("k", [1, 2, 3])
def test_matches_igl(mesh, k):
    V, F, b, bc = mesh
    W = harmonic(V, F, b, bc, k)
    Wi = igl.harmonic(V, F, b, bc, k)
    assert np.abs(W - Wi).max() <= 1e-6 * np.abs(Wi).max()
    np.testing.assert_array_equal(W[b], bc)


def test_cg_matches_direct(mesh):
    V, F, b, bc = mesh
    a, c = harmonic(V, F, b, bc, 2, solver="direct"), harmonic(V, F, b, bc, 2, solver="cg")
    assert np.linalg.norm(a - c) <= 1e-8 * np.linalg.norm(a)


def test_closed_form_cases_on_a_plane():
    # x and y are discrete harmonic on a flat mesh, so k=1 reproduces them from the boundary;
    # constants are in the kernel of every power (L 1 = 0 on every row, boundary included).
    x, y = np.meshgrid(np.linspace(0, 1, 15), np.linspace(0, 1, 15))
    import scipy.spatial

    P = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    F = scipy.spatial.Delaunay(P[:, :2]).simplices.astype(np.int64)
    b = np.flatnonzero((P[:, 0] % 1 == 0) | (P[:, 1] % 1 == 0))
    assert np.abs(harmonic(P, F, b, P[b, :2], 1) - P[:, :2]).max() < 1e-12
    for k in (2, 3):
        assert np.abs(harmonic(P, F, b, np.full(len(b), 2.5), k) - 2.5).max() < 1e-10


def test_bad_k():
    V, F = gp.icosphere(1)
    with pytest.raises(OptionError):
        harmonic(V, F, np.array([0]), np.zeros((1, 1)), k=4)
