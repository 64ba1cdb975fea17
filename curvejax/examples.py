"""Analytic curve networks with exact normals (paper Section 4), and analytic meshes.

The curves are sampled *irregularly* (log-normal gaps around the nominal spacing), so that the
resampling stage has real work to do, with a median sample spacing equal to ``spacing``: then
``surface(net)`` with no spacing of its own reproduces the example's intended mesh sizes.

Networks: :func:`sphere`, :func:`ellipsoid`, :func:`torus`; their perturbations
:func:`perturb_normals` and :func:`add_noise`. Networks cut from meshes by planes, with the mesh
as their truth: :func:`section_network`, and the real shapes of the README's table,
:func:`real_shape` (:data:`REAL_SHAPES`); the meshes of pymeshlab's samples that they and the
density study are cut from, :func:`sample_mesh` (:data:`SAMPLE_SHAPES`). Meshes (for
:func:`curvejax.surface_mesh` and the curvature estimators): :func:`tube` (Figure 1) and
:func:`irregular_ellipsoid` (Figure 3), with the ellipsoid's exact :func:`ellipsoid_normals` and
:func:`ellipsoid_mean_curvature`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.spatial import ConvexHull

from .errors import OptionError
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


def tilted_ellipsoid(axes=(1.5, 1.0, 0.75), degrees=(20.0, 35.0, 10.0), subdivisions: int = 6,
                     every: int = 3) -> tuple[CurveNetwork, "MeshTruth"]:
    """The ellipsoid with semi-axes ``axes`` cut by three orthogonal planes through its centre,
    turned from its principal planes by the Euler angles ``degrees`` (``xyz``): sections that
    are not lines of curvature, unlike :func:`ellipsoid`'s. ``(network, truth)``: the sections
    of an icosphere of ``subdivisions`` midpoint subdivisions projected on the unit sphere and
    scaled by ``axes`` (:func:`section_network`, a sample every ``every`` crossed edges), with
    the ellipsoid's exact normals (:func:`ellipsoid_normals`); the truth is that mesh."""
    import igl
    from scipy.spatial.transform import Rotation

    t = (1 + 5**0.5) / 2
    V = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    F = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                  [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                  [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                  [8, 6, 7], [9, 8, 1]])
    V, F = igl.upsample(V, F, subdivisions)
    V = V / np.linalg.norm(V, axis=1, keepdims=True) * np.asarray(axes, float)
    R = Rotation.from_euler("xyz", degrees, degrees=True).as_matrix()
    planes = np.array([np.r_[R[:, k], 0.0] for k in range(3)])
    return section_network(V, F, planes, ellipsoid_normals(V, axes), every=every,
                           name="tilted ellipsoid")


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


# -- networks cut from meshes ------------------------------------------------------------------


@dataclass(frozen=True)
class MeshTruth:
    """The surface a sectioned network was cut from, to measure results against.

    ``vertices (n,3)``, ``faces (m,3)`` (counter-clockwise seen from outside), ``normals (n,3)``
    the unit vertex normals the network's normals were interpolated from; ``name``; ``left_out``
    says, one line each, which section loops or groups of curves were left out of the network,
    where and why. ``diagonal`` is the bounding-box diagonal, the unit of the real-shape tables.
    """

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    name: str = ""
    left_out: tuple[str, ...] = ()

    @property
    def diagonal(self) -> float:
        V = self.vertices[np.unique(self.faces)]
        return float(np.linalg.norm(V.max(0) - V.min(0)))


#: The most the normal may turn between two samples of a section (radians), beyond which
#: :func:`section_network` keeps a crossing it would skip.
MAX_SAMPLE_TURN = np.deg2rad(30.0)


def axis_planes(x=(), y=(), z=()) -> np.ndarray:
    """``(k,4)`` planes ``a x + b y + c z = d`` (rows ``[a, b, c, d]``): ``x = x_i``, then
    ``y = y_i``, then ``z = z_i``."""
    rows = [np.r_[np.eye(3)[axis], v] for axis, vs in enumerate((x, y, z)) for v in vs]
    return np.array(rows, float).reshape(-1, 4)


def even_planes(V: np.ndarray, k: int, offset: float = 0.0) -> np.ndarray:
    """``(3k,4)`` planes (:func:`axis_planes`' rows): ``k`` per axis at the fractions
    ``(i + 1/2) / k + offset`` of the bounding box of ``V (n,3)``, the section planes of a
    study of section density (``experiments/density.py``)."""
    at = (np.arange(k) + 0.5) / k + offset
    return _box_planes(V, {a: at for a in "xyz"})


