"""Polyline curve networks in OBJ (``v``, ``vn``, ``l`` lines): read and write.

A producer of :class:`~curvejax.network.CurveNetwork`, upstream of resampling, like the
``.net`` reader. The OBJ statements read:

- ``v x y z [w]`` (a trailing ``w`` or vertex colour is ignored): the points;
- ``vn nx ny nz``: optional normals, one per ``v`` in the same order (OBJ's ``l`` lines carry
  no normal indices, so the ``k``-th ``vn`` is the normal of the ``k``-th ``v``);
- ``l i j k ...``: one polyline, 1-based vertex indices (``i/t`` texture suffixes ignored,
  negative indices counted back from the last ``v`` read, as OBJ specifies); a polyline whose
  last index repeats its first is closed;
- ``g NAME`` / ``o NAME``: polylines after a group or object named ``boundary`` are boundary
  curves (the ``.net`` boundary flag); another ``g``/``o`` ends the group.

Nodes are where polylines share a vertex index (:attr:`CurveNetwork.nodes`). With a
``tolerance > 0``, vertices closer than it are merged first (endpoints that coincide), and
two segments that pass within it of each other get a shared vertex where they cross.
Vertices that no polyline uses are dropped.

Errors are :class:`~curvejax.errors.FormatError` naming the file, the 1-based line and what to
fix, as for ``.net`` (``io._read_rows``, ``io._numbers``).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import chain

import numpy as np

from .errors import FormatError, OptionError
from .io import _atomic_write, _formatted, _numbers, _read_rows, _show
from .network import Curve, CurveNetwork, SourceLines

#: Statements read and ignored: grouping, materials, smoothing, texture coordinates, points.
_IGNORED = {"vt", "vp", "s", "usemtl", "mtllib", "p", "#"}
#: Free-form geometry, which only a polyline export can replace.
_FREE_FORM = {"cstype", "deg", "bmat", "step", "curv", "curv2", "surf", "parm", "trim", "hole",
              "scrv", "sp", "end", "con"}


@dataclass(frozen=True, eq=False)
class Polylines:
    """A polyline network as read: ``points (P,3)``, ``normals (P,3)`` or ``None`` when the
    file has none, the ``curves`` (point indices, closed when the first repeats at the end),
    ``source`` (the file) and ``lines`` (where points and curves are in it)."""

    points: np.ndarray
    normals: np.ndarray | None
    curves: tuple[Curve, ...]
    source: str | None = None
    lines: SourceLines | None = None

    def network(self, normals=None) -> CurveNetwork:
        """The :class:`CurveNetwork` with ``normals (P,3)``, or the file's own if ``None``."""
        normals = self.normals if normals is None else normals
        if normals is None:
            raise OptionError(
                f"{self.source or 'the polylines'}: the polylines carry no normals (no vn lines); "
                "infer them (curvejax.infer_normals, or curvejax surface --normals infer) or give "
                "them as one vn line per v line")
        return CurveNetwork(self.points, normals, self.curves, self.source, self.lines)


