"""Builders and constants that several test files share (import them from here, not from
another test file): the shared data folder, a small valid ``.net`` file and its malformed
variants, and small networks that fail in known ways."""

from pathlib import Path

import numpy as np

from curvejax.network import Curve, CurveNetwork

#: The folder shared between the project's checkouts: the paper and its data (lilium).
SHARED = Path(__file__).resolve().parents[1] / ".." / "shared"
LILIUM = SHARED / "data" / "lilium" / "lilium.net"


# -- a small .net file and its malformed variants (test_io, test_failures) ----------------


# A square loop tagged as boundary, split by an open diagonal 0-4-2 that ends on its nodes.
# Line numbers matter below: 1 count, 2-6 points, 7 curve count, 8-9 curve 0, 10-11 curve 1.
VALID = """\
5
 0 0 0  0 0 1
 1 0 0  0 0 1
 1 1 0  0 0 1
 0 1 0  0 0 1
 0.5 0.5 0.25  0 0 1
2
1
 0 1 2 3 0
0
 0 4 2
"""
LINES = VALID.splitlines()


def edit(line_no, new):
    """VALID with 1-based line ``line_no`` replaced by ``new`` (a string, or None to delete it)."""
    lines = list(LINES)
    if new is None:
        del lines[line_no - 1]
    else:
        lines[line_no - 1] = new
    return "\n".join(lines) + "\n"


MALFORMED = [
    # (id, file content, line the error names, phrase the message holds)
    ("empty", "", 1, "empty"),
    ("only-blanks", "\n   \n\t\n", 1, "empty"),
    ("nul-bytes", edit(3, "\0\1\2").encode(), 3, "not a text file"),
    ("not-utf8", edit(4, " 1 1 0 \xff 0 1").encode("latin-1"), 4, "not UTF-8"),
    ("non-numeric", edit(3, " 1 0 zero  0 0 1"), 3, "'zero' (field 3) is not a number"),
    ("five-numbers", edit(4, " 1 1 0  0 0"), 4, "but this one has 5"),
    ("seven-numbers", edit(4, LINES[3] + " 7"), 4, "but this one has 7"),
    ("comment", "# a sphere\n" + VALID, 1, "a comment, and a curve network file holds none"),
    ("comment-no-space", "#sphere\n" + VALID, 1, "a comment, and a curve network file holds none"),
    ("count-word", edit(1, "five"), 1, "number of points must be one non-negative integer"),
    ("count-negative", edit(1, "-5"), 1, "non-negative integer, found '-5'"),
    ("count-float", edit(1, "5.0"), 1, "non-negative integer, found '5.0'"),
    ("count-two-numbers", edit(1, "5 6"), 1, "non-negative integer"),
    ("count-too-large", edit(1, "7"), 7, "found only 5 point rows where line 1 announces 7"),
    ("count-too-small", edit(1, "4"), 6, "more point rows than the 4 announced on line 1"),
    ("ends-in-points", "\n".join(LINES[:4]), 4, "ends after 3 of the 5 point rows"),
    ("no-curve-count", "\n".join(LINES[:6]), 6, "number of curves is missing"),
    ("curve-count-word", edit(7, "two"), 7, "number of curves must be one non-negative integer"),
    ("flag-2", edit(8, "2"), 8, "boundary flag of curve 0 must be 0 or 1, found '2'"),
    ("flag-word", edit(10, "yes"), 10, "boundary flag of curve 1 must be 0 or 1"),
    # Python's own conversion reads 0_25 as 25 and other scripts' digits as digits
    ("underscore-in-number", edit(6, " 0.5 0.5 0_25  0 0 1"), 6, "'0_25' (field 3) is not a number"),
    ("other-script-digit", edit(4, " 1 \uff11 0  0 0 1"), 4, "'\uff11' (field 2) is not a number"),
    ("underscore-in-index", edit(11, " 0 4 2_0"), 11, "'2_0' (field 3) is not a point index"),
    ("index-float", edit(11, " 0 4.5 2"), 11, "'4.5' (field 2) is not a point index"),
    ("index-word", edit(9, " 0 1 x 3 0"), 9, "'x' (field 3) is not a point index"),
    ("index-overflow", edit(11, " 0 99999999999999999999 2"), 11, "is not a point index"),
    ("ends-in-curve", "\n".join(LINES[:10]), 10, "ends after 1 of the 2 curves"),
    ("ends-after-curve", "\n".join(LINES[:9]), 9, "ends after 1 of the 2 curves"),
    ("curve-count-large", edit(7, "3"), 11, "ends after 2 of the 3 curves announced on line 7"),
    ("trailing", VALID + "0\n 1 3\n", 12, "unexpected data from line 12 on"),
    ("trailing-after-blanks", VALID + "\n\n junk\n", 14, "unexpected data from line 14 on"),
    ("blank-lines-count", "\n\n" + edit(3, " 1 0 zero  0 0 1"), 5, "'zero'"),
    ("cr-only", VALID.replace("\n", "\r"), 1, "end in a carriage return alone"),
    ("crlf-count", edit(6, " 0.5 0.5").replace("\n", "\r\n"), 6, "but this one has 2"),
]


