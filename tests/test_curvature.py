"""Formula (1) and its normalisation: an exact sphere with exact normals minimises energy (2)."""

import gpytoolbox as gp
import jax.numpy as jnp
import numpy as np
import pytest

import curvejax  # noqa: F401
from curvejax.curvature import mean_curvature_vectors, scalar_curvature
from curvejax.operators import laplacian_and_areas, voronoi_areas
from curvejax.energy import energy_matrices


def _hvec(V, N, F):
    n = len(V)
    A = voronoi_areas(jnp.asarray(V[F]), jnp.asarray(F), n)
    return np.asarray(mean_curvature_vectors(jnp.asarray(V), jnp.asarray(N), jnp.asarray(F), A, n))


@pytest.mark.parametrize("radius", [1.0, 3.0])
def test_formula1_halved_is_twice_mean_curvature(radius):
    V, F = gp.icosphere(4)
    N = V.copy()
    h = _hvec(radius * V, N, F)
    hn = np.einsum("ij,ij->i", h, N)
    # hvec ~ 2 H n = (2/r) n
    assert hn.mean() == pytest.approx(2 / radius, rel=1e-3)
    assert hn.std() < 0.01 * 2 / radius
    np.testing.assert_allclose(scalar_curvature(jnp.asarray(h), jnp.asarray(N), "norm"),
                               np.linalg.norm(h, axis=1))


def test_flat_and_concave_signs():
    # A plane: zero curvature. The inside of a sphere (normals pointing in): signed h < 0,
    # while the paper's |h| stays positive.
    V, F = gp.icosphere(3)
    Ninv = -V
    h = _hvec(V, Ninv, F[:, ::-1])  # faces turned to agree with the inward normals
    s = np.asarray(scalar_curvature(jnp.asarray(h), jnp.asarray(Ninv), "signed"))
    u = np.asarray(scalar_curvature(jnp.asarray(h), jnp.asarray(Ninv), "norm"))
    assert np.all(s < -1.5) and np.all(u > 1.5)  # -2 up to this coarse mesh's error
    x, y = np.meshgrid(np.linspace(0, 1, 12), np.linspace(0, 1, 12))
    P = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    import scipy.spatial

    Fp = scipy.spatial.Delaunay(P[:, :2]).simplices
    hp = _hvec(P, np.tile([0, 0, 1.0], (len(P), 1)), Fp)
    interior = (P[:, 0] > 0) & (P[:, 0] < 1) & (P[:, 1] > 0) & (P[:, 1] < 1)
    assert np.abs(hp[interior]).max() < 1e-12


def _solve_sphere(factor):
    """Free vertices of an icosphere minimising (2) with h scaled by ``factor``; the curve-like
    band vertices fixed. Returns the max distance of the free vertices to the sphere."""
    V, F = gp.icosphere(4)
    fixed = np.flatnonzero((np.abs(V) < 0.05).any(1))
    free = np.setdiff1d(np.arange(len(V)), fixed)
    n = len(V)
    L, M = laplacian_and_areas(V[F], F, n)
    h = factor * np.einsum("ij,ij->i", _hvec(V, V, F), V)
    Q, G, _ = energy_matrices(L, M, "area")
    import scipy.sparse.linalg as sla

    rhs = -(Q[free][:, fixed] @ V[fixed]) - (G @ (h[:, None] * V))[free]
    Vf = sla.spsolve(Q[free][:, free].tocsc(), rhs)
    return np.abs(np.linalg.norm(Vf, axis=1) - 1).max()


def test_exact_sphere_is_a_minimiser():
    err = {f: _solve_sphere(f) for f in (0.9, 1.0, 1.1, 2.0)}
    # With the written normalisation the solve returns the sphere to discretisation error
    # (measured 6.2e-4) ...
    assert err[1.0] < 1e-3
    # ... a 10% error in the factor is clearly worse (measured 1.7e-3, 1.5e-3), and formula (1)
    # as printed, without the 1/2, far worse.
    assert err[0.9] > 2 * err[1.0] and err[1.1] > 2 * err[1.0]
    assert err[2.0] > 20 * err[1.0]


def test_cotan_mean_curvature_on_a_sphere():
    from curvejax.curvature import cotan_mean_curvature_vectors

    V, F = gp.icosphere(4)
    h = np.asarray(cotan_mean_curvature_vectors(3 * V, F))
    np.testing.assert_allclose(np.median(np.einsum("ij,ij->i", h, V)), 2 / 3, rtol=1e-3)


