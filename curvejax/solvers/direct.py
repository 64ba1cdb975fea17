"""Sparse Cholesky, factorised once per matrix outside traced code (PARDISO or cholespy).

The factor lives on the host. Traced code refers to it by an integer *handle* (an array, so that
jit-compiled functions are shared by every mesh of the same size and nothing recompiles when a
new factor is made) and reaches it through ``jax.pure_callback``; back-substitution of all
right-hand sides at once is a few milliseconds.

The factoriser is chosen by measurement (``benchmarks/bench_factorize.py``, 2 cores, medians):
MKL's PARDISO (through pypardiso, with the settings below) factorised the sphere network's
biharmonic system in 0.071 / 0.154 / 0.364 s at 10k / 20k / 39k unknowns, cholespy in
0.113 / 0.316 / 0.727 s and SciPy's SuperLU in 0.177 / 0.542 / 1.714 s (libigl's whole
``harmonic``: 0.115 / 0.343 / 1.164 s); back-substitution of three right-hand sides took
3.3 / 7.2 / 14.8 ms against cholespy's 1.8 / 10.3 / 16.5 ms. MKL exists for x86-64 only;
elsewhere cholespy serves.
"""

from __future__ import annotations

import itertools
import weakref

import cholespy
import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp

from ..errors import OptionError, SolveError

try:
    import pypardiso
except ImportError:  # no MKL on this platform
    pypardiso = None

FACTORIZERS = ("pardiso", "cholespy")
#: The factoriser used unless one is asked for: the fastest available (see the module doc).
DEFAULT_FACTORIZER = "pardiso" if pypardiso is not None else "cholespy"

_FACTORS: "weakref.WeakValueDictionary[int, CholeskyFactor]" = weakref.WeakValueDictionary()
_IDS = itertools.count()

#: PARDISO's settings (1-based iparm): our own (1), METIS ordering (2), no iterative refinement
#: (8) and no pivot perturbation (10) or scaling (11, 13), which a positive definite system does
#: not need, and the parallel factorisation and solve (24, 25). Measured at 10k unknowns: factor
#: 0.089 s and back-substitution 5.4 ms (3 right-hand sides), against 0.057 s and 18 ms with
#: MKL's defaults, which refine every solve twice.
_PARDISO_IPARM = {1: 1, 2: 2, 8: 0, 10: 0, 11: 0, 13: 0, 24: 1, 25: 1}
#: Idle PARDISO instances: a fresh one spends about 0.1 s setting up before its first
#: factorisation (0.18 s against 0.07 s for a reused one at 10k unknowns), so freed factors
#: give theirs back for the next.
_PARDISO_POOL: list = []


def _pardiso_instance():
    if _PARDISO_POOL:
        return _PARDISO_POOL.pop()
    ps = pypardiso.PyPardisoSolver(mtype=2)
    for k, v in _PARDISO_IPARM.items():
        ps.set_iparm(k, v)
    return ps


class CholeskyFactor:
    """The factor of a sparse SPD matrix ``A (n,n)``, registered under ``handle``.

    ``factorizer``: ``"pardiso"`` or ``"cholespy"`` (default: :data:`DEFAULT_FACTORIZER`).
    Keep this object alive as long as traced code may use its handle: the registry holds it
    weakly, so that a factor is freed with the model that made it.
    """

    def __init__(self, A: sp.spmatrix, factorizer: str | None = None):
        self.factorizer = factorizer or DEFAULT_FACTORIZER
        self.n = A.shape[0]
        if self.factorizer == "pardiso":
            if pypardiso is None:
                raise OptionError("the pardiso factoriser needs pypardiso (MKL, x86-64 only); "
                                  "use factorizer='cholespy'")
            # PARDISO's symmetric positive definite mode reads the upper triangle.
            self._upper = sp.triu(A, format="csr")
            self._upper.sort_indices()
            self._solver = _pardiso_instance()
            self._solver.factorize(self._upper)
        elif self.factorizer == "cholespy":
            coo = sp.coo_matrix(A)
            self._solver = cholespy.CholeskySolverD(
                self.n, coo.row.astype(np.int32), coo.col.astype(np.int32),
                coo.data.astype(np.float64), cholespy.MatrixType.COO,
            )
        else:
            raise OptionError(f"unknown factorizer {factorizer!r}; choose one of {FACTORIZERS}")
        self.handle = next(_IDS)
        _FACTORS[self.handle] = self

    def solve(self, B: np.ndarray) -> np.ndarray:
        """``A^-1 B`` for ``B (n,)`` or ``(n,k)``."""
        B = np.array(B, dtype=np.float64, order="C")  # a writable copy: cholespy wants one
        if self.factorizer == "pardiso":
            return self._solver.solve(self._upper, B)
        X = np.empty_like(B)
        self._solver.solve(B, X)
        return X

    def __del__(self):
        if getattr(self, "factorizer", None) == "pardiso" and hasattr(self, "_solver"):
            _PARDISO_POOL.append(self._solver)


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
