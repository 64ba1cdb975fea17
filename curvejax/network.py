"""The curve network with normals: the input of the whole pipeline (paper Section 3).

A network is ``P`` points with unit surface normals and a list of curves, each an ordered list
of point indices. A point index that appears in two or more curves, or twice in one curve other
than as the closing repeat of a closed curve, is a *node* (a curve intersection).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from .errors import NetworkError

#: relative deviation of a normal's length from 1 above which normalising it warns.
NORMAL_LENGTH_WARN = 1e-3
#: the largest coordinate magnitude, and the least extent, of a network: beyond them the sums of
#: squares that distances are taken from overflow or underflow in float64.
MAX_COORDINATE, MIN_EXTENT = 1e100, 1e-100
#: a sample further than this many times the distance between its two neighbours (and the
#: median sample spacing) from each of them is a spike out and back, refused.
SPIKE = 50.0


@dataclass(frozen=True)
class Curve:
    """One curve of the network: ``indices (k,)`` into the network's points, in order.

    The curve is closed when its first and last index are equal. ``boundary`` tags a curve that
    bounds an open surface: the surface lies on one side of it only.
    """

    indices: np.ndarray
    boundary: bool = False

    def __post_init__(self):
        idx = np.asarray(self.indices)
        if idx.ndim != 1 or (idx.size and not np.issubdtype(idx.dtype, np.integer)):
            if idx.ndim == 1 and idx.size and np.all(np.mod(idx, 1) == 0):
                idx = idx.astype(np.int64)
            else:
                raise NetworkError("a curve's indices must be a 1-D array of integers")
        idx = idx.astype(np.int64, copy=True)
        idx.setflags(write=False)
        object.__setattr__(self, "indices", idx)
        object.__setattr__(self, "boundary", bool(self.boundary))

    @property
    def closed(self) -> bool:
        return len(self.indices) > 1 and self.indices[0] == self.indices[-1]

    def reversed(self) -> "Curve":
        return Curve(self.indices[::-1], self.boundary)


@dataclass(frozen=True)
class SourceLines:
    """Where a network stands in the file it was read from: the 1-based line of each point's row,
    ``points (P,)``, and of each curve's index list, ``curves (C,)``. ``cut``: the file's last
    line when it ends without a line break, as a file cut short does (else None)."""

    points: np.ndarray
    curves: np.ndarray
    cut: int | None = None

    def cut_short(self) -> str:
        """What to suspect of a file that may be cut short (``cut`` is set): a sentence naming
        its last line and the curve on it; empty otherwise."""
        if self.cut is None:
            return ""
        on = np.flatnonzero(self.curves == self.cut)
        what = f"curve {int(on[0])}" if on.size else "the data"
        return (f"line {self.cut}, the file's last, ends without a line break, as a file cut short "
                f"does: if it was, {what} on that line is incomplete; check the end of the file")


@dataclass(frozen=True, eq=False)
class CurveNetwork:
    """Points ``(P,3)``, unit normals ``(P,3)`` and curves, validated on construction.

    Non-unit normals are normalised (with a warning when a length is off by more than 1e-3);
    everything else that would make the network impossible to surface raises
    :class:`~curvejax.errors.NetworkError` naming the curve and point.

    ``source`` names where the network came from (a file path) and ``lines`` where its points and
    curves are in that file, for error messages (see :meth:`locate`).
    """

    points: np.ndarray
    normals: np.ndarray
    curves: tuple[Curve, ...]
    source: str | None = field(default=None)
    lines: SourceLines | None = field(default=None, repr=False)

    def __post_init__(self):
        try:
            self._validate()
        except NetworkError as e:
            raise self.locate(e) from None

    def _validate(self):
        P = _as_array(self.points, "points")
        N = _as_array(self.normals, "normals")
        if N.shape != P.shape:
            raise NetworkError(
                f"normals have shape {N.shape} but points have {P.shape}; give one normal per point"
            )
        curves = tuple(c if isinstance(c, Curve) else Curve(c) for c in self.curves)
        object.__setattr__(self, "curves", curves)
        self._check_finite(P, "position")
        self._check_finite(N, "normal")
        self._check_range(P)
        N = self._normalised(N)
        P.setflags(write=False)
        N.setflags(write=False)
        object.__setattr__(self, "points", P)
        object.__setattr__(self, "normals", N)
        self._check_curves()
        self._check_spikes()
        self._check_nodes()
        self._check_normal_flips()

    # -- derived structure ------------------------------------------------------------------

    @property
    def nodes(self) -> np.ndarray:
        """Sorted point indices of the nodes ``(k,)``.

        A node is a point used by two or more curves, or twice by one curve (not counting the
        closing repeat of a closed curve). A closed curve that meets no other curve gets its
        first point as a node, so that every curve splits into segments between nodes.
        """
        cached = self.__dict__.get("_nodes")
        if cached is not None:
            return cached
        counts = np.zeros(len(self.points), dtype=np.int64)
        for c in self.curves:
            idx = c.indices[:-1] if c.closed else c.indices
            np.add.at(counts, idx, 1)
        is_node = counts >= 2
        for c in self.curves:
            if c.closed and not is_node[c.indices[:-1]].any():
                is_node[c.indices[0]] = True
        nodes = np.flatnonzero(is_node)
        nodes.setflags(write=False)
        self.__dict__["_nodes"] = nodes
        return nodes

    def with_normals(self, normals) -> "CurveNetwork":
        """A copy of this network with other normals ``(P,3)``."""
        return CurveNetwork(self.points, normals, self.curves, self.source, self.lines)

    def locate(self, error: NetworkError) -> NetworkError:
        """``error`` with this network's source file and the line of the point or curve it is
        about (its ``point`` first, else its ``curve``), unless it has a file already.

        Every stage raises :class:`NetworkError` naming input points and curves only; the
        pipeline passes them through here so that the message names the file and line too.
        """
        if error.path is not None or self.source is None:
            return error
        line, hint = None, ""
        if self.lines is not None:
            if error.point is not None and 0 <= error.point < len(self.lines.points):
                line = int(self.lines.points[error.point])
            elif error.curve is not None and 0 <= error.curve < len(self.lines.curves):
                line = int(self.lines.curves[error.curve])
            hint = self.lines.cut_short() and f" (note: {self.lines.cut_short()})"
        return NetworkError(error.message + hint, self.source, line, curve=error.curve,
                            point=error.point)

    def median_spacing(self) -> float:
        """Median distance between consecutive samples over all curves: the default spacing."""
        d = np.concatenate(
            [np.linalg.norm(np.diff(self.points[c.indices], axis=0), axis=1) for c in self.curves]
        )
        return float(np.median(d))

    def bounding_box_diagonal(self) -> float:
        return float(np.linalg.norm(self.points.max(0) - self.points.min(0)))

    # -- validation -------------------------------------------------------------------------

    def _check_finite(self, X, what):
        bad = np.flatnonzero(~np.isfinite(X).all(axis=1))
        if bad.size:
            raise NetworkError(
                f"point {bad[0]} has a {what} that is not finite ({X[bad[0]]}); "
                f"{bad.size} point(s) in all. Remove or repair them.", point=bad[0]
            )

    def _check_range(self, P):
        # distances are taken as square roots of sums of squares, which overflow or underflow
        # far inside float64's range: refuse coordinates there rather than trace garbage
        big = np.abs(P).max(axis=1)
        k = int(big.argmax())
        if big[k] > MAX_COORDINATE:
            raise NetworkError(
                f"point {k} has a coordinate of magnitude {big[k]:.3g}, beyond the {MAX_COORDINATE:.0e} "
                "that distances here can be taken at; rescale the network (to about unit size)",
                point=k)
        extent = float((P.max(0) - P.min(0)).max())
        if 0 < extent < MIN_EXTENT:
            raise NetworkError(
                f"the network spans only {extent:.3g}, below the {MIN_EXTENT:.0e} that distances "
                "here can be taken at; rescale it (to about unit size)")

    def _normalised(self, N):
        with np.errstate(over="ignore"):
            length = np.linalg.norm(N, axis=1)
        # the squares of a normal like (1e200, 1e200, 0) overflow: its length, and its direction,
        # from the normal scaled by its largest component
        huge = ~np.isfinite(length)
        big = np.abs(N[huge]).max(axis=1, keepdims=True)
        direction = N[huge] / big
        with np.errstate(over="ignore"):
            length[huge] = big[:, 0] * np.linalg.norm(direction, axis=1)
        zero = np.flatnonzero(length < 1e-12)
        if zero.size:
            raise NetworkError(
                f"point {zero[0]} has a zero normal; {zero.size} point(s) in all. "
                "Every point needs the unit surface normal there.", point=zero[0]
            )
        off = np.abs(length - 1.0)
        if off.max() > NORMAL_LENGTH_WARN:
            k = int(off.argmax())
            where = f"{self.source}: " if self.source else ""
            warnings.warn(
                f"{where}normals are not unit (point {k} has length {length[k]:.6g}); "
                "normalising them",
                stacklevel=5,
            )
        # Rows already unit to rounding stay bit-identical, so that files round-trip exactly.
        scale = np.where(off > 4 * np.finfo(float).eps, length, 1.0)
        scale[huge] = 1.0
        out = N / scale[:, None]
        out[huge] = direction / np.linalg.norm(direction, axis=1, keepdims=True)
        return out

    def _check_curves(self):
        n = len(self.points)
        if not self.curves:
            raise NetworkError("the network has no curves; give at least one")
        scale = max(self.bounding_box_diagonal(), 1e-300)
        for ci, c in enumerate(self.curves):
            idx = c.indices
            if len(idx) < 2:
                raise NetworkError(
                    f"curve {ci} has {len(idx)} point(s); a curve needs at least two. Add points "
                    "or remove it", curve=ci
                )
            out = np.flatnonzero((idx < 0) | (idx >= n))
            if out.size:
                raise NetworkError(
                    f"curve {ci}, position {out[0]}: point index {idx[out[0]]} is out of range "
                    f"(the network has {n} points, indices 0..{n - 1}); fix the index", curve=ci
                )
            if c.closed and len(np.unique(idx)) < 3:
                raise NetworkError(
                    f"curve {ci} is closed but has fewer than three distinct points; add points or "
                    "remove it", curve=ci
                )
            step = np.linalg.norm(np.diff(self.points[idx], axis=0), axis=1)
            dup = np.flatnonzero(step <= 1e-12 * scale)
            if dup.size:
                k = int(dup[0])
                raise NetworkError(
                    f"curve {ci}, positions {k} and {k + 1} (points {idx[k]} and {idx[k + 1]}) are "
                    "the same point twice in a row; remove the duplicate", curve=ci
                )

    def _check_spikes(self):
        # a sample far from both its neighbours, which lie close together: a spike out and back,
        # as a mistyped coordinate makes
        median = self.median_spacing()
        for ci, c in enumerate(self.curves):
            P = self.points[c.indices]
            if len(P) < 3:
                continue
            step = np.linalg.norm(np.diff(P, axis=0), axis=1)
            skip = np.linalg.norm(P[2:] - P[:-2], axis=1)
            spike = np.flatnonzero(np.minimum(step[:-1], step[1:]) > SPIKE * np.maximum(skip, median))
            if spike.size:
                k = int(spike[0]) + 1
                raise NetworkError(
                    f"curve {ci}, position {k}: point {c.indices[k]} lies {min(step[k - 1], step[k]):.3g} "
                    f"from its neighbours on the curve, which lie {skip[k - 1]:.3g} apart (the median "
                    f"sample spacing is {median:.3g}): a spike out and back. Check its coordinates",
                    curve=ci, point=c.indices[k])

    def _check_nodes(self):
        is_node = np.zeros(len(self.points), dtype=bool)
        is_node[self.nodes] = True
        for ci, c in enumerate(self.curves):
            if c.closed:
                continue
            for end in (c.indices[0], c.indices[-1]):
                if not is_node[end]:
                    raise NetworkError(
                        f"curve {ci} is open and its end point {end} meets no other curve (a "
                        "dangling curve): every open curve must end on another curve. Close it "
                        "(repeat its first index at the end), join it to the network, or remove it",
                        curve=ci
                    )

    def _check_normal_flips(self):
        for ci, c in enumerate(self.curves):
            n = self.normals[c.indices]
            dots = np.einsum("ij,ij->i", n[:-1], n[1:])
            bad = np.flatnonzero(dots < 0)
            if bad.size:
                k = int(bad[0])
                raise NetworkError(
                    f"curve {ci}: the normals flip between positions {k} and {k + 1} (points "
                    f"{c.indices[k]} and {c.indices[k + 1]}, n.n' = {dots[k]:.3f}); normals must all "
                    "point to the same side of the surface. Flip the wrong ones",
                    curve=ci, point=c.indices[k + 1]
                )


def _as_array(X, what) -> np.ndarray:
    try:
        A = np.array(X, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise NetworkError(f"{what} must be a (P,3) array of numbers: {e}") from None
    if A.ndim != 2 or A.shape[1] != 3:
        raise NetworkError(f"{what} must have shape (P,3); got {A.shape}")
    if A.shape[0] == 0:
        raise NetworkError(f"the network has no {what}")
    return A
