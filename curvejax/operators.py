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
from functools import cached_property, partial

import jax
import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from jax.experimental import sparse as jsparse


# Corner i's angle is opposite the edge (j, k).
_NEXT = np.array([1, 2, 0])
_PREV = np.array([2, 0, 1])


@dataclass(frozen=True)
class LaplacianPattern:
    """The sparsity of ``L_s`` for faces ``F (m,3)``: its CSR structure ``indptr (n+1,)``,
    ``cols (nnz,)`` (sorted within rows), the row of each entry ``rows (nnz,)``,
    ``slot (m,12)``, the entry each face's 12 contributions add to, and ``faces (nnz,)``, how
    many faces an off-diagonal entry's edge borders."""

    rows: np.ndarray
    cols: np.ndarray
    indptr: np.ndarray
    slot: np.ndarray
    faces: np.ndarray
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
        faces = np.bincount(inverse[: 6 * len(F)], minlength=len(uniq))  # each face adds an edge once
        return cls(rows, cols, indptr, slot, faces, n)

    def open_boundary(self) -> np.ndarray:
        """``(n,)`` bool: the vertices on an edge that only one face borders."""
        rim = np.zeros(self.n, dtype=bool)
        rim[self.rows[(self.faces == 1) & (self.rows != self.cols)]] = True
        return rim

    @cached_property
    def components(self) -> np.ndarray:
        """``(n,)`` the connected component of each vertex (found once per pattern: every model
        built on it and the refinement rounds ask)."""
        return connected_components(self.csr(np.ones(len(self.rows))), directed=False)[1]

    def csr(self, values: np.ndarray) -> sp.csr_matrix:
        """The SciPy CSR matrix with this pattern and ``values (nnz,)``, in canonical form."""
        A = sp.csr_matrix((np.asarray(values), self.cols, self.indptr), shape=(self.n, self.n))
        A.has_canonical_format = True  # sorted and unique by construction
        return A


def _unique_inverse(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(key, return_inverse=True)`` for non-negative int64 ``key``: one plain sort of
    each key packed with its position, faster than ``np.unique``
    (``benchmarks/results/design_measurements.md``)."""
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


# The formulas are written once for both array modules (``xp``): JAX, jit-compiled, for
# differentiable use, and numpy, in which the pipeline assembles its host-side matrices (faster
# than dispatching each small step to XLA: benchmarks/results/design_measurements.md).


def _corners(X, order, xp):
    """``X (m,3,...)`` with its corners in the cyclic ``order`` (:data:`_NEXT`, :data:`_PREV`): in
    numpy by ``take`` (faster than fancy indexing, ``benchmarks/results/design_measurements.md``),
    in JAX by ``roll``, whose reverse pass is slices where a gather's is a scatter-add (which
    made the reverse pass of the mixed-Voronoi areas six times their forward pass on the CPU)."""
    if xp is np:
        return np.take(X, order, axis=1)
    return jnp.roll(X, -int(order[0]), axis=1)


def opposite_edge_vectors(C, xp=jnp):
    """``(m,3,d)``: each face's edge opposite each corner, counter-clockwise, from ``C (m,3,d)``."""
    return _corners(C, _PREV, xp) - _corners(C, _NEXT, xp)


def _dot(u, v, xp):
    """Row-wise dot products over the last axis (einsum: faster than numpy's sum over a short
    last axis, ``benchmarks/results/design_measurements.md``)."""
    return xp.einsum("...d,...d->...", u, v)


def _edge_products(C, xp):
    """``(sq (m,3), dot (m,3), twice (m,))`` from ``C (m,3,d)``: each face's squared edge
    lengths (the edge opposite each corner), the dot product ``(C_next - C) . (C_prev - C)`` of
    the two edges at each corner, and twice the face's area (Lagrange's identity on two of its
    edges, once a face). The cotangents and the mixed-Voronoi areas are both made of them."""
    e = opposite_edge_vectors(C, xp)
    sq = _dot(e, e, xp)
    dot = -_dot(_corners(e, _NEXT, xp), _corners(e, _PREV, xp), xp)
    twice = xp.sqrt(xp.maximum(sq[:, 1] * sq[:, 2] - dot[:, 0] ** 2, 0.0))
    return sq, dot, twice


def cotangents(C, xp=jnp):
    """``cot (m,3)``: cotangent of each face's angle at each corner, from ``C (m,3,d)``: the
    dot product of the corner's two edges over twice the face's area."""
    _, dot, twice = _edge_products(C, xp)
    return dot / twice[:, None]


