"""Preconditioned conjugate gradients in pure JAX (lineax), on a JAX sparse matvec.

This path runs on accelerators and batches under ``vmap``. Convergence is tested in lineax's
element-wise form, ``|r_i| <= tol * max|b|`` and the same for the last step, after scaling the
right-hand side to unit maximum.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import lineax as lx


def cg_solve(matvec, precondition, b: jax.Array, x0: jax.Array | None, tol: float,
             max_steps: int) -> tuple[jax.Array, jax.Array]:
    """Solve ``A x = b`` for ``b (n,d)`` by CG: ``(x, steps)``.

    ``matvec`` applies ``A``, ``precondition`` an SPD approximation of ``A^-1``; ``x0`` is a warm
    start (None: zero).
    """
    scale = jnp.maximum(jnp.max(jnp.abs(b)), jnp.finfo(b.dtype).tiny)
    structure = jax.ShapeDtypeStruct(b.shape, b.dtype)
    A = lx.FunctionLinearOperator(matvec, structure, tags=lx.positive_semidefinite_tag)
    P = lx.FunctionLinearOperator(precondition, structure, tags=lx.positive_semidefinite_tag)
    options = {"preconditioner": P}
    if x0 is not None:
        options["y0"] = x0 / scale
    solver = lx.CG(rtol=tol, atol=tol, max_steps=max_steps)
    sol = lx.linear_solve(A, b / scale, solver, options=options, throw=False)
    return sol.value * scale, sol.stats["num_steps"]
