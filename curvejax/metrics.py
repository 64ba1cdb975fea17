"""Error measures (paper Sections 4.3, 4.4): distances to analytic surfaces and between meshes,
Table 1's summaries, and the per-vertex maps of Figure 5 (mean curvature, normal deviation).

Figure 5's fourth measure, isophotes, is a picture rather than a number: ``viz.isophotes``.

For networks with a reference mesh in another frame (the lilium: ``lilium.off`` is a rigid
motion away from ``lilium.net``), :func:`rigid_align` brings the network onto the reference
first (ICP), and :func:`percent_distance` measures in % of the reference's bounding-box
diagonal, the unit of the real-shape table.
"""

from __future__ import annotations

import igl
import numpy as np
from scipy.spatial.transform import Rotation

from .align import kabsch
from .geometry import vertex_normals  # noqa: F401  (also metrics.vertex_normals, as before)
from .curvature import cotan_mean_curvature_vectors
from .errors import OptionError
from .operators import LaplacianPattern


def sphere_distance(V: np.ndarray, radius: float = 1.0, center=(0.0, 0.0, 0.0)) -> np.ndarray:
    """``d (n,)``: distance of each point ``V (n,3)`` to the sphere."""
    return np.abs(np.linalg.norm(np.asarray(V) - center, axis=1) - radius)


def torus_distance(V: np.ndarray, R: float = 4.0, r: float = 2.0) -> np.ndarray:
    """``d (n,)``: distance of each point ``V (n,3)`` to the torus of radii ``R > r`` about z."""
    V = np.asarray(V)
    rho = np.hypot(V[:, 0], V[:, 1])
    return np.abs(np.hypot(rho - R, V[:, 2]) - r)


def summary(d: np.ndarray) -> dict:
    """Table 1's columns for distances ``d (n,)``: min, max, mean and RMS."""
    d = np.asarray(d)
    return dict(min=float(d.min()), max=float(d.max()), mean=float(d.mean()),
                rms=float(np.sqrt(np.mean(d**2))))


def point_mesh_distance(P: np.ndarray, V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``d (k,)``: exact distance from each point ``P (k,3)`` to the triangle mesh ``V, F``.

    libigl's AABB tree, faster than an exact k-d tree search of our own (the figures:
    ``benchmarks/results/design_measurements.md``), which is why libigl is a run-time dependency.
    """
    sq = igl.point_mesh_squared_distance(np.asarray(P, float), np.asarray(V, float),
                                         np.asarray(F, np.int64))[0]
    return np.sqrt(sq)


def hausdorff(V1: np.ndarray, F1: np.ndarray, V2: np.ndarray, F2: np.ndarray) -> float:
    """Symmetric Hausdorff distance between two meshes, vertex-to-triangle both ways:
    ``max(max_i d(V1_i, mesh2), max_j d(V2_j, mesh1))`` (exact point-to-triangle distances; the
    vertices sample each surface)."""
    return float(max(point_mesh_distance(V1, V2, F2).max(), point_mesh_distance(V2, V1, F1).max()))


def mean_curvature(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``H (n,)``: the mean curvature (mean of the principal curvatures, 1 on a unit sphere whose
    faces turn outwards) of the mesh ``V (n,3), F (m,3)`` from its own positions: half the
    length of the cotan mean curvature vector ``-Delta v`` (``curvature.py``), signed positive
    where it points along the vertex normal. NaN on boundary vertices, where the cotangent
    Laplacian is one-sided and no curvature."""
    V, F = np.asarray(V, float), np.asarray(F, np.int64)
    hvec = np.asarray(cotan_mean_curvature_vectors(V, F))
    sign = np.where(np.einsum("ij,ij->i", hvec, vertex_normals(V, F)) < 0, -1.0, 1.0)
    H = 0.5 * sign * np.linalg.norm(hvec, axis=1)
    H[LaplacianPattern.of(F, len(V)).open_boundary()] = np.nan
    return H


def normal_angle(N: np.ndarray, V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``a (n,)``: angle in degrees between the given normals ``N (n,3)`` (e.g. the propagated
    ``N*``) and the vertex normals of the mesh ``V (n,3), F (m,3)`` (Figure 5, bottom row)."""
    N = np.asarray(N, float)
    N = N / np.linalg.norm(N, axis=1, keepdims=True)
    cos = np.einsum("ij,ij->i", N, vertex_normals(V, F))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def adjacent_face_angles(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``a (e,)``: for each of the ``e`` edges that exactly two faces of the mesh ``V (n,3),
    F (m,3)`` share, the angle in degrees between their normals (0 where the surface is flat
    across it). Its median is the bending that shading shows as facets; rim edges (one face)
    and non-manifold ones are left out. Ordered by the edge's sorted vertex pair."""
    V, F = np.asarray(V, float), np.asarray(F, np.int64)
    edges = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    code = edges[:, 0] * len(V) + edges[:, 1]
    order = np.argsort(code, kind="stable")
    _, start, count = np.unique(code[order], return_index=True, return_counts=True)
    first = start[count == 2]
    face = order % len(F)
    f, g = face[first], face[first + 1]
    N = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    # atan2 of sine and cosine: arccos loses the small angles of a smooth surface
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(N[f], N[g]), axis=1),
                                 np.einsum("ij,ij->i", N[f], N[g])))


