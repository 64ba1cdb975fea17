"""Discrete Laplace-Beltrami operator (paper Section 3.4): cotangent ``L_s`` and mass ``M``.

``L_s (n,n)`` is symmetric negative semidefinite, ``(L_s)_ij = (cot a_ij + cot b_ij) / 2`` and
``(L_s)_ii = -sum_j (L_s)_ij``; ``M (n,)`` holds the mixed-Voronoi vertex areas (Meyer et al.
2003), and ``L = M^-1 L_s`` so that ``L x ~ -2 H n`` on a surface (``H`` the mean of the
principal curvatures, ``n`` the outward normal); these are libigl's ``cotmatrix`` and
``massmatrix(..., VORONOI)``.

Both are computed from *corner coordinates* ``C (m,3,d)``, the positions of every face's three
corners in any dimension ``d``: ``V[F]`` for a 3D mesh, or the per-patch planar coordinates of
the tessellation, from which the paper takes its weights (a curve vertex has a different
planar position in each of its patches).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from jax.experimental import sparse as jsparse

# Corner i's angle is opposite the edge (j, k).
_NEXT = np.array([1, 2, 0])
_PREV = np.array([2, 0, 1])


@dataclass(frozen=True)
class LaplacianPattern:
    """The sparsity of ``L_s`` for faces ``F (m,3)``: sorted unique ``rows, cols (nnz,)`` and
    ``slot (m,12)``, the entry each face's 12 contributions add to."""

    rows: np.ndarray
    cols: np.ndarray
    slot: np.ndarray
    n: int

    @classmethod
    def of(cls, F: np.ndarray, n: int) -> "LaplacianPattern":
        F = np.asarray(F, dtype=np.int64)
        j, k = F[:, _NEXT], F[:, _PREV]
        # Per face and corner: (j,k), (k,j) get +w; (j,j), (k,k) get -w.
        r = np.concatenate([j, k, j, k], axis=1)
        c = np.concatenate([k, j, j, k], axis=1)
        key = r * n + c
        uniq, slot = np.unique(key.ravel(), return_inverse=True)
        return cls(uniq // n, uniq % n, slot.reshape(len(F), 12), n)


def cotangents(C: jax.Array) -> jax.Array:
    """``cot (m,3)``: cotangent of each face's angle at each corner, from ``C (m,3,d)``."""
    u = C[:, _NEXT] - C
    v = C[:, _PREV] - C
    dot = jnp.sum(u * v, -1)
    cross = jnp.sqrt(jnp.maximum(jnp.sum(u * u, -1) * jnp.sum(v * v, -1) - dot**2, 0.0))
    return dot / cross


@partial(jax.jit, static_argnames=("nnz",))
def _laplacian_values(C, slot, nnz):
    w = 0.5 * cotangents(C)  # weight of the edge opposite each corner
    contrib = jnp.concatenate([w, w, -w, -w], axis=1)
    return jax.ops.segment_sum(contrib.ravel(), slot.ravel(), num_segments=nnz)


def cotangent_laplacian(C: jax.Array, pattern: LaplacianPattern) -> jsparse.BCOO:
    """``L_s (n,n)`` as a JAX sparse matrix, from corner coordinates ``C (m,3,d)``."""
    vals = _laplacian_values(jnp.asarray(C), jnp.asarray(pattern.slot), len(pattern.rows))
    idx = jnp.asarray(np.stack([pattern.rows, pattern.cols], 1))
    return jsparse.BCOO((vals, idx), shape=(pattern.n, pattern.n), indices_sorted=True,
                        unique_indices=True)


@partial(jax.jit, static_argnames=("n",))
def voronoi_areas(C: jax.Array, F: jax.Array, n: int) -> jax.Array:
    """``M (n,)``: mixed-Voronoi area of every vertex (Meyer et al. 2003), from ``C (m,3,d)``.

    On a face with no obtuse angle each corner gets its Voronoi region,
    ``(|e_ij|^2 cot_k + |e_ik|^2 cot_j) / 8``; on an obtuse face the obtuse corner gets half
    the face's area and the others a quarter each.
    """
    cot = cotangents(C)
    e = C[:, _PREV] - C[:, _NEXT]  # edge opposite each corner
    sq = jnp.sum(e * e, -1)
    dot = -jnp.sum(e[:, _NEXT] * e[:, _PREV], -1)
    area = 0.5 * jnp.sqrt(jnp.maximum(sq[:, 1] * sq[:, 2] - dot[:, 0] ** 2, 0.0))
    voronoi = (sq[:, _NEXT] * cot[:, _NEXT] + sq[:, _PREV] * cot[:, _PREV]) / 8
    obtuse = cot < 0
    any_obtuse = obtuse.any(1, keepdims=True)
    mixed = jnp.where(any_obtuse, jnp.where(obtuse, 0.5, 0.25) * area[:, None], voronoi)
    return jax.ops.segment_sum(mixed.ravel(), F.ravel(), num_segments=n)


def to_scipy(A: jsparse.BCOO) -> sp.csr_matrix:
    """A JAX sparse matrix as a SciPy CSR matrix (for factorisation and products)."""
    idx = np.asarray(A.indices)
    return sp.csr_matrix((np.asarray(A.data), (idx[:, 0], idx[:, 1])), shape=A.shape)


def from_scipy(A: sp.spmatrix) -> jsparse.BCOO:
    """A SciPy sparse matrix as a JAX BCOO matrix with sorted unique indices."""
    A = sp.csr_matrix(A)
    A.sum_duplicates()
    A.sort_indices()
    coo = A.tocoo()
    idx = np.stack([coo.row, coo.col], 1).astype(np.int64)
    return jsparse.BCOO((jnp.asarray(coo.data), jnp.asarray(idx)), shape=A.shape,
                        indices_sorted=True, unique_indices=True)
