"""Sparse Cholesky, factorised once per matrix outside traced code (PARDISO or cholespy).

The factor lives on the host. Traced code refers to it by an integer *handle* (an array, so that
jit-compiled functions are shared by every mesh of the same size and nothing recompiles when a
new factor is made) and reaches it through a host callback; back-substitution of all
right-hand sides at once is a few milliseconds.

A sparse Cholesky factorisation has two parts: the *analysis* (a fill-reducing ordering and the
symbolic factorisation), which depends only on where the non-zeros are, and the *numeric*
factorisation. The analysis is the larger part here, and the pipeline's two biharmonic
matrices, with planar and with ``V*`` weights, share one pattern: so PARDISO factors of the same
pattern share one analysis (PARDISO's ``maxfct``), the second matrix costing a numeric
factorisation only.

The factoriser is chosen by measurement (``benchmarks/bench_factorize.py``): MKL's PARDISO
(through pypardiso's MKL, with the settings below) factorises fastest, ahead of cholespy and
SciPy's SuperLU. MKL exists for x86-64 only; elsewhere cholespy serves. The
figures: ``benchmarks/results/bench_factorize.md`` and ``benchmarks/results/design_measurements.md``.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import glob
import importlib.util
import itertools
import os
import sys
import threading
import weakref

import cholespy
import jax
import numpy as np
import scipy.sparse as sp

try:
    from jax.experimental.buffer_callback import buffer_callback
except ImportError:  # JAX before buffer_callback: pure_callback (slower) serves
    buffer_callback = None

from ..errors import OptionError, SolveError

#: Whether MKL's PARDISO is installed: pypardiso, which brings the ``mkl`` wheel (x86-64 only).
#: pypardiso is imported only where :func:`_mkl_library` needs its search: importing it runs
#: that search, which every process paid (``benchmarks/results/design_measurements.md``).
HAVE_PARDISO = importlib.util.find_spec("pypardiso") is not None

FACTORIZERS = ("pardiso", "cholespy")
#: The factoriser used unless one is asked for: the fastest available (see the module doc).
DEFAULT_FACTORIZER = "pardiso" if HAVE_PARDISO else "cholespy"

#: The host objects traced code reaches by handle: factors and the products made from them.
_FACTORS: "weakref.WeakValueDictionary[int, CholeskyFactor | FactoredProduct]" = weakref.WeakValueDictionary()
_IDS = itertools.count()

#: PARDISO's settings (1-based iparm): our own (1); the minimum degree ordering (2 = 0); no
#: iterative refinement (8) and no pivot perturbation (10) or scaling (11, 13), which a positive
#: definite system does not need; the parallel solve (25); PARDISO's count of the factor's
#: non-zeros (18 < 0).
_PARDISO_IPARM = {1: 1, 2: 0, 8: 0, 10: 0, 11: 0, 13: 0, 18: -1, 25: 1}
#: The factorisation (iparm 24) for a pattern solved with a few times (``many_solves=False``) or
#: many, or factorised again (True): the classic one has the cheapest analysis; the two-level one
#: (24 = 1) orders for less fill, which costs more analysis but speeds up the back-substitutions
#: that re-solves for new normals are made of and the numeric factorisations that share the
#: analysis, one per refinement round (``benchmarks/bench_factorize.py``: "second").
_FACTORISATION = {False: 0, True: 1}
#: How many numeric factors one analysis serves (PARDISO's ``maxfct``).
_MAX_FACTORS = 4
_SPD = 2  # PARDISO's mtype: real symmetric positive definite
#: Call the host through ``jax.pure_callback`` even where ``buffer_callback`` exists (tests).
_PURE_CALLBACK = False


def _mkl_library() -> ctypes.CDLL:
    """MKL's runtime library, as pypardiso finds it, but first where pypardiso's own dependency,
    the ``mkl`` wheel, installs it (``sys.prefix/lib``): pypardiso's search asks the system's
    linker (``ctypes.util.find_library``, which runs ``ldconfig``) and then walks every folder
    under ``sys.prefix``, which a ``curvejax`` call paid once per process
    (``benchmarks/results/design_measurements.md``); pypardiso is imported only for that
    search, which its import runs. ``PYPARDISO_MKL_RT`` still names it first, as for
    pypardiso."""
    if os.environ.get("PYPARDISO_MKL_RT") is None:
        for path in sorted(glob.glob(os.path.join(sys.prefix, "lib", "libmkl_rt.*")), key=len):
            with contextlib.suppress(OSError):
                return ctypes.CDLL(path)
    import pypardiso

    return pypardiso.PyPardisoSolver().libmkl


def _mkl_pardiso():
    """MKL's ``pardiso`` entry point (:func:`_mkl_library`, loaded once)."""
    global _PARDISO_FN
    if _PARDISO_FN is None:
        fn = _mkl_library().pardiso
        i32 = ctypes.POINTER(ctypes.c_int32)
        fn.argtypes = [ctypes.POINTER(ctypes.c_int64)] + [i32] * 5 + [ctypes.c_void_p, i32, i32, i32,
                                                                     i32, i32, i32, ctypes.c_void_p,
                                                                     ctypes.c_void_p, i32]
        fn.restype = None
        _PARDISO_FN = fn
    return _PARDISO_FN


