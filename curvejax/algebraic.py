"""Algebraic normal fields for the refinement rounds (``refine.py``): where the curve normals
around a patch are those of one low-degree algebraic surface, ``N*`` inside the patch is that
surface's gradient direction instead of the biharmonic propagation.

The biharmonic propagation of unit normals (Section 3.4) is not a surface's normal field: even
on a sphere it is flatter than the sphere's, and rounds that take it converge to a surface
worse than the paper's (``experiments/refinement_normals.py``). A patch's boundary normals
``N_j`` at the curve vertices ``x_j`` often say more: a sphere's, an ellipsoid's, a cylinder's
or a plane's are exactly parallel to the gradient of a polynomial ``P`` of degree 2 or 1.
For each degree of :data:`DEGREES` in turn, ``P`` is fitted by least squares on the directions,

    min_t  sum_j |(I - N_j N_j') grad P_t(x_j)|^2   subject to   sum_j N_j . grad P_t(x_j) = 1,

(``t`` the coefficients of the monomials of degree 1..d, ``t = A^-1 b / (b' A^-1 b)``), and the
first whose gradient is within :data:`MISFIT` degrees RMS of the normals, with at least
:data:`SAMPLES_PER_COEFFICIENT` samples per coefficient and no other polynomial nearly as good
(:data:`DETERMINED`), is kept. The test is made once per
network, on its own normals; the coefficients are then a smooth function of the normals, so the
rounds stay differentiable. A patch no polynomial fits keeps the biharmonic ``N*``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import jax.scipy.linalg
import numpy as np

from .sparse import to_jax

#: The polynomial degrees tried, lowest first: a plane, then a quadric (a sphere, an ellipsoid, a
#: cylinder or a cone). A quartic would fit a torus's normals too, but its boundary curves leave
#: it undetermined (:data:`DETERMINED`).
DEGREES = (1, 2)
#: The largest RMS angle, in degrees, between a fit's gradient and the boundary normals for the
#: fit to be used: far above the analytic networks' resampling error and below every patch of the
#: real shapes (the margins are in the README, "A fitted normal field where the curves say so").
MISFIT = 0.05
#: A fit is used only if the second least eigenvalue of ``A`` (module docstring) is at least this
#: fraction of its trace: one polynomial, up to scale, then fits the normals, and the field
#: inside the patch is determined by them. A quartic fitted to a torus's patch is not (on a
#: sphere's, ``P q`` fits as well as ``P`` for any quadric ``q``), and a turned normal would then
#: move its field in the whole patch far more than the biharmonic ``N*`` moves (README).
DETERMINED = 1e-5
#: The ridge added to ``A``, relative to its trace, so that the fit's own null direction (the
#: scale of ``P``, fixed by the constraint) does not make the solve singular.
RIDGE = 1e-12
#: A fit needs at least this many boundary samples per coefficient (each sample gives two
#: equations), so that a small patch is not fitted exactly by a polynomial it does not follow.
SAMPLES_PER_COEFFICIENT = 2


def exponents(degree: int) -> tuple[tuple[int, int, int], ...]:
    """The exponents ``(i, j, k)`` of the monomials ``x^i y^j z^k`` of degree 1 to ``degree``,
    the three linear ones first."""
    return tuple(e for d in range(1, degree + 1) for e in itertools.product(range(d + 1), repeat=3)
                 if sum(e) == d)


def gradient_basis(D, exps, xp=np):
    """``(..., 3, m)``: the gradients at the points ``D (..., 3)`` of the ``m`` monomials
    ``exps`` (:func:`exponents`); ``xp`` numpy or ``jax.numpy``. The powers are Python
    integers, so that JAX differentiates them at 0 too."""
    x = [D[..., k] for k in range(3)]

    def monomial(e):
        out = xp.ones_like(x[0])
        for k in range(3):
            if e[k]:
                out = out * x[k] ** e[k]
        return out

    def derivative(e, a):
        if not e[a]:
            return xp.zeros_like(x[0])
        return e[a] * monomial(tuple(p - (k == a) for k, p in enumerate(e)))

    return xp.stack([xp.stack([derivative(e, a) for e in exps], -1) for a in range(3)], -2)


def normal_equations(J, N, w=None, xp=np):
    """``(A (..., m, m), b (..., m))``: the module docstring's objective ``t' A t`` and
    constraint ``b' t = 1`` for the unit normals ``N (..., s, 3)`` and the gradients
    ``J (..., s, 3, m) t``, the samples weighted by ``w (..., s)`` (padding 0)."""
    w = xp.ones(N.shape[:-1]) if w is None else w
    PJ = J - N[..., :, None] * xp.einsum("...sd,...sdq->...sq", N, J)[..., None, :]  # (I - N N') J
    # one matrix product over the samples and axes (a three-operand einsum would loop in C)
    shape = J.shape[:-3] + (J.shape[-3] * 3, J.shape[-1])
    WJ = (w[..., :, None, None] * J).reshape(shape)
    A = xp.swapaxes(WJ, -1, -2) @ PJ.reshape(shape)
    return A, xp.einsum("...sd,...sdq->...q", w[..., :, None] * N, J)


def fitted_coefficients(J, N, w=None, xp=np):
    """``t (..., m)``: the module docstring's fit, ``J``, ``N``, ``w`` as for
    :func:`normal_equations`; differentiable in ``N`` with ``xp = jax.numpy``."""
    A, b = normal_equations(J, N, w, xp)
    A = A + RIDGE * xp.trace(A, axis1=-2, axis2=-1)[..., None, None] * xp.eye(A.shape[-1])
    if xp is np:
        t = np.linalg.solve(A, b[..., None])[..., 0]
    else:  # A is SPD: JAX's Cholesky solve compiles faster than its LU solve (design_measurements.md)
        t = jax.scipy.linalg.cho_solve(jax.scipy.linalg.cho_factor(A), b[..., None])[..., 0]
    return t / xp.sum(b * t, axis=-1, keepdims=True)


def misfit(J, N, t, w=None):
    """The RMS angle in degrees between the gradients ``J (..., s,3,m) t (..., m)`` and the
    normals ``N (..., s,3)``, over the samples weighted by ``w (..., s)`` (padding 0):
    ``(...)``."""
    w = np.ones(N.shape[:-1]) if w is None else w
    G = np.einsum("...sdq,...q->...sd", J, t)
    cos = np.sum(G * N, -1) / np.maximum(np.linalg.norm(G, axis=-1), np.finfo(float).tiny)
    angle = np.arccos(np.clip(cos, -1.0, 1.0))
    return np.degrees(np.sqrt(np.sum(w * angle ** 2, -1) / np.sum(w, -1)))


def frame(P: np.ndarray) -> tuple[np.ndarray, float]:
    """``(origin (3,), scale)``: the centroid of the points ``P (s,3)`` and their RMS distance
    from it, the frame a fit takes its points in (``(P - origin) / scale``)."""
    origin = P.mean(0)
    return origin, float(np.sqrt(np.mean(np.sum((P - origin) ** 2, 1))))


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class PatchFits:
    """The ``p`` fitted patches of one degree, padded to the largest: their boundary's curve
    vertices ``samples (p,s)`` (``weight (p,s)`` 1, padding 0) and their gradient basis
    ``J (p,s,3,m)`` (points taken relative to ``origin (p,3)`` and divided by ``scale (p,)``),
    their free vertices ``inner (p,k)`` (padding repeats one); static: the monomials ``exps``
    and the flat positions ``kept`` of ``inner``'s real entries."""

    samples: jax.Array
    weight: jax.Array
    J: jax.Array
    inner: jax.Array
    origin: jax.Array
    scale: jax.Array
    exps: tuple = field(metadata=dict(static=True))
    kept: tuple = field(metadata=dict(static=True))

    @classmethod
    def of(cls, fits: list, X_c: np.ndarray, exps: tuple) -> "PatchFits":
        """``fits``: ``(samples, inner)`` index arrays, one pair per patch."""
        padded = _padded(fits, X_c, exps)
        return cls(*map(to_jax, padded[:-1]), exps, padded[-1])


