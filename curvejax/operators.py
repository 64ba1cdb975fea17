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
    """The sparsity of ``L_s`` for faces ``F (m,3)``: its CSR structure ``indptr (n+1,)``,
    ``cols (nnz,)`` (sorted within rows), the row of each entry ``rows (nnz,)`` and
    ``slot (m,12)``, the entry each face's 12 contributions add to."""

    rows: np.ndarray
    cols: np.ndarray
    indptr: np.ndarray
    slot: np.ndarray
    n: int

    @classmethod
    def of(cls, F: np.ndarray, n: int) -> "LaplacianPattern":
        F = np.asarray(F, dtype=np.int64)
        j, k = F[:, _NEXT], F[:, _PREV]
        # Per face and corner: (j,k), (k,j) get +w; (j,j), (k,k) get -w. The entries are the
        # directed edges opposite each corner and the diagonal (every vertex's, so that it
        # reads off by vertex).
        key = np.concatenate([(j * n + k).ravel(), (k * n + j).ravel(), np.arange(n) * (n + 1)])
        uniq, inverse = _unique_inverse(key)
        off = inverse[: 6 * len(F)].reshape(2, len(F), 3)
        diag = inverse[6 * len(F):]
        slot = np.concatenate([off[0], off[1], diag[j], diag[k]], axis=1)
        rows, cols = uniq // n, uniq % n
        indptr = np.concatenate([[0], np.cumsum(np.bincount(rows, minlength=n))])
        return cls(rows, cols, indptr, slot, n)

    def csr(self, values: np.ndarray) -> sp.csr_matrix:
        """The SciPy CSR matrix with this pattern and ``values (nnz,)``, in canonical form."""
        A = sp.csr_matrix((np.asarray(values), self.cols, self.indptr), shape=(self.n, self.n))
        A.has_canonical_format = True  # sorted and unique by construction
        return A


def _unique_inverse(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(key, return_inverse=True)`` for non-negative int64 ``key``: one plain sort of
    each key packed with its position, several times faster than ``np.unique`` (numpy 2.4:
    1.5 ms against 16 ms for 120k keys)."""
    bits = max(int(len(key)).bit_length(), 1)
    if int(key.max(initial=0)).bit_length() + bits > 62:
        return np.unique(key, return_inverse=True)
    packed = np.sort((key << bits) | np.arange(len(key)))
    sorted_key, where = packed >> bits, packed & ((1 << bits) - 1)
    first = np.empty(len(key), dtype=bool)
    first[:1] = True
    np.not_equal(sorted_key[1:], sorted_key[:-1], out=first[1:])
    inverse = np.empty(len(key), dtype=np.int64)
    inverse[where] = np.cumsum(first) - 1
    return sorted_key[first], inverse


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


def laplacian_and_areas(C, F: np.ndarray, n: int, pattern: LaplacianPattern | None = None
                        ) -> tuple[sp.csr_matrix, np.ndarray]:
    """``(L_s (n,n), M (n,))`` as SciPy CSR (canonical) and numpy, from the corner coordinates
    ``C (m,3,d)`` of the faces ``F (m,3)``; ``pattern``: ``LaplacianPattern.of(F, n)``, when the
    caller has it."""
    pattern = LaplacianPattern.of(F, n) if pattern is None else pattern
    vals, M = _laplacian_and_areas(jnp.asarray(C), jnp.asarray(pattern.slot), jnp.asarray(F),
                                   len(pattern.rows), n)
    return pattern.csr(np.asarray(vals)), np.asarray(M)


@partial(jax.jit, static_argnames=("nnz", "n"))
def _laplacian_and_areas(C, slot, F, nnz, n):
    return _laplacian_values(C, slot, nnz), voronoi_areas(C, F, n)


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
    A.sum_duplicates()  # a check only, when A is canonical already
    rows = np.repeat(np.arange(A.shape[0], dtype=A.indices.dtype), np.diff(A.indptr))
    idx = np.stack([rows, A.indices], 1)
    return jsparse.BCOO((jnp.asarray(A.data), jnp.asarray(idx)), shape=A.shape,
                        indices_sorted=True, unique_indices=True)
