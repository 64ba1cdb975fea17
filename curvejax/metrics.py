"""Error measures (paper Sections 4.3, 4.4): distances to analytic surfaces and between meshes,
Table 1's summaries, and the per-vertex maps of Figure 5 (mean curvature, normal deviation).

Figure 5's fourth measure, isophotes, is a picture rather than a number: ``viz.isophotes``.
"""

from __future__ import annotations

import igl
import numpy as np

from .curvature import cotan_mean_curvature_vectors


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

    libigl's AABB tree: measured 9x faster than an exact k-d tree search of our own on 10k-vertex
    spheres (0.045 s against 0.39 s), which is why libigl is a run-time dependency.
    """
    sq = igl.point_mesh_squared_distance(np.asarray(P, float), np.asarray(V, float),
                                         np.asarray(F, np.int64))[0]
    return np.sqrt(sq)


def hausdorff(V1: np.ndarray, F1: np.ndarray, V2: np.ndarray, F2: np.ndarray) -> float:
    """Symmetric Hausdorff distance between two meshes, vertex-to-triangle both ways:
    ``max(max_i d(V1_i, mesh2), max_j d(V2_j, mesh1))`` (exact point-to-triangle distances; the
    vertices sample each surface)."""
    return float(max(point_mesh_distance(V1, V2, F2).max(), point_mesh_distance(V2, V1, F1).max()))


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``N (n,3)``: unit vertex normals of the mesh ``V (n,3), F (m,3)``, the area-weighted
    mean of the face normals around each vertex (libigl; the normals ``viz.isophotes`` uses)."""
    return np.asarray(igl.per_vertex_normals(np.asarray(V, float), np.asarray(F, np.int64),
                                             igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_AREA))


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
    border = np.asarray(igl.is_border_vertex(F), bool)
    H[: len(border)][border] = np.nan
    return H


def normal_angle(N: np.ndarray, V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``a (n,)``: angle in degrees between the given normals ``N (n,3)`` (e.g. the propagated
    ``N*``) and the vertex normals of the mesh ``V (n,3), F (m,3)`` (Figure 5, bottom row)."""
    N = np.asarray(N, float)
    N = N / np.linalg.norm(N, axis=1, keepdims=True)
    cos = np.einsum("ij,ij->i", N, vertex_normals(V, F))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
