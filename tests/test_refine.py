"""Refinement beyond V* (``refine.py``): the normal part of an update, the stopping rule, and the
rounds against the truth (a sphere, the lilium's reference)."""

import numpy as np
import pytest

import curvejax
from curvejax import examples, metrics
from curvejax.errors import OptionError
from curvejax.geometry import vertex_normals
from curvejax.options import ROUNDS
from curvejax.refine import (FIRST_STEP, MIN_FRACTION, largest_move, network_size,
                             may_go_on, normal_update, round_update, rounds_taken, taken,
                             tangential_shares)
from helpers import gradient_against_central_differences


def grid(k=6):
    x, y = np.meshgrid(np.linspace(0, 1, k), np.linspace(0, 1, k))
    V = np.c_[x.ravel(), y.ravel(), np.zeros(k * k)]
    F = []
    for i in range(k - 1):
        for j in range(k - 1):
            a = i * k + j
            F += [[a, a + 1, a + k + 1], [a, a + k + 1, a + k]]
    return V, np.array(F)


def test_vertex_normals_of_a_plane_and_a_tetrahedron():
    V, F = grid()
    np.testing.assert_allclose(vertex_normals(V, F), np.tile([0, 0, 1.0], (len(V), 1)), atol=1e-15)
    T = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1.0]])
    TF = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]])
    # a regular tetrahedron centred at 0: every vertex normal points away from the centre
    np.testing.assert_allclose(vertex_normals(T, TF), T / np.sqrt(3), atol=1e-15)


def test_normal_update_keeps_only_the_part_along_the_normals():
    V, F = grid()
    rng = np.random.default_rng(0)
    tangential = np.c_[rng.standard_normal((len(V), 2)), np.zeros(len(V))]
    across = rng.standard_normal(len(V))
    X = V + 0.1 * tangential + across[:, None] * [0, 0, 1.0]
    np.testing.assert_allclose(normal_update(V, X, F), V + across[:, None] * [0, 0, 1.0], atol=1e-15)


def test_round_update_keeps_its_share_of_the_tangential_part():
    V, F = grid()
    rng = np.random.default_rng(1)
    tangential = 0.1 * np.c_[rng.standard_normal((len(V), 2)), np.zeros(len(V))]
    across = rng.standard_normal(len(V))[:, None] * [0, 0, 1.0]
    shares = rng.uniform(0, 1, len(V))
    for share in (0.0, 0.25, 1.0, shares):
        update, normal = round_update(V, V + tangential + across, F, share)
        np.testing.assert_allclose(normal, V + across, rtol=0, atol=1e-15)
        np.testing.assert_allclose(update, V + across + np.reshape(share, (-1, 1)) * tangential,
                                   rtol=0, atol=1e-15)


def test_fitted_vertices_keep_no_tangential_share(monkeypatch):
    from curvejax import refine

    monkeypatch.setattr(refine, "TANGENTIAL", 0.5)
    np.testing.assert_array_equal(tangential_shares(np.array([True, False, False, True])), [0, 0.5, 0.5, 0])
    # the sphere's patches are all fitted: its surface is the default's, to the bit
    net = examples.sphere(spacing=0.2)
    monkeypatch.setattr(refine, "TANGENTIAL", 0.0)
    default = curvejax.surface(net, spacing=0.2)
    monkeypatch.setattr(refine, "TANGENTIAL", 0.5)
    assert default.rounds == (1,)
    np.testing.assert_array_equal(curvejax.surface(net, spacing=0.2).vertices, default.vertices)


def test_tangential_share_in_the_map_as_in_the_surface(lilium, monkeypatch):
    """With a share of the tangential update kept (``refine.TANGENTIAL``), the differentiable
    map takes the rounds ``surface()`` takes and gives its vertices; the surface differs from
    the default's, whose rounds keep the normal part alone."""
    from curvejax import refine

    h = 0.08
    default = curvejax.surface(lilium, spacing=h)
    monkeypatch.setattr(refine, "TANGENTIAL", 0.5)
    s = curvejax.surface(lilium, spacing=h)
    fn, n0 = curvejax.normals_to_vertices(lilium, spacing=h)
    assert fn.model.rounds.rounds == s.rounds[0] >= 2
    np.testing.assert_allclose(np.asarray(fn(n0)), s.vertices, rtol=0, atol=1e-11)
    assert np.abs(s.vertices - default.vertices).max() > 1e-4