def _padded(fits: list, X_c: np.ndarray, exps: tuple) -> tuple:
    """:class:`PatchFits`' fields as NumPy arrays, ``kept`` last, for ``fits`` as
    :meth:`PatchFits.of`."""
    s, k = max(len(b) for b, _ in fits), max(len(i) for _, i in fits)
    samples, weight = np.zeros((len(fits), s), np.int64), np.zeros((len(fits), s))
    inner, kept = np.zeros((len(fits), k), np.int64), []
    origin, scale = np.zeros((len(fits), 3)), np.zeros(len(fits))
    for p, (b, i) in enumerate(fits):
        samples[p], weight[p, :len(b)] = b[0], 1.0
        samples[p, :len(b)] = b
        inner[p], inner[p, :len(i)] = i[0], i
        kept += range(p * k, p * k + len(i))
        origin[p], scale[p] = frame(X_c[b])
    J = gradient_basis((X_c[samples] - origin[:, None]) / scale[:, None, None], exps)
    return samples, weight, J, inner, origin, scale, tuple(kept)


def patch_fits(X_c: np.ndarray, N_c: np.ndarray, F: np.ndarray, face_patch: np.ndarray | None,
               n: int) -> tuple[PatchFits, ...]:
    """The patches whose boundary normals a polynomial fits (module docstring), one
    :class:`PatchFits` per degree, for the curve vertices ``X_c (c,3)`` with unit normals
    ``N_c (c,3)``, the faces ``F (m,3)`` over ``n`` vertices (curve vertices first) and each
    face's patch ``face_patch (m,)`` (None: no patches, none fitted)."""
    if face_patch is None:
        return ()
    c = len(X_c)
    vertex_patch = np.full(n, -1)
    vertex_patch[F.ravel()] = np.repeat(face_patch, 3)
    # each patch's vertices, by patch then vertex: one sort for all patches
    pairs = np.unique(np.repeat(face_patch, 3).astype(np.int64) * n + F.ravel())
    patch_of, at = np.divmod(pairs, n)
    starts = np.flatnonzero(np.diff(patch_of, prepend=-1))
    patches = []
    for at_q, q in zip(np.split(at, starts[1:]), patch_of[starts]):
        samples, inner = at_q[at_q < c], at_q[(at_q >= c) & (vertex_patch[at_q] == q)]
        if len(inner) and len(samples):
            patches.append((samples, inner))
    by_degree = {}
    for degree in DEGREES:  # every patch left is fitted at once, padded to the largest
        exps = exponents(degree)
        patches = [f for f in patches if len(f[0]) >= SAMPLES_PER_COEFFICIENT * len(exps)]
        if not patches:
            break
        samples, weight, J, *_ = _padded(patches, X_c, exps)
        N = N_c[samples]
        A = normal_equations(J, N, weight)[0]
        second = np.linalg.eigvalsh(A)[:, 1] / np.trace(A, axis1=1, axis2=2)
        good = (second >= DETERMINED) & (misfit(J, N, fitted_coefficients(J, N, weight), weight) <= MISFIT)
        by_degree[degree] = [f for f, g in zip(patches, good) if g]
        patches = [f for f, g in zip(patches, good) if not g]
    return tuple(PatchFits.of(f, X_c, exponents(d)) for d, f in by_degree.items() if f)


def fitted_vertices(fits: tuple[PatchFits, ...], n: int) -> np.ndarray:
    """``(n,)``: whether each vertex's ``N*`` is a fit's."""
    on = np.zeros(n, bool)
    for fit in fits:
        on[np.asarray(fit.inner)] = True
    return on


def fitted_normals(fits: tuple[PatchFits, ...], V: jax.Array, N_c: jax.Array, N: jax.Array) -> jax.Array:
    """``N (n,3)`` with each fitted patch's free vertices replaced by the unit gradient, at
    their positions in ``V (n,3)``, of the polynomial fitted to the unit curve normals
    ``N_c (c,3)``; differentiable in ``V`` and ``N_c``."""
    for fit in fits:
        t = fitted_coefficients(fit.J, N_c[fit.samples], fit.weight, jnp)
        D = (V[fit.inner] - fit.origin[:, None]) / fit.scale[:, None, None]
        G = jnp.einsum("pkdq,pq->pkd", gradient_basis(D, fit.exps, jnp), t).reshape(-1, 3)
        kept = np.asarray(fit.kept)
        N = N.at[fit.inner.ravel()[kept]].set(G[kept] / jnp.linalg.norm(G[kept], axis=1, keepdims=True))
    return N