_PARDISO_FN = None


class _PardisoAnalysis:
    """PARDISO's ordering and symbolic factorisation of the pattern of ``upper`` (the upper
    triangle of an ``(n,n)`` SPD matrix, CSR, sorted), shared by up to ``_MAX_FACTORS`` numeric
    factors, each in its own slot (PARDISO's ``mnum``)."""

    def __init__(self, upper: sp.csr_matrix, many_solves: bool):
        self.n, self.many_solves = upper.shape[0], many_solves
        self.indptr, self.indices = upper.indptr, upper.indices
        # PARDISO indexes from 1
        self._ia = (upper.indptr + 1).astype(np.int32)
        self._ja = (upper.indices + 1).astype(np.int32)
        self._pt = np.zeros(64, dtype=np.int64)
        self.iparm = np.zeros(64, dtype=np.int32)
        for k, v in {**_PARDISO_IPARM, 24: _FACTORISATION[many_solves]}.items():
            self.iparm[k - 1] = v
        self._free = list(range(_MAX_FACTORS, 0, -1))
        self._lock = threading.Lock()  # one PARDISO handle: one call at a time
        self._call(11, 1, upper.data, np.zeros((self.n, 1), order="F"))

    def same_pattern(self, upper: sp.csr_matrix) -> bool:
        return (upper.shape[0] == self.n and len(upper.indices) == len(self.indices)
                and np.array_equal(upper.indptr, self.indptr)
                and np.array_equal(upper.indices, self.indices))

    def _call(self, phase: int, mnum: int, data: np.ndarray, b: np.ndarray) -> np.ndarray:
        x = np.empty_like(b)  # the solve (phase 33) writes all of it; the others none
        error = ctypes.c_int32(0)
        i32 = lambda v: ctypes.byref(ctypes.c_int32(v))  # noqa: E731
        p32 = lambda a: a.ctypes.data_as(ctypes.POINTER(ctypes.c_int32))  # noqa: E731
        with self._lock:
            _mkl_pardiso()(
                self._pt.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)), i32(_MAX_FACTORS),
                i32(mnum), i32(_SPD), i32(phase), i32(self.n), data.ctypes.data, p32(self._ia),
                p32(self._ja), None, i32(b.shape[1]), p32(self.iparm), i32(0), b.ctypes.data,
                x.ctypes.data, ctypes.byref(error))
        if error.value == -4:
            raise SolveError("the matrix is not positive definite (PARDISO found a zero or "
                             "negative pivot); check for degenerate triangles or patches")
        if error.value != 0:
            raise SolveError(f"PARDISO failed with error {error.value} (phase {phase})")
        return x

    def factorize(self, data: np.ndarray) -> int | None:
        """Factorise the matrix with this pattern and values ``data`` into a free slot and
        return it; None when every slot is taken."""
        if not self._free:
            return None
        slot = self._free.pop()
        try:
            self._call(22, slot, data, np.zeros((self.n, 1), order="F"))
        except BaseException:
            self._free.append(slot)
            raise
        return slot

    def solve(self, slot: int, data: np.ndarray, B: np.ndarray) -> np.ndarray:
        """``A^-1 B`` for ``B (n,k)`` with the factor in ``slot``, column-major as PARDISO writes
        it (the host callbacks copy it into XLA's buffer anyway)."""
        return self._call(33, slot, data, np.asfortranarray(B, dtype=np.float64))

    def release(self, slot: int):
        self._call(0, slot, np.zeros(1), np.zeros((self.n, 1), order="F"))
        self._free.append(slot)

    def __del__(self):
        if hasattr(self, "iparm") and not sys.is_finalizing():  # at exit the OS frees it
            self._call(-1, 1, np.zeros(1), np.zeros((self.n, 1), order="F"))


