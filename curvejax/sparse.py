"""Sparse matrices between SciPy and JAX: the converters, and :class:`SparseMap`, a constant
sparse matrix as a linear map with its transpose stored. Apart from the operators (a domain
stage) so that the solvers, which need them too, import no stage of the method.
"""

from __future__ import annotations

from dataclasses import dataclass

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


def from_scipy(A: sp.spmatrix) -> jsparse.BCSR:
    """A SciPy sparse matrix as a JAX BCSR matrix (sorted, unique): its products with dense
    arrays run faster on the CPU than BCOO's (``benchmarks/results/design_measurements.md``),
    and the conversion needs no row indices."""
    A = sp.csr_matrix(A)
    A.sum_duplicates()  # a check only, when A is canonical already
    return jsparse.BCSR((jnp.asarray(A.data), jnp.asarray(A.indices), jnp.asarray(A.indptr)),
                        shape=A.shape, indices_sorted=True, unique_indices=True)
