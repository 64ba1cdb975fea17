"""Sparse Cholesky, factorised once per matrix outside traced code (cholespy).

The factor lives on the host. Traced code refers to it by an integer *handle* (an array, so that
jit-compiled functions are shared by every mesh of the same size and nothing recompiles when a
new factor is made) and reaches it through ``jax.pure_callback``; back-substitution of all
right-hand sides at once is a few milliseconds.
"""

from __future__ import annotations

import itertools
import weakref

import cholespy
import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp

from ..errors import SolveError

_FACTORS: "weakref.WeakValueDictionary[int, CholeskyFactor]" = weakref.WeakValueDictionary()
_IDS = itertools.count()


class CholeskyFactor:
    """The Cholesky factor of a sparse SPD matrix ``A (n,n)``, registered under ``handle``.

    Keep this object alive as long as traced code may use its handle: the registry holds it
    weakly, so that a factor is freed with the model that made it.
    """

    def __init__(self, A: sp.spmatrix):
        coo = sp.coo_matrix(A)
        self.n = A.shape[0]
        self._solver = cholespy.CholeskySolverD(
            self.n, coo.row.astype(np.int32), coo.col.astype(np.int32), coo.data.astype(np.float64),
            cholespy.MatrixType.COO,
        )
        self.handle = next(_IDS)
        _FACTORS[self.handle] = self

    def solve(self, B: np.ndarray) -> np.ndarray:
        """``A^-1 B`` for ``B (n,)`` or ``(n,k)``."""
        B = np.array(B, dtype=np.float64, order="C")  # a writable copy: cholespy wants one
        X = np.empty_like(B)
        self._solver.solve(B, X)
        return X


def _host_solve(handle, b):
    """``b (..., n, d)`` with any leading batch axes (from vmap) -> ``A^-1 b``, same shape."""
    factor = _FACTORS.get(int(np.ravel(handle)[0]))
    if factor is None:
        raise SolveError("a direct solver's factor was freed while still in use; keep the model "
                         "(or the function made by normals_to_vertices) alive while you call it")
    b = np.asarray(b)
    n = b.shape[-2]
    cols = np.moveaxis(b, -2, 0).reshape(n, -1)
    x = factor.solve(cols).reshape((n,) + b.shape[:-2] + b.shape[-1:])
    return np.moveaxis(x, 0, -2)


def direct_solve(handle: jax.Array, b: jax.Array) -> jax.Array:
    """``A^-1 b`` for ``b (n,d)`` by back-substitution with the factor ``handle``; vmap-able."""
    return jax.pure_callback(_host_solve, jax.ShapeDtypeStruct(b.shape, b.dtype), handle, b,
                             vmap_method="expand_dims")
