"""Sensitivities of the surface to one input normal, against central differences and the
closed-form facts they must obey; batches of normal sets under vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import curvejax
from curvejax import examples
from curvejax.errors import OptionError
from curvejax.model import vertices_from_normals
from curvejax.jacobians import rotate
from curvejax.solvers.direct import host_calls

BACKENDS = ("direct", "cg")


@pytest.fixture(scope="module")
def coarse():
    """A coarse sphere (spacing 0.2: ~300 vertices) and its maps, one per solver."""
    net = examples.sphere(spacing=0.2)
    return net, {b: curvejax.normals_to_vertices(net, solver=b)[0] for b in BACKENDS}


def _node_and_mid_segment(fn):
    """An input point at a node and one in the middle of a segment."""
    seg = fn.discretization.resampling.segments[0]
    return [int(fn.discretization.network.nodes[0]), int(seg.samples[len(seg.samples) // 2])]


def test_rotate_is_rodrigues_and_smooth_at_zero():
    rng = np.random.default_rng(0)
    n = rng.standard_normal((50, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    omega = rng.standard_normal((50, 3)) * np.logspace(-6, 0.5, 50)[:, None]
    expected = Rotation.from_rotvec(omega).apply(n)
    np.testing.assert_allclose(rotate(jnp.asarray(n), jnp.asarray(omega)), expected, atol=1e-15)
    # d R(w) n / dw at w = 0 is the cross-product matrix: column j is e_j x n; finite, no NaN
    J = jax.jacfwd(lambda w: rotate(jnp.asarray(n[0]), w))(jnp.zeros(3))
    np.testing.assert_allclose(J, np.cross(np.eye(3), n[0]).T, atol=1e-15)
    assert np.isfinite(jax.jacrev(lambda w: rotate(jnp.asarray(n[0]), w))(jnp.zeros(3))).all()


@pytest.mark.parametrize("backend", BACKENDS)
def test_sensitivity_matches_central_differences(coarse, backend):
    net, fns = coarse
    fn = fns[backend]
    ks = _node_and_mid_segment(fn)
    J = curvejax.sensitivity(net, ks, fn=fn)
    n0 = jnp.asarray(net.normals)
    eps = 1e-5
    for Jk, k in zip(J, ks):
        turned = lambda w: fn(n0.at[k].set(rotate(n0[k], w)))  # noqa: E731
        fd = np.stack([(turned(eps * e) - turned(-eps * e)) / (2 * eps) for e in np.eye(3)], -1)
        # measured: 1.3e-8 and 2.6e-8 (direct), 2.2e-7 (cg, whose tolerance is 1e-13)
        assert np.linalg.norm(Jk - fd) <= (1e-6 if backend == "direct" else 1e-5) * np.linalg.norm(Jk)


def test_a_gradient_transposes_each_solve_once(coarse):
    """Reverse mode adds one transposed back-substitution per forward one, with the same factor,
    and nothing else on the host: 2 host solves for a re-solve, 4 for a gradient of a loss that
    is not linear in the vertices (its cotangent needs them). The paper's map: the default's
    fitted round on this sphere (``algebraic.py``) adds its own."""
    net, _ = coarse
    model, n0 = curvejax.normals_to_vertices(net, solver="direct", refine=0)[0].model, jnp.asarray(net.normals)
    loss = lambda m, x: jnp.sum(vertices_from_normals(m, x) ** 2)  # noqa: E731
    assert host_calls(vertices_from_normals, model, n0) == 2
    assert host_calls(jax.jit(jax.value_and_grad(loss, argnums=1)), model, n0) == 4


def test_cg_gradient_agrees_with_the_direct_solvers(coarse):
    """Reverse mode through CG, whose transposed solves stop at ``CG.adjoint_rtol`` (looser than
    the forward solves'), against the direct solver's gradient."""
    net, fns = coarse
    n0 = jnp.asarray(examples.perturb_normals(net, 15.0, seed=1).normals)
    w = jnp.asarray(np.random.default_rng(5).standard_normal(fns["direct"](n0).shape))
    g = {b: jax.grad(lambda x: jnp.sum(w * fns[b](x)))(n0) for b in BACKENDS}  # noqa: B023
    # measured: 5e-10
    assert float(jnp.abs(g["cg"] - g["direct"]).max()) <= 1e-8 * float(jnp.abs(g["direct"]).max())


def test_sensitivity_closed_form_facts(coarse):
    net, fns = coarse
    fn = fns["direct"]
    ks = _node_and_mid_segment(fn)
    J = curvejax.sensitivity(net, ks, fn=fn)
    assert J.shape == (2, len(fn.model.V_star), 3, 3)
    c = len(fn.discretization.tessellation.constrained)
    for Jk, k in zip(J, ks):
        # curve vertices are hard constraints: they never move
        assert np.abs(Jk[:c]).max() == 0
        # turning a normal about itself does nothing
        assert np.abs(Jk @ net.normals[k]).max() <= 1e-12 * np.abs(Jk).max()
        assert np.abs(Jk).max() > 0
    np.testing.assert_allclose(curvejax.sensitivity(net, ks[1], fn=fn), J[1], rtol=0,
                               atol=1e-12 * np.abs(J[1]).max())


def test_sensitivity_turns_with_the_network():
    """A rotated network Q has sensitivities Q J Q^T (world-axis columns turn with it)."""
    net = examples.sphere(spacing=0.2)
    Q = Rotation.from_rotvec([0.3, -0.5, 0.8]).as_matrix()
    moved = curvejax.CurveNetwork(net.points @ Q.T, net.normals @ Q.T, net.curves)
    k = int(net.nodes[0])
    J = curvejax.sensitivity(net, k)
    Jq = curvejax.sensitivity(moved, k)
    np.testing.assert_allclose(Jq, Q @ J @ Q.T, atol=1e-9 * np.abs(J).max())


def test_sensitivity_errors(coarse):
    net, fns = coarse
    with pytest.raises(OptionError, match="out of range"):
        curvejax.sensitivity(net, len(net.points), fn=fns["direct"])
    with pytest.raises(OptionError, match="index"):
        curvejax.sensitivity(net, 1.5, fn=fns["direct"])
    other = examples.sphere(spacing=0.3)
    with pytest.raises(OptionError, match="other points or curves"):
        curvejax.sensitivity(other, 0, fn=fns["direct"])
    with pytest.raises(OptionError, match="either fn or spacing"):
        curvejax.sensitivity(net, 0, solver="cg", fn=fns["direct"])


@pytest.mark.parametrize("backend", BACKENDS)
def test_vmap_over_normal_sets_equals_a_loop(coarse, backend):
    net, fns = coarse
    fn = fns[backend]
    batch = jnp.stack([jnp.asarray(examples.perturb_normals(net, 15.0, seed).normals) for seed in range(4)])
    together = jax.vmap(fn)(batch)
    one_by_one = jnp.stack([fn(n) for n in batch])
    np.testing.assert_allclose(together, one_by_one, rtol=0, atol=1e-10)
    assert float(jnp.abs(together[0] - together[1]).max()) > 1e-3  # the draws differ
