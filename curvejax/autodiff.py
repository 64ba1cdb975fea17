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
import numpy as np


def linear_map(apply, transpose, x: jax.Array, rows) -> jax.Array:
    """``apply(x)`` for a linear ``apply: (q,d) -> (rows,d)``, transposed by ``transpose:
    (rows,d) -> (q,d)`` rather than by JAX. Forward and reverse mode and ``vmap`` all work.
    ``rows`` may instead be the output's whole shape, where its trailing axes are not ``x``'s
    (a map from the entries of a sparse matrix to its products, ``sparse.symmetric_product``).

    ``jax.lax.custom_linear_solve`` is JAX's one rule that takes a transpose from the caller; it
    wants a square map, so both sides are padded with zero rows to ``max(q, rows)`` (and
    flattened first where their trailing axes differ). Its "matrix" (the identity here) is only
    read for its own derivative, which is zero.
    """
    shape = (rows, *x.shape[1:]) if isinstance(rows, int) else tuple(rows)
    if shape[1:] != x.shape[1:]:  # one axis on both sides: a flat map
        q, p = x.size, int(np.prod(shape))
        flat = linear_map(lambda v: apply(v.reshape(x.shape)).reshape(p),
                          lambda w: transpose(w.reshape(shape)).reshape(q), x.reshape(q), p)
        return flat.reshape(shape)
    q, rows = x.shape[0], shape[0]
    size = max(q, rows)

    def pad(v, k):  # zero rows up to size, whatever v's trailing axes
        return v if k == size else jnp.pad(v, ((0, size - k),) + ((0, 0),) * (v.ndim - 1))

    y = jax.lax.custom_linear_solve(lambda v: v, pad(x, q), lambda _, b: pad(apply(b[:q]), rows),
                                    transpose_solve=lambda _, c: pad(transpose(c[:rows]), q))
    return y[:rows]
