"""Analytic curve networks with exact normals (paper Section 4).

The curves are sampled *irregularly* (log-normal gaps around the nominal spacing), so that the
resampling stage has real work to do, with a median sample spacing equal to ``spacing``: then
``surface(net)`` with no spacing of its own reproduces the example's intended mesh sizes.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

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

    def circle(a, b):
        def f(t):
            p = np.cos(t)[:, None] * a + np.sin(t)[:, None] * b
            return radius * p, p

        return f

    ex, ey, ez = np.eye(3)
    node_xyz = radius * np.array([ex, -ex, ey, -ey, ez, -ez])
    node_id = {tuple(np.round(p / radius).astype(int)): i for i, p in enumerate(node_xyz)}
    quarter = np.pi / 2 * np.arange(5)
    curves = []
    for a, b in ((ex, ey), (ey, ez), (ez, ex)):
        ends = [node_id[tuple(np.round(np.cos(t) * a + np.sin(t) * b).astype(int))] for t in quarter]
        curves.append((circle(a, b), radius, quarter, ends))
    return _sample_network(node_xyz, node_xyz / radius, curves, spacing, seed)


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
