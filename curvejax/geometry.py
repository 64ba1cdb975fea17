"""Small vector helpers shared by several stages: a tangent frame (numpy); dot products and
unit vectors (JAX), the latter with its derivative written out (``autodiff.py``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .autodiff import linear_map


def tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors ``e1, e2 (k,3)`` such that ``(e1, e2, n)`` is a right-handed orthonormal frame.

    ``n (k,3)`` or ``(3,)`` must be unit vectors.
    """
    n = np.atleast_2d(n)
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    e1 = np.cross(helper, n)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(n, e1)


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``N (n,3)``: unit vertex normals of the mesh ``V (n,3), F (m,3)``, the area-weighted mean
    of the normals of the faces around each vertex (libigl's default); zero for a vertex in no
    face."""
    V, F = np.asarray(V, float), np.asarray(F, np.int64)
    C = np.take(V, F, axis=0)  # one gather of the corners, not one per column of F
    face = np.cross(C[:, 1] - C[:, 0], C[:, 2] - C[:, 0])  # twice the area, normal
    # a weighted bincount per component: np.add.at's unbuffered scatter is far slower
    corners, n = F.ravel(), len(V)
    N = np.stack([np.bincount(corners, np.repeat(face[:, k], 3), n) for k in range(3)], 1)
    length = np.linalg.norm(N, axis=1, keepdims=True)
    return np.divide(N, length, out=np.zeros_like(N), where=length > 0)


# -- JAX: 3-vectors along the last axis, component by component (slices, not reductions over
# -- a length-3 axis: see autodiff.py)

def dot(u: jax.Array, v: jax.Array) -> jax.Array:
    """``u . v (...)`` for ``u, v (...,3)``."""
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1] + u[..., 2] * v[..., 2]


def cross(u: jax.Array, v: jax.Array) -> jax.Array:
    """``u x v (...,3)`` for ``u, v (...,3)`` (broadcast), component by component: ``jnp.cross``
    moves the vector axis first and back, two copies of strided data."""
    return jnp.stack([u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
                      u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
                      u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]], -1)


def scale(s: jax.Array, X: jax.Array) -> jax.Array:
    """``s X (...,3)``: each vector of ``X (...,3)`` times its scalar in ``s (...)``."""
    return X * s[..., None]


def norm(X: jax.Array) -> jax.Array:
    """``|X| (...)`` for ``X (...,3)``."""
    return jnp.sqrt(dot(X, X))


def project_out(U: jax.Array, T: jax.Array) -> jax.Array:
    """``T - (U . T) U (...,3)``: ``T`` less its part along the unit vectors ``U (...,3)``."""
    return T - scale(dot(U, T), U)


@jax.custom_jvp
def normalize(X: jax.Array) -> jax.Array:
    """The rows of ``X (k,3)`` scaled to unit length."""
    return scale(1.0 / norm(X), X)


@normalize.defjvp
def _normalize_jvp(primals, tangents):
    # d(x/|x|) = (I - u u^T) dx / |x|, symmetric: its own transpose
    (X,), (dX,) = primals, tangents
    inv = 1.0 / norm(X)
    U = scale(inv, X)
    tangent = lambda T: scale(inv, project_out(U, T))  # noqa: E731
    return U, linear_map(tangent, tangent, dX, X.shape[0])


def vertex_normals_jax(V: jax.Array, F: jax.Array) -> jax.Array:
    """:func:`vertex_normals` in JAX, differentiable: ``N (n,3)``; a vertex whose faces cancel
    (a fold) gets a zero normal rather than NaN."""
    X = V[F]
    face = cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0])
    N = jax.ops.segment_sum(jnp.concatenate([face, face, face]), F.T.ravel(), num_segments=V.shape[0])
    return N / jnp.sqrt(dot(N, N) + 1e-200)[:, None]