def _box_planes(V: np.ndarray, fractions: dict) -> np.ndarray:
    """:func:`axis_planes` at ``fractions[a]`` (a sequence per axis ``a`` of ``"xyz"``) of the
    bounding box of ``V (n,3)`` along each axis."""
    lo, hi = V.min(0), V.max(0)
    return axis_planes(**{a: [lo[i] + f * (hi[i] - lo[i]) for f in fractions[a]]
                          for i, a in enumerate("xyz")})


def section_network(V: np.ndarray, F: np.ndarray, planes, normals: np.ndarray | None = None,
                    every: int = 3, name: str = "") -> tuple[CurveNetwork, MeshTruth]:
    """Cut the triangle mesh ``V (n,3), F (m,3)`` by ``planes (k,4)`` (rows ``[a, b, c, d]``,
    the plane ``a x + b y + c z = d``) into a curve network: ``(network, truth)``.

    - Every connected piece of a plane's section is a curve: a closed loop, or on an open mesh
      a polyline from the mesh's boundary to its boundary. Its samples are the points where it
      crosses the mesh's edges, of which every ``every``-th is kept (irregular spacing, as the
      mesh's edges are), and any other where the normal has turned by more than
      :data:`MAX_SAMPLE_TURN` since the last sample (creases), each with the mesh's vertex
      normals (``normals``, default the area-weighted ones) interpolated linearly along that
      edge.
    - Where two sections cross (inside one triangle: the point of the first section's segment
      where the second plane's linear function vanishes) is a node, computed once and shared by
      both curves, with the normal interpolated barycentrically in that triangle.
    - An open mesh's boundary loops become boundary curves (``Curve.boundary``), sampled at
      every ``every``-th boundary vertex, with a node where a section meets them.
    - A loop that meets no other curve would be a patch of its own, cut off from the rest: it
      is left out, and ``truth.left_out`` says so. So are the groups of curves that meet one
      another but not the largest group (by sample count): each would be surfaced as a closed
      surface of its own (a small feature, an ear, cut by two planes that miss the rest).

    Curves that meet at a very small angle, or nodes that nearly coincide, are the caller's
    choice of planes; the network's own checks report them.
    """
    V, F = np.asarray(V, float), np.asarray(F, np.int64)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3 or not len(F):
        raise OptionError(f"the mesh must be V (n,3) and F (m,3), m > 0; got {V.shape} and {F.shape}")
    if F.min() < 0 or F.max() >= len(V):
        raise OptionError(f"F refers to vertices outside 0..{len(V) - 1}")
    planes = np.asarray(planes, float).reshape(-1, 4)
    if not len(planes) or not np.isfinite(planes).all() or (np.linalg.norm(planes[:, :3], axis=1) == 0).any():
        raise OptionError("planes must be rows [a, b, c, d] with a finite, non-zero normal (a, b, c)")
    if int(every) != every or every < 1:
        raise OptionError(f"every must be a positive integer; got {every}")
    if normals is None:
        import igl

        normals = igl.per_vertex_normals(V, F, igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_AREA)
    N = np.asarray(normals, float)
    N = N / np.linalg.norm(N, axis=1, keepdims=True)
    # so that the sampling does not depend on the order a mesh lists its faces in
    F = _canonical_faces(F)
    mesh = _EdgeMesh(F, len(V))
    diag = float(np.linalg.norm(np.ptp(V[np.unique(F)], axis=0)))
    # Signed distances, with zeros moved off the plane: a vertex on a plane would make the
    # section pass through it, three edges crossing at one point.
    S = (V @ planes[:, :3].T - planes[:, 3]) / np.linalg.norm(planes[:, :3], axis=1)
    S[np.abs(S) < 1e-9 * diag] = 1e-9 * diag

    pts = _Points()
    # The sections of each plane as lists of pieces; a piece is a list of (face, edge in, edge out).
    pieces = [(j, piece) for j in range(len(planes)) for piece in _trace_plane(mesh, S[:, j])]
    # Nodes: per face, the planes crossing it, and where each pair's segments cross.
    crossing = {}
    for j, piece in pieces:
        for f, _, _ in piece:
            crossing.setdefault(f, []).append(j)
    nodes_on = {}  # (face, plane) -> [(parameter along the plane's segment, point id)]
    for f, js in crossing.items():
        for a in range(len(js)):
            for b in range(a + 1, len(js)):
                j, k = js[a], js[b]
                if j == k:
                    continue
                ends = _segment_ends(mesh, V, S[:, j], f)
                sk = [_lerp_value(mesh, S[:, k], S[:, j], e) for e in mesh.crossed(f, S[:, j])]
                if sk[0] * sk[1] >= 0:
                    continue
                t = sk[0] / (sk[0] - sk[1])
                X = ends[0] + t * (ends[1] - ends[0])
                w = _barycentric(V[F[f]], X)
                pid = pts.add(X, w @ N[F[f]])
                # the same point's parameter along plane k's segment, for the order there
                ends_k = _segment_ends(mesh, V, S[:, k], f)
                d = ends_k[1] - ends_k[0]
                tk = float((X - ends_k[0]) @ d / (d @ d))
                nodes_on.setdefault((f, j), []).append((t, pid))
                nodes_on.setdefault((f, k), []).append((tk, pid))

    edge_point = {}  # (edge, plane) -> point id of a boundary edge's crossing (shared with its loop)

    def crossing_point(e, j):
        a, b = mesh.edges[e]
        t = S[a, j] / (S[a, j] - S[b, j])
        n = (1 - t) * N[a] + t * N[b]
        return (1 - t) * V[a] + t * V[b], n / np.linalg.norm(n)

    curves, left_out = [], []
    boundary_nodes = {}  # boundary edge -> [(parameter from its first vertex, point id)]
    for j, piece in pieces:
        closed = mesh.n_faces_of(piece[0][1]) == 2 and piece[0][1] == piece[-1][2]
        items = []  # ("e", edge) edge crossings and ("n", point id) nodes, in order
        for i, (f, e_in, e_out) in enumerate(piece):
            if i == 0:
                items.append(("e", e_in))
            inside = sorted(nodes_on.get((f, j), []))
            # the plane's segment in f runs from its crossed edge e_in to e_out
            if mesh.crossed(f, S[:, j])[0] != e_in:
                inside = [(1 - t, p) for t, p in inside][::-1]
            items += [("n", p) for _, p in inside]
            items.append(("e", e_out))
        ids, has_node = [], False
        count = 0
        for i, (kind, x) in enumerate(items):
            end = not closed and i in (0, len(items) - 1)
            if kind == "n":
                ids.append(x)
                has_node = True
            elif end:
                if (x, j) not in edge_point:
                    edge_point[(x, j)] = pts.add(*crossing_point(x, j))
                    a, b = mesh.edges[x]
                    boundary_nodes.setdefault(x, []).append((S[a, j] / (S[a, j] - S[b, j]), edge_point[(x, j)]))
                ids.append(edge_point[(x, j)])
                has_node = True
            elif not (closed and i == len(items) - 1):
                p, n = crossing_point(x, j)
                # every every-th crossing, and any at which the normal has turned by more than
                # MAX_SAMPLE_TURN since the last sample: across a crease the normals would
                # otherwise flip from one sample to the next
                if count % every == 0 or (ids and n @ pts.N[ids[-1]] < np.cos(MAX_SAMPLE_TURN)):
                    ids.append(pts.add(p, n))
                count += 1
        if closed:
            if not has_node:
                at = V[F[[f for f, _, _ in piece]]].mean((0, 1))
                left_out.append(f"a section loop of plane {j} ({_plane_text(planes[j])}) through "
                                f"{len(piece)} triangles around ({at[0]:.3g}, {at[1]:.3g}, {at[2]:.3g}) "
                                "meets no other curve")
                continue
            ids.append(ids[0])
        curves.append(Curve(np.array(ids)))

    for loop in mesh.boundary_loops():
        ids, met = [], False
        for i in range(len(loop)):
            a, b = loop[i], loop[(i + 1) % len(loop)]
            if i % every == 0:
                ids.append(pts.add(V[a], N[a]))
            e = mesh.edge_id(a, b)
            along = sorted((t if mesh.edges[e][0] == a else 1 - t, p) for t, p in boundary_nodes.get(e, []))
            ids += [p for _, p in along]
            met |= bool(along)
        if not met:
            left_out.append(f"a boundary loop of {len(loop)} mesh vertices meets no section")
            continue
        curves.append(Curve(np.array(ids + ids[:1]), boundary=True))

    if not curves:
        raise OptionError("no two sections cross on the mesh: every loop was left out; add planes "
                          "that cross the others on the surface")
    curves, apart = _largest_group(curves, pts.arrays()[0])
    left_out += apart
    P, Nn = pts.arrays()
    node = np.zeros(len(P), bool)
    for c in curves:
        idx, k = np.unique(c.indices[:-1] if c.closed else c.indices, return_counts=True)
        node[idx[k > 1]] = True
    is_node = node | np.isin(np.arange(len(P)), list(edge_point.values()))
    seen = np.zeros(len(P), np.int64)
    for c in curves:
        seen[np.unique(c.indices)] += 1
    is_node |= seen > 1
    curves = [Curve(_thin(c.indices, is_node, P, 1e-7 * diag), c.boundary) for c in curves]
    used = np.unique(np.concatenate([c.indices for c in curves]))
    remap = np.full(len(P), -1)
    remap[used] = np.arange(len(used))
    net = CurveNetwork(P[used], Nn[used], [Curve(remap[c.indices], c.boundary) for c in curves])
    return net, MeshTruth(V, F, N, name, tuple(left_out))


