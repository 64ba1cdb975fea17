"""The variational surface (Section 3.4) against the analytic sphere and torus, and its
differentiable map from input normals to vertices."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import curvejax
from curvejax import examples, metrics

SHARED = Path(__file__).resolve().parents[1].parent / "shared"


@pytest.fixture(scope="module")
def table1_sphere():
    return curvejax.surface(examples.sphere(spacing=0.0255))


def _free_summary(s, dist, V=None):
    c = len(s.constrained)
    return metrics.summary(dist((s.vertices if V is None else V)[c:]))


def test_sphere_default_beats_the_paper(table1_sphere):
    s = table1_sphere
    err = _free_summary(s, metrics.sphere_distance)
    paper = _free_summary(curvejax.surface(examples.sphere(spacing=0.0255), refine=0), metrics.sphere_distance)
    # Table 1 (the paper's method: rms 0.0343, max 0.0502). Measured: the paper's one-shot
    # surface rms 0.000435, max 0.00113; the default (its fitted round) rms 3.4e-5, max 1.5e-4
    assert paper["rms"] <= 0.00045 and paper["max"] <= 0.0012
    assert err["rms"] <= 1e-4 and err["max"] <= 5e-4
    assert err["rms"] <= paper["rms"] / 8
    assert abs(len(s.constrained) - 738) <= 74 and abs(s.n_free - 19545) <= 0.2 * 19545
    # the result interpolates the resampled curves exactly (hard constraints)
    net = examples.sphere(spacing=0.0255)
    rs = curvejax.discretize(net).resampling
    np.testing.assert_array_equal(s.vertices[: len(s.constrained)], rs.points)


def test_sphere_planar_weights(table1_sphere):
    s = curvejax.surface(examples.sphere(spacing=0.0255), laplacian="planar")
    err = _free_summary(s, metrics.sphere_distance)
    biharmonic = _free_summary(s, metrics.sphere_distance, s.initial_vertices)
    # measured: rms 0.0111 (planar) against the biharmonic V* 0.0180
    assert err["rms"] <= 0.02
    assert err["rms"] < biharmonic["rms"]


def test_torus_default_beats_biharmonic():
    s = curvejax.surface(examples.torus())
    err = _free_summary(s, metrics.torus_distance)
    biharmonic = _free_summary(s, metrics.torus_distance, s.initial_vertices)
    # Table 1, no worse than 0.0045 (measured 0.00449, no round taken), against the
    # biharmonic 0.0748 on the same mesh
    assert err["rms"] <= 0.0045
    assert err["rms"] <= biharmonic["rms"] / 15


def test_method_biharmonic_returns_v_star():
    net = examples.sphere(spacing=0.1)
    a = curvejax.surface(net, method="biharmonic")
    b = curvejax.surface(net)
    np.testing.assert_array_equal(a.vertices, b.initial_vertices)


def test_surface_outputs_are_consistent(table1_sphere):
    s = table1_sphere
    n = len(s.vertices)
    assert s.faces.shape[1] == 3 and s.faces.max() == n - 1
    np.testing.assert_allclose(np.linalg.norm(s.normals, axis=1), 1, atol=1e-12)
    # propagated normals are close to the exact ones, and faces turn outwards
    assert np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", s.normals, s.vertices / np.linalg.norm(
        s.vertices, axis=1, keepdims=True)), -1, 1))).max() < 1.0
    V, F = s.vertices, s.faces
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    assert np.all(np.einsum("ij,ij->i", fn, V[F].mean(1)) > 0)
    # h ~ 2 H = 2 on the unit sphere
    assert np.median(s.mean_curvature) == pytest.approx(2.0, rel=0.02)
    assert set(s.timings) >= {"resample", "cycles", "tessellate", "factorize", "solve"}


def test_soft_constraints_move_curve_points_but_not_nodes():
    net = examples.sphere(spacing=0.1)
    hard = curvejax.surface(net)
    soft = curvejax.surface(net, soft_weight=10.0)
    k = len(net.nodes)
    c = len(hard.constrained)
    np.testing.assert_array_equal(soft.vertices[:k], hard.vertices[:k])
    moved = np.linalg.norm(soft.vertices[k:c] - hard.vertices[k:c], axis=1)
    assert moved.max() > 0
    # exact input: soft constraints stay near the exact curves, and a large weight tends to hard
    assert metrics.sphere_distance(soft.vertices).max() < 0.01
    stiff = curvejax.surface(net, soft_weight=1e9)
    assert np.abs(stiff.vertices - hard.vertices).max() < 1e-5


def test_rigid_motion_and_scale_equivariance():
    net = examples.torus(spacing=0.5)
    rng = np.random.default_rng(3)
    R, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    R *= np.sign(np.linalg.det(R))
    t, k = np.array([1.0, -2.0, 0.5]), 2.5
    moved = curvejax.CurveNetwork(k * net.points @ R.T + t, net.normals @ R.T, net.curves)
    for options in ({}, {"soft_weight": 1.0}):
        a = curvejax.surface(net, **options)
        b = curvejax.surface(moved, spacing=k * net.median_spacing(), **options)
        np.testing.assert_allclose(b.vertices, k * a.vertices @ R.T + t, atol=1e-8 * k * 6)


@pytest.fixture(scope="module")
def coarse_fn():
    net = examples.sphere(spacing=0.12)
    return net, {b: curvejax.normals_to_vertices(net, solver=b) for b in ("direct", "cg")}


def test_fn_reproduces_surface(coarse_fn):
    net, fns = coarse_fn
    fn, n0 = fns["direct"]
    np.testing.assert_allclose(jax.jit(fn)(n0), curvejax.surface(net).vertices, rtol=0, atol=1e-12)


def test_direct_and_cg_agree(coarse_fn):
    _, fns = coarse_fn
    (fd, n0), (fc, _) = fns["direct"], fns["cg"]
    a, b = fd(n0), fc(n0)
    assert jnp.linalg.norm(a - b) <= 1e-8 * jnp.linalg.norm(a)


@pytest.mark.parametrize("backend", ["direct", "cg"])
def test_gradient_matches_central_differences(coarse_fn, backend):
    net, fns = coarse_fn
    fn, n0 = fns[backend]
    rng = np.random.default_rng(4)
    w = jnp.asarray(rng.standard_normal(fn(n0).shape))
    d = jnp.asarray(rng.standard_normal(n0.shape))
    loss = lambda n: jnp.sum(w * fn(n))  # noqa: E731
    g = jax.jit(jax.grad(loss))(n0)
    eps = 1e-5
    fd = (loss(n0 + eps * d) - loss(n0 - eps * d)) / (2 * eps)
    # measured: relative differences of 2.1e-8 (direct) and 9.1e-6 (cg, its tolerances)
    assert float(jnp.sum(g * d)) == pytest.approx(float(fd), rel=1e-6 if backend == "direct" else 1e-4)


@pytest.mark.skipif(not (SHARED / "data/lilium/lilium.net").exists(), reason="needs ../shared")
def test_lilium_surface_is_an_oriented_manifold_with_one_boundary_loop():
    net = curvejax.read_net(SHARED / "data/lilium/lilium.net")
    s = curvejax.surface(net)
    F = s.faces
    directed = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    key = directed[:, 0] * len(s.vertices) + directed[:, 1]
    assert len(np.unique(key)) == len(key)  # no directed edge twice: consistently oriented
    und, count = np.unique(np.sort(directed, 1), axis=0, return_counts=True)
    assert set(count) == {1, 2}
    boundary = und[count == 1]
    # the boundary edges form one loop, on curve vertices of the tagged boundary curve
    assert np.all(np.bincount(boundary.ravel())[np.unique(boundary)] == 2)
    import scipy.sparse as sp
    import scipy.sparse.csgraph as csg

    G = sp.coo_matrix((np.ones(len(boundary)), (boundary[:, 0], boundary[:, 1])), shape=(len(s.vertices),) * 2)
    ncomp, labels = csg.connected_components(G, directed=False)
    assert len(np.unique(labels[np.unique(boundary)])) == 1
    assert np.all(np.unique(boundary) < len(s.constrained))
    rs = curvejax.discretize(net).resampling
    np.testing.assert_array_equal(s.vertices[: len(s.constrained)], rs.points)
    assert np.isfinite(s.vertices).all()


def test_surface_mesh_on_a_given_sphere_mesh():
    import gpytoolbox as gp

    V, F = gp.icosphere(4)
    rng = np.random.default_rng(5)
    b = np.flatnonzero((np.abs(V) < 0.04).any(1))  # three bands around great circles
    V0 = V.copy()
    free = np.setdiff1d(np.arange(len(V)), b)
    V0[free] *= 1 + 0.05 * rng.standard_normal((len(free), 1))  # a bumpy initial mesh
    s = curvejax.surface_mesh(V0, F, b, V[b], V[b])
    np.testing.assert_array_equal(s.vertices[b], V[b])
    np.testing.assert_array_equal(s.constrained, b)
    err = metrics.summary(metrics.sphere_distance(s.vertices[free]))
    bih = metrics.summary(metrics.sphere_distance(s.initial_vertices[free]))
    # measured: rms 3.7e-4 against the biharmonic 6.5e-3
    assert err["rms"] < 1e-3 and err["rms"] < bih["rms"] / 10
    with pytest.raises(curvejax.errors.OptionError, match="one row per entry of b"):
        curvejax.surface_mesh(V0, F, b, V[b][:-1], V[b])


@pytest.mark.parametrize("degrees", [-30.0, 0.0, 30.0])
def test_open_boundary_rows_follow_the_prescribed_normals(degrees):
    # Figure 1's tube: two circles with normals turned by `degrees` (outwards when > 0). With
    # the full mean curvature vector as the target on the open boundary, the surface leaves
    # the rim at the prescribed angle (measured -30.0, -0.1, +29.9 degrees; with the scalar
    # target there it left at 0 whatever the normals).
    V, F, bottom, top = examples.tube(1.0, 2.0, 64)
    b = np.concatenate([bottom, top])
    radial = V[b] * [1.0, 1.0, 0.0]
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    a = np.deg2rad(degrees)
    normals = np.cos(a) * radial + np.sin(a) * np.sign(V[b, 2:3]) * [0.0, 0.0, 1.0]
    s = curvejax.surface_mesh(V, F, b, V[b], normals)
    ring = np.arange(len(V)) // 64
    top_ring = ring.max()
    dr = np.hypot(*s.vertices[ring == top_ring - 1, :2].T).mean() - 1.0
    dz = s.vertices[ring == top_ring - 1, 2].mean() - 1.0
    assert np.degrees(np.arctan2(dr, -dz)) == pytest.approx(degrees, abs=1.0)
    # The rings crowd towards the rim (a tangential effect: first ring 0.009 below it instead
    # of 0.083), but no longer collapse onto it (0.002 with the scalar target).
    assert -dz > 0.005