def test_largest_move_is_in_units_of_the_network_size_which_a_rigid_motion_keeps():
    # the six vertices of an octahedron of radius 2 about (1, 2, 3): RMS distance 2 from the centroid
    X_c = np.r_[2 * np.eye(3), -2 * np.eye(3)] + [1, 2, 3]
    assert network_size(X_c) == pytest.approx(2, rel=1e-15)
    R = np.linalg.qr(np.random.default_rng(0).standard_normal((3, 3)))[0]
    assert network_size(X_c @ R.T + [5, -1, 0]) == pytest.approx(2, rel=1e-14)
    V, _ = grid()
    X = V.copy()
    X[7] += [0, 0, 0.3]
    X[3] += [0.1, 0, 0]
    assert largest_move(V, X, network_size(X_c)) == pytest.approx(0.15, rel=1e-14)


def test_a_round_is_taken_while_the_steps_shrink():
    # moves, in units of the network's size: the paper's step from V*, then each round's
    assert FIRST_STEP == pytest.approx(0.006) and MIN_FRACTION == pytest.approx(0.01)
    # the first round: at least FIRST_STEP, whatever its ratio to the paper's step
    assert taken([0.06, 0.009]) and not taken([0.01, 0.004])  # the bored bunny's; the torus's
    assert taken([0.0594, 0.0656])  # spot's: larger than the paper's
    assert taken([0.7, 0.0065])  # under 1% of the paper's step: that bounds later rounds only
    # later rounds: no larger than the step before, and at least 1% of the paper's
    assert taken([0.233, 0.0644, 0.0121, 0.00267])  # the tilted ellipsoid's: a fifth of the step before
    assert not taken([0.03, 0.01, 0.011])  # a step that grows
    assert not taken([0.1, 0.05, 0.00099])  # under 1% of the paper's step
    assert rounds_taken([]) == 0 and rounds_taken([0.01, 0.004]) == 0
    assert rounds_taken([0.05, 0.03, 0.01, 0.003]) == 3 and rounds_taken([0.03, 0.01, 0.011]) == 1
    # with every N* fitted (algebraic.py) a first round needs no least step, later ones as before
    assert taken([0.01, 0.004], fitted=True) and not taken([0.04, 0.001, 0.0001], fitted=True)
    assert rounds_taken([0.04, 0.001, 0.0001], fitted=True) == 1
    # once a step is under 1% of the paper's, no later round can be taken: none is tried
    assert not may_go_on([0.04, 0.00039]) and may_go_on([0.04, 0.0007])


def test_sphere_takes_no_round_and_keeps_the_paper_surface(monkeypatch):
    """Where V* is close to the shape (an analytic network) and ``N*`` is the biharmonic
    propagation (no fit: ``algebraic.MISFIT`` 0), the first round moves the surface by less than
    ``FIRST_STEP`` of the network's size: it is not taken, and the surface is the paper's, to
    the bit."""
    monkeypatch.setattr("curvejax.algebraic.MISFIT", 0.0)
    net = examples.sphere(spacing=0.1)
    one = curvejax.surface(net, spacing=0.1, refine=0)
    refined = curvejax.surface(net, spacing=0.1)  # the default: up to ROUNDS rounds
    assert one.refinement == () and one.options["refine"] == 0
    assert refined.options["refine"] == ROUNDS
    (moves,) = refined.refinement  # one component
    assert len(moves) == 2 and rounds_taken(moves) == 0
    paper, first = moves
    size = network_size(one.vertices[one.constrained])
    assert paper == pytest.approx(largest_move(one.initial_vertices, one.vertices, size))
    assert first < FIRST_STEP
    np.testing.assert_array_equal(refined.vertices, one.vertices)
    d = np.abs(metrics.sphere_distance(refined.vertices))
    assert d.max() < 0.01  # the paper's accuracy on this coarse sphere, unchanged
    assert refined.stats()["refinement_moves"] == [[round(m, 6) for m in moves]]
    assert refined.rounds == (0,) and refined.stats()["refinement_rounds"] == [0]


def test_lilium_refined_is_closer_to_its_reference(shared):
    """The lilium's V* is far from the petal: rounds are taken, and the mean distance to the
    reference (rigidly aligned) falls from 0.74% of its diagonal to under 0.3%, the largest
    from 7.0% to under 4% (issue 16's targets: 0.4% and 4%): the default, against the paper's
    surface (``refine=0``)."""
    net, truth = examples.real_shape("lilium", shared / "data")
    one = curvejax.surface(net, refine=0)
    refined = curvejax.surface(net)
    assert rounds_taken(refined.refinement[0]) >= 1
    d0 = metrics.percent_distance(one.vertices, truth.vertices, truth.faces)
    d1 = metrics.percent_distance(refined.vertices, truth.vertices, truth.faces)
    assert d0.mean() > 0.7 and d0.max() > 6
    assert d1.mean() < 0.3 and d1.max() < 4  # measured 0.23% and 2.3%
    # the curves stay where they are (hard constraints)
    c = refined.constrained
    np.testing.assert_array_equal(refined.vertices[c], one.vertices[c])