def _canonical_faces(F: np.ndarray) -> np.ndarray:
    """The faces ``F (m,3)`` in a canonical order: each turned to start at its smallest vertex
    (its orientation kept), then sorted."""
    F = np.asarray(F, np.int64)
    F = np.take_along_axis(F, (np.argmin(F, 1)[:, None] + np.arange(3)) % 3, 1)
    return F[np.lexsort(F.T[::-1])]


def _largest_group(curves: list[Curve], P: np.ndarray) -> tuple[list[Curve], list[str]]:
    """The curves connected (through shared points of ``P (k,3)``) to the largest group, and a
    line for each other group, which is left out."""
    n_points = len(P)
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    rows = np.concatenate([np.full(len(c.indices), i) for i, c in enumerate(curves)])
    cols = np.concatenate([c.indices for c in curves])
    incidence = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(curves), n_points))
    _, label = connected_components(incidence @ incidence.T, directed=False)
    size = np.bincount(label, weights=[len(c.indices) for c in curves])
    main = int(np.argmax(size))
    notes = []
    for g in range(len(size)):
        if g != main:
            at = np.concatenate([P[c.indices] for c, k in zip(curves, label) if k == g]).mean(0)
            notes.append(f"a group of {int(np.sum(label == g))} curves ({int(size[g])} samples) around "
                         f"({at[0]:.3g}, {at[1]:.3g}, {at[2]:.3g}) meets no curve of the largest group")
    return [c for c, g in zip(curves, label) if g == main], notes


