"""Calibration of input normals: the point-to-triangle fit against libigl, its gradient against
central differences, and the recovery of a sphere from 15-degree noisy normals."""

import igl
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import curvejax
from curvejax import examples, metrics
from curvejax.calibrate import (Fit, _minimise, fit_loss, nearest_faces, nearest_point_weights,
                               point_triangle_squared_distance)
from curvejax.errors import OptionError

BACKENDS = ("direct", "cg")


def _sphere_targets(count, seed=1):
    X = np.random.default_rng(seed).standard_normal((count, 3))
    return X / np.linalg.norm(X, axis=1, keepdims=True)


def test_point_triangle_distance_matches_libigl():
    rng = np.random.default_rng(0)
    tri = rng.standard_normal((400, 3, 3))
    # points near, inside the prism of, and far from their triangle: every nearest feature
    p = tri.mean(1) + rng.standard_normal((400, 3)) * rng.choice([0.05, 0.5, 3.0], (400, 1))
    d2 = point_triangle_squared_distance(*map(jnp.asarray, (p, tri[:, 0], tri[:, 1], tri[:, 2])))
    expected = [igl.point_mesh_squared_distance(p[i:i + 1], tri[i], np.array([[0, 1, 2]]))[0][0]
                for i in range(len(p))]
    np.testing.assert_allclose(d2, expected, rtol=1e-10, atol=1e-14)


def test_fit_loss_over_all_faces_is_the_exact_mesh_distance():
    import gpytoolbox as gp

    V, F = gp.icosphere(2)
    X = 1.1 * _sphere_targets(300)
    all_faces = np.tile(np.arange(len(F)), (len(X), 1))
    exact = np.mean(metrics.point_mesh_distance(X, V, F) ** 2)
    assert float(fit_loss(jnp.asarray(V), jnp.asarray(F), jnp.asarray(X), jnp.asarray(all_faces))) == pytest.approx(exact, rel=1e-12)
    # the 8 faces with the nearest centroids hold the nearest face on this regular mesh
    near = nearest_faces(V, F, X)
    assert float(fit_loss(jnp.asarray(V), jnp.asarray(F), jnp.asarray(X), jnp.asarray(near))) == pytest.approx(exact, rel=1e-12)


def test_fit_loss_derivative_is_the_nearest_candidates():
    """The written-out derivative (through each target's nearest point) against JAX's own
    differentiation of the minimum over all candidates, in the vertices and the targets."""
    import gpytoolbox as gp

    V, F = gp.icosphere(2)
    rng = np.random.default_rng(3)
    V = V * (1 + 0.05 * rng.standard_normal((len(V), 1)))  # generic: every nearest face unique
    X = 1.05 * _sphere_targets(200)
    near = jnp.asarray(nearest_faces(V, F, X))
    V, F, X = map(jnp.asarray, (V, F, X))
    def plain(V, X):
        C = V[F[near]]
        return jnp.mean(jnp.min(point_triangle_squared_distance(X[:, None], C[..., 0, :], C[..., 1, :],
                                                                C[..., 2, :]), -1))

    ours = lambda V, X: fit_loss(V, F, X, near)  # noqa: E731
    assert float(ours(V, X)) == pytest.approx(float(plain(V, X)), rel=1e-14)
    for a, b in zip(jax.grad(ours, (0, 1))(V, X), jax.grad(plain, (0, 1))(V, X)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)
        assert float(jnp.abs(b).max()) > 1e-4  # the derivative is not trivially zero
    dV = jnp.asarray(rng.standard_normal(V.shape))
    np.testing.assert_allclose(jax.jvp(lambda V: ours(V, X), (V,), (dV,))[1],
                               jax.jvp(lambda V: plain(V, X), (V,), (dV,))[1], rtol=1e-12)
    # separate random triangles, two candidates each, points whose nearest feature is a face,
    # an edge or a vertex (as in the libigl test above)
    tri = rng.standard_normal((300, 3, 3))
    X = jnp.asarray(tri.mean(1) + rng.standard_normal((300, 3)) * rng.choice([0.05, 0.5, 3.0], (300, 1)))
    V, F = jnp.asarray(tri.reshape(-1, 3)), jnp.arange(900).reshape(300, 3)
    near = jnp.stack([jnp.arange(300), (jnp.arange(300) + 1) % 300], 1)
    zeros = (np.abs(nearest_point_weights(X, *(jnp.asarray(tri[:, i]) for i in range(3)))) < 1e-15).sum(1)
    assert min(np.bincount(zeros, minlength=3)[:3]) >= 30  # faces, edges and vertices all nearest
    for a, b in zip(jax.grad(ours, (0, 1))(V, X), jax.grad(plain, (0, 1))(V, X)):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-13)


