"""The direct and CG back ends: agreement, differentiability, vmap, failure."""

import gpytoolbox as gp
import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
import pytest

import curvejax  # noqa: F401
from curvejax.errors import SolveError
from curvejax.operators import laplacian_and_areas
from curvejax.sparse import to_scipy
from curvejax.propagate import biharmonic_matrix
from curvejax.solvers import CG, Direct, fixed_blocks, raised_as_solve_error, solver_of

SOLVERS = {"direct": Direct(), "cg": CG()}


@pytest.fixture(scope="module")
def biharmonic_block():
    V, F = gp.icosphere(3)
    n = len(V)
    L, M = laplacian_and_areas(V[F], F, n)
    A, _ = fixed_blocks(biharmonic_matrix(L, M), 40)
    return A


def test_direct_and_cg_agree(biharmonic_block):
    direct, cg = (SOLVERS[b].system(biharmonic_block) for b in ("direct", "cg"))
    b = jnp.asarray(np.random.default_rng(0).standard_normal((biharmonic_block.shape[0], 3)))
    x1, x2 = direct.solve(b), cg.solve(b)
    assert np.abs(biharmonic_block @ np.asarray(x1) - b).max() < 1e-9 * np.abs(b).max()
    assert jnp.linalg.norm(x1 - x2) <= 1e-8 * jnp.linalg.norm(x1)


@pytest.mark.parametrize("backend", ["direct", "cg"])
def test_gradient_is_one_more_solve(biharmonic_block, backend):
    s = SOLVERS[backend].system(biharmonic_block)
    rng = np.random.default_rng(1)
    u = biharmonic_block.shape[0]
    w = jnp.asarray(rng.standard_normal((u, 3)))
    b = jnp.asarray(rng.standard_normal((u, 3)))
    g = jax.grad(lambda b: jnp.sum(w * s.solve(b)))(b)
    # d/db <w, A^-1 b> = A^-T w = A^-1 w
    expected = np.linalg.solve(biharmonic_block.toarray(), np.asarray(w))
    assert np.abs(g - expected).max() <= 1e-8 * np.abs(expected).max()
    jf = jax.jit(jax.jvp, static_argnums=0)(lambda b: s.solve(b), (b,), (w,))[1]
    assert np.abs(jf - expected).max() <= 1e-8 * np.abs(expected).max()


@pytest.mark.parametrize("backend", ["direct", "cg"])
def test_vmap_matches_loop(biharmonic_block, backend):
    s = SOLVERS[backend].system(biharmonic_block)
    B = jnp.asarray(np.random.default_rng(2).standard_normal((4, biharmonic_block.shape[0], 3)))
    batched = jax.jit(jax.vmap(lambda b: s.solve(b)))(B)
    loop = jnp.stack([s.solve(b) for b in B])
    assert jnp.abs(batched - loop).max() <= 1e-9 * jnp.abs(loop).max()


def test_cg_not_converged_raises(biharmonic_block):
    """An unconverged CG solve raises where it runs (inside the compiled program), as the one-line
    SolveError under :func:`raised_as_solve_error`; the host-side check reports the residual."""
    s = CG(max_steps=5).system(biharmonic_block)
    b = jnp.ones((biharmonic_block.shape[0], 3))
    with pytest.raises(jax.errors.JaxRuntimeError, match="did not converge.*limit of 5 iterations"):
        s.solve(b).block_until_ready()
    with pytest.raises(SolveError, match="^the CG solve did not converge.*limit of 5 iterations.*"
                                         "solver='direct'"), raised_as_solve_error():
        s.solve(b).block_until_ready()
    # the host-side check after the fact (surface() runs it too): a solution far off
    with pytest.raises(SolveError, match="did not converge \\(relative residual 1\\).*5 iterations"):
        s.check(jnp.zeros_like(b), b, "test")


def _with_cg_limit(model, max_steps):
    """``model`` (a ``model.Model``) whose CG systems stop after ``max_steps`` iterations."""
    from dataclasses import replace

    def limited(p):
        return replace(p, system=replace(p.system, max_steps=max_steps))

    es = model.energy
    return replace(model, normals=limited(model.normals),
                   energy=replace(es, solution=limited(es.solution)))


