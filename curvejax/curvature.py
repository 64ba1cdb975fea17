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
- ``curvature="norm"``:   ``h = |hvec|``, the paper's choice;
- ``curvature="vector"``: the target is ``hvec`` itself at every vertex, as on the open boundary
  below (``h = hvec . n*`` is still the scalar reported). Its tangential part is what makes a
  smooth surface with its own normals a fixed point of a refinement round (``refine.py``): the
  cotangent Laplacian of an irregularly sampled surface is not normal to it, and a target
  ``h n*`` asks it to be, so the solve moves the vertices off the surface to make it so.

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
from jax.custom_derivatives import SymbolicZero

from .autodiff import linear_map
from .geometry import cross, dot, norm, normalize, project_out, scale
from .operators import LaplacianPattern, cotangent_laplacian, opposite_edge_vectors, voronoi_areas
from .options import CURVATURES, check_choice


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
    return opposite_edge_vectors(V[F]) * (0.5 / A[F])[..., None]


@partial(jax.jit, static_argnames=("n",))
def mean_curvature_vectors_on(E: jax.Array, N: jax.Array, F: jax.Array, n: int) -> jax.Array:
    """``hvec (n,3)`` of formula (1) (halved) from ``E = opposite_edges(V, F, A)`` and unit
    vertex normals ``N (n,3)``."""
    return _corner_sum(E, normalize(_face_sums(N, F)), F, n)


def _face_sums(N: jax.Array, F: jax.Array) -> jax.Array:
    """``(m,3)``: the sum of each face's three vertex normals."""
    # three gathers of rows rather than one (m,3,3) gather summed over corners: under vmap,
    # XLA gave the latter a layout-changing copy (benchmarks/results/design_measurements.md)
    return N[F[:, 0]] + N[F[:, 1]] + N[F[:, 2]]


def _corner_sum(E: jax.Array, M: jax.Array, F: jax.Array, n: int) -> jax.Array:
    """``(n,3)``: at each vertex, the sum over its faces ``f`` of ``M_f x E_f`` (its corner's)."""
    contrib = cross(M[:, None, :], E)
    return jax.ops.segment_sum(contrib.reshape(-1, 3), F.ravel(), num_segments=n)


def targets_from_hvec(hvec: jax.Array, N: jax.Array, curvature: str, rim: jax.Array) -> jax.Array:
    """``H (n,3)``, the mean curvature vectors energy (2) aims for, from formula (1)'s ``hvec
    (n,3)`` and unit normals ``N (n,3)``: ``h n*`` with the scalar ``h`` of ``curvature``, and
    ``hvec`` itself on the open-boundary vertices ``rim (n,)`` (everywhere for ``"vector"``)."""
    if curvature == "vector":  # no h: its reverse pass (reductions over the length-3 axis) was
        return hvec  # about half of a refinement round's, for a value that every row drops
    return _targets_from_h(hvec, scalar_curvature(hvec, N, curvature), N, _vector_rows(rim, curvature))


def _vector_rows(rim, curvature):
    """``(n,)``: the vertices whose target is ``hvec`` itself: the open boundary ``rim``, or
    every vertex for ``curvature="vector"``."""
    return jnp.ones_like(rim) if curvature == "vector" else rim


def _targets_from_h(hvec, h, N, rim):
    """``H (n,3)`` from ``hvec (n,3)`` and its scalar ``h (n,)`` already taken, ``hvec`` itself
    on the vertices ``rim (n,)``."""
    return jnp.where(rim[:, None], hvec, scale(h, N))


def scalar_curvature(hvec: jax.Array, N: jax.Array, curvature: str) -> jax.Array:
    """``h (n,)`` from ``hvec (n,3)`` and normals ``N (n,3)``: ``|hvec|`` for ``"norm"``, else
    the signed ``hvec . n``."""
    check_choice("curvature", curvature, CURVATURES)
    return norm(hvec) if curvature == "norm" else dot(hvec, N)


