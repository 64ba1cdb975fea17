"""Derivative rules given by hand: a linear map with its own transpose.

JAX transposes a linear computation operation by operation, and on the CPU some of those
transposes cost far more than the operations: a slice becomes a pad of the whole array, a
broadcast becomes a reduction (which XLA's CPU backend hands to YNNPACK, slow at a length-3
axis), a sparse product becomes a scatter; and a host callback has no transpose at all. For the
kernels that the map from normals to vertices spends its time in, the tangent map and its
transpose are therefore written out (``geometry.normalize``, ``curvature.targets_from_normals``,
``solvers.DirectProduct.apply``), both as forward computations, and joined by :func:`linear_map`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def linear_map(apply, transpose, x: jax.Array, rows: int) -> jax.Array:
    """``apply(x)`` for a linear ``apply: (q,d) -> (rows,d)``, transposed by ``transpose:
    (rows,d) -> (q,d)`` rather than by JAX. Forward and reverse mode and ``vmap`` all work.

    ``jax.lax.custom_linear_solve`` is JAX's one rule that takes a transpose from the caller; it
    wants a square map, so both sides are padded with zero rows to ``max(q, rows)``. Its
    "matrix" (the identity here) is only read for its own derivative, which is zero.
    """
    q = x.shape[0]
    size = max(q, rows)
    pad = lambda v, k: v if k == size else jnp.pad(v, ((0, size - k), (0, 0)))  # noqa: E731
    y = jax.lax.custom_linear_solve(lambda v: v, pad(x, q), lambda _, b: pad(apply(b[:q]), rows),
                                    transpose_solve=lambda _, c: pad(transpose(c[:rows]), q))
    return y[:rows]
