"""Tessellation of the cycles (paper Section 3.3): one planar Triangle mesh per patch, merged.

Each cycle is projected onto its plane (mean position, mean unit normal of its resampled
points) and triangulated by Shewchuk's Triangle with quality triangles, an area bound from the
spacing ``h``, and no Steiner points on the boundary, so that neighbouring patches share exactly
the curve vertices. When the projection is not a simple counter-clockwise polygon (it folds
over), the cycle is instead embedded injectively on a circle by arc length, and the patch is
listed in ``Tessellation.fallback``.

The merged mesh numbers the ``c`` curve vertices first (the resampled network's order), then the
free vertices patch by patch. Triangles are counter-clockwise seen from the side the normals
point to. Each face keeps the planar coordinates of its corners in its own patch, from which the
paper takes the Laplacian's cotangent weights.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import triangle

from .cycles import Cycles
from .errors import NetworkError, OptionError
from .geometry import tangent_basis
from .resample import MAX_VERTICES, Resampling

#: Triangle's area bound, in units of h^2. With MIN_ANGLE = 30 it makes the mean edge of the
#: interior triangles equal to h (1.003 h on Table 1's sphere, 19610 free vertices; paper 19545).
AREA_FACTOR = 0.65
#: Triangle's minimum angle (degrees) for quality triangles.
MIN_ANGLE = 30
#: Grid (in units of a patch's RMS radius) that Triangle's input is snapped to.
_SNAP = 2.0**20
#: Mean area per free vertex in units of h^2 under the bounds above (measured on the sphere).
_AREA_PER_VERTEX = 0.85


@dataclass(frozen=True)
class Patch:
    """One patch's projection plane: ``origin (3,)`` and the frame ``e1, e2, normal (3,)``."""

    origin: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    normal: np.ndarray
    fallback: bool


@dataclass(frozen=True)
class Tessellation:
    """The mesh topology with its planar parametrisation.

    ``V0 (n,3)``: curve vertices at their resampled positions, free vertices on their patch's
    plane. ``F (m,3)``: faces. ``uv (m,3,2)``: each face's corners in its patch's plane.
    ``face_patch (m,)``: the patch of each face. ``n_constrained``: the curve vertices are
    ``0 .. n_constrained-1``.
    """

    V0: np.ndarray
    F: np.ndarray
    uv: np.ndarray
    face_patch: np.ndarray
    n_constrained: int
    patches: tuple[Patch, ...]

    @property
    def fallback(self) -> tuple[int, ...]:
        """The patches whose projection folded, embedded on a circle instead."""
        return tuple(i for i, p in enumerate(self.patches) if p.fallback)

    @property
    def constrained(self) -> np.ndarray:
        return np.arange(self.n_constrained)

    def flat_patches(self) -> tuple[np.ndarray, np.ndarray]:
        """Every patch laid flat on its projection plane, patches not joined: ``(V (k,3), F (m,3))``.

        The curve vertices are repeated once per patch, so that the planar triangulations can be
        inspected as they are.
        """
        key = self.face_patch[:, None] * len(self.V0) + self.F
        uniq, inverse = np.unique(key.ravel(), return_inverse=True)
        corner = np.zeros((len(uniq), 2))
        corner[inverse] = self.uv.reshape(-1, 2)
        p = uniq // len(self.V0)
        O, E1, E2 = (np.array([getattr(q, a) for q in self.patches])[p] for a in ("origin", "e1", "e2"))
        return O + corner[:, :1] * E1 + corner[:, 1:] * E2, inverse.reshape(-1, 3)


def tessellate(rs: Resampling, cycles: Cycles) -> Tessellation:
    """Triangulate every cycle of ``cycles`` and merge them into one mesh (see module doc)."""
    area = AREA_FACTOR * rs.spacing**2
    c = len(rs.points)
    V = [rs.points]
    F, UV, owner, patches = [], [], [], []
    count = c
    projected = [_project(rs.points[loop], rs.normals[loop]) for loop in cycles.loops]
    # The size guard first: the fold test below costs O(k^2) in the loop length.
    _check_size(sum(abs(_signed_area(uv)) for _, uv in projected), rs.spacing)
    for i, (loop, (patch, uv)) in enumerate(zip(cycles.loops, projected)):
        if patch.fallback or _folds(uv):
            projected[i] = (replace(patch, fallback=True), _circle(rs.points[loop]))
    for pi, (loop, (patch, uv)) in enumerate(zip(cycles.loops, projected)):
        points, local = _triangulate(uv, area, pi)
        inner = points[len(loop) :]
        ids = np.concatenate([loop, np.arange(count, count + len(inner))])
        count += len(inner)
        V.append(patch.origin + inner[:, :1] * patch.e1 + inner[:, 1:] * patch.e2)
        F.append(ids[local])
        UV.append(points[local])
        owner.append(np.full(len(local), pi))
        patches.append(patch)
    return Tessellation(
        np.concatenate(V), np.concatenate(F), np.concatenate(UV), np.concatenate(owner), c,
        tuple(patches),
    )


def _check_size(area: float, h: float):
    n = area / (_AREA_PER_VERTEX * h**2)
    if n > MAX_VERTICES:
        h_ok = h * np.sqrt(n / (MAX_VERTICES / 4))
        raise OptionError(
            f"spacing {h:.4g} would make about {n:.3g} vertices, more than the {MAX_VERTICES:.0e} "
            f"curvejax builds; use a spacing of {h_ok:.3g} or more (about 1e6 vertices)"
        )