def test_default_rounds_only_where_they_apply():
    """``refine=None`` (the default) allows rounds for ours with V*'s weights and none for the
    baselines or the planar weights, which an explicit number of rounds refuses (below)."""
    net = examples.sphere(spacing=0.3)
    assert curvejax.surface(net, spacing=0.3).options["refine"] == ROUNDS
    for options in (dict(method="biharmonic"), dict(laplacian="planar")):
        s = curvejax.surface(net, spacing=0.3, **options)
        assert s.options["refine"] == 0 and s.refinement == ()
    fn, _ = curvejax.normals_to_vertices(net, spacing=0.3, soft_weight=1.0)
    assert fn.options["refine"] == 0


def test_refine_options_are_checked():
    net = examples.sphere(spacing=0.3)
    with pytest.raises(OptionError, match="refine must be a number of rounds"):
        curvejax.surface(net, spacing=0.3, refine=-1)
    with pytest.raises(OptionError, match="refinement applies to method 'ours' with laplacian 'initial'"):
        curvejax.surface(net, spacing=0.3, refine=1, laplacian="planar")
    with pytest.raises(OptionError, match="the differentiable refinement takes hard constraints"):
        curvejax.normals_to_vertices(net, spacing=0.3, refine=1, soft_weight=10.0)


def test_refined_map_matches_the_surface_and_central_differences(lilium):
    """``normals_to_vertices(refine=5)``: the rounds taken for the network's own normals, as a
    JAX map whose value is ``surface(refine=5)``'s and whose gradient, through the metric's
    dependence on the surface, matches central differences (and differs from the one-shot
    map's, which ignores that dependence)."""
    import jax
    import jax.numpy as jnp

    h = 0.05
    s = curvejax.surface(lilium, spacing=h, refine=5)
    fn, n0 = curvejax.normals_to_vertices(lilium, spacing=h, refine=5)
    assert fn.model.rounds is not None and fn.model.rounds.rounds == rounds_taken(s.refinement[0]) >= 1
    np.testing.assert_allclose(np.asarray(fn(n0)), s.vertices, rtol=0, atol=1e-11)
    # the differences' truncation error: 5e-8 at this step, 3e-7 at 1e-5 (three rounds)
    g, w, gap = gradient_against_central_differences(fn, n0, eps=3e-6)
    assert gap <= 1e-6
    one_shot, _ = curvejax.normals_to_vertices(lilium, spacing=h, refine=0)
    assert one_shot.model.rounds is None
    g0 = jax.grad(lambda n: jnp.sum(w * one_shot(n)))(n0)
    assert float(jnp.linalg.norm(g - g0)) > 0.1 * float(jnp.linalg.norm(g))
    np.testing.assert_allclose(fn.surface(n0).vertices, s.vertices, rtol=0, atol=1e-11)


def test_tilted_ellipsoid_rounds_beat_the_paper_surface_twice():
    """Three central sections of an ellipsoid turned 20, 35, 10 degrees from its principal
    planes are not lines of curvature: ``V*`` is far off, rounds are taken, and the default is
    over twice as close to the ellipsoid as the paper's surface (``paper_figs/refinement.md``
    measures it at three spacings)."""
    axes = np.array([1.5, 1.0, 0.75])
    net, truth = examples.tilted_ellipsoid(axes, subdivisions=5)
    # the network lies on the ellipsoid, up to the icosphere's chords
    assert np.abs(np.sum((net.points / axes) ** 2, axis=1) - 1).max() < 1e-3
    np.testing.assert_allclose(net.normals, examples.ellipsoid_normals(net.points, axes), atol=1e-3)
    h = 2 * net.median_spacing()
    paper = curvejax.surface(net, spacing=h, refine=0)
    default = curvejax.surface(net, spacing=h)
    assert rounds_taken(default.refinement[0]) >= 1

    def rms(s):
        return np.sqrt(np.mean(metrics.percent_distance(s.vertices, truth.vertices, truth.faces) ** 2))

    assert rms(default) < rms(paper) / 2