def _laplacian_contributions(cot, xp):
    """``(m,12)``: what each face adds to the entries ``LaplacianPattern.slot`` of ``L_s``, from
    its corners' cotangents ``cot (m,3)``."""
    w = 0.5 * cot  # weight of the edge opposite each corner
    return xp.concatenate([w, w, -w, -w], axis=1)


def _corner_areas(sq, cot, twice, xp):
    """``(m,3)``: each corner's share of its face in the mixed-Voronoi areas (Meyer et al. 2003),
    from :func:`_edge_products`' ``sq (m,3)`` and ``twice (m,)`` and the cotangents ``cot (m,3)``.

    On a face with no obtuse angle each corner gets its Voronoi region,
    ``(|e_ij|^2 cot_k + |e_ik|^2 cot_j) / 8``; on an obtuse face the obtuse corner gets half
    the face's area and the others a quarter each.
    """
    voronoi = (_corners(sq, _NEXT, xp) * _corners(cot, _NEXT, xp)
               + _corners(sq, _PREV, xp) * _corners(cot, _PREV, xp)) / 8
    obtuse = cot < 0
    any_obtuse = obtuse.any(1, keepdims=True)
    return xp.where(any_obtuse, xp.where(obtuse, 0.25, 0.125) * twice[:, None], voronoi)


def _cotangents_and_corner_areas(C, xp):
    """``(cot (m,3), corner areas (m,3))`` from ``C (m,3,d)``, their edge products made once."""
    sq, dot, twice = _edge_products(C, xp)
    cot = dot / twice[:, None]
    return cot, _corner_areas(sq, cot, twice, xp)


@partial(jax.jit, static_argnames=("nnz",))
def _laplacian_values(C, slot, nnz):
    contrib = _laplacian_contributions(cotangents(C), jnp)
    return jax.ops.segment_sum(contrib.ravel(), slot.ravel(), num_segments=nnz)


def cotangent_laplacian(C: jax.Array, pattern: LaplacianPattern) -> jsparse.BCOO:
    """``L_s (n,n)`` as a JAX sparse matrix, from corner coordinates ``C (m,3,d)``."""
    vals = _laplacian_values(jnp.asarray(C), jnp.asarray(pattern.slot), len(pattern.rows))
    idx = jnp.asarray(np.stack([pattern.rows, pattern.cols], 1))
    return jsparse.BCOO((vals, idx), shape=(pattern.n, pattern.n), indices_sorted=True,
                        unique_indices=True)


@partial(jax.jit, static_argnames=("n",))
def voronoi_areas(C: jax.Array, F: jax.Array, n: int) -> jax.Array:
    """``M (n,)``: mixed-Voronoi area of every vertex, from ``C (m,3,d)`` (see
    :func:`_corner_areas`)."""
    return jax.ops.segment_sum(_cotangents_and_corner_areas(C, jnp)[1].ravel(), F.ravel(), num_segments=n)


def laplacian_and_areas(C, F: np.ndarray, n: int, pattern: LaplacianPattern | None = None
                        ) -> tuple[sp.csr_matrix, np.ndarray]:
    """``(L_s (n,n), M (n,))`` as SciPy CSR (canonical) and numpy, computed in numpy, from the
    corner coordinates ``C (m,3,d)`` of the faces ``F (m,3)``; ``pattern``:
    ``LaplacianPattern.of(F, n)``, when the caller has it."""
    F = np.asarray(F)
    pattern = LaplacianPattern.of(F, n) if pattern is None else pattern
    C = np.asarray(C, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):  # degenerate faces: as JAX, inf/nan
        cot, areas = _cotangents_and_corner_areas(C, np)
        vals = np.bincount(pattern.slot.ravel(), _laplacian_contributions(cot, np).ravel(),
                           minlength=len(pattern.rows))
        M = np.bincount(F.ravel(), areas.ravel(), minlength=n)
    return pattern.csr(vals), M


def scale_rows(A: sp.spmatrix, s: np.ndarray) -> sp.csr_matrix:
    """``diag(s) A`` for ``A (n,k)``, ``s (n,)``, without a sparse product (a fifth of its cost)."""
    A = sp.csr_matrix(A, copy=True)
    A.data *= np.repeat(s, np.diff(A.indptr))
    return A


def sorted_symmetric(Q: sp.spmatrix) -> sp.csr_matrix:
    """The symmetric product ``Q`` (SciPy) in canonical CSR, so that its blocks convert without
    sorting: a sparse product's rows come out unsorted, and the transpose, converted to CSR, is
    ``Q`` sorted, at a quarter of the cost of sorting."""
    Q = sp.csr_matrix(Q).T.tocsr()
    Q.has_canonical_format = True
    return Q