def upper_triangle(A: sp.spmatrix) -> sp.csr_matrix:
    """The upper triangle of ``A (n,n)``, diagonal included, as canonical CSR (what PARDISO's
    symmetric modes read); ``sp.triu`` makes the same through COO at five times the cost."""
    A = sp.csr_matrix(A)
    A.sum_duplicates()
    rows = np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))
    keep = A.indices >= rows
    indptr = np.concatenate([[0], np.cumsum(np.bincount(rows[keep], minlength=A.shape[0]))])
    U = sp.csr_matrix((A.data[keep], A.indices[keep], indptr), shape=A.shape)
    U.has_canonical_format = True
    return U


#: The analyses of patterns that live factors use, for the next factor of the same pattern.
_ANALYSES: "weakref.WeakSet[_PardisoAnalysis]" = weakref.WeakSet()
#: The analyses that :func:`shared_analyses` keeps alive, one list per open context.
_KEPT: list[list[_PardisoAnalysis]] = []


@contextlib.contextmanager
def shared_analyses():
    """Keep every PARDISO analysis made inside alive until the end of the block, even after the
    factors that made it are freed, so that a factor of the same pattern made later in the
    block reuses it. The refinement rounds (``model.refine_on_host``) free each model's
    factors before the next is made, and the analysis is the larger part of a factorisation."""
    kept: list[_PardisoAnalysis] = []
    _KEPT.append(kept)
    try:
        yield
    finally:
        del _KEPT[next(i for i, k in enumerate(_KEPT) if k is kept)]


class CholeskyFactor:
    """The factor of a sparse SPD matrix ``A (n,n)``, registered under ``handle``.

    ``factorizer``: ``"pardiso"`` or ``"cholespy"`` (default: :data:`DEFAULT_FACTORIZER`).
    ``many_solves``: whether it will back-substitute often enough to be worth a costlier
    analysis with faster solves (PARDISO's; see ``_FACTORISATION``). A PARDISO factor shares
    the analysis of any live factor with the same pattern and ``many_solves``.
    ``upper``: ``A`` is given by its upper triangle, diagonal included, in canonical CSR (as
    :func:`upper_triangle` makes it).
    Keep this object alive as long as traced code may use its handle: the registry holds it
    weakly, so that a factor is freed with the model that made it.
    """

    def __init__(self, A: sp.spmatrix, factorizer: str | None = None, many_solves: bool = False,
                 upper: bool = False):
        self.factorizer = factorizer or DEFAULT_FACTORIZER
        self.n = A.shape[0]
        if upper:  # A is its upper triangle already, as upper_triangle makes it
            self._upper = sp.csr_matrix(A)
        else:
            self.A = sp.csr_matrix(A)
        if self.factorizer == "pardiso":
            if not HAVE_PARDISO:
                raise OptionError("the pardiso factoriser needs pypardiso (MKL, x86-64 only); "
                                  "use factorizer='cholespy'")
            triangle = self._upper if upper else upper_triangle(A)
            self._data = np.ascontiguousarray(triangle.data, dtype=np.float64)
            self._slot = None
            for analysis in list(_ANALYSES):
                if analysis.many_solves == many_solves and analysis.same_pattern(triangle):
                    self._slot = analysis.factorize(self._data)
                    if self._slot is not None:
                        break
            if self._slot is None:
                analysis = _PardisoAnalysis(triangle, many_solves)
                _ANALYSES.add(analysis)
                if _KEPT:
                    _KEPT[-1].append(analysis)
                self._slot = analysis.factorize(self._data)
            self.analysis = analysis
        elif self.factorizer == "cholespy":
            coo = sp.coo_matrix(self.A)
            self._solver = cholespy.CholeskySolverD(
                self.n, coo.row.astype(np.int32), coo.col.astype(np.int32),
                coo.data.astype(np.float64), cholespy.MatrixType.COO,
            )
        else:
            raise OptionError(f"unknown factorizer {factorizer!r}; choose one of {FACTORIZERS}")
        self.handle = next(_IDS)
        _FACTORS[self.handle] = self

    @functools.cached_property
    def A(self) -> sp.csr_matrix:
        """The whole matrix, made from its upper triangle where that was given (``upper``):
        a product needs it, PARDISO's factor does not."""
        U = self._upper
        return (U + sp.triu(U, 1).T).tocsr()

    def solve(self, B: np.ndarray) -> np.ndarray:
        """``A^-1 B`` for ``B (n,)`` or ``(n,k)``."""
        B = np.asarray(B, dtype=np.float64)
        if self.factorizer == "pardiso":
            return self.analysis.solve(self._slot, self._data, B.reshape(self.n, -1)).reshape(B.shape)
        B = np.array(B, order="C")  # a writable copy: cholespy wants one
        X = np.empty_like(B)
        self._solver.solve(B, X)
        return X

    def __del__(self):
        if getattr(self, "_slot", None) is not None and not sys.is_finalizing():
            self.analysis.release(self._slot)


