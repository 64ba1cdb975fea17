"""Preconditioned conjugate gradients in pure JAX (lineax), on a JAX sparse matvec.

This path runs on accelerators and batches under ``vmap``. Convergence is tested in lineax's
element-wise form, ``|r_i| <= atol + rtol |b_i|`` and the same for the last step, after scaling
the right-hand side to unit maximum.

A solve that stops short (its iteration limit, or a breakdown) raises inside the compiled
program, as lineax's ``throw=True`` would, but with a message that says what to do: under
``jit``, ``grad`` or ``vmap`` there is no later point at which the host could check.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

#: The start of the message of a CG solve that did not converge (``solvers.raised_as_solve_error``
#: turns the runtime error that carries it into a :class:`~curvejax.errors.SolveError`).
NOT_CONVERGED = "the CG solve did not converge"


def cg_solve(matvec, precondition, b: jax.Array, x0: jax.Array | None, rtol: float, atol: float,
             max_steps: int) -> tuple[jax.Array, jax.Array]:
    """Solve ``A x = b`` for ``b (n,d)`` by CG: ``(x, steps)``.

    ``matvec`` applies ``A``, ``precondition`` an SPD approximation of ``A^-1``; ``x0`` is a warm
    start (None: zero). Raises at run time (a ``jax.errors.JaxRuntimeError`` whose message
    starts with :data:`NOT_CONVERGED`) when lineax reports anything but success.
    """
    # imported here: the direct solver, the CPU's default, needs neither, and their imports
    # are a sizeable part of a process's start (``benchmarks/results/design_measurements.md``)
    import equinox as eqx
    import lineax as lx

    scale = jnp.maximum(jnp.max(jnp.abs(b)), jnp.finfo(b.dtype).tiny)
    structure = jax.ShapeDtypeStruct(b.shape, b.dtype)
    A = lx.FunctionLinearOperator(matvec, structure, tags=lx.positive_semidefinite_tag)
    P = lx.FunctionLinearOperator(precondition, structure, tags=lx.positive_semidefinite_tag)
    options = {"preconditioner": P}
    if x0 is not None:
        options["y0"] = x0 / scale
    solver = lx.CG(rtol=rtol, atol=atol, max_steps=max_steps)
    sol = lx.linear_solve(A, b / scale, solver, options=options, throw=False)
    x = eqx.error_if(sol.value, sol.result != lx.RESULTS.successful,
                     f"{NOT_CONVERGED}: it stopped at its limit of {max_steps} iterations "
                     f"(relative tolerance {rtol:g}); use solver='direct', or a coarser spacing")
    return x * scale, sol.stats["num_steps"]
