"""``sparse.symmetric_product``: a symmetric sparse matrix with varying entries times a dense
array, against SciPy's product and JAX's own sparse product's derivatives."""

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from jax.experimental import sparse as jsparse

from curvejax.sparse import RowSlots, symmetric_product


def _matrix(n=40, seed=1):
    A = sp.random(n, n, 0.15, random_state=seed)
    A = (A + A.T + sp.eye(n)).tocsr()
    A.sort_indices()
    return A, np.repeat(np.arange(n), np.diff(A.indptr)), A.indices


def test_symmetric_product_and_its_derivatives_match_scipy_and_bcoo():
    A, rows, cols = _matrix()
    n = A.shape[0]
    rng = np.random.default_rng(0)
    X, W = rng.standard_normal((n, 3)), rng.standard_normal((n, 3))
    values, slots = jnp.asarray(A.data), RowSlots.of(rows, cols, n)
    np.testing.assert_allclose(np.asarray(symmetric_product(values, slots, jnp.asarray(X))), A @ X,
                               rtol=0, atol=1e-13)

    def ours(v, X):
        return jnp.sum(W * jnp.sin(symmetric_product(v, slots, symmetric_product(v, slots, X))))

    def bcoo(v, X):
        L = jsparse.BCOO((v, jnp.stack([jnp.asarray(rows), jnp.asarray(cols)], 1)), shape=(n, n))
        return jnp.sum(W * jnp.sin(L @ (L @ X)))

    args = (values, jnp.asarray(X))
    for a, b in zip(jax.grad(ours, (0, 1))(*args), jax.grad(bcoo, (0, 1))(*args)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=0, atol=1e-12)
    tangents = (values * 0.3, jnp.asarray(rng.standard_normal((n, 3))))
    np.testing.assert_allclose(jax.jvp(ours, args, tangents)[1], jax.jvp(bcoo, args, tangents)[1], rtol=1e-12)
    # second order (forward over reverse), as the sensitivities take it
    np.testing.assert_allclose(np.asarray(jax.hessian(ours, 1)(*args)), np.asarray(jax.hessian(bcoo, 1)(*args)),
                               rtol=0, atol=1e-11)


def test_row_slots_pad_short_and_empty_rows_with_zeros():
    """Rows of 1 to 4 entries and an empty one (an isolated vertex): each row's product is its
    own entries' sum, the padded slots adding nothing, in the product and in its derivatives."""
    n = 6
    dense = np.zeros((n, n))
    for i, j in ((0, 0), (0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (2, 2), (3, 3), (5, 5)):
        dense[i, j] = dense[j, i] = 1.0 + i + 2 * j
    A = sp.csr_matrix(dense)
    A.sort_indices()
    rows, cols = np.repeat(np.arange(n), np.diff(A.indptr)), A.indices
    slots = RowSlots.of(rows, cols, n)
    assert slots.slot.shape == (4, n) and np.asarray(slots.slot)[:, 4].tolist() == [A.nnz] * 4
    X = np.random.default_rng(2).standard_normal((n, 2))
    np.testing.assert_allclose(symmetric_product(jnp.asarray(A.data), slots, jnp.asarray(X)), dense @ X,
                               rtol=0, atol=1e-14)
    g = jax.grad(lambda v: jnp.sum(symmetric_product(v, slots, jnp.asarray(X)) ** 2))(jnp.asarray(A.data))
    np.testing.assert_allclose(g, 2 * np.sum((dense @ X)[rows] * X[cols], axis=1), rtol=1e-13)


def test_to_jax_copies_host_arrays_with_their_dtype_and_compiles_nothing():
    """``to_jax`` is ``jnp.asarray`` for host data, a copy by ``device_put``: where
    ``jnp.asarray`` of a NumPy array compiles an identity program for each new shape, it
    compiles none."""
    from jax._src import compiler

    from curvejax.sparse import to_jax

    compiled = []
    original = compiler.backend_compile_and_load
    compiler.backend_compile_and_load = lambda *a, **k: compiled.append(1) or original(*a, **k)
    try:
        host = np.arange(12.0).reshape(4, 3) + 0.5
        x = to_jax(host)
        ints = to_jax(np.arange(5), np.int32)
        flags = to_jax(np.array([True, False, True]))
    finally:
        compiler.backend_compile_and_load = original
    assert compiled == []
    assert x.dtype == jnp.float64 and ints.dtype == jnp.int32 and flags.dtype == jnp.bool_
    host[0, 0] = -7.0  # a copy: the host array may change after
    np.testing.assert_array_equal(np.asarray(x), np.arange(12.0).reshape(4, 3) + 0.5)
    np.testing.assert_array_equal(np.asarray(ints), np.arange(5))
    assert to_jax(x) is x and to_jax(x, jnp.float32).dtype == jnp.float32
    # what it stands for: jnp.asarray of a new shape compiles
    compiler.backend_compile_and_load = lambda *a, **k: compiled.append(1) or original(*a, **k)
    try:
        jnp.asarray(np.zeros((3, 331, 2)) + 0.25)  # a shape no other test makes
    finally:
        compiler.backend_compile_and_load = original
    assert compiled, "jnp.asarray no longer compiles: to_jax may go (sparse.to_jax)"