def test_unconverged_cg_inside_grad_raises():
    """A CG limit too small for the reverse pass's solves raises inside ``jax.grad`` (where no host
    check runs after the fact) and, through the API, as a SolveError."""
    from curvejax import calibrate_normals, examples, normals_to_vertices
    from curvejax.model import vertices_from_normals

    net = examples.sphere()
    fn, n0 = normals_to_vertices(net, spacing=0.25, solver="cg")
    w = jnp.asarray(np.random.default_rng(3).standard_normal(fn(n0).shape))
    loss = lambda model, n: jnp.sum(w * vertices_from_normals(model, n))  # noqa: E731
    targets = np.asarray(fn(n0))[::20]
    good = jax.jit(jax.grad(loss, argnums=1))(fn.model, n0)  # the full limit converges
    assert np.isfinite(np.asarray(good)).all() and np.abs(good).max() > 0
    with pytest.raises(jax.errors.JaxRuntimeError, match="CG solve did not converge.*limit of 3 "):
        jax.jit(jax.grad(loss, argnums=1))(_with_cg_limit(fn.model, 3), n0).block_until_ready()
    fn.model = _with_cg_limit(fn.model, 3)
    with pytest.raises(SolveError, match="CG solve did not converge.*limit of 3 iterations"):
        calibrate_normals(net, targets, fn=fn, steps=2)


def test_direct_solve_of_non_finite_input_raises(lilium):
    """NaN normals reach the direct solver's host call, which refuses them rather than returning
    NaN vertices: inside jit as a runtime error, through the API as a SolveError."""
    from curvejax import normals_to_vertices

    fn, n0 = normals_to_vertices(lilium)
    bad = n0.at[7].set(jnp.nan)
    with pytest.raises(jax.errors.JaxRuntimeError, match="non-finite values.*input normals"):
        fn(bad).block_until_ready()
    with pytest.raises(SolveError, match="^a direct solve was given non-finite values"):
        fn.surface(bad)
    g = jax.grad(lambda n: jnp.sum(fn(n) ** 2))
    with pytest.raises(jax.errors.JaxRuntimeError, match="non-finite values"):
        g(bad).block_until_ready()


@pytest.mark.parametrize("factorizer", ["pardiso", "cholespy"])
def test_factorizers_solve_to_rounding(biharmonic_block, factorizer):
    from curvejax.solvers import direct

    if factorizer == "pardiso" and not direct.HAVE_PARDISO:
        pytest.skip("pypardiso (MKL) is not available on this platform")
    f = direct.CholeskyFactor(biharmonic_block, factorizer)
    B = np.random.default_rng(5).standard_normal((biharmonic_block.shape[0], 3))
    X = f.solve(B)
    assert np.abs(biharmonic_block @ X - B).max() <= 1e-10 * np.abs(B).max()


@pytest.mark.parametrize("factorizer", ["pardiso", "cholespy"])
def test_a_factor_given_its_upper_triangle_is_the_whole_matrix_s(biharmonic_block, factorizer):
    """``upper=True`` (the refinement rounds' factors, ``propagate.FreeBlockPlan``): the same
    solves as the whole matrix's factor, and the whole matrix back for products."""
    from curvejax.solvers import direct

    if factorizer == "pardiso" and not direct.HAVE_PARDISO:
        pytest.skip("pypardiso (MKL) is not available on this platform")
    A = sp.csr_matrix(biharmonic_block)
    f = direct.CholeskyFactor(direct.upper_triangle(A), factorizer, upper=True)
    B = np.random.default_rng(6).standard_normal((A.shape[0], 3))
    np.testing.assert_allclose(f.solve(B), direct.CholeskyFactor(A, factorizer).solve(B), rtol=0, atol=1e-12 * np.abs(f.solve(B)).max())
    assert abs(f.A - A).max() <= 1e-14 * abs(A).max()  # A is symmetric to rounding