def projected_face_angles(V: np.ndarray, F: np.ndarray, V_truth: np.ndarray,
                          F_truth: np.ndarray) -> np.ndarray:
    """``t (e,)``: :func:`adjacent_face_angles` of the triangles ``F (m,3)`` with each vertex of
    ``V (n,3)`` moved to its nearest point on the truth mesh ``V_truth, F_truth``: how much the
    true surface bends across each edge at this tessellation, to set a result's angles against
    (a surface with fewer facets than this is smoother than the shape)."""
    nearest = igl.point_mesh_squared_distance(np.asarray(V, float), np.asarray(V_truth, float),
                                              np.asarray(F_truth, np.int64))[2]
    return adjacent_face_angles(nearest, F)


def percent_distance(P: np.ndarray, V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``d (k,)``: distance from each point ``P (k,3)`` to the mesh ``V, F`` in percent of the
    bounding-box diagonal of the mesh's vertices that its faces use."""
    used = V[np.unique(np.asarray(F, np.int64))]
    return 100.0 * point_mesh_distance(P, V, F) / np.linalg.norm(used.max(0) - used.min(0))


#: Point-to-point ICP steps before the point-to-plane ones (:func:`rigid_align`).
_POINT_STEPS = 5


def rigid_align(P: np.ndarray, V: np.ndarray, F: np.ndarray, steps: int = 100, tol: float = 1e-13):
    """``(R (3,3), t (3,), d (k,))``: the rigid motion ``x -> R x + t`` that brings the points
    ``P (k,3)`` (a network's) onto the mesh ``V (n,3), F (m,3)`` (its reference), and the
    distances ``d`` of the moved points to the mesh.

    ICP against the mesh's closest points (libigl's AABB tree): a few point-to-point steps
    (Besl and McKay 1992; each the least-squares rotation of the matched pairs, SciPy's
    ``Rotation.align_vectors``), robust from afar, then point-to-plane Gauss-Newton steps (Chen and Medioni 1992: the distance along the
    closest face's normal, linearised in the rotation), which converge where point-to-point
    ICP slides slowly along the surface, until the motion changes by less than ``tol`` (in
    units of the points' size). It starts from the translation of the centroids and from the
    four proper rotations that map the principal axes of ``P`` to those of the mesh's vertices
    (the axes' signs are what principal axes do not tell), and keeps the best.
    """
    P, V, F = np.asarray(P, float), np.asarray(V, float), np.asarray(F, np.int64)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) < 3:
        raise OptionError(f"rigid_align needs at least three points (k,3); got {P.shape}")
    used = V[np.unique(F)]
    cp, cv = P.mean(0), used.mean(0)
    size = np.sqrt(np.mean(np.sum((P - cp) ** 2, 1)))
    face_n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    face_n /= np.maximum(np.linalg.norm(face_n, axis=1, keepdims=True), 1e-300)
    starts = [np.eye(3)]
    ep = np.linalg.eigh(np.cov((P - cp).T))[1]
    ev = np.linalg.eigh(np.cov((used - cv).T))[1]
    for signs in ((1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1)):
        R = ev @ np.diag(signs) @ ep.T
        starts.append(R if np.linalg.det(R) > 0 else ev @ np.diag(signs) @ np.diag([1, 1, -1]) @ ep.T)
    best = None
    for R in starts:
        t = cv - R @ cp
        for step in range(steps):
            X = P @ R.T + t
            sq, face, C = igl.point_mesh_squared_distance(X, V, F)
            if step < _POINT_STEPS:
                R, t = kabsch(P, C)
                continue
            n = face_n[face]
            # (X + w x (X - c) + u - C) . n = 0 in the small rotation w and shift u
            c = X.mean(0)
            A = np.hstack([np.cross(X - c, n), n])
            x = np.linalg.lstsq(A, np.einsum("ij,ij->i", C - X, n), rcond=None)[0]
            dR = Rotation.from_rotvec(x[:3]).as_matrix()
            R, t = dR @ R, dR @ (t - c) + c + x[3:]
            if np.linalg.norm(x[:3]) * size + np.linalg.norm(x[3:]) < tol * size:
                break
        d = point_mesh_distance(P @ R.T + t, V, F)
        if best is None or np.mean(d**2) < np.mean(best[2] ** 2):
            best = (R, t, d)
    return best
