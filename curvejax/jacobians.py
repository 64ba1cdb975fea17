"""Sensitivities of the surface to its input normals: the derivative of the output vertices
with respect to a rotation of one input normal.

The map from input normals to output vertices (``model.vertices_from_normals``) is a JAX
function, so its derivatives are exact (up to the solves' tolerance): a JVP costs one more
back-substitution per solve, with the factors made once in ``build_model``.

**Parametrisation.** Input normals stay unit: they are moved by rotations, ``n -> R(ω) n``
with ``ω (3,)`` a rotation vector (axis times angle, in world coordinates). The sensitivity
of normal ``k`` is ``J (n,3,3)`` with ``J[v, :, j] = d v / d ω_j`` at ``ω = 0``: the
displacement of every vertex ``v`` when normal ``k`` turns about the world axis ``e_j``, to
first order ``n_k -> n_k + ω x n_k``. The component of ``ω`` along ``n_k`` turns the normal
about itself and does nothing, so ``J[v] @ n_k = 0``: the three columns span a 2D space, the
tangent rotations. Three world columns rather than two in a tangent frame of our choosing make
``J`` independent of that choice: the per-vertex magnitude ``|J[v]|_F`` equals that of the two
tangent columns of any orthonormal tangent frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from .errors import OptionError
from .network import CurveNetwork
from .model import vertices_from_normals
from .pipeline import NormalsToVertices, normals_to_vertices
from .solvers import raised_as_solve_error

#: Below this squared angle Rodrigues' coefficients are their Taylor series (exact to 1e-18).
_SMALL_ANGLE_SQ = 1e-8


def rotate(N: jax.Array, omega: jax.Array) -> jax.Array:
    """``R(ω) n`` for vectors ``N (...,3)`` and rotation vectors ``omega (...,3)`` (Rodrigues).

    Differentiable everywhere, ``ω = 0`` included (the point every sensitivity and every
    calibration starts from): ``jax.scipy.spatial.transform.Rotation.from_rotvec`` has NaN
    derivatives there, since it differentiates ``|ω|``. Here the coefficients
    ``sin r / r`` and ``(1 - cos r) / r^2 = (sin(r/2) / (r/2))^2 / 2`` take their Taylor series
    for small ``r^2`` and never differentiate ``r`` at 0.
    """
    r2 = jnp.sum(omega * omega, -1, keepdims=True)
    small = r2 < _SMALL_ANGLE_SQ
    r = jnp.sqrt(jnp.where(small, 1.0, r2))
    a = jnp.where(small, 1 - r2 / 6 + r2**2 / 120, jnp.sin(r) / r)
    b = jnp.where(small, 0.5 - r2 / 24 + r2**2 / 720, 0.5 * (jnp.sin(r / 2) / (r / 2)) ** 2)
    wxn = jnp.cross(omega, N)
    return N + a * wxn + b * jnp.cross(omega, wxn)


@jax.jit
def rotation_jacobian(model, normals: jax.Array, k: jax.Array) -> jax.Array:
    """``J (n,3,3)``: ``d vertices / d ω`` for a rotation ``ω`` of input normal ``k`` (module
    docstring), at the input normals ``normals (P,3)``, for the ``model.Model`` ``model``.

    Forward mode (``jax.jacfwd``): three JVPs, batched into one solve with three times the
    right-hand sides. ``k`` is traced, so every normal shares one compilation.
    """

    def vertices(omega):
        return vertices_from_normals(model, normals.at[k].set(rotate(normals[k], omega)))

    return jax.jacfwd(vertices)(jnp.zeros(3, normals.dtype))


@raised_as_solve_error()
def sensitivity(net: CurveNetwork, k: int | Sequence[int], spacing: float | None = None, *,
                fn: NormalsToVertices | None = None, **options) -> np.ndarray:
    """The sensitivity of the surface of ``net`` to its input normal(s) ``k``.

    Returns ``J (n,3,3)`` for an index ``k`` (``J[v, :, j]``: the displacement of output
    vertex ``v`` per radian of rotation of normal ``k`` about the world axis ``e_j``; see the
    module docstring), or ``(K,n,3,3)`` for a sequence of ``K`` indices. Evaluated at the
    network's own normals. ``spacing`` and ``options`` as for :func:`curvejax.surface`;
    ``fn`` (from :func:`curvejax.normals_to_vertices` on a network with the same points and
    curves) reuses its discretisation and factorisations instead of building them again.
    """
    fn = normals_map(net, spacing, fn, options)
    ks = np.atleast_1d(np.asarray(k))
    if ks.ndim != 1 or not np.issubdtype(ks.dtype, np.integer) or ks.size == 0:
        raise OptionError(f"k must be an input point index or a non-empty sequence of them; got {k!r}")
    P = len(net.points)
    if ks.min() < -P or ks.max() >= P:
        raise OptionError(f"normal index {k!r} is out of range for a network of {P} points")
    normals = jnp.asarray(net.normals)
    J = jax.vmap(lambda i: rotation_jacobian(fn.model, normals, i))(jnp.asarray(ks % P))
    return np.asarray(J if np.ndim(k) else J[0])


def normals_map(net: CurveNetwork, spacing: float | None, fn: NormalsToVertices | None,
                options: dict) -> NormalsToVertices:
    """``fn`` for ``net``: built by :func:`normals_to_vertices`, or the caller's ``fn`` after
    checking that it was made for a network with the same points and curves (its matrices
    depend on them; the normals may differ) and no conflicting options."""
    if fn is None:
        return normals_to_vertices(net, spacing, **options)[0]
    if spacing is not None or options:
        raise OptionError("give either fn or spacing/options: fn was built with its own")
    other = fn.discretization.network
    same = (other.points.shape == net.points.shape and np.array_equal(other.points, net.points)
            and len(other.curves) == len(net.curves)
            and all(np.array_equal(a.indices, b.indices) and a.boundary == b.boundary
                    for a, b in zip(other.curves, net.curves)))
    if not same:
        raise OptionError("fn was built for a network with other points or curves; build it with "
                          "normals_to_vertices(net) for this one")
    return fn