def test_cow_front_takes_its_round_measured_against_the_network_size():
    """On the cow's front (an open real shape) the paper's step from ``V*`` is large, its first
    round's step a fifth of it; measured against the network's size it is over ``FIRST_STEP``,
    the round is taken, and the surface comes closer to the cow's mesh."""
    pytest.importorskip("pymeshlab")
    net, truth = examples.real_shape("cow-front")
    paper = curvejax.surface(net, refine=0)
    default = curvejax.surface(net)
    (moves,) = default.refinement
    paper_step, first = moves[:2]
    assert first < 0.2 * paper_step and first >= FIRST_STEP
    assert rounds_taken(moves) >= 1

    def rms(s):
        return np.sqrt(np.mean(metrics.percent_distance(s.vertices, truth.vertices, truth.faces) ** 2))

    assert rms(default) < rms(paper) - 0.004  # 0.342% -> 0.338% of the diagonal


@pytest.mark.slow
def test_lilium_meshes_converge_as_the_spacing_halves(lilium):
    """Figure 6 on the lilium with the default rounds: the Hausdorff distance between the
    meshes at spacings 0.05 and 0.025 is under 0.03 and that between 0.025 and 0.0125 under
    half of it (measured 0.0200 and 0.0078). With the samples of the sensor's pauses fitted
    one by one (``resample.SAMPLE_MERGE`` 0) they were 0.053 and 0.134: no convergence."""
    meshes = [curvejax.surface(lilium, spacing=h) for h in (0.05, 0.025, 0.0125)]
    d = [metrics.hausdorff(a.vertices, a.faces, b.vertices, b.faces) for a, b in zip(meshes, meshes[1:])]
    assert d[0] < 0.03 and d[1] < 0.5 * d[0]


def test_a_gradient_through_the_rounds_factorises_each_round_once(monkeypatch):
    """The rounds' host solves keep a factor for every round the map takes, however many (at
    least ``MetricSolves.KEEP``): a gradient through ``KEEP + 2`` rounds factorises
    ``KEEP + 2`` matrices, its transposed solves, which come back through the rounds in
    reverse, none again (with the last ``KEEP`` alone kept, the first two rounds' factors were
    made twice)."""
    import jax
    import jax.numpy as jnp
    from dataclasses import replace

    import curvejax.solvers
    from curvejax.model import Problem, build_model, discretize, vertices_from_normals
    from curvejax.options import Options
    from curvejax.refine import MetricSolves, Rounds

    net = examples.sphere(spacing=0.2)
    problem = Problem.of(discretize(net))
    model, _ = build_model(problem, Options(), many_solves=True)
    rounds = MetricSolves.KEEP + 2
    model = replace(model, rounds=Rounds.of(problem.F, problem.pattern, problem.X_c, [rounds]))
    assert model.rounds.solves.keep == rounds
    made = []
    factorise = curvejax.solvers.CholeskyFactor
    monkeypatch.setattr(curvejax.solvers, "CholeskyFactor",
                        lambda *a, **k: made.append(1) or factorise(*a, **k))
    n0 = jnp.asarray(net.normals)
    g = jax.grad(lambda n: jnp.sum(vertices_from_normals(model, n) ** 2))(n0)
    assert len(made) == rounds and np.isfinite(np.asarray(g)).all() and float(jnp.abs(g).max()) > 0
    jax.grad(lambda n: jnp.sum(vertices_from_normals(model, n) ** 2))(n0)  # the same normals
    assert len(made) == rounds  # every factor found again


@pytest.mark.parametrize("c", [0, 37])
def test_the_free_block_plan_sums_what_scipy_multiplies(c):
    """``propagate.FreeBlockPlan`` (the rounds' factors): the upper triangle of the free block
    of ``L_s M^-1 L_s`` with SciPy's pattern, to rounding, on a bumpy sphere's cotangents and
    areas, with none and 37 vertices constrained, for two metrics of one plan."""
    import gpytoolbox as gp
    import scipy.sparse as sp

    from curvejax.operators import LaplacianPattern, laplacian_and_areas
    from curvejax.propagate import FreeBlockPlan, biharmonic_matrix
    from curvejax.solvers import fixed_blocks
    from curvejax.solvers.direct import upper_triangle

    V, F = gp.icosphere(3)
    F = F.astype(np.int64)
    pattern = LaplacianPattern.of(F, len(V))
    plan = FreeBlockPlan.of(pattern, c)
    for bump in (0.0, 0.1):
        W = V * (1 + bump * np.sin(5 * V[:, :1]))
        L, M = laplacian_and_areas(W[F], F, len(V), pattern)
        want = upper_triangle(fixed_blocks(biharmonic_matrix(L, M), c)[0])
        values = sp.csr_matrix(L)[pattern.rows, pattern.cols].A1
        got = plan.upper(values, np.asarray(M))
        np.testing.assert_array_equal(got.indptr, want.indptr)
        np.testing.assert_array_equal(got.indices, want.indices)
        np.testing.assert_allclose(got.data, want.data, rtol=0, atol=1e-13 * np.abs(want.data).max())