# -- networks that fail in known ways (test_cycles, test_tessellate, test_failures) -----------


def circle_net(boundary, k=40, normal_sign=1.0):
    t = 2 * np.pi * np.arange(k) / k
    P = np.stack([np.cos(t), np.sin(t), 0 * t], 1)
    N = np.tile([0.0, 0.0, normal_sign], (k, 1))
    return CurveNetwork(P, N, [Curve(np.r_[np.arange(k), 0], boundary=boundary)])


def bridged_squares() -> CurveNetwork:
    """Two boundary squares joined by a straight curve (curve 2): that curve is not between two
    patches."""
    def square(x0, k0):
        s = np.linspace(0, 1, 5)[:-1]
        P = np.concatenate([np.stack([s, 0 * s], 1), np.stack([1 + 0 * s, s], 1),
                            np.stack([1 - s, 1 + 0 * s], 1), np.stack([0 * s, 1 - s], 1)])
        P = np.c_[P[:, 0] + x0, P[:, 1], 0 * P[:, 0]]
        return P, Curve(np.r_[np.arange(16), 0] + k0, boundary=True)

    Pa, a = square(0.0, 0)
    Pb, b = square(2.0, 16)
    bridge = np.array([[1.25, 0.5, 0], [1.5, 0.5, 0], [1.75, 0.5, 0]])
    P = np.concatenate([Pa, Pb, bridge])
    N = np.tile([0.0, 0.0, 1.0], (len(P), 1))
    # Point 6 is (1, 0.5) on square a, point 16 + 14 is (2, 0.5) on square b.
    return CurveNetwork(P, N, [a, b, Curve([6, 32, 33, 34, 30])])


def lens(tilt_deg, k=20):
    """Nodes A = 0 and B = (1,1,0) joined by the quarter circle ``y = 1 - sqrt(1 - x^2)``
    (tangent +x at A) and by the parabola ``y = x^2 + tan(tilt) x (1 - x)``, which leaves A
    ``tilt_deg`` degrees above +x and lies above the circle between A and B (a simple lens)."""
    t = np.linspace(0, np.pi / 2, k)
    arc = np.stack([np.sin(t), 1 - np.cos(t), 0 * t], 1)
    x = np.linspace(0, 1, k)
    par = np.stack([x, x**2 + np.tan(np.deg2rad(tilt_deg)) * x * (1 - x), 0 * x], 1)
    P = np.concatenate([arc, par[1:-1]])
    ia = np.arange(k)
    ib = np.r_[0, np.arange(k, len(P)), k - 1]
    return CurveNetwork(P, np.tile([0.0, 0.0, 1.0], (len(P), 1)), [Curve(ia), Curve(ib)])


