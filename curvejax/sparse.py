"""Sparse matrices between SciPy and JAX: the converters, :class:`SparseMap`, a constant
sparse matrix as a linear map with its transpose stored, and :func:`symmetric_product`, a
symmetric one whose entries vary (a refinement round's own Laplacian). Apart from the operators (a domain
stage) so that the solvers, which need them too, import no stage of the method.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from jax.experimental import sparse as jsparse

from .autodiff import linear_map


def to_scipy(A) -> sp.csr_matrix:
    """A JAX sparse matrix (BCOO or BCSR) as a SciPy CSR matrix (for factorisation and
    products)."""
    if isinstance(A, jsparse.BCSR):
        return sp.csr_matrix((np.asarray(A.data), np.asarray(A.indices), np.asarray(A.indptr)),
                             shape=A.shape)
    idx = np.asarray(A.indices)
    return sp.csr_matrix((np.asarray(A.data), (idx[:, 0], idx[:, 1])), shape=A.shape)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class SparseMap:
    """A constant sparse matrix ``M (p,q)`` as a linear map ``x (q,d) -> M x``, its transpose
    ``MT`` stored for the reverse pass: JAX transposes a BCSR product by rebuilding the row
    indices and scattering, which costs more than the product itself
    (``benchmarks/results/design_measurements.md``)."""

    M: jsparse.BCSR
    MT: jsparse.BCSR

    @classmethod
    def of(cls, A: sp.spmatrix) -> "SparseMap":
        return cls(from_scipy(A), from_scipy(sp.csr_matrix(A).T))

    def __matmul__(self, x: jax.Array) -> jax.Array:
        return linear_map(lambda v: self.M @ v, lambda w: self.MT @ w, x, self.M.shape[0])


def symmetric_product(values: jax.Array, rows: jax.Array, cols: jax.Array, X: jax.Array) -> jax.Array:
    """``A X (n,d)`` for the symmetric ``A (n,n)`` whose entries ``values (nnz,)`` sit at ``rows
    (nnz,)`` (sorted) and ``cols (nnz,)``, ``X (n,d)``; differentiable in ``values`` and ``X``
    with derivatives that gather only: ``d values = sum_d (W[rows] * X[cols])`` and ``dX = A W``
    (``A`` symmetric), where JAX's own rules for a sparse product with varying entries
    transpose to scatters, over twice the time on the CPU
    (``benchmarks/results/design_measurements.md``)."""
    return _symmetric_product(values, rows, cols, X)


@jax.custom_jvp
def _symmetric_product(values, rows, cols, X):
    terms = values[:, None] * X[cols]
    return jax.ops.segment_sum(terms, rows, num_segments=X.shape[0], indices_are_sorted=True)


@partial(_symmetric_product.defjvp, symbolic_zeros=True)
def _symmetric_product_jvp(primals, tangents):
    values, rows, cols, X = primals
    d_values, _, _, d_X = tangents
    out = _symmetric_product(values, rows, cols, X)
    d_out = jnp.zeros_like(out)
    if not isinstance(d_values, jax.custom_derivatives.SymbolicZero):
        # column by column: the transpose is then products and sums, where the product with
        # d_values broadcast would transpose to a reduction over the length-d axis (slow on
        # the CPU, autodiff.py)
        Xc = X[cols]
        d_out = d_out + jnp.stack([jax.ops.segment_sum(d_values * Xc[:, k], rows, num_segments=X.shape[0],
                                                       indices_are_sorted=True)
                                   for k in range(X.shape[1])], 1)
    if not isinstance(d_X, jax.custom_derivatives.SymbolicZero):
        product = lambda W: _symmetric_product(values, rows, cols, W)  # noqa: E731
        d_out = d_out + linear_map(product, product, d_X, X.shape[0])
    return out, d_out


def from_scipy(A: sp.spmatrix) -> jsparse.BCSR:
    """A SciPy sparse matrix as a JAX BCSR matrix (sorted, unique): its products with dense
    arrays run faster on the CPU than BCOO's (``benchmarks/results/design_measurements.md``),
    and the conversion needs no row indices."""
    A = sp.csr_matrix(A)
    A.sum_duplicates()  # a check only, when A is canonical already
    return jsparse.BCSR((jnp.asarray(A.data), jnp.asarray(A.indices), jnp.asarray(A.indptr)),
                        shape=A.shape, indices_sorted=True, unique_indices=True)
