"""Arrays and sparse matrices between the host (NumPy, SciPy) and JAX: :func:`to_jax` and the
converters, :class:`SparseMap`, a constant sparse matrix as a linear map with its transpose
stored, and :func:`symmetric_product`, a symmetric one whose entries vary (a refinement round's
own Laplacian), over its pattern laid out row by row (:class:`RowSlots`). Apart from the
operators (a domain stage) so that the solvers, which need them too, import no stage of the
method.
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


def to_jax(a, dtype=None) -> jax.Array:
    """``jnp.asarray(a, dtype)`` for host data ``a`` (what ``np.asarray`` takes) or a JAX array,
    copied to the device by ``jax.device_put``. Outside a trace, ``jnp.asarray`` of a NumPy
    array (JAX 0.10) binds ``lax.stage``, which compiles an identity program for each new shape
    and dtype, and a ``dtype`` that differs compiles a conversion: a dozen programs in a first
    ``surface()`` (``benchmarks/results/design_measurements.md``).
    For host code: under a trace, ``a`` would become a constant of the program."""
    if isinstance(a, jax.Array):
        return a if dtype is None else a.astype(dtype)
    return jax.device_put(np.asarray(a, dtype))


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


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class RowSlots:
    """A sparse pattern's entries row by row, for products with entries that vary: ``slot
    (K,n)``, the position in the entries ``values (nnz,)`` of each row's ``k``-th (``nnz``
    past a row's end, where a zero is read) and ``col (K,n)`` its column, ``K`` the longest
    row; ``rows (nnz,)`` and ``cols (nnz,)`` the entries' own row and column."""

    slot: jax.Array
    col: jax.Array
    rows: jax.Array
    cols: jax.Array

    @classmethod
    def of(cls, rows: np.ndarray, cols: np.ndarray, n: int) -> "RowSlots":
        """From the entries' ``rows (nnz,)`` (sorted) and ``cols (nnz,)`` of an ``(n,n)``
        pattern."""
        rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
        count = np.bincount(rows, minlength=n)
        k = np.arange(len(rows)) - np.repeat(np.cumsum(count) - count, count)
        slot = np.full((count.max(initial=1), n), len(rows))
        col = np.zeros_like(slot)
        slot[k, rows], col[k, rows] = np.arange(len(rows)), cols
        return cls(*(to_jax(a, np.int32) for a in (slot, col, rows, cols)))


def symmetric_product(values: jax.Array, slots: RowSlots, X: jax.Array) -> jax.Array:
    """``A X (n,d)`` for the symmetric ``A (n,n)`` whose entries ``values (nnz,)`` sit at
    ``slots`` (:class:`RowSlots`), ``X (n,d)``: a sum over each row's ``K`` slots of gathers,
    differentiable in ``values`` and ``X`` with derivatives that gather too: ``d values =
    sum_d (W[rows] * X[cols])`` and ``dX = A W`` (``A`` symmetric). A sum by row index
    (``segment_sum``) is a scatter on the CPU, and JAX's own rules for a sparse product with
    varying entries transpose to scatters (``benchmarks/results/design_measurements.md``)."""
    return _symmetric_product(values, slots, X)


def _row_sums(values, slots: RowSlots, X):
    v = jnp.concatenate([values, jnp.zeros(1, values.dtype)])[slots.slot]  # (K,n)
    out = v[0][:, None] * X[slots.col[0]]
    for k in range(1, v.shape[0]):
        out = out + v[k][:, None] * X[slots.col[k]]
    return out


@jax.custom_jvp
def _symmetric_product(values, slots, X):
    return _row_sums(values, slots, X)


@partial(_symmetric_product.defjvp, symbolic_zeros=True)
def _symmetric_product_jvp(primals, tangents):
    values, slots, X = primals
    d_values, _, d_X = tangents
    out = _row_sums(values, slots, X)
    d_out = jnp.zeros_like(out)
    if not isinstance(d_values, jax.custom_derivatives.SymbolicZero):
        Xc = X[slots.cols]

        def entries(W):  # the transpose, column by column: a reduction over the length-d
            Wr = W[slots.rows]  # axis runs slowly on XLA's CPU backend (autodiff.py)
            return sum(Wr[:, k] * Xc[:, k] for k in range(X.shape[1]))

        # the tangents through this rule again, so that second derivatives gather too
        d_out = d_out + linear_map(lambda dv: _symmetric_product(dv, slots, X), entries, d_values, out.shape)
    if not isinstance(d_X, jax.custom_derivatives.SymbolicZero):
        product = lambda W: _symmetric_product(values, slots, W)  # noqa: E731
        d_out = d_out + linear_map(product, product, d_X, X.shape[0])
    return out, d_out


def from_scipy(A: sp.spmatrix) -> jsparse.BCSR:
    """A SciPy sparse matrix as a JAX BCSR matrix (sorted, unique): its products with dense
    arrays run faster on the CPU than BCOO's (``benchmarks/results/design_measurements.md``),
    and the conversion needs no row indices."""
    A = sp.csr_matrix(A)
    A.sum_duplicates()  # a check only, when A is canonical already
    return jsparse.BCSR((to_jax(A.data), to_jax(A.indices), to_jax(A.indptr)),
                        shape=A.shape, indices_sorted=True, unique_indices=True)
