"""``experiments/refinement_normals.py``'s shape operators at the curve vertices and the
first-order extension of the curves' normals, against the sphere's and the torus's closed forms."""

import sys
from pathlib import Path

import numpy as np
import pytest

from curvejax import examples
from curvejax.model import Problem, discretize

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import refinement_normals as rn  # noqa: E402


def _tangent_projectors(N):
    return np.eye(3)[None] - N[:, :, None] * N[:, None, :]


def test_sphere_shape_operators_from_the_nodes_and_from_the_truth():
    """On the unit sphere (outward normals ``n = x``, so ``S = -(I - n n')``) both estimates of
    the cross curvature are the truth's -1, and the curves' own derivative gives the rest."""
    res = discretize(examples.sphere()).resampling
    truth = -_tangent_projectors(res.normals)
    for S in (rn.curve_shape_operators(res), rn.curve_shape_operators(res, rn.unit)):
        err = np.linalg.norm(S - truth, axis=(1, 2)) / np.sqrt(2)
        assert np.median(err) < 1e-3 and err.max() < 2e-2


def test_torus_cross_curvature_interpolated_from_the_nodes():
    """The torus's curves are lines of curvature. Across a parallel the curvature is the
    meridian's, ``-1/r`` everywhere, which the nodes give exactly; across a meridian it is the
    parallel's normal curvature ``-cos(v) / (R + r cos(v))``, which varies between the nodes
    and which only the truth's normals give exactly."""
    R, r = 4.0, 2.0
    res = discretize(examples.torus()).resampling
    X, N = res.points, res.normals
    rho = np.linalg.norm(X[:, :2], axis=1)
    cos_v = (rho - R) / r
    inner, on_parallel, t = np.zeros(len(X), bool), np.zeros(len(X), bool), np.zeros_like(X)
    for seg in res.segments:
        v = seg.vertices
        inner[v[1:-1]] = True
        on_parallel[v[1:-1]] = np.ptp(X[v, 2]) < 1e-9  # a parallel keeps its height
        t[v[1:-1]] = X[v[2:]] - X[v[:-2]]
    t, N = t[inner], N[inner]
    b = np.cross(N, rn.unit(t - np.sum(t * N, 1, keepdims=True) * N))  # across the curve
    truth = rn.truth_normals("torus")
    across = {}
    for name, S in (("nodes", rn.curve_shape_operators(res)), ("truth", rn.curve_shape_operators(res, truth))):
        across[name] = np.einsum("ka,kab,kb->k", b, S[inner], b)
    parallel, cos_v = on_parallel[inner], cos_v[inner]
    meridian = ~parallel
    assert parallel.sum() > 100 and meridian.sum() > 100
    for name in across:
        np.testing.assert_allclose(across[name][parallel], -1 / r, atol=2e-3)
    exact = -cos_v / (R + r * cos_v)
    assert np.abs(across["truth"][meridian] - exact[meridian]).max() < 2e-3
    # between the nodes the interpolation errs, but it is a curvature, not noise
    err = np.abs(across["nodes"][meridian] - exact[meridian])
    assert 0.01 < err.max() < np.abs(exact[meridian]).max()


@pytest.mark.parametrize("exact", [None, rn.unit])
def test_first_order_ring_on_the_sphere(exact):
    """The ring one edge from the curves, extended to first order from them: within the second
    order's error of the sphere's normals, and closer than the curve neighbours' own normals."""
    disc = discretize(examples.sphere())
    problem = Problem.of(disc)
    V, F, c = disc.tessellation.V0, problem.F, len(problem.X_c)
    V = rn.unit(V)  # the planar mesh lifted onto the sphere
    hops = rn.hops_from_curves(F, problem.n, c)
    ring = hops == 1
    N_c = disc.resampling.normals
    S = rn.curve_shape_operators(disc.resampling, exact)
    angle = lambda A, B: np.degrees(np.arccos(np.clip(np.sum(A * B, 1), -1, 1)))  # noqa: E731
    first = angle(rn.first_order_ring(V, F, c, N_c, S, ring), V[ring])
    zeroth = angle(rn.first_order_ring(V, F, c, N_c, np.zeros_like(S), ring), V[ring])
    assert np.sqrt(np.mean(first ** 2)) < 0.05 * np.sqrt(np.mean(zeroth ** 2))