def test_pardiso_factors_of_one_pattern_share_an_analysis(biharmonic_block):
    from curvejax.solvers import direct

    if not direct.HAVE_PARDISO:
        pytest.skip("pypardiso (MKL) is not available on this platform")
    A = biharmonic_block.tocsr()
    # same pattern, other values: a factor in another slot of the same analysis must solve the
    # other matrix, not the first one's
    A2 = A.copy()
    A2.data = A2.data * (1.0 + 0.5 * np.random.default_rng(8).random(A2.nnz))
    A2 = (A2 + A2.T) * 0.5 + sp.identity(A.shape[0]) * np.abs(A2).sum(1).max()
    A2 = sp.csr_matrix(A2)
    assert (sp.triu(A2) != 0).nnz == sp.triu(A).nnz
    f, g = direct.CholeskyFactor(A), direct.CholeskyFactor(A2)
    assert f.analysis is g.analysis and f._slot != g._slot
    B = np.random.default_rng(9).standard_normal((A.shape[0], 3))
    assert np.abs(A @ f.solve(B) - B).max() <= 1e-10 * np.abs(B).max()
    assert np.abs(A2 @ g.solve(B) - B).max() <= 1e-10 * np.abs(B).max()
    # a freed slot serves the next factor
    slot = g._slot
    del g
    h = direct.CholeskyFactor(A2)
    assert h.analysis is f.analysis and h._slot == slot
    assert np.abs(A2 @ h.solve(B[:, 0]) - B[:, 0]).max() <= 1e-10 * np.abs(B).max()


def test_shared_analyses_outlive_their_factors_within_the_block(biharmonic_block):
    import gc
    import weakref

    from curvejax.solvers import direct, shared_analyses

    if not direct.HAVE_PARDISO:
        pytest.skip("pypardiso (MKL) is not available on this platform")
    A = biharmonic_block.tocsr()[1:, 1:]  # a pattern no other test's live factor has
    B = np.random.default_rng(10).standard_normal((A.shape[0], 2))
    # outside a block, the analysis dies with the last factor of its pattern
    f = direct.CholeskyFactor(A)
    first = weakref.ref(f.analysis)
    del f
    gc.collect()
    assert first() is None
    with shared_analyses():
        f = direct.CholeskyFactor(A)
        kept = weakref.ref(f.analysis)
        del f
        gc.collect()
        assert kept() is not None
        g = direct.CholeskyFactor(A * 2.0)  # the next round's matrix: the same pattern
        assert g.analysis is kept()
        assert np.abs(2.0 * (A @ g.solve(B)) - B).max() <= 1e-10 * np.abs(B).max()
        del g
    gc.collect()
    assert kept() is None


def test_mkl_is_the_library_pypardisos_search_finds(monkeypatch):
    import os

    from curvejax.solvers import direct

    if not direct.HAVE_PARDISO:
        pytest.skip("pypardiso (MKL) is not available on this platform")
    import sys
    from ctypes.util import find_library

    ours = direct._mkl_library()
    assert hasattr(ours, "pardiso")
    if find_library("mkl_rt") is None:  # pypardiso then searches sys.prefix, as here
        import pypardiso

        theirs = pypardiso.PyPardisoSolver().libmkl
        assert os.path.realpath(ours._name) == os.path.realpath(theirs._name)
    else:  # a system-wide MKL: ours is still the one beside this Python
        assert os.path.realpath(ours._name).startswith(os.path.realpath(sys.prefix))
    # the variable pypardiso reads names the library whatever is installed beside Python
    monkeypatch.setenv("PYPARDISO_MKL_RT", "/nonexistent/libmkl_rt.so")
    with pytest.raises(OSError):
        direct._mkl_library()


def test_pardiso_rejects_an_indefinite_matrix(biharmonic_block):
    from curvejax.solvers import direct

    if not direct.HAVE_PARDISO:
        pytest.skip("pypardiso (MKL) is not available on this platform")
    with pytest.raises(SolveError, match="not positive definite"):
        direct.CholeskyFactor(-sp.csr_matrix(biharmonic_block))


def test_solver_names_map_to_solvers():
    """The names the options and the CLI take stand for solvers with their defaults; a solver
    object passes as itself; anything else is an OptionError that lists the names."""
    from curvejax.errors import OptionError

    assert solver_of("auto") == (Direct() if jax.default_backend() == "cpu" else CG())
    assert solver_of("direct") == Direct() and solver_of("cg") == CG()
    tight = CG(rtol=1e-10, max_steps=50)
    assert solver_of(tight) is tight
    with pytest.raises(OptionError, match="unknown solver 'lu'; choose one of 'auto', 'direct', 'cg'"):
        solver_of("lu")
    with pytest.raises(OptionError, match="unknown factorizer 'umfpack'"):
        Direct(factorizer="umfpack")