def read_polylines(path, tolerance: float = 0.0) -> Polylines:
    """Read an OBJ polyline network (module docstring); ``tolerance`` (length units) merges
    vertices closer than it and joins segments that cross within it."""
    name = str(path)
    rows = _read_rows(path, "an OBJ polyline network")
    v_rows, vn_rows, l_rows, f_line = [], [], [], None
    boundary = False
    for ln, t in rows:
        key = t[0]
        if key.startswith("#"):
            continue
        if key == "v":
            if len(t) not in (4, 5, 7, 8):
                raise FormatError(f"a v line has three coordinates (x y z, optionally w or a colour), "
                                  f"found {_show(t[1:])}; fix it", name, ln)
            v_rows.append((ln, t[1:4]))
        elif key == "vn":
            if len(t) != 4:
                raise FormatError(f"a vn line has three numbers (nx ny nz), found {_show(t[1:])}; "
                                  "fix it", name, ln)
            vn_rows.append((ln, t[1:]))
        elif key == "l":
            if len(t) < 3:
                raise FormatError(f"a polyline (l line) needs at least two vertex indices, found "
                                  f"{_show(t[1:])}; add indices or remove the line", name, ln)
            l_rows.append((ln, [s.split("/")[0] for s in t[1:]], len(v_rows), boundary))
        elif key in ("g", "o"):
            boundary = "boundary" in (s.lower() for s in t[1:])
        elif key == "f":
            f_line = f_line or ln
        elif key in _FREE_FORM:
            raise FormatError(f"free-form geometry ({key!r}) is not read; export the curves as "
                              "polylines (v and l lines)", name, ln)
        elif key not in _IGNORED:
            raise FormatError(f"unknown OBJ statement {key!r}; a polyline network has v, vn and l "
                              "lines (g, o, vt, s, usemtl and comments are skipped)", name, ln)
    if not l_rows:
        if f_line is not None:
            raise FormatError(
                "this is a triangle mesh (OBJ with f lines and no l lines), not a curve network: "
                "give polylines (l lines), a .net or a .rawnet file. To surface a mesh of your own "
                "with constrained vertices, call curvejax.surface_mesh(V0, F, b, positions, normals)",
                name, f_line)
        raise FormatError("the file has no polylines (l lines); a curve network in OBJ is v lines "
                          "and one l line of vertex indices per curve", name, rows[-1][0])
    if f_line is not None:
        raise FormatError("the file mixes faces (f lines) and polylines (l lines); remove the f "
                          "lines to read it as a curve network", name, f_line)
    if not v_rows:
        raise FormatError("the file has polylines but no vertices (v lines)", name, l_rows[0][0])
    V = _numbers(v_rows, np.float64, "a number", name).reshape(-1, 3)
    N = None
    if vn_rows:
        if len(vn_rows) != len(v_rows):
            raise FormatError(
                f"the file has {len(vn_rows)} vn lines for {len(v_rows)} v lines: a polyline "
                "network's normals are one vn per v, in the same order; add the missing ones or "
                "remove them all (they can be inferred)", name, vn_rows[-1][0])
        N = _numbers(vn_rows, np.float64, "a number", name).reshape(-1, 3)

    curves, curve_lines = [], []
    for ln, tokens, n_before, is_boundary in l_rows:
        idx = _numbers([(ln, tokens)], np.int64, "a vertex index (a non-zero integer)", name)[0]
        # OBJ: 1-based; negative counts back from the last v line read before this l line
        idx = np.where(idx < 0, idx + n_before, idx - 1)
        bad = np.flatnonzero((idx < 0) | (idx >= len(V)) | (np.asarray(tokens) == "0"))
        if bad.size:
            raise FormatError(
                f"vertex index {tokens[bad[0]]} (field {bad[0] + 1}) is out of range: the file has "
                f"{len(V)} v lines, numbered from 1 (negative: back from the last); fix it", name, ln)
        curves.append((idx, is_boundary))
        curve_lines.append(ln)
    v_lines = np.array([ln for ln, _ in v_rows], np.int64)
    if tolerance:
        if not (np.isfinite(tolerance) and tolerance > 0):
            raise OptionError(f"tolerance must be a positive length or 0; got {tolerance!r}")
        V, N, curves, v_lines = _join(V, N, curves, v_lines, float(tolerance))
    return _compact(V, N, curves, v_lines, np.array(curve_lines, np.int64), name)


def _compact(V, N, curves, v_lines, curve_lines, name) -> Polylines:
    """Drop the vertices no curve uses, and repeats of a vertex in a row (merged vertices)."""
    kept = []
    for idx, b in curves:
        idx = idx[np.r_[True, idx[1:] != idx[:-1]]]
        kept.append((idx, b))
    used = np.unique(np.concatenate([idx for idx, _ in kept]))
    new = np.full(len(V), -1, np.int64)
    new[used] = np.arange(len(used))
    curves = tuple(Curve(new[idx], boundary=b) for idx, b in kept)
    return Polylines(V[used], None if N is None else N[used], curves, name,
                     SourceLines(v_lines[used], curve_lines))