class FactoredProduct:
    """``X -> A^-1 C X`` for the factor of ``A (u,u)`` and a sparse ``C (u,q)``, its transpose
    ``Y -> C^T A^-1 Y``, and ``X -> A^-1 (r + C X)`` for a constant ``r (u,d)`` (or none), on the
    host, registered under ``handle``.

    SciPy's product with three columns is faster than XLA's CPU kernel, and its
    transpose, stored, spares the reverse pass JAX's transposition of a sparse product (a
    scatter; figures in ``benchmarks/results/design_measurements.md``). Keep it alive as long as traced
    code may use its handle (it keeps its factor alive).
    """

    def __init__(self, factor: CholeskyFactor, C: sp.spmatrix, r: np.ndarray | None = None):
        self.factor = factor
        self.C = sp.csr_matrix(C)
        self.r = None if r is None else np.asarray(r, dtype=np.float64)
        self.shape = self.C.shape
        self.handle = next(_IDS)
        _FACTORS[self.handle] = self

    @functools.cached_property
    def CT(self) -> sp.csr_matrix:
        """``C^T`` as CSR, made by the first reverse pass (``surface()`` never needs it)."""
        return self.C.T.tocsr()

    def apply(self, X: np.ndarray, affine: bool = False) -> np.ndarray:
        """``A^-1 C X`` for ``X (q,k)``, or ``A^-1 (r + C X)`` if ``affine`` (``k`` then a multiple
        of ``r``'s columns: a batch of them side by side)."""
        B = self.C @ X
        if affine:  # r added to each column block (one per normal set of a batch), in place
            blocks = B.reshape(B.shape[0], -1, self.r.shape[1])
            blocks += self.r[:, None, :]
            B = blocks.reshape(B.shape)
        return self.factor.solve(B)

    def apply_transpose(self, Y: np.ndarray) -> np.ndarray:
        """``C^T A^-1 Y`` for ``Y (u,k)``."""
        return self.CT @ self.factor.solve(Y)


def registered(handle) -> "CholeskyFactor | FactoredProduct":
    """The live host object of ``handle`` (an integer, or an array holding one, or the same one
    repeated: the batch axes that vmap gives it)."""
    handles = np.ravel(np.asarray(handle))
    if (handles != handles[0]).any():
        raise SolveError("one call to the direct solver serves one factor: vmap over models "
                         "with different factors is not supported; loop over them, or use "
                         "solver='cg'")
    obj = _FACTORS.get(int(handles[0]))
    if obj is None:
        raise SolveError("a direct solver's factor was freed while still in use; keep the "
                         "model (or the function made by normals_to_vertices) alive while "
                         "you call it")
    return obj