def grazing_sphere(degrees: float, spacing: float, seed: int = 0) -> CurveNetwork:
    """Three great circles of the unit sphere, exact normals: the equator ``z = 0``, the same
    circle turned by ``degrees`` about the x axis, which crosses it at ``(+-1, 0, 0)`` at that
    angle, and the circle ``x = 0`` through both (6 nodes, 12 segments, 8 patches: four of
    them slivers between the first two, ``sin(degrees)`` wide at most)."""
    from curvejax.examples import _sample_network

    d = np.deg2rad(degrees)
    c, s = np.cos(d), np.sin(d)

    def circle(a, b):  # t -> a cos t + b sin t, its normal itself
        return lambda t: (np.outer(np.cos(t), a) + np.outer(np.sin(t), b),) * 2

    nodes = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, c, s], [0, -c, -s]], float)
    quarters = [0, np.pi / 2, np.pi, 3 * np.pi / 2, 2 * np.pi]
    curves = [(circle([1, 0, 0], [0, 1, 0]), 1.0, quarters, [0, 2, 1, 3, 0]),
              (circle([1, 0, 0], [0, c, s]), 1.0, quarters, [0, 4, 1, 5, 0]),
              (circle([0, 1, 0], [0, 0, 1]), 1.0, [0, d, np.pi, np.pi + d, 2 * np.pi], [2, 4, 3, 5, 2])]
    return _sample_network(nodes, nodes, curves, spacing, seed)


def hanging_loop() -> CurveNetwork:
    """The unit square (a boundary curve, normals +z) and a closed curve inside it, a teardrop
    that leaves the square's bottom edge at its midpoint (the square's first point, 0) at 45
    degrees, turns over the top and comes back at 135: it meets the square at that node alone,
    and the square's patch runs through the node twice."""
    def side(a, b, k):
        return [np.asarray(a, float) + (np.asarray(b, float) - a) * u for u in np.linspace(0, 1, k + 1)[:-1]]

    square = (side((0.5, 0), (1, 0), 5) + side((1, 0), (1, 1), 10) + side((1, 1), (0, 1), 10)
              + side((0, 1), (0, 0), 10) + side((0, 0), (0.5, 0), 5))
    th = np.linspace(-np.pi / 4, 5 * np.pi / 4, 30)
    tear = np.stack([0.5 + 0.15 * np.cos(th), 0.3 + 0.15 * np.sin(th)], 1)
    P = np.concatenate([np.array(square), tear])
    P = np.hstack([P, np.zeros((len(P), 1))])
    k = len(square)
    return CurveNetwork(P, np.tile([0.0, 0.0, 1.0], (len(P), 1)),
                        [Curve(np.r_[np.arange(k), 0], boundary=True), Curve(np.r_[0, np.arange(k, len(P)), 0])])


def wrapped_band(shear=1.5, k=200, reverse=False):
    """A boundary loop on the unit cylinder that wraps 300 degrees round it, sheared along the
    axis: ``theta = 150 + 150 cos(phi)`` degrees, ``z = 0.5 sin(phi) + shear cos(phi)``,
    normals the cylinder's (outwards).

    Seen from its mean normal (theta = 150 degrees) the back of the band (|theta - 150| > 90)
    shows behind the front; with a shear the back's edges cross the front's, so the projected
    loop intersects itself. Without shear the projection folds but its boundary stays simple.
    """
    phi = 2 * np.pi * np.arange(k) / k
    th = np.deg2rad(150 + 150 * np.cos(phi))
    z = 0.5 * np.sin(phi) + shear * np.cos(phi)
    P = np.stack([np.cos(th), np.sin(th), z], 1)
    N = np.stack([np.cos(th), np.sin(th), 0 * z], 1)
    idx = np.r_[np.arange(k), 0]
    return CurveNetwork(P, N, [Curve(idx[::-1] if reverse else idx, boundary=True)])