@pytest.mark.parametrize("curvature", ["signed", "norm", "vector"])
def test_written_out_derivative_matches_autodiff(curvature):
    """``targets_from_normals``'s hand-written JVP and transpose against JAX's differentiation of
    the same formula (1) and targets, on an irregular closed mesh with some rim vertices, and
    ``geometry.normalize``'s against that of ``x / |x|``."""
    import jax

    from curvejax.curvature import mean_curvature_vectors_on, opposite_edges, targets_from_hvec, targets_from_normals
    from curvejax.geometry import normalize

    V, F = gp.icosphere(2)
    rng = np.random.default_rng(3)
    V = V * (1 + 0.2 * rng.random((len(V), 1)))  # bumpy: h changes sign and size
    n = len(V)
    N = jnp.asarray(V / np.linalg.norm(V, axis=1, keepdims=True) + 0.3 * rng.standard_normal((n, 3)))
    N = N / jnp.linalg.norm(N, axis=1, keepdims=True)
    F = jnp.asarray(F)
    E = opposite_edges(jnp.asarray(V), F, voronoi_areas(jnp.asarray(V)[F], F, n))
    rim = jnp.asarray(rng.random(n) < 0.15)
    ours = lambda N: targets_from_normals(E, N, F, rim, curvature)  # noqa: E731
    plain = lambda N: targets_from_hvec(mean_curvature_vectors_on(E, N, F, n), N, curvature, rim)  # noqa: E731
    T, G = (jnp.asarray(rng.standard_normal((n, 3))) for _ in range(2))
    y1, t1 = jax.jvp(ours, (N,), (T,))
    y2, t2 = jax.jvp(plain, (N,), (T,))
    g1, g2 = jax.vjp(ours, N)[1](G)[0], jax.vjp(plain, N)[1](G)[0]
    for a, b in ((y1, y2), (t1, t2), (g1, g2)):
        assert jnp.abs(a - b).max() <= 1e-10 * jnp.abs(b).max()
    with pytest.raises(NotImplementedError, match="normals only"):
        jax.grad(lambda E: jnp.sum(targets_from_normals(E, N, F, rim, curvature)))(E)
    unit = lambda X: X / jnp.linalg.norm(X, axis=-1, keepdims=True)  # noqa: E731
    assert jnp.abs(jax.jvp(normalize, (T,), (G,))[1] - jax.jvp(unit, (T,), (G,))[1]).max() < 1e-12
    assert jnp.abs(jax.vjp(normalize, T)[1](G)[0] - jax.vjp(unit, T)[1](G)[0]).max() < 1e-12


def test_vector_target_keeps_a_sphere_sampled_by_a_lifted_planar_mesh():
    """A refinement round's target (``refine.ROUND_CURVATURE``): on the unit hemisphere sampled
    as the pipeline samples a patch (a planar Delaunay mesh lifted onto it, its triangles
    stretched towards the rim), with its exact normals and three bands of vertices fixed, energy
    (2) with formula (1)'s vector keeps the sphere; with ``h n*`` the solve moves it off, to
    make the stretched mesh's cotangent Laplacian normal to it."""
    import scipy.sparse.linalg as spl
    import triangle

    from curvejax.curvature import targets_from_hvec
    from curvejax.propagate import biharmonic_matrix
    from curvejax.solvers import fixed_blocks

    rng = np.random.default_rng(0)
    r, t = np.sqrt(rng.random(1500)) * 0.995, rng.random(1500) * 2 * np.pi
    ring = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    P = np.vstack([np.c_[r * np.cos(t), r * np.sin(t)], np.c_[np.cos(ring), np.sin(ring)]])
    F = triangle.triangulate(dict(vertices=P))["triangles"]
    V = np.c_[P, np.sqrt(np.clip(1 - np.sum(P**2, 1), 0, None))]
    fixed = (np.abs(V[:, 0]) < 0.04) | (np.abs(V[:, 1]) < 0.04) | (V[:, 2] < 0.05)
    order = np.r_[np.flatnonzero(fixed), np.flatnonzero(~fixed)]  # the fixed vertices first
    V, F, c, n = V[order], np.argsort(order)[F], int(fixed.sum()), len(V)
    L, M = laplacian_and_areas(V[F], F, n)
    Q_ff, Q_fc = fixed_blocks(biharmonic_matrix(L, M), c)
    lu = spl.splu(Q_ff.tocsc())
    hvec = _hvec(V, V, F)
    rms = {}
    for curvature in ("signed", "vector"):
        H = np.asarray(targets_from_hvec(jnp.asarray(hvec), jnp.asarray(V), curvature, jnp.zeros(n, bool)))
        X = np.vstack([V[:c], lu.solve(-(Q_fc @ V[:c]) - (L @ H)[c:])])
        rms[curvature] = np.sqrt(np.mean((np.linalg.norm(X, axis=1) - 1) ** 2))
    assert rms["vector"] < 0.3 * rms["signed"] and rms["vector"] < 0.006  # 0.0048 against 0.0206
