"""Sparse symmetric positive definite solves, differentiable and usable under ``jit``/``vmap``.

Two solvers behind one interface (DESIGN.md, "Solvers"), small immutable configurations in the
manner of lineax's:

- :class:`Direct`: sparse Cholesky factorised once per matrix at setup (``direct.py``);
- :class:`CG`: preconditioned conjugate gradients in pure JAX (``cg.py``).

``solver.system(A)`` prepares a SciPy SPD matrix ``A``: a :class:`DirectSystem` or a
:class:`CGSystem`, pytrees with the same methods (``solve``, ``matvec``, ``product``,
``check``). Both solve through ``jax.lax.custom_linear_solve`` with ``symmetric=True``: the
matrix does not depend on what is differentiated (the normals), so a JVP or VJP is one more
solve with the same matrix and factor.

What the pipeline applies to new normals is a solve after a constant sparse product,
``x -> A^-1 (r + C x)`` (``system.product(C, r)``, with ``apply``): the direct solver runs both
on the host in one callback each way, and the reverse pass multiplies by a stored ``C^T``
(``autodiff.linear_map``).

A direct system or product owns its host factor: the factor lives while the object does (and
so while a model holding it does), and is freed with it. The copies that JAX makes of these
pytrees (inside traced code, ``jax.tree.map``) carry the factor's handle only, so the object
itself must outlive the traced code that uses it.

:func:`solver_of` maps the names the options and the command line take (:data:`SOLVER_NAMES`)
to solvers; every entry point calls it.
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
from ..sparse import SparseMap, from_scipy, to_jax
from .cg import cg_solve
from .direct import (FACTORIZERS, CholeskyFactor, FactoredProduct, direct_matvec, direct_solve,
                     product_apply, product_transpose, registered, shared_analyses)
from .multigrid import Multigrid, multigrid, vcycle
from .quadratic import FixedQuadratic, fixed_blocks, known_first, min_quad_with_fixed  # noqa: F401

#: The names :func:`solver_of` takes.
SOLVER_NAMES = ("auto", "direct", "cg")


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


def _static(default):
    """A solver's setting: part of the pytree's structure, not a leaf."""
    return field(default=default, metadata=dict(static=True))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Direct:
    """Sparse Cholesky, factorised once per matrix on the host (``direct.py``).

    ``factorizer``: one of ``direct.FACTORIZERS``; None: ``direct.DEFAULT_FACTORIZER``.
    """

    factorizer: str | None = _static(None)

    def __post_init__(self):
        if self.factorizer is not None and self.factorizer not in FACTORIZERS:
            raise OptionError(f"unknown factorizer {self.factorizer!r}; choose one of {FACTORIZERS}")

    def system(self, A: sp.spmatrix, factors=None, many_solves: bool = False,
               upper: bool = False) -> DirectSystem:
        """The factored system of the SPD ``A (u,u)`` (SciPy; ``upper``: its upper triangle,
        diagonal included, as ``direct.upper_triangle`` makes it). ``many_solves``: whether the
        factor will serve many solves (``direct.CholeskyFactor``); ``factors`` (a CG
        preconditioner's) is not needed."""
        factor = CholeskyFactor(_unknowns(A), self.factorizer, many_solves, upper)
        return DirectSystem(to_jax(factor.handle, np.int64), factor)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class CG:
    """Preconditioned conjugate gradients in pure JAX (``cg.py``): runs on accelerators and
    batches under ``vmap``.

    A solve stops when every residual entry is within ``atol + rtol |b_i|`` of zero, the
    right-hand side ``b`` scaled to unit maximum (lineax's test). ``rtol``: looser tolerances
    save few iterations but let central differences of a loss through the solve drift.
    ``adjoint_rtol``: the transposed solves of the reverse pass (gradients) stop at the looser
    of it and ``rtol`` (and of it and ``atol``): their right-hand sides, cotangents, are rough
    and cost more iterations, while a gradient's error is the adjoint's, not divided by a step
    (forward-mode tangents keep ``rtol``). The defaults' measurements:
    ``benchmarks/results/design_measurements.md``. ``max_steps``: the iteration limit; None:
    2000 with the multilevel preconditioner, ten times the number of unknowns (at least 1000)
    with Jacobi.
    """

    rtol: float = _static(1e-12)
    atol: float = _static(1e-12)
    adjoint_rtol: float = _static(1e-9)
    max_steps: int | None = _static(None)

    def system(self, A: sp.spmatrix, factors=None, many_solves: bool = False) -> CGSystem:
        """The system of the SPD ``A (u,u)`` (SciPy) for CG. ``factors = (L, d)``, an SPD
        ``L (u,u)`` and ``d (u,)`` with ``A ~ L diag(d) L``, gives it the multilevel
        preconditioner (``multigrid.py``); without, Jacobi. ``many_solves`` is the direct
        solver's concern."""
        A = _unknowns(A)
        if factors is None:
            preconditioner, steps = Jacobi(to_jax(1.0 / A.diagonal())), max(1000, 10 * A.shape[0])
        else:
            L, d = factors
            preconditioner, steps = Multilevel(multigrid(L), to_jax(1.0 / np.asarray(d))), 2000
        return CGSystem(from_scipy(A), preconditioner, self,
                        steps if self.max_steps is None else self.max_steps)


def solver_of(solver: str | Direct | CG) -> Direct | CG:
    """The solver that ``solver`` names: a :class:`Direct` or :class:`CG` itself, or one of
    :data:`SOLVER_NAMES`: ``"direct"``, ``"cg"`` (with their defaults), or ``"auto"``, the
    direct solver on the CPU (measured fastest there) and CG elsewhere."""
    if isinstance(solver, (Direct, CG)):
        return solver
    if isinstance(solver, str) and solver in SOLVER_NAMES:
        if solver == "auto":
            solver = "direct" if jax.default_backend() == "cpu" else "cg"
        return Direct() if solver == "direct" else CG()
    raise OptionError(f"unknown solver {solver!r}; choose one of {', '.join(map(repr, SOLVER_NAMES))}, "
                      "or give a curvejax.solvers.Direct or CG")


def _unknowns(A: sp.spmatrix) -> sp.csr_matrix:
    if A.shape[0] == 0:
        raise SolveError("the system has no unknowns: every vertex is constrained")
    return sp.csr_matrix(A)


def _checked_finite(x, what: str) -> float:
    """A direct solve's check: a Cholesky back-substitution is exact to rounding, so its
    residual is not worth a matvec; only non-finite values say it failed."""
    if not np.isfinite(np.asarray(x)).all():
        raise SolveError(f"the {what} solve gave non-finite values; the matrix may be "
                         "singular: check for degenerate triangles or patches")
    return 0.0


# -- the direct solver's system and products -------------------------------------------------


@dataclass(frozen=True, eq=False)
class DirectSystem:
    """The factor of an SPD ``A (u,u)``: a pytree of its ``handle`` (an array, so that compiled
    functions serve every factor of the same size). ``factor``: the host factor, which this
    object keeps alive; not part of the pytree (None in JAX's copies)."""

    handle: jax.Array
    factor: CholeskyFactor | None = None

    def matvec(self, x: jax.Array) -> jax.Array:
        """``A x`` for ``x (u,d)``, on the host (``custom_linear_solve`` traces it but, the
        matrix being constant, never runs it)."""
        return direct_matvec(self.handle, x)

    def solve(self, b: jax.Array, x0: jax.Array | None = None) -> jax.Array:
        """``A^-1 b`` for ``b (u,d)`` by back-substitution (``x0``, a warm start, is CG's)."""
        back_substitute = lambda _, r: direct_solve(self.handle, r)  # noqa: E731
        return jax.lax.custom_linear_solve(self.matvec, b, back_substitute, symmetric=True,
                                           transpose_solve=back_substitute)

    def product(self, C: sp.spmatrix, r: np.ndarray | None = None) -> DirectProduct:
        """The map ``x (q,d) -> A^-1 (r + C x) (u,d)`` for a constant sparse ``C (u,q)``
        (SciPy) and a constant ``r (u,d)`` or none, both held on the host."""
        C = sp.csr_matrix(C)
        product = FactoredProduct(registered(self.handle), C, r)
        return DirectProduct(to_jax(product.handle, np.int64), C.shape, r is not None,
                             product)

    def check(self, x, b, what: str) -> float:
        """Raise :class:`SolveError` when the solve of ``what`` gave non-finite ``x`` (``b`` is
        CG's concern)."""
        return _checked_finite(x, what)


jax.tree_util.register_pytree_node(DirectSystem, lambda s: ((s.handle,), None),
                                   lambda _, leaves: DirectSystem(*leaves))


@dataclass(frozen=True, eq=False)
class DirectProduct:
    """``x (q,d) -> A^-1 (r + C x) (u,d)`` on the host (``direct.FactoredProduct``, which holds
    ``C``, ``r`` and the factor): a pytree of its ``handle``; static: ``shape = (u, q)`` and
    ``affine``, whether there is an ``r``. ``product``: the host object, kept alive by this
    one; not part of the pytree."""

    handle: jax.Array
    shape: tuple
    affine: bool
    product: FactoredProduct | None = None

    def apply(self, x: jax.Array) -> jax.Array:
        """``A^-1 (r + C x) (u,d)`` for ``x (q,d)``; differentiable both ways and vmap-able: one
        host callback, whose derivative is the linear part ``A^-1 C``, a callback transposed by
        one for ``C^T A^-1`` (``autodiff.linear_map``)."""
        u, q = self.shape
        if self.affine:
            return _solved_affine_on_host(self.handle, x, u, q)
        return _solved_linear(self.handle, x, u, q)

    def check(self, x, y, what: str) -> float:
        """Raise :class:`SolveError` when ``y = self.apply(x)``, the solve of ``what``, is not
        finite."""
        return _checked_finite(y, what)


jax.tree_util.register_pytree_node(DirectProduct, lambda p: ((p.handle,), (p.shape, p.affine)),
                                   lambda aux, leaves: DirectProduct(*leaves, *aux))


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


# -- CG's system and products -----------------------------------------------------------------


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Jacobi:
    """The preconditioner ``r (u,d) -> diag(d_inv) r``, ``d_inv (u,)`` the inverse diagonal."""

    d_inv: jax.Array

    def __call__(self, r: jax.Array) -> jax.Array:
        return self.d_inv[:, None] * r


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Multilevel:
    """The preconditioner ``r (u,d) -> L^-1 diag(d_inv) L^-1 r ~ A^-1 r`` for
    ``A ~ L diag(d) L``, each ``L^-1`` one V-cycle ``mg`` (``multigrid.py``)."""

    mg: Multigrid
    d_inv: jax.Array

    def __call__(self, r: jax.Array) -> jax.Array:
        return vcycle(self.mg, self.d_inv[:, None] * vcycle(self.mg, r))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class CGSystem:
    """An SPD ``A (u,u)`` for CG: the matrix as a JAX sparse matrix and its ``preconditioner``;
    static: the ``solver`` and its iteration limit ``max_steps``."""

    A: jsparse.BCSR
    preconditioner: Jacobi | Multilevel
    solver: CG = field(metadata=dict(static=True))
    max_steps: int = field(metadata=dict(static=True))

    def matvec(self, x: jax.Array) -> jax.Array:
        """``A x`` for ``x (u,d)``."""
        return self.A @ x

    def solve(self, b: jax.Array, x0: jax.Array | None = None) -> jax.Array:
        """``A^-1 b`` for ``b (u,d)``, warm-started from ``x0`` (None: zero); the transposed
        solves of the reverse pass run from zero to ``solver.adjoint_rtol`` (:class:`CG`)."""
        s = self.solver

        def inverse(rtol, atol, x0):
            return lambda _, r: cg_solve(self.matvec, self.preconditioner, r, x0, rtol, atol,
                                         self.max_steps)[0]

        adjoint = inverse(max(s.rtol, s.adjoint_rtol), max(s.atol, s.adjoint_rtol), None)
        return jax.lax.custom_linear_solve(self.matvec, b, inverse(s.rtol, s.atol, x0),
                                           symmetric=True, transpose_solve=adjoint)

    def iterations(self, b: jax.Array, x0: jax.Array | None = None):
        """``(x, steps)``: one CG solve of ``A x = b`` that also reports its iteration count
        (for benchmarks; not differentiable)."""
        return _cg_iterations(self, b, x0)

    def product(self, C: sp.spmatrix, r: np.ndarray | None = None) -> CGProduct:
        """The map ``x (q,d) -> A^-1 (r + C x) (u,d)`` for a constant sparse ``C (u,q)``
        (SciPy) and a constant ``r (u,d)`` or none."""
        return CGProduct(self, SparseMap.of(sp.csr_matrix(C)), None if r is None else to_jax(r))

    def residual(self, x: jax.Array, b: jax.Array) -> float:
        """``|A x - b| / |b|`` (Frobenius), for checking a solve after the fact."""
        r = self.matvec(x) - b
        return float(jnp.linalg.norm(r) / jnp.maximum(jnp.linalg.norm(b), 1e-300))

    def check(self, x, b, what: str, bound: float = 1e-6) -> float:
        """Raise :class:`SolveError` when the solve of ``what`` left a relative residual above
        ``bound`` (or a non-finite one); ``b``: the right-hand side, or a function that
        computes it. Returns the residual."""
        res = self.residual(x, b() if callable(b) else b)
        if not np.isfinite(res) or res > bound:
            raise SolveError(f"the {what} solve did not converge (relative residual {res:.3g}); CG "
                             f"stopped at its limit of {self.max_steps} iterations; use "
                             "solver='direct', or a coarser spacing")
        return res


@jax.jit
def _cg_iterations(system: CGSystem, b: jax.Array, x0: jax.Array | None):
    s = system.solver
    return cg_solve(system.matvec, system.preconditioner, b, x0, s.rtol, s.atol, system.max_steps)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class CGProduct:
    """``x (q,d) -> A^-1 (r + C x) (u,d)`` by CG: the ``system`` of ``A``, ``C (u,q)`` (with its
    transpose) and ``r (u,d)`` or None."""

    system: CGSystem
    C: SparseMap
    r: jax.Array | None

    def apply(self, x: jax.Array) -> jax.Array:
        """``A^-1 (r + C x) (u,d)`` for ``x (q,d)``: one solve, differentiated by
        ``custom_linear_solve`` (one more solve each way); vmap-able."""
        return self.system.solve(self.right_hand_side(x))

    def right_hand_side(self, x: jax.Array) -> jax.Array:
        """``r + C x``."""
        return self.C @ x if self.r is None else self.r + self.C @ x

    def check(self, x, y, what: str) -> float:
        """:meth:`CGSystem.check` for ``y = self.apply(x)``, the solve of ``what``."""
        return self.system.check(y, lambda: self.right_hand_side(x), what)


#: What ``system.product`` makes: ``apply`` and ``check`` as above.
SolvedProduct = DirectProduct | CGProduct
System = DirectSystem | CGSystem