def band_with_close_nodes(gap=1e-8):
    """The wrapped band cut into two boundary curves at its point 0 and at a new point ``gap``
    before it: nodes 0 and 200, joined one way by the whole band and the other by a curve of
    length ``gap``."""
    band = wrapped_band()
    P, N = band.points, band.normals
    k = len(P)
    near = P[0] + gap * (P[-1] - P[0]) / np.linalg.norm(P[-1] - P[0])
    return CurveNetwork(np.vstack([P, near]), np.vstack([N, N[:1]]),
                        [Curve(np.r_[np.arange(k), k], boundary=True), Curve([k, 0], boundary=True)])


def gradient_against_central_differences(fn, n0, eps: float, seed: int = 0):
    """For the loss ``sum(w * fn(n))`` with random weights ``w`` (the shape of ``fn(n0)``):
    ``(g, w, gap)``, ``g`` its gradient at ``n0`` and ``gap`` the relative difference between
    ``g . d`` and the central difference of step ``eps`` along a random direction ``d``."""
    import jax
    import jax.numpy as jnp

    rng = np.random.default_rng(seed)
    w = jnp.asarray(rng.standard_normal(np.shape(fn(n0))))
    d = jnp.asarray(rng.standard_normal(np.shape(n0)))
    loss = lambda n: jnp.sum(w * fn(n))  # noqa: E731
    g = jax.jit(jax.grad(loss))(n0)
    fd = float((loss(n0 + eps * d) - loss(n0 - eps * d)) / (2 * eps))
    return g, w, abs(float(jnp.sum(g * d)) - fd) / abs(fd)


def bunny_five_planes():
    """The bunny of pymeshlab's sample meshes cut by five evenly spaced planes a side (offset
    -0.011, ``examples.even_planes``): a network whose order at node 80 and near-concurrent
    nodes 54 and 56 the cycles' and the tessellation's tests look at. Skips without pymeshlab."""
    import pytest

    from curvejax import examples as ex

    pytest.importorskip("pymeshlab")
    V, F = ex.sample_mesh("bunny")
    return ex.section_network(V, F, ex.even_planes(V, 5, -0.011), every=3, name="bunny")[0]


def near_triple_crossing(d=1e-4, step=0.1):
    """A flat network on ``[0,2]^2`` (its boundary tagged, normals ``+z``) cut by ``y = 1``,
    ``x = 1`` and the line through ``(1 + d, 1)`` and ``(1, 1 + 2d)``: three curves that cross
    pairwise at three nodes ``d`` to ``2.2 d`` apart, sampled every ``step`` or less."""
    table, P = {}, []

    def index(p):
        key = tuple(np.round(p, 12))
        if key not in table:
            table[key] = len(P)
            P.append(p)
        return table[key]

    def line(corners):
        out = []
        for a, b in zip(corners[:-1], corners[1:]):
            a, b = np.asarray(a, float), np.asarray(b, float)
            k = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
            out += [index(a + (b - a) * t) for t in np.arange(k) / k]
        return out + [index(np.asarray(corners[-1], float))]

    a, b, c = (1, 1), (1 + d, 1), (1, 1 + 2 * d)
    bottom, top = (1.5 + d, 0), (0.5 + d, 2)
    ring = line([(0, 0), (1, 0), bottom, (2, 0), (2, 1), (2, 2), (1, 2), top, (0, 2), (0, 1), (0, 0)])
    curves = [Curve(ring, boundary=True), Curve(line([(0, 1), a, b, (2, 1)])),
              Curve(line([(1, 0), a, c, (1, 2)])), Curve(line([bottom, b, c, top]))]
    P = np.c_[np.array(P), np.zeros(len(P))]
    return CurveNetwork(P, np.tile([0.0, 0.0, 1.0], (len(P), 1)), curves)