def test_a_host_rounds_planned_quadratic_is_scipys():
    """``propagate.planned_biharmonic_fixed`` (a refinement round of ``surface()``): the fixed
    block ``Q_fc`` and the solves of ``min_quad_with_fixed(biharmonic_matrix(L, M), c, ...)``
    to rounding, on a bumpy sphere with 37 vertices constrained."""
    import gpytoolbox as gp

    from curvejax.operators import LaplacianPattern, laplacian_and_areas
    from curvejax.propagate import FreeBlockPlan, biharmonic_matrix, planned_biharmonic_fixed
    from curvejax.solvers import Direct, min_quad_with_fixed

    V, F = gp.icosphere(3)
    F, c = F.astype(np.int64), 37
    V = V * (1 + 0.1 * np.sin(5 * V[:, :1]))
    pattern = LaplacianPattern.of(F, len(V))
    L, M = laplacian_and_areas(V[F], F, len(V), pattern)
    got = planned_biharmonic_fixed(FreeBlockPlan.of(pattern, c), L, M, c, Direct(), many_solves=True)
    want = min_quad_with_fixed(biharmonic_matrix(L, M), c, Direct(), many_solves=True)
    assert got.k == want.k == c
    assert abs(got.A_UK - want.A_UK).max() <= 1e-13 * abs(want.A_UK).max()
    y = np.random.default_rng(2).standard_normal((c, 3))
    np.testing.assert_allclose(got.solve(y), want.solve(y), rtol=0, atol=1e-11 * np.abs(want.solve(y)).max())


def test_the_rounds_give_the_map_of_scipys_assembly_and_of_the_previous_version():
    """``MetricSolves`` sums its free block from ``propagate.FreeBlockPlan`` and multiplies by a
    round's Laplacian with ``sparse.RowSlots``; with SciPy's whole product as the factor's
    matrix (``min_quad_with_fixed(biharmonic_matrix(...))``), and with the previous version's
    product and factor lookup (``benchmarks/bench_rounds.py``, which times the two against each
    other), the map through two forced rounds gives the same vertices and gradient, to
    rounding."""
    import runpy
    from dataclasses import replace
    from pathlib import Path

    import jax
    import jax.numpy as jnp

    from curvejax import refine
    from curvejax.model import Problem, build_model, discretize, vertices_from_normals
    from curvejax.options import Options
    from curvejax.propagate import biharmonic_matrix
    from curvejax.refine import MetricSolves, Rounds
    from curvejax.solvers import Direct, min_quad_with_fixed

    def scipy_make(self, values, M):
        Q = biharmonic_matrix(self.pattern.csr(values), M)
        return min_quad_with_fixed(Q, self.c, Direct(), many_solves=True).system.factor

    bench = runpy.run_path(str(Path(__file__).resolve().parents[1] / "benchmarks" / "bench_rounds.py"))
    net = examples.ellipsoid(spacing=0.15)
    problem = Problem.of(discretize(net))
    model, _ = build_model(problem, Options(), many_solves=True)
    model = replace(model, rounds=Rounds.of(problem.F, problem.pattern, problem.X_c, [2]))
    n0 = jnp.asarray(examples.perturb_normals(net, 5.0, seed=3).normals)
    traced = vertices_from_normals.__wrapped__  # traced anew for each version below

    def run():
        model.rounds.solves._factors.clear()
        f = jax.jit(lambda n: traced(model, n))
        return np.asarray(f(n0)), np.asarray(jax.jit(jax.grad(lambda n: jnp.sum(f(n)[:, 2] ** 2)))(n0))

    this = run()
    kept = MetricSolves._make, MetricSolves.factor, refine.symmetric_product
    try:
        MetricSolves._make = scipy_make
        scipy = run()
        MetricSolves._make = kept[0]
        MetricSolves.factor, refine.symmetric_product = bench["VERSIONS"]["previous"]
        previous = run()
    finally:
        MetricSolves._make, MetricSolves.factor, refine.symmetric_product = kept
    assert np.abs(this[0] - np.asarray(model.V_star)).max() > 1e-3  # the rounds moved it
    for other in (scipy, previous):
        for a, b in zip(this, other):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-11 * np.abs(b).max())
