"""Sparse symmetric positive definite solves, differentiable and usable under ``jit``/``vmap``.

Two back ends behind one interface (DESIGN.md, "Solvers"):

- ``direct``: sparse Cholesky factorised once per matrix at setup (``direct.py``);
- ``cg``: preconditioned conjugate gradients in pure JAX (``cg.py``).

Both go through ``jax.lax.custom_linear_solve`` with ``symmetric=True``: the matrix does not
depend on what is differentiated (the normals), so a JVP or VJP is one more solve with the same
matrix and factor.

What the pipeline applies to new normals is a solve after a constant sparse product,
``x -> A^-1 C x`` (:class:`SolvedProduct`): the direct back end runs both on the host in one
callback each way, and the reverse pass multiplies by a stored ``C^T`` (``autodiff.linear_map``).
"""

from __future__ import annotations

import logging
import re
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from jax.experimental import sparse as jsparse

from ..autodiff import linear_map
from ..errors import CurvejaxError, OptionError, SolveError
from ..sparse import SparseMap, from_scipy
from .cg import cg_solve
from .direct import (CholeskyFactor, FactoredProduct, direct_matvec, direct_solve, product_apply,
                     product_transpose, registered)
from .multigrid import Multigrid, multigrid, vcycle

BACKENDS = ("direct", "cg")
#: CG stops when every residual entry is below this times the largest right-hand side entry:
#: looser tolerances save few iterations but let central differences of a loss through the
#: solve drift (``benchmarks/results/design_measurements.md``).
CG_TOL = 1e-12
#: CG's tolerance for the transposed solves of the reverse pass (gradients). Their right-hand
#: sides, cotangents, are rough and took more iterations at ``CG_TOL`` than the forward solves;
#: at this tolerance the gradient stays well within the tests' bound of the direct solver's
#: (``benchmarks/results/design_measurements.md``). The forward solves need ``CG_TOL`` because central differences divide their error
#: by the step; a gradient's error is the adjoint's. Forward-mode tangents (sensitivities) keep
#: ``CG_TOL``.
CG_ADJOINT_TOL = 1e-9
#: CG's iteration limit with the multilevel preconditioner (it needs about a hundred); with
#: Jacobi the limit is ten times the number of unknowns.
CG_MAX_STEPS_MG = 2000


@contextmanager
def raised_as_solve_error():
    """Turn the runtime errors that solves raise inside compiled programs (CG that did not
    converge, ``cg.py``; a direct solve's non-finite values or a freed factor, ``direct.py``)
    into the :class:`SolveError` they stand for, so that the API and the CLI report them as one
    line; any other error passes unchanged. Inside a user's own ``jit``/``grad`` they arrive
    as ``jax.errors.JaxRuntimeError`` carrying the same message."""
    # JAX logs the traceback of a failed callback before raising: the error raised here says
    # all of it, in one line
    callback_log = logging.getLogger("jax._src.callback")
    quiet = lambda record: False  # noqa: E731
    callback_log.addFilter(quiet)
    try:
        yield
    except CurvejaxError:
        raise
    except Exception as e:  # noqa: BLE001  JaxRuntimeError, or (seen once) a ValueError from XLA
        found = _SOLVE_ERROR_IN_TRACE.search(str(e))
        if found is None:
            raise
        raise SolveError(found.group(1).strip()) from None
    finally:
        callback_log.removeFilter(quiet)


# how XLA shows the Python exception a callback raised: its class name, then its message
_SOLVE_ERROR_IN_TRACE = re.compile(r"(?:SolveError|EquinoxRuntimeError): ([^\n]+)")


def default_backend() -> str:
    """``solver="auto"``: the direct solver on the CPU (measured fastest there), CG elsewhere."""
    return "direct" if jax.default_backend() == "cpu" else "cg"


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class SPDSystem:
    """A sparse SPD matrix ``A (u,u)`` ready to solve with.

    ``A``: the matrix as a JAX sparse matrix, for ``cg``'s products; None for ``direct``, whose
    products (which ``custom_linear_solve`` traces but, the matrix being constant, never runs)
    go to the factor's host copy. ``handle``: the Cholesky factor's handle (``direct``). For
    ``cg``, the preconditioner: with ``A ~ L diag(d) L`` known, ``mg`` a V-cycle for ``L`` and
    ``d_inv (u,)`` (see ``multigrid.py``); otherwise Jacobi, ``d_inv`` the inverse diagonal of
    ``A`` and no ``mg``.
    ``backend``, ``tol`` and ``max_steps`` are static.
    """

    A: jsparse.BCSR | None
    d_inv: jax.Array
    mg: Multigrid | None
    handle: jax.Array
    backend: str = field(metadata=dict(static=True))
    tol: float = field(metadata=dict(static=True))
    max_steps: int = field(metadata=dict(static=True))