def _project(X: np.ndarray, N: np.ndarray) -> tuple[Patch, np.ndarray]:
    """Project the loop ``X (k,3)`` with normals ``N (k,3)`` on its mean plane: ``(patch, uv)``;
    ``patch.fallback`` when its mean normal vanishes (the fold test is the caller's)."""
    origin = X.mean(0)
    mean_n = N.mean(0)
    length = np.linalg.norm(mean_n)
    normal = mean_n / length if length > 1e-9 else np.array([0.0, 0.0, 1.0])
    # The frame follows the loop (towards its first vertex), not the coordinate axes, so that
    # a rigid motion of the input moves the triangulation with it.
    d = X[0] - origin
    d -= (d @ normal) * normal
    if np.linalg.norm(d) > 1e-12 * np.abs(X).max():
        e1 = d / np.linalg.norm(d)
        e2 = np.cross(normal, e1)
    else:
        e1, e2 = (e[0] for e in tangent_basis(normal))
    uv = (X - origin) @ np.stack([e1, e2], 1)
    return Patch(origin, e1, e2, normal, length <= 1e-9), uv


def _circle(X: np.ndarray) -> np.ndarray:
    """The loop ``X (k,3)`` on a circle of its own length, by arc length: injective, convex."""
    step = np.linalg.norm(np.roll(X, -1, axis=0) - X, axis=1)
    length = step.sum()
    phi = 2 * np.pi * np.concatenate([[0.0], np.cumsum(step[:-1])]) / length
    return length / (2 * np.pi) * np.stack([np.cos(phi), np.sin(phi)], 1)


def _triangulate(uv: np.ndarray, area: float, pi: int) -> tuple[np.ndarray, np.ndarray]:
    """Triangle's quality mesh of the polygon ``uv (k,2)``: ``(points (k+j,2), faces (t,3))``,
    the ``k`` polygon vertices first (none added on the boundary).

    Triangle's refinement is not continuous in its input: a rounding-level change of the
    coordinates can change the mesh. So it is given the polygon in units of its RMS radius,
    snapped to a grid of 2^-20 of it, and the area bound to six digits: a rotated, moved or
    scaled network then yields bit-identical input and the same triangulation.
    """
    k = len(uv)
    scale = np.sqrt(np.mean(np.sum(uv**2, 1)))
    unit = np.round(uv / scale * _SNAP) / _SNAP
    seg = np.stack([np.arange(k), (np.arange(k) + 1) % k], 1)
    # p: the polygon's inside only; q: quality; a: area bound; Y: no Steiner points on the
    # boundary, so both patches along a curve share its vertices; Q: quiet. Triangle reads the
    # area bound as digits and '.' only: an exponent ("5e-05") would end it at "5" and silently
    # drop the bound (fine spacings), so it is written positionally, to six significant digits.
    bound = np.format_float_positional(area / scale**2, precision=6, unique=False, fractional=False, trim="-")
    flags = f"pq{MIN_ANGLE}a{bound}YQ"
    tri = triangle.triangulate({"vertices": unit, "segments": seg}, flags)
    if "triangles" not in tri or len(tri["vertices"]) < k or not np.array_equal(tri["vertices"][:k], unit):
        raise NetworkError(f"Triangle could not triangulate patch {pi}; its boundary may overlap itself")
    P, t = tri["vertices"], tri["triangles"]
    a, b = P[t[:, 1]] - P[t[:, 0]], P[t[:, 2]] - P[t[:, 0]]
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    if (cross <= 0).any():
        # Triangle's output is counter-clockwise; anything else is a degenerate patch.
        raise NetworkError(f"patch {pi} triangulated with {int((cross <= 0).sum())} inverted triangle(s)")
    return P * scale, t


def _folds(uv: np.ndarray) -> bool:
    """Whether the projected loop ``uv (k,2)`` is not a simple counter-clockwise polygon."""
    return _signed_area(uv) <= 0 or _self_intersects(uv)


def _signed_area(uv: np.ndarray) -> float:
    x, y = uv[:, 0], uv[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _self_intersects(uv: np.ndarray, block: int = 512) -> bool:
    """Whether two non-adjacent edges of the closed polygon ``uv (k,2)`` cross or overlap."""
    a, b = uv, np.roll(uv, -1, axis=0)
    k = len(uv)
    for s in range(0, k, block):
        i = np.arange(s, min(s + block, k))[:, None]
        j = np.arange(k)[None, :]
        adjacent = (j == i) | (j == (i + 1) % k) | (j == (i - 1) % k)
        p, q, r, t = a[i], b[i], a[j], b[j]
        d1, d2 = _orient(r, t, p), _orient(r, t, q)
        d3, d4 = _orient(p, q, r), _orient(p, q, t)
        crossing = (d1 * d2 < 0) & (d3 * d4 < 0)
        # Collinear edges (straight curves) meet only if they overlap.
        overlap = (d1 == 0) & (d2 == 0) & np.all(
            (np.maximum(p, q) >= np.minimum(r, t)) & (np.maximum(r, t) >= np.minimum(p, q)), axis=-1
        )
        if ((crossing | overlap) & ~adjacent).any():
            return True
    return False


def _orient(a, b, c):
    return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])
