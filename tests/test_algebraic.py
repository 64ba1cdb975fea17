"""The fitted normal field of the refinement rounds (``curvejax/algebraic.py``): exact on a
plane, a sphere and a torus, refused on noisy normals, and the default surface's accuracy and
gradients with it."""

import jax
import numpy as np
import pytest

import curvejax
from curvejax import algebraic, examples, metrics
from curvejax.model import Problem, discretize, round_fits, vertices_from_normals
from curvejax.solvers.direct import host_calls
from helpers import gradient_against_central_differences


def ellipsoid_distance(V, axes):
    """The distance of ``V (n,3)`` from the ellipsoid ``sum (x_i / a_i)^2 = 1`` to first order,
    ``f / |grad f|`` (its error is of the distance squared)."""
    f = np.sum((V / axes) ** 2, axis=1) - 1.0
    return f / np.linalg.norm(2 * V / axes**2, axis=1)


def _fit(X, N, degree):
    o = X.mean(0)
    s = np.sqrt(np.mean(np.sum((X - o) ** 2, 1)))
    J = algebraic.gradient_basis((X - o) / s, algebraic.exponents(degree))
    return algebraic.misfit(J, N, algebraic.fitted_coefficients(J, N))


def test_fits_are_exact_on_a_plane_a_sphere_and_a_torus_only_from_their_degree():
    """The fit itself (degree 4 is not among ``DEGREES``: see the next test)."""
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


def test_the_quadrics_patches_are_fitted_and_noisy_normals_and_the_torus_are_not(monkeypatch):
    for net in (examples.sphere(spacing=0.15), examples.ellipsoid(spacing=0.1)):
        problem = Problem.of(discretize(net))
        fits = round_fits(problem, net.normals)
        assert [f.exps for f in fits] == [algebraic.exponents(2)]
        assert algebraic.fitted_vertices(fits, problem.n)[len(problem.X_c):].all()
        noisy = net.normals + np.radians(1.0) * np.random.default_rng(1).standard_normal(net.normals.shape)
        assert round_fits(problem, noisy) == ()
    # a quartic fits the torus's normals, but its boundary curves do not determine it
    net = examples.torus(spacing=0.2)
    problem = Problem.of(discretize(net))
    assert round_fits(problem, net.normals) == ()
    monkeypatch.setattr(algebraic, "DEGREES", (1, 2, 4))
    assert round_fits(problem, net.normals) == ()
    monkeypatch.setattr(algebraic, "DETERMINED", 0.0)
    assert [f.exps for f in round_fits(problem, net.normals)] == [algebraic.exponents(4)]


def test_each_patch_is_judged_by_its_own_boundary_normals():
    """The patches are fitted all at once, padded to the largest: turning the normals near one
    pole refuses the patches that touch it and no other, as fitting each patch alone says."""
    net = examples.sphere(spacing=0.15)
    problem = Problem.of(discretize(net))
    bent = net.normals.copy()
    north = net.points[:, 2] > 0.8
    bent[north] += [0.05, 0.0, 0.0]
    bent /= np.linalg.norm(bent, axis=1, keepdims=True)
    fitted = algebraic.fitted_vertices(round_fits(problem, bent), problem.n)
    N_c = np.asarray(problem.S @ bent)
    N_c /= np.linalg.norm(N_c, axis=1, keepdims=True)
    c, F, patch = len(problem.X_c), problem.F, problem.face_patch
    vertex_patch = np.empty(problem.n, np.int64)
    vertex_patch[F.ravel()] = np.repeat(patch, 3)
    alone = []
    for q in np.unique(patch):
        at = np.unique(F[patch == q])
        samples, inner = at[at < c], at[(at >= c) & (vertex_patch[at] == q)]
        alone.append(_fit(problem.X_c[samples], N_c[samples], 2) <= algebraic.MISFIT)
        assert (fitted[inner] == alone[-1]).all()
    assert any(alone) and not all(alone)


@pytest.mark.parametrize("name", ["sphere", "ellipsoid"])
def test_the_default_is_several_times_closer_than_the_paper_surface(name):
    """With every patch's ``N*`` fitted, the first round is taken however small its step
    (``refine.taken``) and brings the surface to the shape, on its closed-form distance. The
    round's own error falls as the spacing squared, the paper's surface's hardly (3.3x on the
    sphere at this spacing, 11x at Table 1's)."""
    axes = np.array([1.5, 1.0, 0.75])  # examples.ellipsoid's
    net, distance, h, gain = {"sphere": (examples.sphere(spacing=0.05), metrics.sphere_distance, 0.05, 2),
                              "ellipsoid": (examples.ellipsoid(spacing=0.05), lambda V: ellipsoid_distance(V, axes),
                                            0.05, 4)}[name]
    paper = curvejax.surface(net, spacing=h, refine=0)
    default = curvejax.surface(net, spacing=h)
    assert default.rounds[0] >= 1

    def rms(s):
        return np.sqrt(np.mean(distance(s.vertices) ** 2))

    assert rms(default) < rms(paper) / gain


def test_fitted_map_matches_the_surface_and_central_differences():
    """``normals_to_vertices`` with the fitted field (a sphere: degree 2): value as ``surface()``,
    gradient (through the fit's coefficients and the metric) as central differences."""
    net, h = examples.sphere(spacing=0.1), 0.1
    s = curvejax.surface(net, spacing=h)
    fn, n0 = curvejax.normals_to_vertices(net, spacing=h)
    assert fn.model.rounds is not None and fn.model.rounds.fits and s.rounds[0] >= 1
    np.testing.assert_allclose(np.asarray(fn(n0)), s.vertices, rtol=0, atol=1e-11)
    assert gradient_against_central_differences(fn, n0, eps=1e-5)[2] <= 1e-6


def test_a_fully_fitted_round_makes_no_propagation_solve():
    """Where every free vertex's ``N*`` is a fit's (the sphere), a round propagates none: the
    map makes the paper's two host solves and the round's final one (a sphere beside a petal,
    whose patches are not fitted, propagates: ``test_properties``)."""
    fn, n0 = curvejax.normals_to_vertices(examples.sphere(spacing=0.1), spacing=0.1)
    assert fn.model.rounds is not None and not fn.model.rounds.propagate
    assert host_calls(jax.jit(vertices_from_normals), fn.model, n0) == 3