@partial(jax.custom_jvp, nondiff_argnums=(4,))
def targets_from_normals(E: jax.Array, N: jax.Array, F: jax.Array, rim: jax.Array,
                         curvature: str) -> jax.Array:
    """``H (n,3)``: :func:`targets_from_hvec` of formula (1)'s ``hvec`` on ``E =
    opposite_edges(V, F, A) (m,3,3)`` with unit normals ``N (n,3)``, as a function of ``N``
    whose derivative is written out (``autodiff.py``): a VJP by JAX's own rules cost over twice
    the forward pass, YNNPACK's reductions over the length-3 axis most of it
    (``benchmarks/results/design_measurements.md``). Differentiable in ``N`` only."""
    return _targets_and_intermediates(E, N, F, rim, curvature)[-1]


def _targets_and_intermediates(E, N, F, rim, curvature):
    """``(inv, M, hvec, h, H)``: the faces' ``1 / |n* + n*_i + n*_{i+1}|`` and unit average normals
    ``M (m,3)``, formula (1)'s ``hvec``, its scalar ``h`` and the targets ``H``."""
    s = _face_sums(N, F)
    inv = 1.0 / norm(s)
    M = scale(inv, s)
    hvec = _corner_sum(E, M, F, N.shape[0])
    h = scalar_curvature(hvec, N, curvature)
    return inv, M, hvec, h, _targets_from_h(hvec, h, N, _vector_rows(rim, curvature))


def _targets_from_normals_jvp(curvature, primals, tangents):
    E, N, F, rim = primals
    if not all(isinstance(t, SymbolicZero) for t in (tangents[0], tangents[2], tangents[3])):
        raise NotImplementedError("curvature targets are differentiable in the normals only, "
                                  "not in the positions or areas that E holds")
    dN = tangents[1]
    if isinstance(dN, SymbolicZero):
        dN = jnp.zeros_like(N)
    n, signed = N.shape[0], curvature != "norm"
    inv, M, hvec, h, H = _targets_and_intermediates(E, N, F, rim, curvature)
    rim = _vector_rows(rim, curvature)
    inner = ~rim[:, None]
    safe_h = jnp.where(h > 0, h, 1.0)

    def tangent(T):  # dH for dN = T
        dM = scale(inv, project_out(M, _face_sums(T, F)))
        dhvec = _corner_sum(E, dM, F, n)
        dh = dot(dhvec, N) + dot(hvec, T) if signed else jnp.where(h > 0, dot(hvec, dhvec) / safe_h, 0.0)
        return jnp.where(inner, scale(dh, N) + scale(h, T), dhvec)

    def transpose(G):  # dN^T for dH^T = G
        a = jnp.where(rim, 0.0, dot(N, G))  # the cotangent of h
        bar_N = jnp.where(inner, scale(h, G), 0.0)
        if signed:
            bar_N = bar_N + scale(a, hvec)
            bar_hvec = scale(a, N)
        else:
            bar_hvec = scale(jnp.where(h > 0, a / safe_h, 0.0), hvec)
        bar_hvec = jnp.where(inner, bar_hvec, G)
        # (dM x E) . g = dM . (E x g), summed over the face's corners
        C = cross(E, bar_hvec[F])
        bar_M = C[:, 0] + C[:, 1] + C[:, 2]
        bar_s = scale(inv, project_out(M, bar_M))
        # each face's vector added at its three corners in turn: a third less time than one
        # scatter of the vector repeated (which XLA writes out first)
        return bar_N.at[F[:, 0]].add(bar_s).at[F[:, 1]].add(bar_s).at[F[:, 2]].add(bar_s)

    return H, linear_map(tangent, transpose, dN, n)


targets_from_normals.defjvp(_targets_from_normals_jvp, symbolic_zeros=True)


def cotan_mean_curvature_vectors(V, F) -> jax.Array:
    """``-Delta v (n,3)`` with the cotangent Laplacian of the mesh ``V (n,3), F (m,3)`` itself,
    ``~ 2 H n``: the usual discrete mean curvature (Meyer et al. 2003), from positions alone (the
    baseline of the paper's Figure 3, left). Same normalisation as :func:`mean_curvature_vectors`.
    """
    V, F = jnp.asarray(V), jnp.asarray(F)
    n = V.shape[0]
    L = cotangent_laplacian(V[F], LaplacianPattern.of(np.asarray(F), n))
    return -(L @ V) / voronoi_areas(V[F], F, n)[:, None]