def spd_system(A: sp.spmatrix, backend: str, keep: list, tol: float = CG_TOL,
               max_steps: int | None = None, factors=None, factorizer: str | None = None,
               many_solves: bool = False) -> SPDSystem:
    """Prepare ``A`` (SciPy, SPD) for ``backend``; a direct factor is appended to ``keep``,
    which the caller must hold for as long as it solves.

    ``factors = (L, d)``, an SPD ``L (u,u)`` and ``d (u,)`` with ``A ~ L diag(d) L``, gives
    ``cg`` its multilevel preconditioner; without it, ``cg`` uses Jacobi. ``factorizer``: the
    direct back end's (``direct.FACTORIZERS``; default ``direct.DEFAULT_FACTORIZER``);
    ``many_solves``: whether its factor will serve many solves (``direct.CholeskyFactor``).
    ``tol``: CG's for forward solves; the reverse pass's stop at ``max(tol, CG_ADJOINT_TOL)``.
    """
    if backend not in BACKENDS:
        raise OptionError(f"unknown solver {backend!r}; choose one of {BACKENDS} or 'auto'")
    if A.shape[0] == 0:
        raise SolveError("the system has no unknowns: every vertex is constrained")
    A = sp.csr_matrix(A)
    handle, mg, d_inv = -1, None, 1.0 / A.diagonal()
    if backend == "direct":
        factor = CholeskyFactor(A, factorizer, many_solves)
        keep.append(factor)
        handle = factor.handle
    elif factors is not None:
        L, d = factors
        mg, d_inv = multigrid(L), 1.0 / np.asarray(d)
    return SPDSystem(
        None if backend == "direct" else from_scipy(A), jnp.asarray(d_inv), mg,
        jnp.asarray(handle, dtype=jnp.int64),
        backend, tol, max_steps if max_steps is not None else
        (CG_MAX_STEPS_MG if mg is not None else max(1000, 10 * A.shape[0])),
    )


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class SolvedProduct:
    """The map ``x (q,d) -> A^-1 (r + C x) (u,d)`` for the matrix ``A (u,u)`` of ``system``, a
    constant sparse ``C (u,q)`` and a constant ``r (u,d)`` (or none), see :func:`apply_solved`.

    ``direct``: ``handle`` of the host's :class:`direct.FactoredProduct`, which holds ``C`` and
    ``r``; ``cg``: ``C`` (with its transpose) and ``r``. Static: ``shape = (u, q)`` and
    ``affine``, whether there is an ``r``.
    """

    system: SPDSystem
    C: SparseMap | None
    r: jax.Array | None
    handle: jax.Array
    shape: tuple = field(metadata=dict(static=True))
    affine: bool = field(metadata=dict(static=True))


def solved_product(system: SPDSystem, C: sp.spmatrix, keep: list,
                   r: np.ndarray | None = None) -> SolvedProduct:
    """:class:`SolvedProduct` of ``system``, ``C`` (SciPy) and ``r``; a host product is
    appended to ``keep``, which the caller must hold while it applies the map."""
    C = sp.csr_matrix(C)
    if system.backend == "direct":
        product = FactoredProduct(registered(system.handle), C, r)
        keep.append(product)
        return SolvedProduct(system, None, None, jnp.asarray(product.handle, dtype=jnp.int64),
                             C.shape, r is not None)
    return SolvedProduct(system, SparseMap.of(C), None if r is None else jnp.asarray(r),
                         jnp.asarray(-1, dtype=jnp.int64), C.shape, r is not None)


def apply_solved(p: SolvedProduct, x: jax.Array) -> jax.Array:
    """``A^-1 (r + C x) (u,d)`` for ``x (q,d)``; differentiable both ways and vmap-able.

    ``direct``: one host callback, whose derivative is the linear part ``A^-1 C``, a callback
    transposed by one for ``C^T A^-1`` (``autodiff.linear_map``); ``cg``: one solve of
    ``r + C x`` (differentiated by ``custom_linear_solve``, one more solve each way).
    """
    u, q = p.shape
    if p.system.backend == "cg":
        return solve(p.system, _right_hand_side(p, x))
    if p.affine:
        return _solved_affine_on_host(p.handle, x, u, q)
    return _solved_linear(p.handle, x, u, q)


def _right_hand_side(p: SolvedProduct, x: jax.Array) -> jax.Array:
    """``r + C x`` (``cg``)."""
    return p.r + p.C @ x if p.affine else p.C @ x


