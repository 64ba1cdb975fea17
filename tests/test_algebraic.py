"""The fitted normal field of the refinement rounds (``curvejax/algebraic.py``): exact on a
plane, a sphere and a torus, refused on noisy normals, and the default surface's accuracy and
gradients with it."""

import numpy as np
import pytest

import curvejax
from curvejax import algebraic, examples, metrics
from curvejax.model import Problem, discretize, round_fits


def _fit(X, N, degree):
    o = X.mean(0)
    s = np.sqrt(np.mean(np.sum((X - o) ** 2, 1)))
    J = algebraic.gradient_basis((X - o) / s, algebraic.exponents(degree))
    return algebraic.misfit(J, N, algebraic.fitted_coefficients(J, N))


def test_fits_are_exact_on_a_plane_a_sphere_and_a_torus_only_from_their_degree():
    rng = np.random.default_rng(0)
    u, v = rng.uniform(0, 1.5, 300), rng.uniform(0, 1.5, 300)
    plane = np.stack([u, v, 0.3 * u - 0.2 * v], 1), np.tile([-0.3, 0.2, 1.0] / np.sqrt(1.13), (300, 1))
    ball = np.stack([np.cos(u) * np.cos(v), np.sin(u) * np.cos(v), np.sin(v)], 1)
    sphere = 2.0 * ball, ball
    torus = ball * 2.0 + 4.0 * np.stack([np.cos(u), np.sin(u), 0 * u], 1), ball  # R = 4, r = 2
    for (X, N), degree in ((plane, 1), (sphere, 2), (torus, 4)):
        assert _fit(X, N, degree) < 1e-4  # degrees RMS
        if degree > 1:
            assert _fit(X, N, {2: 1, 4: 3}[degree]) > 0.5


def test_the_analytic_networks_patches_are_fitted_and_noisy_normals_are_not():
    for net, degree in ((examples.sphere(spacing=0.15), 2), (examples.torus(spacing=0.2), 4)):
        problem = Problem.of(discretize(net))
        fits = round_fits(problem, net.normals)
        assert [f.exps for f in fits] == [algebraic.exponents(degree)]
        assert algebraic.fitted_vertices(fits, problem.n)[len(problem.X_c):].all()
        noisy = net.normals + np.radians(1.0) * np.random.default_rng(1).standard_normal(net.normals.shape)
        assert round_fits(problem, noisy) == ()


@pytest.mark.parametrize("name", ["sphere", "torus"])
def test_the_default_is_several_times_closer_than_the_paper_surface(name):
    """With every patch's ``N*`` fitted, the first round is taken however small its step
    (``refine.taken``) and brings the surface to the shape, on its closed-form distance. The
    round's own error falls as the spacing squared, the paper's surface's hardly (3.3x on the
    sphere at this spacing, 11x at Table 1's)."""
    net, distance, h, gain = {"sphere": (examples.sphere(spacing=0.05), metrics.sphere_distance, 0.05, 2),
                              "torus": (examples.torus(spacing=0.2), metrics.torus_distance, 0.2, 3)}[name]
    paper = curvejax.surface(net, spacing=h, refine=0)
    default = curvejax.surface(net, spacing=h)
    assert default.rounds[0] >= 1

    def rms(s):
        return np.sqrt(np.mean(distance(s.vertices) ** 2))

    assert rms(default) < rms(paper) / gain


def test_fitted_map_matches_the_surface_and_central_differences():
    """``normals_to_vertices`` with the fitted field (a torus: degree 4): value as ``surface()``,
    gradient (through the fit's coefficients and the metric) as central differences."""
    import jax
    import jax.numpy as jnp

    net, h = examples.torus(spacing=0.22), 0.22  # at least 2 samples per coefficient
    s = curvejax.surface(net, spacing=h)
    fn, n0 = curvejax.normals_to_vertices(net, spacing=h)
    assert fn.model.rounds is not None and fn.model.rounds.fits and s.rounds[0] >= 1
    np.testing.assert_allclose(np.asarray(fn(n0)), s.vertices, rtol=0, atol=1e-11)
    rng = np.random.default_rng(0)
    w = jnp.asarray(rng.standard_normal(s.vertices.shape))
    d = jnp.asarray(rng.standard_normal(n0.shape))
    loss = lambda n: jnp.sum(w * fn(n))  # noqa: E731
    g = jax.jit(jax.grad(loss))(n0)
    # the quartic's fit is nearly singular on a torus's patch (its normal matrix has eigenvalues
    # from 6e-11 of its trace up), so the map is strongly nonlinear in the normals: the
    # differences' truncation error is 3e-4 at a step of 1e-5, 2.4e-6 at 1e-6, 2.4e-7 at 3e-7
    eps = 3e-7
    fd = (loss(n0 + eps * d) - loss(n0 - eps * d)) / (2 * eps)
    assert abs(float(jnp.sum(g * d)) - float(fd)) <= 2e-6 * abs(float(fd))