def _thin(ids: np.ndarray, is_node: np.ndarray, P: np.ndarray, tol: float) -> np.ndarray:
    """``ids`` without the samples (not nodes) within ``tol`` of a neighbour kept along the
    curve: a section passing next to a mesh vertex crosses its edges almost at one point."""
    closed = len(ids) > 1 and ids[0] == ids[-1]
    body = ids[:-1] if closed else ids
    keep: list[int] = []
    for i in map(int, body):
        if keep and np.linalg.norm(P[i] - P[keep[-1]]) <= tol:
            if is_node[i] and not is_node[keep[-1]]:
                keep[-1] = i
            elif not is_node[i]:
                continue
            else:
                keep.append(i)  # two nodes: the network's own checks will name them
        else:
            keep.append(i)
    if closed:
        while len(keep) > 1 and not is_node[keep[-1]] and np.linalg.norm(P[keep[-1]] - P[keep[0]]) <= tol:
            keep.pop()
        keep.append(keep[0])
    return np.array(keep)


class _Points:
    """A growing table of points and normals."""

    def __init__(self):
        self.P, self.N = [], []

    def add(self, p, n) -> int:
        self.P.append(np.asarray(p, float))
        self.N.append(np.asarray(n, float) / np.linalg.norm(n))
        return len(self.P) - 1

    def arrays(self):
        return np.array(self.P).reshape(-1, 3), np.array(self.N).reshape(-1, 3)