def test_cg_tolerances_and_limit(biharmonic_block):
    """``rtol`` sets where CG stops (a looser one stops sooner, further from the solution);
    ``max_steps`` overrides the default limit; ``adjoint_rtol`` is the reverse pass's."""
    b = jnp.asarray(np.random.default_rng(13).standard_normal((biharmonic_block.shape[0], 3)))
    x = Direct().system(biharmonic_block).solve(b)
    tight, loose = CG().system(biharmonic_block), CG(rtol=1e-4, atol=1e-4).system(biharmonic_block)
    (xt, nt), (xl, nl) = tight.iterations(b), loose.iterations(b)
    assert int(nl) < int(nt)
    assert jnp.abs(xt - x).max() < 1e-3 * jnp.abs(xl - x).max()
    assert CG(max_steps=7).system(biharmonic_block).max_steps == 7
    w = jnp.asarray(np.random.default_rng(14).standard_normal(b.shape))
    grads = [jax.grad(lambda b: jnp.sum(w * CG(adjoint_rtol=a).system(biharmonic_block).solve(b)))(b)  # noqa: B023
             for a in (1e-12, 1e-3)]
    expected = np.linalg.solve(biharmonic_block.toarray(), np.asarray(w))
    errors = [np.abs(g - expected).max() / np.abs(expected).max() for g in grads]
    assert errors[0] < 1e-9 < errors[1]


def test_direct_systems_and_products_own_their_factors(biharmonic_block):
    """A factor lives while a system or product made from it does, and is freed with the last
    of them; JAX's copies of the pytrees carry the handle only."""
    import gc
    import weakref

    from curvejax.solvers import direct

    s = Direct().system(biharmonic_block)
    factor = weakref.ref(s.factor)
    p = s.product(sp.identity(biharmonic_block.shape[0], format="csr"))
    copy = jax.tree.map(lambda x: x, s)
    assert copy.factor is None and int(copy.handle) == int(s.handle)
    handle = int(s.handle)
    del s
    gc.collect()
    assert factor() is not None  # the product holds it
    b = jnp.ones((biharmonic_block.shape[0], 3))
    np.testing.assert_allclose(copy.solve(b), p.apply(b), rtol=1e-12)
    del p
    gc.collect()
    assert factor() is None
    with pytest.raises(SolveError, match="factor was freed"):
        direct.registered(handle)


