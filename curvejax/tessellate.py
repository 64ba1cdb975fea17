"""Tessellation of the cycles (paper Section 3.3): one planar Triangle mesh per patch, merged.

Each cycle is projected onto its plane (mean position, mean unit normal of its resampled
points) and triangulated by Shewchuk's Triangle with quality triangles, an area bound from the
spacing ``h``, and no Steiner points on the boundary, so that neighbouring patches share exactly
the curve vertices. When the projection is not a simple counter-clockwise polygon (it folds
over), or its mesh squeezes the surface's fold into an edge of no length (:func:`_squeezes`),
the cycle is instead laid flat by developing its boundary (:func:`_developed`: its
turning in the surface's tangent planes, edge lengths kept as far as closing allows), or where
that folds, squeezes or cannot be triangulated, on a circle by arc length; the patch is listed in
``Tessellation.fallback``. A patch that cannot be triangulated any of these ways (its boundary
vertices coincide once laid flat, or Triangle's mesh is not bounded by the polygon), or whose
mesh joins three curve vertices on one straight line in a face (:func:`_check_flat`), raises a
:class:`~curvejax.errors.NetworkError` naming its cycle by nodes and curves.

The merged mesh numbers the ``c`` curve vertices first (the resampled network's order), then the
free vertices patch by patch. Triangles are counter-clockwise seen from the side the normals
point to. Each face keeps the planar coordinates of its corners in its own patch, from which the
paper takes the Laplacian's cotangent weights.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import triangle
from scipy.spatial import cKDTree

from .cycles import Cycles, describe_cycle
from .errors import NetworkError, OptionError, SpacingError
from .geometry import tangent_basis
from .resample import MAX_VERTICES, Resampling, round_up

#: Triangle's area bound, in units of h^2. With MIN_ANGLE = 30 it makes the mean edge of the
#: interior triangles about h (``tests/test_tessellate.py`` checks it on Table 1's sphere, whose
#: vertex count is in Table 1: README, ``paper_figs/table1.md``).
AREA_FACTOR = 0.65
#: Triangle's minimum angle (degrees) for quality triangles.
MIN_ANGLE = 30
#: Grid (in units of a patch's RMS radius) that Triangle's input is snapped to.
_SNAP = 2.0**20
#: Mean area per free vertex in units of h^2 under the bounds above (measured on the sphere).
_AREA_PER_VERTEX = 0.85
#: Peak memory of ``surface()`` per vertex, with a margin (README, "Footprint"): a mesh whose
#: estimate exceeds the machine's memory is refused before it is built (:func:`_check_size`).
BYTES_PER_VERTEX = 8192
#: A face of three curve vertices with an angle under this (radians) is flat, to rounding: its
#: cotangent, 1e6 or more, would swamp the Laplacian (:func:`_check_flat`).
FLAT_ANGLE = 1e-6
#: A layout whose mesh joins two curve vertices that are not neighbours along the loop, in a
#: face with a free vertex, by an edge shorter than this fraction of their distance in space
#: has squeezed the patch (:func:`_squeezes`): it is laid flat as a folded one.
MIN_CHORD_RATIO = 0.005


@dataclass(frozen=True)
class Patch:
    """One patch's projection plane: ``origin (3,)`` and the frame ``e1, e2, normal (3,)``;
    ``fallback``: its projection folded; ``laid``: how it was laid flat, ``"plane"`` (projected),
    ``"developed"`` (:func:`_developed`), ``"circle"`` (:func:`_circle`) or ``"given"`` (by
    :func:`tessellate`'s ``layout``)."""

    origin: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    normal: np.ndarray
    fallback: bool
    laid: str = "plane"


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
        """The patches whose projection folded, laid flat otherwise (``Patch.laid``)."""
        return tuple(i for i, p in enumerate(self.patches) if p.fallback)

    def how_laid(self) -> str:
        """How the :attr:`fallback` patches were laid flat, for messages: "laid flat by developing
        their boundaries instead", with the ones put on a circle named, or "embedded on a circle
        instead" when all were."""
        circle = [i for i in self.fallback if self.patches[i].laid == "circle"]
        if len(circle) == len(self.fallback):
            return "embedded on a circle instead"
        return "laid flat by developing their boundaries instead" + (f" ({circle} on a circle)" if circle else "")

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


def tessellate(rs: Resampling, cycles: Cycles, layout=None) -> Tessellation:
    """Triangulate every cycle of ``cycles`` and merge them into one mesh (see module doc).

    ``layout(i, X (k,3), N (k,3)) -> uv (k,2) | None``, optional, lays cycle ``i`` (its
    resampled points and normals) flat in its own way (``Patch.laid == "given"``), for
    experiments with the planar domain (``experiments/layouts.py``); ``None``, or a ``uv`` that
    is not a simple counter-clockwise polygon, leaves the patch to the rule above.
    """
    area = AREA_FACTOR * rs.spacing**2
    c = len(rs.points)
    V = [rs.points]
    F, UV, owner, patches = [], [], [], []
    count = c
    projected = [_project(rs.points[loop], rs.normals[loop]) for loop in cycles.loops]
    # The size guard first: the fold test below costs O(k^2) in the loop length.
    _check_size(sum(abs(_signed_area(uv)) for _, uv in projected), rs.spacing)
    for pi, (loop, (patch, uv)) in enumerate(zip(cycles.loops, projected)):
        what = f"patch {pi} ({describe_cycle(rs, cycles.halfedges[pi])})"
        name = lambda i, loop=loop: _vertex_name(rs, loop[i])  # noqa: E731
        given = None if layout is None else layout(pi, rs.points[loop], rs.normals[loop])
        if given is not None and not _folds(given):
            patch, uv = replace(patch, fallback=False, laid="given"), np.asarray(given, float)
            points, local = _triangulate(uv, area, what, "given", name)
            projected[pi] = (patch, uv)
        else:
            meshed = None if patch.fallback or _folds(uv) else _triangulate(uv, area, what, "plane", name)
            if meshed is not None and not _squeezes(*meshed, rs.points[loop]):
                points, local = meshed
            else:
                patch, uv, points, local = _laid_flat(rs.points[loop], rs.normals[loop], patch, area, what, name)
                projected[pi] = (patch, uv)
        _check_flat(local, rs.points[loop], what, name, rs.spacing,
                    lambda i, loop=loop: int(rs.node_points[loop[i]]) if loop[i] < rs.n_nodes else None)
        inner = points[len(loop) :]
        ids = np.concatenate([loop, np.arange(count, count + len(inner))])
        count += len(inner)
        V.append(patch.origin + inner[:, :1] * patch.e1 + inner[:, 1:] * patch.e2)
        F.append(ids[local])
        UV.append(points[local])
        owner.append(np.full(len(local), pi))
        patches.append(patch)
    _check_free_vertices(count - c, sum(abs(_signed_area(uv)) for _, uv in projected), rs.spacing)
    return Tessellation(
        np.concatenate(V), np.concatenate(F), np.concatenate(UV), np.concatenate(owner), c,
        tuple(patches),
    )


def _check_size(area: float, h: float):
    n = area / (_AREA_PER_VERTEX * h**2)
    if n > MAX_VERTICES:
        h_ok = least_spacing(area)
        raise SpacingError(
            f"spacing {h:.4g} would make about {n:.3g} vertices, more than the {MAX_VERTICES:.0e} "
            f"curvejax builds; use a spacing of {round_up(h_ok)} or more (about 1e6 vertices)", h_ok)
    memory = machine_memory()
    if memory and n * BYTES_PER_VERTEX > memory:
        # the spacing for half the memory, if a million vertices would not fit either
        h_ok = max(least_spacing(area), float(np.sqrt(area * 2 * BYTES_PER_VERTEX / (_AREA_PER_VERTEX * memory))))
        raise SpacingError(
            f"spacing {h:.4g} would make about {n:.3g} vertices, which would take about "
            f"{n * BYTES_PER_VERTEX / 2**30:.3g} GiB, more than this machine's {memory / 2**30:.3g} GiB; "
            f"use a spacing of {round_up(h_ok)} or more", h_ok)


def machine_memory() -> int | None:
    """The bytes of memory this process may use: the machine's, or its control group's limit
    where that is lower (a container); None where neither can be read."""
    import os

    sizes = []
    try:
        sizes.append(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        pass
    for limit in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            with open(limit) as f:
                sizes.append(int(f.read().strip()))
        except (OSError, ValueError):  # absent, or "max"
            pass
    sizes = [b for b in sizes if b > 0]
    return min(sizes) if sizes else None


def least_spacing(area: float) -> float:
    """The spacing that makes about a million vertices (a quarter of :data:`MAX_VERTICES`) on
    patches of flat ``area`` in all: what a spacing error suggests."""
    return float(np.sqrt(area / (_AREA_PER_VERTEX * MAX_VERTICES / 4)))


def patches_area(rs: Resampling, cycles: Cycles) -> float:
    """The patches' area in all, each cycle projected on its mean plane (the size guard's)."""
    return sum(abs(_signed_area(_project(rs.points[loop], rs.normals[loop])[1])) for loop in cycles.loops)


def _check_free_vertices(n_free: int, area: float, h: float):
    """Without free vertices there is nothing to solve for: suggest a spacing that gives about
    100 from the patches' flat ``area``."""
    if n_free:
        return
    h_ok = min(h / 2, np.sqrt(area / (_AREA_PER_VERTEX * 100)))
    raise OptionError(
        f"spacing {h:.4g} leaves no vertex inside the patches: every vertex is on a curve, so there "
        f"is nothing to solve for; use a spacing of {h_ok:.3g} or less"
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


def _laid_flat(X: np.ndarray, N: np.ndarray, patch: Patch, area: float, what: str, name):
    """A folded patch's loop ``X (k,3)`` with normals ``N (k,3)`` laid flat and triangulated:
    ``(patch, uv (k,2), points, faces)``, developed (:func:`_developed`) where that gives a simple
    polygon that Triangle meshes without squeezing it (:func:`_squeezes`), else on the circle
    (whose errors are raised)."""
    uv = _developed(X, N)
    if uv is not None and not _folds(uv):
        try:
            meshed = _triangulate(uv, area, what, "developed", name)
        except NetworkError:
            meshed = None
        if meshed is not None and not _squeezes(*meshed, X):
            return replace(patch, fallback=True, laid="developed"), uv, *meshed
    uv = _circle(X)
    return replace(patch, fallback=True, laid="circle"), uv, *_triangulate(uv, area, what, "circle", name)


#: :func:`_developed` gives up (the circle is used) where closing the loop would shorten an edge
#: to less than this fraction of its length.
MIN_CLOSED_LENGTH = 0.2


def _developed(X: np.ndarray, N: np.ndarray) -> np.ndarray | None:
    """The loop ``X (k,3)``, with the surface's unit normals ``N (k,3)`` at its vertices, laid
    flat by its own turning: ``uv (k,2)``, or ``None`` where it cannot be closed.

    At each vertex the turning angle from the incoming to the outgoing edge is measured in the
    tangent plane of its normal (the boundary's geodesic curvature, with the curves' corners at
    the nodes). On a curved patch those angles do not sum to ``2 pi`` (Gauss-Bonnet: the
    difference is the patch's total curvature); the difference is spread along the loop by arc
    length, as the circle spreads all of the turning. The polygon of the edges' lengths and
    these turnings is then closed with the least change of length, ``min sum (l'_i - l_i)^2 /
    l_i`` subject to ``sum l'_i t_i = 0`` (``t_i`` the edges' directions). Intrinsic, so a rigid
    motion of the input gives the same polygon; on a loop of geodesics without corners, the
    circle. ``None`` where closing would shorten an edge below :data:`MIN_CLOSED_LENGTH` of its
    length; the caller checks that the polygon is simple.
    """
    incoming, outgoing = X - np.roll(X, 1, axis=0), np.roll(X, -1, axis=0) - X
    a = incoming - np.sum(incoming * N, axis=1, keepdims=True) * N
    b = outgoing - np.sum(outgoing * N, axis=1, keepdims=True) * N
    turn = np.arctan2(np.sum(N * np.cross(a, b), axis=1), np.sum(a * b, axis=1))
    length = np.linalg.norm(outgoing, axis=1)  # edge i runs from vertex i to i + 1
    share = 0.5 * (length + np.roll(length, 1))
    turn += (2 * np.pi - turn.sum()) * share / share.sum()
    phi = np.concatenate([[0.0], np.cumsum(turn[1:])])  # edge i's direction; edge 0 along u
    t = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    # Lagrange: l' = l - l (t . lam) with (sum l t t^T) lam = sum l t
    lam = np.linalg.solve((t * length[:, None]).T @ t, t.T @ length)
    closed = length * (1.0 - t @ lam)
    if (closed < MIN_CLOSED_LENGTH * length).any():
        return None
    uv = np.vstack([[0.0, 0.0], np.cumsum(closed[:-1, None] * t[:-1], axis=0)])
    return uv - uv.mean(axis=0)


def _circle(X: np.ndarray) -> np.ndarray:
    """The loop ``X (k,3)`` on a circle of its own length, by arc length: injective, convex."""
    step = np.linalg.norm(np.roll(X, -1, axis=0) - X, axis=1)
    length = step.sum()
    phi = 2 * np.pi * np.concatenate([[0.0], np.cumsum(step[:-1])]) / length
    return length / (2 * np.pi) * np.stack([np.cos(phi), np.sin(phi)], 1)


def _vertex_name(rs: Resampling, v: int) -> str:
    if v < rs.n_nodes:
        return f"node {rs.node_points[v]}"
    seg = next(s for s in rs.segments if v in s.vertices)
    return f"a vertex of curve {seg.curve}"


def _triangulate(uv: np.ndarray, area: float, what: str, laid: str = "plane",
                 name=str) -> tuple[np.ndarray, np.ndarray]:
    """Triangle's quality mesh of the polygon ``uv (k,2)``: ``(points (k+j,2), faces (t,3))``,
    the ``k`` polygon vertices first (none added on the boundary). In errors, ``what`` names the
    patch and ``name(i)`` its ``i``-th vertex (default: ``i``); ``laid`` says how ``uv`` was laid
    flat (``Patch.laid``).

    Triangle's refinement is not continuous in its input: a rounding-level change of the
    coordinates can change the mesh. So it is given the polygon in units of its RMS radius,
    snapped to a grid of 2^-20 of it, and the area bound to six digits: a rotated, moved or
    scaled network then yields bit-identical input and the same triangulation.
    """
    k = len(uv)
    scale = np.sqrt(np.mean(np.sum(uv**2, 1)))
    unit = np.round(uv / scale * _SNAP) / _SNAP
    how = {"plane": "on its plane", "developed": "by its boundary's turning (its projection on its plane folds)",
           "circle": "on a circle (its projection on its plane folds)",
           "given": "as the caller laid it"}[laid]
    same = _coinciding(unit)
    if same is not None:
        i, j = same
        raise NetworkError(
            f"{what}: laid flat {how}, its boundary vertices {name(i)} and {name(j)} coincide to "
            "1e-6 of its size, so it cannot be triangulated; merge nodes that nearly coincide, or "
            "move apart curves that nearly touch there"
        )
    seg = np.stack([np.arange(k), (np.arange(k) + 1) % k], 1)
    # p: the polygon's inside only; q: quality; a: area bound; Y: no Steiner points on the
    # boundary, so both patches along a curve share its vertices; Q: quiet. Triangle reads the
    # area bound as digits and '.' only: an exponent ("5e-05") would end it at "5" and silently
    # drop the bound (fine spacings), so it is written positionally, to six significant digits.
    bound = np.format_float_positional(area / scale**2, precision=6, unique=False, fractional=False, trim="-")
    flags = f"pq{MIN_ANGLE}a{bound}YQ"
    try:
        tri = triangle.triangulate({"vertices": unit, "segments": seg}, flags)
    except (ValueError, RuntimeError):
        tri = {}
    P, t = tri.get("vertices", unit[:0]), tri.get("triangles", np.zeros((0, 3), np.int64))
    failed = len(t) == 0 or len(P) < k or not np.array_equal(P[:k], unit)
    if not failed:
        a, b = P[t[:, 1]] - P[t[:, 0]], P[t[:, 2]] - P[t[:, 0]]
        # Triangle's output is counter-clockwise; anything else is a degenerate patch. And where
        # the boundary crosses itself Triangle splits it at the crossing: then the mesh's boundary
        # is not the polygon's.
        failed = bool((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] <= 0).any()) or not _bounded_by(t, seg, len(P))
    if failed:
        raise NetworkError(
            f"{what} could not be triangulated laid flat {how}: its boundary overlaps itself; check "
            "the curves around it for a loop or a fold"
        )
    return P * scale, t


def _coinciding(unit: np.ndarray) -> tuple[int, int] | None:
    """The first two of the points ``unit (k,2)`` (on :data:`_SNAP`'s grid) that coincide, the
    smallest such point first in ``(u, v)`` order, or None: each point packed into one integer
    and sorted, less than half the time of ``np.unique`` over rows (``design_measurements.md``)."""
    grid = np.rint(unit * _SNAP)
    if not np.abs(grid).max(initial=0.0) < 2.0**31:  # not packable (or NaN): rows compared
        _, first, count = np.unique(unit, axis=0, return_index=True, return_counts=True)
        if not (count > 1).any():
            return None
        i, j = np.flatnonzero(np.all(unit == unit[first[count > 1][0]], axis=1))[:2]
        return int(i), int(j)
    key = (grid[:, 0].astype(np.int64) << 32) + grid[:, 1].astype(np.int64)
    order = np.argsort(key, kind="stable")
    repeated = np.flatnonzero(key[order[1:]] == key[order[:-1]])
    if not repeated.size:
        return None
    r = repeated[0]  # the smallest repeated point; stable: its first two indices in order
    return int(order[r]), int(order[r + 1])


def _check_flat(t: np.ndarray, X: np.ndarray, what: str, name, h: float, point=lambda i: None):
    """Refuse a face of ``t (m,3)`` whose three corners are boundary vertices (at ``X (k,3)``,
    the first ``k`` ids; ``point(i)`` the input point of vertex ``i`` if it is a node, else
    None, for the error's line) on one straight line: its angles are 0 and 180 degrees, its
    cotangent weights infinite, on the curves as on any layout. Triangle makes one where a straight run of
    boundary (a segment with no input sample between its nodes is a straight line) bends by a
    hair outwards once laid flat, which it closes with a face it may not split; in practice
    where curves meet at points far closer than the spacing (three section planes that nearly
    meet at one point of the surface)."""
    k = len(X)
    on = np.flatnonzero((t < k).all(axis=1))
    if not on.size:
        return
    C = X[t[on]]
    u, v = np.roll(C, -1, axis=1) - C, np.roll(C, 1, axis=1) - C
    angle = np.arctan2(np.linalg.norm(np.cross(u, v), axis=2), np.einsum("fij,fij->fi", u, v))
    flat = np.flatnonzero(angle.min(axis=1) < FLAT_ANGLE)
    if flat.size:
        corners = t[on[flat[0]]]
        longest = np.linalg.norm(u[flat[0]], axis=1).max()
        at = [p for p in map(point, corners) if p is not None]
        raise NetworkError(
            f"{what}: its boundary vertices {', '.join(name(i) for i in corners)} lie on one straight "
            f"line {longest:.2g} long (the spacing is {h:.3g}), and Triangle joined them in a face "
            "that has no shape, so no Laplacian weights. Curves meet there at points much closer "
            "than the spacing: make them meet at one node, or move them apart (whether Triangle "
            "makes such a face depends on the spacing too)", point=at[0] if at else None
        )


def _bounded_by(t: np.ndarray, seg: np.ndarray, n: int) -> bool:
    """Whether the boundary edges of the triangles ``t (m,3)`` over ``n`` points are exactly the
    directed edges ``seg (k,2)``."""
    t = t.astype(np.int64)
    head = np.take(t, [1, 2, 0], axis=1)
    key, twin = (t * n + head).ravel(), (head * n + t).ravel()
    # membership by binary search, faster than np.isin's hashing, and of sorted keys, three
    # times faster than of the faces' order (design_measurements.md)
    key.sort()
    twin.sort()
    at = np.minimum(np.searchsorted(twin, key), len(twin) - 1)
    boundary = key[twin[at] != key]
    return np.array_equal(boundary, np.sort(seg[:, 0].astype(np.int64) * n + seg[:, 1]))


def _folds(uv: np.ndarray) -> bool:
    """Whether the projected loop ``uv (k,2)`` is not a simple counter-clockwise polygon."""
    return _signed_area(uv) <= 0 or _self_intersects(uv)


def _squeezes(points: np.ndarray, faces: np.ndarray, X: np.ndarray) -> bool:
    """Whether the mesh ``points (k+j,2), faces (t,3)`` of a loop laid flat (its ``k`` vertices
    first, at ``X (k,3)`` in space) joins two loop vertices that are not neighbours along it, in
    a face with a free vertex, by an edge shorter than :data:`MIN_CHORD_RATIO` of their
    distance in space.

    A projection can fold the surface over without folding its boundary: a curve that turns
    away from the plane comes back along itself, seen from the plane's normal. Triangle then
    joins two of its vertices, far apart on the surface, by an edge all but of no length; the
    face across it has an angle near zero at its free vertex, whose cotangent swamps the
    Laplacian, and the biharmonic energy throws ``V*`` off the shape (found on the bored bunny
    with normals inferred from its curves: README, "Squeezed projections"). Faces of three curve
    vertices are left out: they take their own triangle for the weights where they are
    squeezed (``model.planar_corners``).
    """
    k = len(X)
    with_free = faces[(faces >= k).any(axis=1)]
    a = with_free.ravel()
    b = np.roll(with_free, -1, axis=1).ravel()
    on_loop = (a < k) & (b < k)
    a, b = a[on_loop], b[on_loop]
    chord = ((a - b) % k > 1) & ((b - a) % k > 1)
    a, b = a[chord], b[chord]
    flat = np.linalg.norm(points[a] - points[b], axis=1)
    return bool((flat < MIN_CHORD_RATIO * np.linalg.norm(X[a] - X[b], axis=1)).any())


def _signed_area(uv: np.ndarray) -> float:
    """The shoelace formula for the closed polygon ``uv (k,2)`` (counter-clockwise: positive),
    by slices: ``np.roll``'s overhead was most of its time on a loop of tens of vertices."""
    x, y = uv[:, 0], uv[:, 1]
    return 0.5 * float(x[:-1] @ y[1:] - x[1:] @ y[:-1] + x[-1] * y[0] - x[0] * y[-1])


def _self_intersects(uv: np.ndarray) -> bool:
    """Whether two non-adjacent edges of the closed polygon ``uv (k,2)`` cross or overlap.

    Two edges can meet only if their midpoints are at most the longest edge apart: a k-d tree
    lists those pairs, so a loop of resampled curves (edges about the spacing long) costs
    O(k log k), not O(k^2) (four loops of 18k vertices took three minutes that way).
    """
    a, b = uv, np.roll(uv, -1, axis=0)
    k = len(uv)
    reach = np.linalg.norm(b - a, axis=1).max() * (1 + 1e-9)
    i, j = cKDTree((a + b) / 2).query_pairs(reach, output_type="ndarray").T
    apart = (j - i) % k > 1  # query_pairs gives i < j; edges k-1 and 0 are adjacent too
    apart &= (i - j) % k > 1
    i, j = i[apart], j[apart]
    p, q, r, t = a[i], b[i], a[j], b[j]
    d1, d2 = _orient(r, t, p), _orient(r, t, q)
    d3, d4 = _orient(p, q, r), _orient(p, q, t)
    crossing = (d1 * d2 < 0) & (d3 * d4 < 0)
    # Collinear edges (straight curves) meet only if they overlap.
    overlap = (d1 == 0) & (d2 == 0) & np.all(
        (np.maximum(p, q) >= np.minimum(r, t)) & (np.maximum(r, t) >= np.minimum(p, q)), axis=-1
    )
    return bool((crossing | overlap).any())


def _orient(a, b, c):
    return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])
