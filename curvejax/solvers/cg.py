"""Preconditioned conjugate gradients in pure JAX (lineax), on a JAX sparse matvec.

This path runs on accelerators and batches under ``vmap``. Convergence is tested in lineax's
element-wise form, ``|r_i| <= tol * max|b|`` and the same for the last step, after scaling the
right-hand side to unit maximum.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import lineax as lx


def cg_solve(matvec, inv_diag: jax.Array, b: jax.Array, x0: jax.Array | None, tol: float,
             max_steps: int) -> jax.Array:
    """Solve ``A x = b`` for ``b (n,d)`` with Jacobi-preconditioned CG; ``x0`` a warm start."""
    scale = jnp.maximum(jnp.max(jnp.abs(b)), jnp.finfo(b.dtype).tiny)
    structure = jax.ShapeDtypeStruct(b.shape, b.dtype)
    A = lx.FunctionLinearOperator(matvec, structure, tags=lx.positive_semidefinite_tag)
    P = lx.DiagonalLinearOperator(jnp.broadcast_to(inv_diag[:, None], b.shape))
    options = {"preconditioner": lx.TaggedLinearOperator(P, lx.positive_semidefinite_tag)}
    if x0 is not None:
        options["y0"] = x0 / scale
    solver = lx.CG(rtol=tol, atol=tol, max_steps=max_steps)
    sol = lx.linear_solve(A, b / scale, solver, options=options, throw=False)
    return sol.value * scale