def _on_host(apply):
    """A host function writing into ``out (..., r, d)`` the result ``(r, k)`` of
    ``apply(obj, B (n,k))`` on all columns of ``b (..., n, d)`` at once (any leading batch axes,
    from vmap), ``obj`` the factor or product of ``handle``."""

    def host(out, handle, b):
        obj = registered(handle)
        out, b = np.asarray(out), np.asarray(b)
        b.flags.writeable = False  # XLA's own buffer (buffer_callback): read only
        n = b.shape[-2]
        cols = np.moveaxis(b, -2, 0).reshape(n, -1)
        x = np.asarray(apply(obj, cols))
        if not np.isfinite(x).all():
            # raised here, inside the compiled program: under jit or grad the host gets no
            # later look at the result
            raise SolveError(_non_finite(b))
        x = x.reshape(out.shape[-2:-1] + b.shape[:-2] + b.shape[-1:])
        # a batch of handles (one factor: registered checks) over one b shares one result
        out[...] = np.moveaxis(x, 0, -2)

    return host


def _non_finite(b: np.ndarray) -> str:
    """Why a host solve gave non-finite values: its input, or the matrix."""
    if not np.isfinite(b).all():
        return ("a direct solve was given non-finite values (NaN or inf in the input normals, or "
                "in the cotangents a gradient sends back); check the arrays passed in")
    return ("a direct solve gave non-finite values from finite input: the matrix may be singular; "
            "check the mesh for degenerate triangles or patches")


_host_solve = _on_host(lambda factor, B: factor.solve(B))
_host_matvec = _on_host(lambda factor, B: factor.A @ B)
_host_apply = _on_host(lambda p, X: p.apply(X))
_host_apply_affine = _on_host(lambda p, X: p.apply(X, affine=True))
_host_apply_transpose = _on_host(lambda p, Y: p.apply_transpose(Y))


def _callback(host, handle, b, rows=None):
    """``host(out, handle, b)`` from traced code, ``rows`` rows out (default: ``b``'s); vmap-able.

    On the CPU through ``buffer_callback``, which hands the host XLA's own buffers (the result
    written in place): ``jax.pure_callback`` copies its arguments into new arrays first, which
    costs more per call (the figures: ``benchmarks/results/design_measurements.md``; four calls
    make a gradient). ``pure_callback`` serves elsewhere (it copies device arrays to the host, where
    ``buffer_callback`` would hand over device buffers) and where JAX has no ``buffer_callback``.
    """
    shape = lambda b: b.shape[:-2] + (b.shape[-2] if rows is None else rows,) + b.shape[-1:]  # noqa: E731
    out = jax.ShapeDtypeStruct(shape(b), b.dtype)
    if buffer_callback is not None and not _PURE_CALLBACK and jax.default_backend() == "cpu":
        return buffer_callback(lambda _, o, h, v: host(o, h, v), out, vmap_method="expand_dims")(handle, b)

    def returning(h, v):  # under vmap, h and v have the batch axes that out's shape lacks
        o = np.empty(np.broadcast_shapes(np.shape(h), v.shape[:-2]) + shape(v)[-2:], v.dtype)
        host(o, h, v)
        return o

    return jax.pure_callback(returning, out, handle, b, vmap_method="expand_dims")


def host_calls(jitted, *args) -> int:
    """How many host callbacks (back-substitutions, each with its product) the compiled program
    of ``jitted(*args)`` makes, ``jitted`` a ``jax.jit`` function: a static count, for tests
    and benchmarks (a re-solve for new normals makes 2, a gradient 4)."""
    return jitted.lower(*args).compile().as_text().count('python_cpu_callback"')


def direct_solve(handle: jax.Array, b: jax.Array) -> jax.Array:
    """``A^-1 b`` for ``b (n,d)`` by back-substitution with the factor ``handle``."""
    return _callback(_host_solve, handle, b)


def direct_matvec(handle: jax.Array, b: jax.Array) -> jax.Array:
    """``A b`` for ``b (n,d)`` with the factored matrix of ``handle``."""
    return _callback(_host_matvec, handle, b)


def product_apply(handle: jax.Array, x: jax.Array, rows: int, affine: bool = False) -> jax.Array:
    """``A^-1 C x (rows,d)`` for ``x (q,d)`` with the :class:`FactoredProduct` ``handle``, or
    ``A^-1 (r + C x)`` if ``affine``."""
    return _callback(_host_apply_affine if affine else _host_apply, handle, x, rows)


def product_transpose(handle: jax.Array, y: jax.Array, rows: int) -> jax.Array:
    """``C^T A^-1 y (rows,d)`` for ``y (u,d)`` with the :class:`FactoredProduct` ``handle``."""
    return _callback(_host_apply_transpose, handle, y, rows)