def test_min_quad_with_fixed_against_dense_algebra():
    """The three maps of the fixed-value quadratic ``1/2 x^T A x + x^T c``, ``x[known] = y``
    (known rows anywhere, ordered first by ``known_first``), against the dense KKT-free answer
    ``x_U = A_UU^-1 (-c_U - A_UK y)``."""
    from curvejax.solvers import known_first, min_quad_with_fixed

    rng = np.random.default_rng(15)
    n, d = 40, 2
    R = sp.random(n, n, 0.1, random_state=3)
    A = sp.csr_matrix(R @ R.T + sp.identity(n))
    known = np.array([7, 3, 31, 12])
    order, rank = known_first(known, n)
    assert np.array_equal(order[:4], known) and np.array_equal(order[rank], np.arange(n))
    Ap = A[order][:, order]
    k, U = len(known), order[4:]
    y, z = rng.standard_normal((k, d)), rng.standard_normal((n, d))
    G, c0 = sp.csr_matrix(sp.random(n, n, 0.2, random_state=4)), rng.standard_normal((n, d))
    Ad = A.toarray()
    dense = lambda c: np.linalg.solve(Ad[np.ix_(U, U)], -c[U] - Ad[np.ix_(U, known)] @ y)  # noqa: E731
    for solver in (Direct(), CG()):
        quadratic = min_quad_with_fixed(Ap, k, solver)
        np.testing.assert_allclose(quadratic.solve(y), dense(np.zeros((n, d))), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(quadratic.interpolant().apply(jnp.asarray(y)),
                                   dense(np.zeros((n, d))), rtol=1e-9, atol=1e-12)
        # c = c0 + G z in the original order is c[order] = c0[order] + G[order] z
        got = quadratic.solution(G[order], y, c0[order]).apply(jnp.asarray(z))
        np.testing.assert_allclose(got, dense(c0 + G @ z), rtol=1e-9, atol=1e-12)


def test_multigrid_preconditioner_cuts_cg_iterations():
    from curvejax import examples
    from curvejax.model import Problem, build_model

    net = examples.sphere(spacing=0.08)
    model, _ = build_model(Problem.of(curvejax.discretize(net)), curvejax.Options(solver="cg"))
    mg = model.energy.solution.system  # the multilevel preconditioner, A = L M^-1 L
    jacobi = CG().system(to_scipy(mg.A))
    b = jnp.asarray(np.random.default_rng(6).standard_normal((mg.A.shape[0], 3)))
    xj, nj = jacobi.iterations(b)
    xm, nm = mg.iterations(b)
    # measured on these 1580 unknowns: 627 (Jacobi) against 71 iterations (multilevel); warm 56
    assert int(nm) * 8 < int(nj)
    assert jnp.linalg.norm(xm - xj) <= 1e-8 * jnp.linalg.norm(xj)
    # a warm start from the solution of a nearby right-hand side needs fewer
    _, warm = mg.iterations(1.001 * b, xm)
    assert int(warm) < int(nm)


def test_direct_matvec_is_the_factored_matrix(biharmonic_block):
    from curvejax.solvers import direct

    s = Direct().system(biharmonic_block)
    leaves = jax.tree.leaves(s)  # the direct solver keeps its matrix on the host
    assert len(leaves) == 1 and leaves[0] is s.handle
    B = np.random.default_rng(10).standard_normal((2, biharmonic_block.shape[0], 3))
    out = jax.vmap(lambda b: direct.direct_matvec(s.handle, b))(jnp.asarray(B))
    np.testing.assert_allclose(out, np.stack([biharmonic_block @ b for b in B]), rtol=1e-13, atol=1e-9)


@pytest.fixture(scope="module")
def biharmonic_split():
    V, F = gp.icosphere(3)
    L, M = laplacian_and_areas(V[F], F, len(V))
    return fixed_blocks(biharmonic_matrix(L, M), 40)  # A (u,u), B (u,40)


@pytest.fixture
def pure_callback(monkeypatch, request):
    """The direct solver's host calls through ``jax.pure_callback`` (older JAX's way); the
    functions compiled meanwhile are dropped afterwards, whatever the test's outcome."""
    from curvejax.solvers import direct

    monkeypatch.setattr(direct, "_PURE_CALLBACK", True)
    jax.clear_caches()  # compiled functions chose their callback when traced
    request.addfinalizer(jax.clear_caches)


@pytest.mark.parametrize("callback", ["buffer_callback", "pure_callback"])
def test_direct_solves_under_vmap_serve_one_factor(callback, request):
    """A batch of handles to one factor shares its result; handles to different factors are an
    error, not the first factor's answer for all."""
    import scipy.sparse as sp

    from curvejax.solvers import direct

    if callback == "pure_callback":
        request.getfixturevalue("pure_callback")
    M = sp.random(50, 50, 0.1, random_state=1)
    A = (M @ M.T + 5 * sp.eye(50)).tocsr()
    fa, fb = direct.CholeskyFactor(A), direct.CholeskyFactor(2 * A)
    b = jnp.asarray(np.random.default_rng(0).standard_normal((50, 3)))
    x = jax.vmap(direct.direct_solve, (0, None))(jnp.asarray([fa.handle, fa.handle]), b)
    np.testing.assert_allclose(x, np.stack([fa.solve(np.asarray(b))] * 2), rtol=1e-12)
    x = jax.vmap(direct.direct_solve, (None, 0))(jnp.asarray(fb.handle), jnp.stack([b, 2 * b]))
    np.testing.assert_allclose(x[1], 2 * fb.solve(np.asarray(b)), rtol=1e-12)
    with pytest.raises(Exception, match="one call to the direct solver serves one factor"):
        jax.vmap(direct.direct_solve, (0, None))(jnp.asarray([fa.handle, fb.handle]), b).block_until_ready()


@pytest.mark.parametrize("backend", ["direct", "cg", "direct, pure_callback"])
def test_solved_product_both_ways_and_batched(biharmonic_split, backend, request):
    """``A^-1 (r + C x)`` and its derivatives against dense algebra: forward (value, JVP),
    reverse (``C^T A^-1 w``), vmap, and the constant ``r`` kept out of the derivative; the direct
    back end through ``buffer_callback`` and through the ``pure_callback`` that older JAX has."""
    if backend.endswith("pure_callback"):
        request.getfixturevalue("pure_callback")
        backend = "direct"
    A, C = biharmonic_split
    rng = np.random.default_rng(11)
    u, q = C.shape
    r = rng.standard_normal((u, 3))
    p = SOLVERS[backend].system(A).product(-C, r)
    x, dx = (jnp.asarray(rng.standard_normal((q, 3))) for _ in range(2))
    w = jnp.asarray(rng.standard_normal((u, 3)))
    Ad, Cd = A.toarray(), C.toarray()
    tol = 1e-9 if backend == "direct" else 1e-7
    close = lambda a, b: np.abs(np.asarray(a) - b).max() <= tol * np.abs(b).max()  # noqa: E731
    y, dy = jax.jvp(p.apply, (x,), (dx,))
    assert close(y, np.linalg.solve(Ad, r - Cd @ np.asarray(x)))
    assert close(dy, np.linalg.solve(Ad, -Cd @ np.asarray(dx)))
    g = jax.jit(jax.grad(lambda x: jnp.sum(w * p.apply(x))))(x)
    assert close(g, -Cd.T @ np.linalg.solve(Ad, np.asarray(w)))
    batched = jax.vmap(p.apply)(jnp.stack([x, dx]))
    assert close(batched[1], np.linalg.solve(Ad, r - Cd @ np.asarray(dx)))


def test_linear_map_uses_the_given_transpose():
    """Reverse mode takes the transpose it is given (here on purpose twice the true one), forward
    mode and vmap the map itself; a map from 3 to 5 rows and one from 5 to 3 (padding both ways)."""
    from curvejax.autodiff import linear_map

    rng = np.random.default_rng(12)
    for rows, cols in ((5, 3), (3, 5)):
        A = jnp.asarray(rng.standard_normal((rows, cols)))
        f = lambda x: linear_map(lambda v: A @ v, lambda w: 2 * A.T @ w, x, rows)  # noqa: E731
        x, dx = (jnp.asarray(rng.standard_normal((cols, 2))) for _ in range(2))
        w = jnp.asarray(rng.standard_normal((rows, 2)))
        np.testing.assert_allclose(f(x), A @ x, rtol=1e-14)
        np.testing.assert_allclose(jax.jvp(f, (x,), (dx,))[1], A @ dx, rtol=1e-14)
        np.testing.assert_allclose(jax.vjp(f, x)[1](w)[0], 2 * A.T @ w, rtol=1e-14)
        np.testing.assert_allclose(jax.vmap(f)(jnp.stack([x, dx]))[1], A @ dx, rtol=1e-14)
        J = jax.jacfwd(lambda x: f(x)[0, 0])(x)
        np.testing.assert_allclose(J[:, 0], A[0], rtol=1e-14)
    # a map whose output's trailing axes are not its input's: from (4,) to (3,2)
    B = jnp.asarray(rng.standard_normal((6, 4)))
    f = lambda x: linear_map(lambda v: (B @ v).reshape(3, 2), lambda w: 2 * B.T @ w.ravel(), x, (3, 2))  # noqa: E731
    x, dx, w = (jnp.asarray(rng.standard_normal(k)) for k in (4, 4, (3, 2)))
    np.testing.assert_allclose(f(x), (B @ x).reshape(3, 2), rtol=1e-14)
    np.testing.assert_allclose(jax.jvp(f, (x,), (dx,))[1], (B @ dx).reshape(3, 2), rtol=1e-14)
    np.testing.assert_allclose(jax.vjp(f, x)[1](w)[0], 2 * B.T @ w.ravel(), rtol=1e-14)
    np.testing.assert_allclose(jax.vmap(f)(jnp.stack([x, dx]))[1], (B @ dx).reshape(3, 2), rtol=1e-14)


def test_a_surface_with_the_direct_solver_imports_no_solver_it_does_not_use():
    """The CPU's default path needs neither CG's libraries (equinox, lineax, pyamg: 0.45 s of
    imports) nor pypardiso where MKL lies beside this Python, whose import searches for it
    (``solvers.direct._mkl_library``)."""
    import glob
    import os
    import subprocess
    import sys

    from curvejax.solvers import direct

    code = ("import sys, curvejax; from curvejax import examples; "
            "curvejax.surface(examples.sphere(spacing=0.3)); "
            "print(sorted({m.split('.')[0] for m in sys.modules} & "
            "{'equinox', 'lineax', 'pyamg', 'pypardiso', 'optimistix', 'jaxopt'}))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                       cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert r.returncode == 0, r.stderr
    beside = direct.HAVE_PARDISO and glob.glob(os.path.join(sys.prefix, "lib", "libmkl_rt.*"))
    assert r.stdout.strip() == ("[]" if beside or not direct.HAVE_PARDISO else "['pypardiso']"), r.stdout
