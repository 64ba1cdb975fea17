"""Analytic curve networks with exact normals (paper Section 4), and analytic meshes.

The curves are sampled *irregularly* (log-normal gaps around the nominal spacing), so that the
resampling stage has real work to do, with a median sample spacing equal to ``spacing``: then
``surface(net)`` with no spacing of its own reproduces the example's intended mesh sizes.

Networks: :func:`sphere`, :func:`ellipsoid`, :func:`torus`; their perturbations
:func:`perturb_normals` and :func:`add_noise`. Meshes (for :func:`curvejax.surface_mesh` and
the curvature estimators): :func:`tube` (Figure 1) and :func:`irregular_ellipsoid` (Figure 3),
with the ellipsoid's exact :func:`ellipsoid_normals` and :func:`ellipsoid_mean_curvature`.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.spatial import ConvexHull

from .geometry import tangent_basis
from .network import Curve, CurveNetwork

#: Table 1's sphere: its 738 curve vertices on three great circles of length 2 pi give this.
SPHERE_SPACING = 0.0255
#: Default torus sampling; chosen so the default 4x4 grid has about Table 1's 24321 free
#: vertices (see README, "Examples").
TORUS_SPACING = 0.114
#: Spread (log-normal sigma) of the irregular sample gaps.
_GAP_SIGMA = 0.35

# A parametric curve: t (k,) -> positions (k,3), normals (k,3); unit speed times `speed`.
Param = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def sphere(radius: float = 1.0, spacing: float = SPHERE_SPACING, seed: int = 0) -> CurveNetwork:
    """The three great circles in the coordinate planes of a sphere centred at the origin.

    6 nodes (the points ``+-radius e_k``) of valence 4, 12 segments (quarter circles), 8
    triangular patches: Table 1's sphere. Normals point outwards.
    """
    return ellipsoid((radius, radius, radius), spacing, seed)


def ellipsoid(axes=(1.5, 1.0, 0.75), spacing: float = 0.05, seed: int = 0) -> CurveNetwork:
    """The three principal ellipses (in the coordinate planes) of the ellipsoid
    ``sum_k (x_k / axes_k)^2 = 1``, with its outward normals (:func:`ellipsoid_normals`).

    The same combinatorics as :func:`sphere` (6 nodes ``+-axes_k e_k`` of valence 4, 12
    segments, 8 triangular patches), but a curvature that varies along every curve and between
    the patches. Samples are placed by arc length.
    """
    axes = np.asarray(axes, float)
    if axes.shape != (3,) or not (axes > 0).all():
        raise ValueError(f"axes must be three positive semi-axes, got {axes}")
    E = np.eye(3)
    node_xyz = np.stack([axes[:, None] * E, -axes[:, None] * E], 1).reshape(6, 3)  # +-x, +-y, +-z
    # Dense table of arc length s(t) for t in [0, 2 pi], the quarters falling on table entries.
    t = np.linspace(0.0, 2 * np.pi, 4 * 2048 + 1)
    curves = []
    for i, j in ((0, 1), (1, 2), (2, 0)):
        speed = np.hypot(axes[i] * np.sin(t), axes[j] * np.cos(t))
        s = cumulative_trapezoid(speed, t, initial=0.0)

        def ellipse(sv, i=i, j=j, s=s):
            tv = np.interp(sv, s, t)
            p = np.outer(axes[i] * np.cos(tv), E[i]) + np.outer(axes[j] * np.sin(tv), E[j])
            return p, ellipsoid_normals(p, axes)

        # Nodes at t = 0, pi/2, pi, 3 pi/2, 2 pi: +e_i, +e_j, -e_i, -e_j, +e_i.
        curves.append((ellipse, 1.0, s[::2048], [2 * i, 2 * j, 2 * i + 1, 2 * j + 1, 2 * i]))
    return _sample_network(node_xyz, ellipsoid_normals(node_xyz, axes), curves, spacing, seed)


def ellipsoid_normals(P: np.ndarray, axes) -> np.ndarray:
    """``(k,3)`` outward unit normals of the ellipsoid with semi-axes ``axes (3,)`` at its points
    ``P (k,3)``: the normalised gradient ``P / axes^2`` of the implicit function."""
    g = np.asarray(P, float) / np.asarray(axes, float) ** 2
    return g / np.linalg.norm(g, axis=1, keepdims=True)


def ellipsoid_mean_curvature(P: np.ndarray, axes) -> np.ndarray:
    """``H (k,)``, the mean of the principal curvatures (positive: the ellipsoid is convex and
    its normals point outwards) at points ``P (k,3)`` of the ellipsoid with semi-axes ``axes``:

        H = (a^2 + b^2 + c^2 - |p|^2) / (2 a^2 b^2 c^2 (x^2/a^4 + y^2/b^4 + z^2/c^4)^(3/2)).

    At ``(a, 0, 0)`` it is ``(a/b^2 + a/c^2) / 2``; on a sphere of radius r, ``1/r``.
    """
    P, axes = np.asarray(P, float), np.asarray(axes, float)
    q = np.sum(P**2 / axes**4, axis=1)
    return (np.sum(axes**2) - np.sum(P**2, axis=1)) / (2 * np.prod(axes) ** 2 * q**1.5)


def torus(
    R: float = 4.0,
    r: float = 2.0,
    grid: tuple[int, int] = (4, 4),
    spacing: float = TORUS_SPACING,
    seed: int = 0,
) -> CurveNetwork:
    """A grid of ``grid[0]`` meridians and ``grid[1]`` parallels on the torus of radii R > r.

    The torus is ``((R + r cos v) cos u, (R + r cos v) sin u, r sin v)`` with outward normal
    ``(cos v cos u, cos v sin u, sin v)``; meridians are ``u = 2 pi i / grid[0]``, parallels
    ``v = 2 pi j / grid[1]``. Every cell is a disc: ``grid[0] * grid[1]`` nodes of valence 4 and
    as many patches, Euler characteristic 0.
    """
    nu, nv = grid
    if nu < 2 or nv < 2:
        raise ValueError("the torus grid needs at least 2 meridians and 2 parallels")
    us = 2 * np.pi * np.arange(nu) / nu
    vs = 2 * np.pi * np.arange(nv) / nv

    def point(u, v):
        n = np.stack([np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v) * np.ones_like(u)], -1)
        p = np.stack([(R + r * np.cos(v)) * np.cos(u), (R + r * np.cos(v)) * np.sin(u),
                      r * np.sin(v) * np.ones_like(u)], -1)
        return p, n

    uu, vv = np.meshgrid(us, vs, indexing="ij")
    node_xyz, node_n = point(uu.ravel(), vv.ravel())
    curves = []
    for i, u in enumerate(us):  # meridian u = const, parameter v, speed r
        ends = [i * nv + (j % nv) for j in range(nv + 1)]
        curves.append((lambda t, u=u: point(np.full_like(t, u), t), r, np.append(vs, 2 * np.pi), ends))
    for j, v in enumerate(vs):  # parallel v = const, parameter u, speed R + r cos v
        ends = [(i % nu) * nv + j for i in range(nu + 1)]
        curves.append((lambda t, v=v: point(t, np.full_like(t, v)), R + r * np.cos(v),
                       np.append(us, 2 * np.pi), ends))
    return _sample_network(node_xyz, node_n, curves, spacing, seed)


def perturb_normals(net: CurveNetwork, degrees: float, seed: int = 0) -> CurveNetwork:
    """Rotate every normal by exactly ``degrees`` about a uniformly random tangent axis."""
    rng = np.random.default_rng(seed)
    n = net.normals
    e1, e2 = tangent_basis(n)
    phi = rng.uniform(0, 2 * np.pi, len(n))[:, None]
    t = np.cos(phi) * e1 + np.sin(phi) * e2
    a = np.deg2rad(degrees)
    return net.with_normals(np.cos(a) * n + np.sin(a) * t)


def add_noise(net: CurveNetwork, fraction: float = 0.05, correlation: float = 0.1,
              seed: int = 0) -> CurveNetwork:
    """``net`` with noise of ``fraction`` on its positions and on its normals (Figure 7's "5%").

    Positions move by a random vector field whose RMS length over the points is exactly
    ``fraction`` times the bounding-box diagonal ``d``. Normals get a random *tangent* vector
    field whose RMS length is exactly ``fraction`` (of the normals' unit length) and are
    normalised again: each turns by ``atan`` of its vector's length, RMS about ``fraction``
    radians (2.9 degrees for 5%).

    Both fields are smooth Gaussian random fields of 3D space with the covariance
    ``exp(-|x - y|^2 / (2 l^2))``, ``l = correlation * d`` (random Fourier features), so a node
    shared by several curves moves once and the curves stay curves: with ``correlation=0`` the
    noise is independent from point to point, which at 5% turns densely sampled curves into
    zigzags whose tangents at the nodes (and so the cycles) are lost.
    """
    rng = np.random.default_rng(seed)
    P, n = net.points, net.normals
    d = net.bounding_box_diagonal()
    shift = _random_field(P, correlation * d, rng)
    turn = _random_field(P, correlation * d, rng)
    turn -= np.sum(turn * n, axis=1, keepdims=True) * n
    rms = lambda X: np.sqrt(np.mean(np.sum(X**2, axis=1)))  # noqa: E731
    noisy_n = n + fraction / rms(turn) * turn
    return CurveNetwork(P + fraction * d / rms(shift) * shift,
                        noisy_n / np.linalg.norm(noisy_n, axis=1, keepdims=True), net.curves, net.source)


def _random_field(P: np.ndarray, length: float, rng, features: int = 1024) -> np.ndarray:
    """``(k,3)``: a sample at ``P (k,3)`` of a zero-mean vector Gaussian field of unit variance
    per component and squared-exponential covariance of length ``length`` (random Fourier
    features, Rahimi and Recht 2007); independent per point when ``length`` is 0."""
    if length == 0:
        return rng.standard_normal(P.shape)
    omega = rng.standard_normal((features, 3)) / length
    phase = rng.uniform(0.0, 2 * np.pi, features)
    return np.sqrt(2.0 / features) * np.cos(P @ omega.T + phase) @ rng.standard_normal((features, 3))


# -- analytic meshes ---------------------------------------------------------------------------


def tube(radius: float = 1.0, height: float = 2.0, segments: int = 64):
    """A triangulated open cylinder about the z axis: ``(V (n,3), F (m,3), bottom, top)``.

    ``segments`` vertices on each of ``K + 1`` rings (``K`` even, chosen so that the triangles
    are nearly equilateral), every other ring turned by half a step; ``bottom``/``top`` are
    the vertex indices of the circles at ``z = -height/2`` and ``+height/2``, and the ring
    ``K/2`` lies at mid-height ``z = 0``. Faces are counter-clockwise seen from outside.
    """
    step = 2 * np.pi / segments
    K = max(2, 2 * int(round(height / (radius * step * np.sqrt(3) / 2) / 2)))
    k = np.arange(K + 1)[:, None]
    theta = step * np.arange(segments)[None, :] + (k % 2) * step / 2
    z = np.broadcast_to(-height / 2 + height * k / K, theta.shape)
    V = np.stack([radius * np.cos(theta), radius * np.sin(theta), z], -1).reshape(-1, 3)
    j = np.arange(segments)[None, :]
    k = k[:-1]
    a, b = k * segments + j, k * segments + (j + 1) % segments  # ring k
    c, d = a + segments, b + segments  # ring k + 1, which is turned half a step against ring k
    even = (k % 2 == 0)[..., None]
    # Between an even ring and the odd one above it, vertex c sits over the edge ab; the other
    # way round, b sits under the edge cd.
    F = np.concatenate([np.where(even, np.stack([a, b, c], -1), np.stack([a, b, d], -1)),
                        np.where(even, np.stack([b, d, c], -1), np.stack([a, d, c], -1))], 1)
    return V, F.reshape(-1, 3), np.arange(segments), K * segments + np.arange(segments)


def irregular_ellipsoid(axes=(1.0, 0.75, 0.5), n: int = 3000, crowding: float = 0.6, seed: int = 0):
    """An irregular triangle mesh of the ellipsoid with semi-axes ``axes``: ``(V (n,3), F (m,3))``.

    Vertices are random (not jittered from a grid) and non-uniform, denser towards ``+x``: unit
    Gaussian directions shifted by ``crowding * e_x``, normalised, then scaled by ``axes``, so
    every vertex lies exactly on the ellipsoid. Faces are their convex hull (the Delaunay
    triangulation on the sphere), counter-clockwise seen from outside: triangle sizes vary by
    orders of magnitude and many are slivers, the low-quality mesh of the paper's Figure 3.
    """
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((n, 3))
    u = u / np.linalg.norm(u, axis=1, keepdims=True) + [crowding, 0.0, 0.0]
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    F = ConvexHull(u).simplices.astype(np.int64)
    V = u * np.asarray(axes, float)
    normal = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    inward = np.einsum("ij,ij->i", normal, V[F].mean(1)) < 0  # the origin is inside
    F[inward] = F[inward][:, ::-1]
    return V, F


def _sample_network(node_xyz, node_n, curves, spacing, seed) -> CurveNetwork:
    """Sample parametric closed curves irregularly between their nodes.

    ``curves`` holds ``(f, speed, node_params, node_ids)``: ``f(t)`` gives positions and normals,
    ``speed`` the constant ``|df/dt|``, and node ``node_ids[k]`` sits at ``t = node_params[k]``.
    Points are the nodes first, then the samples of each segment in order.
    """
    rng = np.random.default_rng(seed)
    P, N = [np.asarray(node_xyz, float)], [np.asarray(node_n, float)]
    count = len(node_xyz)
    out = []
    for f, speed, params, ids in curves:
        indices = [ids[0]]
        for k in range(len(params) - 1):
            t = params[k] + _irregular_gaps((params[k + 1] - params[k]) * speed, spacing, rng) / speed
            p, n = f(t)
            P.append(p)
            N.append(n)
            indices += list(range(count, count + len(t))) + [ids[k + 1]]
            count += len(t)
        out.append(Curve(np.array(indices)))
    return CurveNetwork(np.concatenate(P), np.concatenate(N), out)


def _irregular_gaps(length: float, spacing: float, rng) -> np.ndarray:
    """Interior sample positions ``(k-1,)`` in ``(0, length)`` with log-normal gaps of median ~spacing."""
    mean_gap = spacing * np.exp(_GAP_SIGMA**2 / 2)
    k = max(2, int(round(length / mean_gap)))
    gaps = np.exp(_GAP_SIGMA * rng.standard_normal(k))
    s = np.cumsum(gaps)
    return length * s[:-1] / s[-1]