def test_nearest_point_weights_and_degenerate_faces():
    """The weights are barycentric (non-negative, summing to 1) and give the nearest point: its
    squared distance is the distance libigl's test above checks. A zero-length edge and a
    collinear triangle among the candidates leave the loss and its gradient finite."""
    rng = np.random.default_rng(4)
    tri = jnp.asarray(rng.standard_normal((400, 3, 3)))
    p = jnp.asarray(tri.mean(1) + rng.standard_normal((400, 3)) * rng.choice([0.05, 0.5, 3.0], (400, 1)))
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    w = nearest_point_weights(p, a, b, c)
    assert float(w.min()) >= 0.0 and float(jnp.abs(w.sum(1) - 1).max()) < 1e-14
    q = w[:, :1] * a + w[:, 1:2] * b + w[:, 2:] * c
    np.testing.assert_allclose(jnp.sum((p - q) ** 2, 1), point_triangle_squared_distance(p, a, b, c),
                               rtol=1e-10, atol=1e-15)
    V = jnp.asarray([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 0], [2, 0, 0], [1, 1, 0]])
    F = jnp.asarray([[0, 1, 2], [3, 0, 1], [0, 1, 4]])  # a fine face; a zero-length edge; collinear
    X = jnp.asarray([[0.2, 0.2, 0.1], [0.6, -0.3, 0.2]])
    cand = jnp.asarray([[0, 1, 2], [2, 1, 0]])
    loss, (gV, gX) = jax.value_and_grad(fit_loss, (0, 2))(V, F, X, cand)
    assert np.isfinite(float(loss)) and np.isfinite(np.asarray(gV)).all() and np.isfinite(np.asarray(gX)).all()
    # the first target is nearest to the fine face's interior: distance 0.1, gradient 2 * 0.1 / 2
    np.testing.assert_allclose(gX[0], [0, 0, 0.1], atol=1e-15)


@pytest.fixture(scope="module")
def coarse():
    """A coarse sphere (spacing 0.1), its maps per solver and 15-degree noisy normals."""
    net = examples.sphere(spacing=0.1)
    fns = {b: curvejax.normals_to_vertices(net, solver=b)[0] for b in BACKENDS}
    return net, fns, examples.perturb_normals(net, 15.0, seed=0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_loss_gradient_matches_central_differences(coarse, backend):
    net, fns, noisy = coarse
    fit = Fit.of(fns[backend], noisy.normals, _sphere_targets(500))
    rng = np.random.default_rng(2)
    theta = jnp.asarray(0.01 * rng.standard_normal((len(net.points), 2)))
    d = jnp.asarray(rng.standard_normal(theta.shape))
    value_and_grad = jax.jit(jax.value_and_grad(fit.loss))  # one compilation serves both
    g = value_and_grad(theta)[1]
    eps = 1e-5
    fd = (value_and_grad(theta + eps * d)[0] - value_and_grad(theta - eps * d)[0]) / (2 * eps)
    # measured: relative differences of about 1e-9 (direct) and 2.5e-6 (cg, its tolerances)
    assert float(jnp.sum(g * d)) == pytest.approx(float(fd), rel=1e-6 if backend == "direct" else 1e-4)


def test_normals_stay_unit_and_turn_by_theta(coarse):
    net, fns, noisy = coarse
    fit = Fit.of(fns["direct"], noisy.normals, _sphere_targets(10))
    theta = jnp.asarray(np.random.default_rng(3).uniform(-1, 1, (len(net.points), 2)))
    n = np.asarray(fit.normals(theta))
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1, atol=1e-14)
    angle = np.arccos(np.clip(np.sum(n * noisy.normals, 1), -1, 1))
    np.testing.assert_allclose(angle, np.linalg.norm(theta, axis=1), atol=1e-7)


