"""The mean curvature guide, formula (1) of the paper, and its scalar versions.

Formula (1) sums, over the edges opposite a vertex ``v`` (oriented counter-clockwise around it),
the normalised average of the three vertex normals of the face crossed with the edge, and
divides by the Voronoi area ``A`` of ``v``:

    h1(v) = (1/A) sum_i  normalize(n* + n*_i + n*_{i+1}) x (v*_{i+1} - v*_i)        (1)

**Normalisation (written down once, here).** Since ``(L_s x)_v = -(1/2) sum_f n_f x e_f`` for
the cotangent Laplacian (the gradient of the one-ring's area), formula (1) with the true face
normals ``n_f`` equals ``-2 (M^-1 L_s x)_v = -2 Delta v``: as printed it is *twice* the mean
curvature vector, about ``4 H n`` on a sphere (``H`` the mean of the principal curvatures). We
therefore define

    hvec(v) = h1(v) / 2,           so that  hvec ~ -Delta v ~ 2 H n,

and the energy (2) reads ``sum_v A_v |Delta v + h(v) n*(v)|^2`` with the scalar ``h``:

- ``curvature="signed"``: ``h = hvec . n*`` (keeps the sign in concave and saddle regions);
- ``curvature="norm"``:   ``h = |hvec|``, the paper's choice.

With exact normals on an exact sphere the residual ``Delta v + h n*`` then vanishes up to the
discretisation error, so the sphere is (to that error) a minimiser; ``tests/test_curvature.py``
checks it.

**Open boundaries (our extension).** At a vertex on the boundary of an open surface the one-ring
is not closed, and both ``-Delta v`` and ``hvec`` gain the same large in-plane (conormal) part:
with the true face normals they are still equal, row by row. The scalar ``h n*`` drops that
part, so energy (2) would ask the boundary rows for a Laplacian the mesh can only meet by
collapsing its first rings onto the boundary (measured on Figure 1's tube: the ring next to the
rim moved to within 0.002 of it) and would ignore the boundary's normals. There the target is
therefore the full vector ``hvec``, which carries the prescribed normals through its face
averages: the tube's rim then tilts by the prescribed angle, and the lilium's distance to its
reference surface falls from RMS 0.064 to 0.040.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from .errors import OptionError
from .operators import LaplacianPattern, cotangent_laplacian, voronoi_areas

CURVATURES = ("signed", "norm")


def normalize(X: jax.Array) -> jax.Array:
    """Rows of ``X (k,3)`` scaled to unit length."""
    return X / jnp.linalg.norm(X, axis=-1, keepdims=True)


@partial(jax.jit, static_argnames=("n",))
def mean_curvature_vectors(V: jax.Array, N: jax.Array, F: jax.Array, A: jax.Array, n: int) -> jax.Array:
    """``hvec (n,3)``: formula (1) divided by 2 (see the module docstring).

    ``V (n,3)`` positions, ``N (n,3)`` unit vertex normals, ``F (m,3)`` counter-clockwise faces,
    ``A (n,)`` Voronoi areas.
    """
    return mean_curvature_vectors_on(opposite_edges(V, F, A), N, F, n)


@jax.jit
def opposite_edges(V: jax.Array, F: jax.Array, A: jax.Array) -> jax.Array:
    """``E (m,3,3)``: the edge of each face ``F (m,3)`` opposite each corner, counter-clockwise,
    over twice the corner vertex's area ``A (n,)``: the part of formula (1) that depends on the
    positions ``V (n,3)`` alone, computed once when only the normals change."""
    X = V[F]
    return (X[:, [2, 0, 1]] - X[:, [1, 2, 0]]) * (0.5 / A[F])[..., None]


@partial(jax.jit, static_argnames=("n",))
def mean_curvature_vectors_on(E: jax.Array, N: jax.Array, F: jax.Array, n: int) -> jax.Array:
    """``hvec (n,3)`` of formula (1) (halved) from ``E = opposite_edges(V, F, A)`` and unit
    vertex normals ``N (n,3)``."""
    m = normalize(N[F].sum(1))  # (m,3) the face's average normal
    contrib = jnp.cross(m[:, None, :], E)
    return jax.ops.segment_sum(contrib.reshape(-1, 3), F.ravel(), num_segments=n)


def curvature_targets(hvec: jax.Array, N: jax.Array, curvature: str, rim: jax.Array) -> jax.Array:
    """``H (n,3)``, the mean curvature vectors energy (2) aims for: ``h n*`` with the scalar
    ``h`` of ``curvature``, and ``hvec`` itself on the open-boundary vertices ``rim (n,)``."""
    H = scalar_curvature(hvec, N, curvature)[:, None] * N
    return jnp.where(rim[:, None], hvec, H)


def scalar_curvature(hvec: jax.Array, N: jax.Array, curvature: str) -> jax.Array:
    """``h (n,)`` from ``hvec (n,3)`` and normals ``N (n,3)``: signed ``hvec . n`` or ``|hvec|``."""
    if curvature == "signed":
        return jnp.sum(hvec * N, -1)
    if curvature == "norm":
        return jnp.linalg.norm(hvec, axis=-1)
    raise OptionError(f"unknown curvature {curvature!r}; choose one of {CURVATURES}")


def cotan_mean_curvature_vectors(V, F) -> jax.Array:
    """``-Delta v (n,3)`` with the cotangent Laplacian of the mesh ``V (n,3), F (m,3)`` itself,
    ``~ 2 H n``: the usual discrete mean curvature (Meyer et al. 2003), from positions alone (the
    baseline of the paper's Figure 3, left). Same normalisation as :func:`mean_curvature_vectors`.
    """
    V, F = jnp.asarray(V), jnp.asarray(F)
    n = V.shape[0]
    L = cotangent_laplacian(V[F], LaplacianPattern.of(np.asarray(F), n))
    return -(L @ V) / voronoi_areas(V[F], F, n)[:, None]