@partial(jax.custom_jvp, nondiff_argnums=(2, 3))
def _solved_affine_on_host(handle, x, u: int, q: int):
    return product_apply(handle, x, u, affine=True)


@_solved_affine_on_host.defjvp
def _solved_affine_on_host_jvp(u, q, primals, tangents):
    # the derivative of x -> A^-1 (r + C x) is its linear part
    handle, x = primals
    return _solved_affine_on_host(handle, x, u, q), _solved_linear(handle, tangents[1], u, q)


def _solved_linear(handle, x, u: int, q: int):
    """``A^-1 C x`` on the host, transposed by ``C^T A^-1`` on the host."""
    return linear_map(lambda v: product_apply(handle, v, u), lambda w: product_transpose(handle, w, q),
                      x, u)


def residual_check(p: SolvedProduct, x: jax.Array, y: jax.Array, what: str) -> float:
    """:func:`check_converged` for ``y = apply_solved(p, x)``."""
    return check_converged(p.system, y, lambda: _right_hand_side(p, x), what)


def unknown_factors(L: sp.spmatrix, d: np.ndarray, k: int) -> tuple[sp.csr_matrix, np.ndarray]:
    """The ``factors`` argument of :func:`spd_system` for the unknowns ``k..`` of
    ``Q = L_s diag(d) L_s``: the SPD block ``-L_s[k:, k:]`` and ``d[k:]``, for the cotangent
    matrix ``L_s (n,n)`` (negative semidefinite) and ``d (n,)``."""
    return -sp.csr_matrix(L)[k:, k:], np.asarray(d)[k:]


def _matvec(system: SPDSystem):
    """``x -> A x``: JAX's sparse product (``cg``), or the host's through a callback (``direct``)."""
    if system.backend == "direct":
        return lambda x: direct_matvec(system.handle, x)
    return lambda x: system.A @ x


def precondition(system: SPDSystem, r: jax.Array) -> jax.Array:
    """The ``cg`` preconditioner applied to ``r (u,d)``: ``~ A^-1 r``."""
    if system.mg is None:
        return system.d_inv[:, None] * r
    return vcycle(system.mg, system.d_inv[:, None] * vcycle(system.mg, r))


def solve(system: SPDSystem, b: jax.Array, x0: jax.Array | None = None) -> jax.Array:
    """``A^-1 b`` for ``b (u,d)``; ``x0`` warm-starts CG (the direct solver ignores it). CG's
    transposed solves (the reverse pass) run from zero to the looser of ``system.tol`` and
    :data:`CG_ADJOINT_TOL`."""
    matvec = _matvec(system)

    def inverse(tol, x0):
        def run(_, r):
            if system.backend == "direct":
                return direct_solve(system.handle, r)
            return cg_solve(matvec, lambda v: precondition(system, v), r, x0, tol, system.max_steps)[0]
        return run

    return jax.lax.custom_linear_solve(matvec, b, inverse(system.tol, x0), symmetric=True,
                                       transpose_solve=inverse(max(system.tol, CG_ADJOINT_TOL), None))


@jax.jit
def cg_iterations(system: SPDSystem, b: jax.Array, x0: jax.Array | None = None):
    """``(x, steps)``: one CG solve of ``A x = b`` that also reports its iteration count (for
    benchmarks; not differentiable)."""
    return cg_solve(_matvec(system), lambda v: precondition(system, v), b, x0, system.tol,
                    system.max_steps)


def relative_residual(system: SPDSystem, x: jax.Array, b: jax.Array) -> float:
    """``|A x - b| / |b|`` (Frobenius), for checking a solve after the fact."""
    r = _matvec(system)(x) - b
    return float(jnp.linalg.norm(r) / jnp.maximum(jnp.linalg.norm(b), 1e-300))


def check_converged(system: SPDSystem, x, b, what: str, bound: float = 1e-6) -> float:
    """Raise :class:`SolveError` when the solve of ``what`` left a residual above ``bound``
    (CG), or a non-finite solution (both back ends: a Cholesky back-substitution is exact to
    rounding, so its residual is not worth a matvec). ``b``: the right-hand side, or a function
    that computes it (called for CG only)."""
    if system.backend == "direct":
        if not np.isfinite(np.asarray(x)).all():
            raise SolveError(f"the {what} solve gave non-finite values; the matrix may be "
                             "singular: check for degenerate triangles or patches")
        return 0.0
    res = relative_residual(system, x, b() if callable(b) else b)
    if not np.isfinite(res) or res > bound:
        raise SolveError(f"the {what} solve did not converge (relative residual {res:.3g}); CG "
                         f"stopped at its limit of {system.max_steps} iterations; use "
                         "solver='direct', or a coarser spacing")
    return res