def test_calibration_recovers_the_sphere_3x_within_60_steps(coarse):
    net, fns, noisy = coarse
    fn = fns["direct"]
    c = len(fn.discretization.tessellation.constrained)
    rms = lambda V: metrics.summary(metrics.sphere_distance(np.asarray(V)[c:]))["rms"]  # noqa: E731
    X = _sphere_targets(2000)
    before = rms(fn(jnp.asarray(noisy.normals)))
    r = curvejax.calibrate_normals(noisy, X, steps=60, fn=fn)
    after = rms(r.surface.vertices)
    # measured: 0.0132 -> 0.0017 (8x) in 60 steps
    assert after <= before / 3
    assert r.steps == 60 and r.history.shape == (60,) and r.trajectory.shape == (60, len(net.points), 3)
    assert np.all(np.diff(r.history) <= 0)  # the loss of the accepted iterate never rises
    np.testing.assert_allclose(np.linalg.norm(r.normals, axis=1), 1, atol=1e-14)
    np.testing.assert_allclose(r.surface.vertices, fn(jnp.asarray(r.normals)), atol=1e-12)
    # the candidate faces sufficed: the loss is the exact distance to the whole mesh
    assert r.fit_rms == pytest.approx(np.sqrt(r.history[-1]), rel=1e-9)
    assert r.history[0] == pytest.approx(
        np.mean(metrics.point_mesh_distance(X, fn(jnp.asarray(noisy.normals)), r.surface.faces) ** 2), rel=1e-9)
    # another draw on the same map compiles nothing new
    compiled = _minimise._cache_size()
    curvejax.calibrate_normals(examples.perturb_normals(net, 5.0, seed=1), X, steps=60, fn=fn)
    assert _minimise._cache_size() == compiled


def test_calibration_errors(coarse):
    net, fns, noisy = coarse
    X = _sphere_targets(10)
    with pytest.raises(OptionError, match="unknown optimizer 'adam'; choose one of 'lbfgs', 'bfgs'"):
        curvejax.calibrate_normals(noisy, X, optimizer="adam", fn=fns["direct"])
    with pytest.raises(OptionError, match="steps"):
        curvejax.calibrate_normals(noisy, X, steps=0, fn=fns["direct"])
    with pytest.raises(OptionError, match="target_points"):
        curvejax.calibrate_normals(noisy, X[:, :2], fn=fns["direct"])
    with pytest.raises(OptionError, match="target_points"):
        curvejax.calibrate_normals(noisy, np.full((3, 3), np.nan), fn=fns["direct"])


@pytest.mark.slow
def test_calibration_study_quick_meets_the_bar(tmp_path, monkeypatch):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "experiments" / "calibration.py"
    monkeypatch.syspath_prepend(str(path.parent))  # as `python experiments/calibration.py` has it
    spec = importlib.util.spec_from_file_location("calibration_study", path)
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    rows = study.run(quick=True, out=tmp_path)
    assert study.bar_row(rows)["improvement_at_60"] >= study.BAR
    assert all(r["rms_after"] < r["rms_before"] for r in rows)
    assert (tmp_path / "calibration.png").is_file() and (tmp_path / "calibration.csv").is_file()