def _join(V, N, curves, v_lines, tol):
    """Merge vertices within ``tol`` of each other, then add a shared vertex where two
    segments pass within ``tol`` (``(V, N, curves, v_lines)`` as read, renumbered)."""
    from scipy.cluster.hierarchy import DisjointSet
    from scipy.spatial import cKDTree

    ds = DisjointSet(range(len(V)))
    for i, j in cKDTree(V).query_pairs(tol):
        ds.merge(int(i), int(j))
    root = np.array([ds[i] for i in range(len(V))])
    curves = [(root[idx], b) for idx, b in curves]

    # segments (curve, position) and their crossings within tol, away from their ends
    seg = np.array([(c, k) for c, (idx, _) in enumerate(curves) for k in range(len(idx) - 1)
                    if idx[k] != idx[k + 1]], np.int64).reshape(-1, 2)
    a = np.array([V[curves[c][0][k]] for c, k in seg]).reshape(-1, 3)
    b = np.array([V[curves[c][0][k + 1]] for c, k in seg]).reshape(-1, 3)
    splits = {}  # (curve, position) -> [(t, new vertex)]
    new_points, new_normals, new_lines = [], [], []
    if len(seg):
        half = 0.5 * np.linalg.norm(b - a, axis=1)
        tree = cKDTree(0.5 * (a + b))
        for i, j in tree.query_pairs(2 * half.max() + tol):
            (ci, ki), (cj, kj) = seg[i], seg[j]
            ends_i = {curves[ci][0][ki], curves[ci][0][ki + 1]}
            if ends_i & {curves[cj][0][kj], curves[cj][0][kj + 1]}:
                continue  # neighbours: they meet at a vertex already
            s, t = _closest(a[i], b[i], a[j], b[j])
            p, q = a[i] + s * (b[i] - a[i]), a[j] + t * (b[j] - a[j])
            li, lj = 2 * half[i], 2 * half[j]
            if np.linalg.norm(p - q) > tol or min(s, 1 - s) * li <= tol or min(t, 1 - t) * lj <= tol:
                continue  # apart, or at a vertex (merged above or left as is)
            k = len(V) + len(new_points)
            new_points.append(0.5 * (p + q))
            if N is not None:
                n = N[curves[ci][0][ki]] + N[curves[ci][0][ki + 1]]
                new_normals.append(n / np.linalg.norm(n))
            new_lines.append(v_lines[curves[ci][0][ki]])
            splits.setdefault((ci, ki), []).append((s, k))
            splits.setdefault((cj, kj), []).append((t, k))
    if new_points:
        V = np.vstack([V, new_points])
        N = None if N is None else np.vstack([N, new_normals])
        v_lines = np.concatenate([v_lines, new_lines])
        out = []
        for c, (idx, bd) in enumerate(curves):
            parts = [idx[:1]]
            for k in range(len(idx) - 1):
                parts.append(np.array([q for _, q in sorted(splits.get((c, k), []))], np.int64))
                parts.append(idx[k + 1:k + 2])
            out.append((np.concatenate(parts), bd))
        curves = out
    if N is not None:  # a merged vertex's normal: the mean of its group's, before dropping them
        Nm = np.zeros_like(N)
        np.add.at(Nm, np.r_[root, np.arange(len(root), len(N))], N)
        N = Nm / np.maximum(np.linalg.norm(Nm, axis=1, keepdims=True), 1e-300)
    return V, N, curves, v_lines


def _closest(p0, p1, q0, q1):
    """``(s, t)`` in [0,1]^2: the parameters of the closest points of segments ``p0p1`` and
    ``q0q1`` (Ericson, Real-Time Collision Detection, 5.1.9)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = d1 @ d1, d2 @ d2, d2 @ r
    c, b = d1 @ r, d1 @ d2
    denom = a * e - b * b
    s = np.clip((b * f - c * e) / denom, 0, 1) if denom > 1e-300 else 0.0
    t = (b * s + f) / e
    if t < 0:
        t, s = 0.0, np.clip(-c / a, 0, 1)
    elif t > 1:
        t, s = 1.0, np.clip((b - c) / a, 0, 1)
    return float(s), float(t)


def write_polylines(path, net, normals: bool = True) -> None:
    """Write a network (:class:`CurveNetwork` or :class:`Polylines`) as OBJ polylines,
    atomically: ``v`` lines, ``vn`` lines (if ``normals`` and it has them), then the curves as
    ``l`` lines in order, boundary curves after ``g boundary``. Floats with 17 significant digits, so
    that :func:`read_polylines` reads back the same bits."""
    N = net.normals if normals else None

    def curves():  # in order, a g line wherever the boundary flag changes
        group = None
        for c in net.curves:
            if c.boundary != group:
                group = c.boundary
                yield "g boundary\n" if group else "g curves\n"
            yield " ".join(["l", *map(str, (c.indices + 1).tolist())]) + "\n"

    _atomic_write(path, chain(
        ["# curve network: polylines (curvejax)\n"],
        _formatted("v %.17g %.17g %.17g\n", np.asarray(net.points)),
        [] if N is None else _formatted("vn %.17g %.17g %.17g\n", np.asarray(N)),
        curves()))