class _EdgeMesh:
    """Edges of a triangle mesh: ``edges (e,2)``, ``face_edges (m,3)`` (edge ``i`` of a face
    joins its corners ``i`` and ``i+1``) and the one or two faces of each edge."""

    def __init__(self, F, n):
        self.F = F
        he = np.stack([F, np.roll(F, -1, axis=1)], -1).reshape(-1, 2)
        key = np.sort(he, 1)
        self.edges, inverse, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        self.face_edges = inverse.reshape(-1, 3)
        if (count > 2).any():
            a, b = self.edges[np.argmax(count)]
            raise OptionError(f"the mesh is not a manifold: its edge between vertices {a} and {b} has "
                              f"{count.max()} faces; section a manifold mesh")
        self.faces_of = np.full((len(self.edges), 2), -1)
        order = np.argsort(inverse, kind="stable")
        first = np.r_[True, inverse[order][1:] != inverse[order][:-1]]
        self.faces_of[inverse[order][first], 0] = order[first] // 3
        self.faces_of[inverse[order][~first], 1] = order[~first] // 3
        self.n = n
        self._he = {(int(a), int(b)): i // 3 for i, (a, b) in enumerate(he)}
        self._key = {(int(a), int(b)): i for i, (a, b) in enumerate(self.edges)}

    def n_faces_of(self, e) -> int:
        return int((self.faces_of[e] >= 0).sum())

    def edge_id(self, a, b) -> int:
        return self._key[(min(a, b), max(a, b))]

    def crossed(self, f, s) -> list[int]:
        """The two edges of face ``f`` that the plane with vertex values ``s`` crosses."""
        return [int(e) for e in self.face_edges[f] if s[self.edges[e][0]] * s[self.edges[e][1]] < 0]

    def boundary_loops(self) -> list[list[int]]:
        """The boundary loops as vertex lists, in the faces' orientation."""
        nxt = {}
        for (a, b), f in self._he.items():
            if (b, a) not in self._he:
                nxt[a] = b
        loops, seen = [], set()
        for a in sorted(nxt):
            if a in seen:
                continue
            loop = [a]
            seen.add(a)
            v = nxt[a]
            while v != a:
                loop.append(v)
                seen.add(v)
                v = nxt[v]
            loops.append(loop)
        return loops


def _trace_plane(mesh: _EdgeMesh, s: np.ndarray) -> list[list[tuple[int, int, int]]]:
    """The pieces of the zero set of the vertex function ``s`` over the mesh, each a list of
    ``(face, edge in, edge out)``: open pieces from boundary edge to boundary edge first, then
    closed loops."""
    E = mesh.edges
    crossed_edges = np.flatnonzero(s[E[:, 0]] * s[E[:, 1]] < 0)
    done = set()
    pieces = []

    def walk(e, f):
        piece = []
        start = e
        while True:
            a, b = mesh.crossed(f, s)
            out = b if a == e else a
            piece.append((int(f), int(e), int(out)))
            done.add(e)
            done.add(out)
            g = [x for x in mesh.faces_of[out] if x >= 0 and x != f]
            if not g or out == start:
                return piece
            e, f = out, g[0]

    boundary = [e for e in crossed_edges if mesh.n_faces_of(e) == 1]
    for e in boundary:
        if e not in done:
            pieces.append(walk(e, mesh.faces_of[e][0]))
    for e in crossed_edges:
        if e not in done:
            pieces.append(walk(e, mesh.faces_of[e][0]))
    return pieces


def _segment_ends(mesh, V, s, f):
    """The two ends ``(2,3)`` of the plane's segment in face ``f`` (on its crossed edges, in the
    order of :meth:`_EdgeMesh.crossed`)."""
    out = []
    for e in mesh.crossed(f, s):
        a, b = mesh.edges[e]
        t = s[a] / (s[a] - s[b])
        out.append((1 - t) * V[a] + t * V[b])
    return np.array(out)


def _lerp_value(mesh, value, s, e):
    """``value`` interpolated linearly along edge ``e`` at the zero of ``s``."""
    a, b = mesh.edges[e]
    t = s[a] / (s[a] - s[b])
    return (1 - t) * value[a] + t * value[b]


def _barycentric(T: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Barycentric coordinates ``(3,)`` of the point ``X`` in the triangle ``T (3,3)``."""
    A = np.stack([T[1] - T[0], T[2] - T[0]], 1)
    uv = np.linalg.lstsq(A, X - T[0], rcond=None)[0]
    return np.array([1 - uv.sum(), uv[0], uv[1]])


def _plane_text(p) -> str:
    a, b, c, d = p
    if np.count_nonzero(p[:3]) == 1:
        axis = int(np.flatnonzero(p[:3])[0])
        return f"{'xyz'[axis]} = {d / p[axis]:.4g}"
    return f"{a:.3g} x + {b:.3g} y + {c:.3g} z = {d:.4g}"


# -- real shapes -------------------------------------------------------------------------------

#: The real-shape networks of ``experiments/realshapes.py``, each with its truth
#: (:func:`real_shape`): two given with the project's data, three cut here from pymeshlab's
#: sample meshes (a closed genus-0 one, a genus-1 one, an open one).
REAL_SHAPES = ("spot", "lilium", "bunny", "bunny-bored", "cow-front")

#: The section planes of the shapes cut here, as fractions of the truth's bounding box per axis.
_SECTIONS = {
    "bunny": dict(x=(0.17, 0.38, 0.61, 0.83), y=(0.13, 0.37, 0.55, 0.71), z=(0.21, 0.43, 0.64, 0.85)),
    "bunny-bored": dict(x=(0.17, 0.42, 0.53, 0.83), y=(0.13, 0.31, 0.40, 0.71), z=(0.3, 0.43, 0.56, 0.85)),
    "cow-front": dict(x=(0.23, 0.5, 0.77), y=(0.2, 0.45, 0.7), z=(0.15, 0.4, 0.65, 0.9)),
}


def real_shape(name: str, data=None) -> tuple[CurveNetwork, MeshTruth]:
    """A network from a real shape and the mesh it came from: ``(network, truth)``.

    - ``"spot"``: ``data/spot/spot.net``, cut from Keenan Crane's cow; the truth is
      ``spot.obj`` Loop-subdivided twice (``data/spot/README.md``).
    - ``"lilium"``: ``data/lilium/lilium.net``, an open petal; the truth is ``lilium.off``
      moved into the network's frame by :func:`curvejax.metrics.rigid_align` (ICP).
    - ``"bunny"``: the Stanford bunny of pymeshlab's sample meshes (closed, genus 0).
    - ``"bunny-bored"``: the same with a cylinder of radius 0.07 bored through its body from
      front to back (pymeshlab's boolean difference), remeshed and Taubin-smoothed so that
      the bore's rim is rounded: genus 1.
    - ``"cow-front"``: pymeshlab's sample cow, Loop-subdivided once, its front (``z > 0.3``)
      split off along the plane: an open surface, its boundary a tagged boundary curve.

    The last three are cut by :func:`section_network` with the planes of ``_SECTIONS``
    (fractions of the truth's bounding box), every third edge crossing a sample. ``data``: the
    folder holding ``spot/`` and ``lilium/`` (default ``../shared/data`` beside the
    checkout); the others need pymeshlab (``pip install 'curvejax[poisson]'``).
    """
    if name in ("spot", "lilium"):
        from . import io, metrics

        folder = _data_folder(data) / name
        net = io.read_net(folder / f"{name}.net")
        if name == "spot":
            import igl

            V, F = io.read_mesh(folder / "spot.obj")
            V, F = igl.loop(V, F, 2)[:2]
        else:
            V, F = io.read_mesh(folder / "lilium.off")
            R, t, _ = metrics.rigid_align(net.points, V, F)
            V = (V - t) @ R  # the inverse motion: the reference in the network's frame
        return net, MeshTruth(V, F, _area_normals(V, F), name)
    if name not in _SECTIONS:
        raise OptionError(f"unknown real shape {name!r}; choose one of {', '.join(map(repr, REAL_SHAPES))}")
    V, F = sample_mesh(name)
    return section_network(V, F, _box_planes(V, _SECTIONS[name]), _area_normals(V, F), every=3,
                           name=name)


def real_shapes(names=REAL_SHAPES, data=None) -> dict[str, tuple[CurveNetwork, MeshTruth]]:
    """``{name: (network, truth)}`` for :func:`real_shape` of each name."""
    return {n: real_shape(n, data) for n in names}


def _data_folder(data):
    from pathlib import Path

    folder = Path(data) if data is not None else Path(__file__).resolve().parents[1] / ".." / "shared" / "data"
    if not folder.is_dir():
        raise OptionError(f"the data folder {folder} is missing; pass data= the folder holding spot/ "
                          "and lilium/ (the project's shared/data)")
    return folder


def _area_normals(V, F):
    import igl

    return igl.per_vertex_normals(np.asarray(V, float), np.asarray(F, np.int64),
                                  igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_AREA)


#: The shapes :func:`sample_mesh` makes from pymeshlab's sample meshes: those of
#: :data:`REAL_SHAPES` that come from them, and two closed ones that only
#: ``experiments/density.py`` cuts (a bone, elongated; an airplane, with thin wings).
SAMPLE_SHAPES = ("bunny", "bunny-bored", "cow-front", "bone", "airplane")


def sample_mesh(name: str):
    """The truth mesh ``(V, F)`` of a shape of :data:`SAMPLE_SHAPES`, made from pymeshlab's
    sample meshes."""
    if name not in SAMPLE_SHAPES:
        raise OptionError(f"unknown sample shape {name!r}; choose one of "
                          f"{', '.join(map(repr, SAMPLE_SHAPES))}")
    try:
        import pymeshlab
        from threadpoolctl import threadpool_limits
    except ImportError as e:
        raise OptionError(f"the real shape {name!r} is made from pymeshlab's sample meshes; "
                          "pip install 'curvejax[poisson]'") from e
    import os

    folder = os.path.join(os.path.dirname(pymeshlab.__file__), "tests", "sample_meshes")
    ms = pymeshlab.MeshSet()
    if name in ("bunny", "bunny-bored"):
        ms.load_new_mesh(os.path.join(folder, "bunny.obj"))
        if name == "bunny-bored":
            ms.create_cone(r0=0.07, r1=0.07, h=2.0, subdiv=96)
            ms.compute_matrix_from_rotation(rotaxis="X axis", angle=90)  # along z
            ms.compute_matrix_from_translation(traslmethod="XYZ translation", axisx=0.3, axisy=0.15, axisz=0.3)
            ms.generate_boolean_difference(first_mesh=0, second_mesh=1)
            # the boolean lists its faces in a different order from run to run (threads), and
            # the remeshing below follows that order: put them in a canonical one first
            m = ms.current_mesh()
            V, F = m.vertex_matrix().astype(float), _canonical_faces(m.face_matrix())
            ms = pymeshlab.MeshSet()
            ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F))
            # The bore's rim is a right-angled crease, across which interpolated normals
            # turn by more than 90 degrees between two samples: a remesh to even triangles and
            # Taubin smoothing (no shrinking) round it off, as a machined part's chamfer would.
            # MeshLab's remeshing runs OpenMP threads whose races change its mesh from run to
            # run (44089 or 44100 vertices from the same input, about one run in five): one
            # thread makes it the same every time.
            with threadpool_limits(limits=1, user_api="openmp"):
                ms.meshing_isotropic_explicit_remeshing(targetlen=pymeshlab.PercentageValue(0.5),
                                                        featuredeg=180.0)
                ms.apply_coord_taubin_smoothing(stepsmoothnum=20)
    elif name in ("bone", "airplane"):
        import igl

        ms.load_new_mesh(os.path.join(folder, "bone.ply" if name == "bone" else "airplane.obj"))
        # both files list vertices that no face uses, which the subdivision would keep
        ms.meshing_remove_unreferenced_vertices()
        m = ms.current_mesh()
        # Loop subdivision (the bone's coarser mesh twice) smooths the triangles into a truth
        # that curves between the samples, as spot's
        V, F = igl.loop(m.vertex_matrix().astype(float), m.face_matrix().astype(np.int64),
                        2 if name == "bone" else 1)[:2]
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F))
    else:  # cow-front
        import igl

        ms.load_new_mesh(os.path.join(folder, "cow.obj"))
        m = ms.current_mesh()
        V, F = igl.loop(m.vertex_matrix().astype(float), m.face_matrix().astype(np.int64), 1)[:2]
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F))
        ms.generate_polyline_from_planar_section(planeaxis="Z Axis", planeoffset=0.3,
                                                 splitsurfacewithsection=True)
        # layers: the mesh, the section polyline, then the parts under and over the plane
        over = max(range(2, ms.mesh_number()), key=lambda i: ms.mesh(i).vertex_matrix()[:, 2].mean())
        ms.set_current_mesh(over)
    ms.meshing_remove_unreferenced_vertices()
    m = ms.current_mesh()
    return m.vertex_matrix().astype(float), m.face_matrix().astype(np.int64)
