"""Validation and derived structure of CurveNetwork (curvejax.network, paper Section 3)."""

import re
import warnings

import numpy as np
import pytest

from curvejax.errors import NetworkError
from curvejax.network import NORMAL_LENGTH_WARN, Curve, CurveNetwork


def square(n_side=3):
    """A planar square loop with ``n_side`` samples per side, normals +z, plus a diagonal.

    Corners 0..3 are points 0..3; the loop is curve 0 (closed); curve 1 is the open diagonal from
    corner 0 to corner 2 through the middle, so corners 0 and 2 are nodes.
    """
    corners = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    P = [corners]
    loop = []
    count = 4
    for k in range(4):
        a, b = corners[k], corners[(k + 1) % 4]
        s = np.linspace(0, 1, n_side + 1)[1:-1, None]
        P.append(a + s * (b - a))
        loop += [k] + list(range(count, count + len(s)))
        count += len(s)
    loop.append(0)
    P.append([[0.5, 0.5, 0.1]])
    diag = [0, count, 2]
    P = np.concatenate(P)
    N = np.tile([0.0, 0.0, 1.0], (len(P), 1))
    return P, N, [Curve(loop, boundary=True), Curve(diag)]


def test_square_is_valid_and_its_nodes_are_the_diagonal_ends():
    P, N, curves = square()
    net = CurveNetwork(P, N, curves)
    assert net.nodes.tolist() == [0, 2]
    assert net.curves[0].closed and not net.curves[1].closed
    assert net.curves[0].boundary and not net.curves[1].boundary
    assert np.array_equal(net.points, P) and np.array_equal(net.normals, N)


# -- validation errors name the curve and the point ----------------------------------------


@pytest.mark.parametrize("what", ["points", "normals"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_values_name_the_point(what, bad):
    P, N, curves = square()
    X = {"points": P, "normals": N}[what]
    X[5, 1] = bad
    word = {"points": "position", "normals": "normal"}[what]
    with pytest.raises(NetworkError, match=rf"point 5 has a {word} that is not finite"):
        CurveNetwork(P, N, curves)


def test_zero_normal_names_the_point():
    P, N, curves = square()
    N[6] = 0.0
    with pytest.raises(NetworkError, match=r"point 6 has a zero normal"):
        CurveNetwork(P, N, curves)


def test_tiny_but_nonzero_normal_is_zero():
    P, N, curves = square()
    N[6] = [0, 0, 1e-13]
    with pytest.raises(NetworkError, match=r"point 6 has a zero normal"):
        CurveNetwork(P, N, curves)


@pytest.mark.parametrize("index", [-1, 10_000])
def test_index_out_of_range_names_curve_and_position(index):
    P, N, curves = square()
    idx = curves[1].indices.copy()
    idx[1] = index
    with pytest.raises(NetworkError, match=rf"curve 1, position 1: point index {index} is out of range"):
        CurveNetwork(P, N, [curves[0], Curve(idx)])


def test_curve_of_one_point():
    P, N, curves = square()
    with pytest.raises(NetworkError, match=r"curve 2 has 1 point\(s\)"):
        CurveNetwork(P, N, [*curves, Curve([3])])


def test_duplicated_consecutive_points_name_positions_and_points():
    P, N, curves = square()
    idx = curves[0].indices
    # Point 5 repeated in place, and a distinct point that coincides with its neighbour.
    dup = np.insert(idx, 3, idx[2])
    with pytest.raises(NetworkError, match=rf"curve 0, positions 2 and 3 \(points {idx[2]} and {idx[2]}\)"):
        CurveNetwork(P, N, [Curve(dup, boundary=True), curves[1]])
    P2 = np.concatenate([P, P[idx[4]][None]])
    N2 = np.concatenate([N, N[:1]])
    twin = np.insert(idx, 5, len(P))  # a new point with the coordinates of idx[4]
    with pytest.raises(NetworkError, match=rf"curve 0, positions 4 and 5 \(points {idx[4]} and {len(P)}\)"):
        CurveNetwork(P2, N2, [Curve(twin, boundary=True), curves[1]])


def test_dangling_open_curve_names_curve_and_end():
    P, N, curves = square()
    # The diagonal stopped at the middle point: its end meets nothing.
    mid = curves[1].indices[1]
    with pytest.raises(NetworkError, match=rf"curve 1 is open and its end point {mid} meets no other curve"):
        CurveNetwork(P, N, [curves[0], Curve(curves[1].indices[:2])])


def test_lone_open_curve_dangles_at_its_start():
    P = np.array([[0, 0, 0], [1, 0, 0], [2, 0.5, 0]], float)
    N = np.tile([0, 0, 1.0], (3, 1))
    with pytest.raises(NetworkError, match=r"curve 0 is open and its end point 0 meets no other"):
        CurveNetwork(P, N, [Curve([0, 1, 2])])


def test_flipped_normals_name_the_sample():
    P, N, curves = square()
    k = 5  # position in the loop of the one flipped normal
    p = curves[0].indices[k]
    N[p] = np.array([0.1, 0.0, -1.0]) / np.sqrt(1.01)
    with pytest.raises(NetworkError) as e:
        CurveNetwork(P, N, curves)
    msg = str(e.value)
    assert re.search(rf"curve 0: the normals flip between positions {k - 1} and {k} ", msg), msg
    assert f"(points {curves[0].indices[k - 1]} and {p}" in msg
    # n.n' is reported with its value: (0,0,1).(0.1,0,-1)/|.| = -0.995
    assert "n.n' = -0.995" in msg


def test_perpendicular_normals_are_not_a_flip():
    P, N, curves = square()
    N[5] = [1.0, 0.0, 0.0]  # n.n' = 0 with both neighbours: allowed (< 0 only)
    CurveNetwork(P, N, curves)


def test_source_prefixes_the_messages():
    P, N, curves = square()
    N[4] = 0
    with pytest.raises(NetworkError, match=r"^some/file\.net: point 4 has a zero normal"):
        CurveNetwork(P, N, curves, source="some/file.net")


# -- normalisation of normals --------------------------------------------------------------


def unit_rows(k, seed=0):
    """Random unit rows that are fixed points of x/|x| (so bit-identity is a fair demand)."""
    rng = np.random.default_rng(seed)
    rows = []
    while len(rows) < k:
        n = rng.normal(size=3) + [0, 0, 4.0]
        n /= np.linalg.norm(n)
        if np.array_equal(n / np.linalg.norm(n), n):
            rows.append(n)
    return np.array(rows)


def test_unit_to_rounding_normals_stay_bit_identical():
    P, _, curves = square()
    N = unit_rows(len(P))
    # Also rows whose length is 1 to a few ulps but that x/|x| would change.
    rng = np.random.default_rng(1)
    changed = 0
    for i in range(len(P)):
        n = rng.normal(size=3) + [0, 0, 4.0]
        n /= np.linalg.norm(n)
        if not np.array_equal(n / np.linalg.norm(n), n) and abs(np.linalg.norm(n) - 1) <= 2.3e-16:
            N[i] = n
            changed += 1
    assert changed > 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        net = CurveNetwork(P, N, curves)
    assert np.array_equal(net.normals, N)
    assert net.normals is not N  # a copy, read-only
    assert not net.normals.flags.writeable


@pytest.mark.parametrize("scale", [1 + 0.5 * NORMAL_LENGTH_WARN, 1 - 0.5 * NORMAL_LENGTH_WARN, 1 + 1e-9])
def test_slightly_long_normals_are_normalised_silently(scale):
    P, N, curves = square()
    N = unit_rows(len(P))
    M = N.copy()
    M[3] *= scale
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        net = CurveNetwork(P, M, curves)
    # normalising is exact to rounding, a few units in the last place: how many depends on the
    # machine's vector instructions (numpy's norm), so compare to a few eps, not bits
    eps = np.finfo(float).eps
    assert abs(np.linalg.norm(net.normals[3]) - 1) <= 4 * eps
    np.testing.assert_allclose(net.normals[3], N[3], rtol=0, atol=4 * eps)
    assert np.array_equal(net.normals[np.arange(len(P)) != 3], N[np.arange(len(P)) != 3])


# 1e200 and up: the squares overflow, and the length taken naively is inf (the normal read as 0)
@pytest.mark.parametrize("scale", [1 + 2 * NORMAL_LENGTH_WARN, 1 - 2 * NORMAL_LENGTH_WARN, 3.0, 0.01,
                                   1e200, 1e300, 1.7e308])
def test_non_unit_normals_warn_and_are_normalised(scale):
    P, _, curves = square()
    N = unit_rows(len(P))
    M = N.copy()
    M[7] *= scale
    with pytest.warns(UserWarning, match=r"point 7 has length"):
        net = CurveNetwork(P, M, curves)
    np.testing.assert_allclose(np.linalg.norm(net.normals, axis=1), 1.0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(net.normals[7], N[7], rtol=0, atol=4 * np.finfo(float).eps)


def test_warning_threshold_is_relative_1e_3():
    assert NORMAL_LENGTH_WARN == 1e-3


# -- with_normals --------------------------------------------------------------------------


def test_with_normals_is_a_copy_with_new_normals():
    P, N, curves = square()
    net = CurveNetwork(P, N, curves, source="x.net")
    N2 = unit_rows(len(P), seed=3)
    other = net.with_normals(N2)
    assert other is not net
    assert np.array_equal(other.normals, N2)
    assert np.array_equal(net.normals, N)  # the original is untouched
    assert np.array_equal(other.points, net.points)
    assert len(other.curves) == len(net.curves)
    for a, b in zip(other.curves, net.curves):
        assert np.array_equal(a.indices, b.indices) and a.boundary == b.boundary
    assert other.source == "x.net"
    assert other.nodes.tolist() == net.nodes.tolist()


def test_with_normals_validates():
    P, N, curves = square()
    net = CurveNetwork(P, N, curves)
    N2 = N.copy()
    N2[5] = -N2[5]
    with pytest.raises(NetworkError, match=r"curve 0: the normals flip"):
        net.with_normals(N2)


# -- nodes ---------------------------------------------------------------------------------


def test_point_shared_by_two_curves_is_a_node_closing_repeat_is_not():
    # Two loops touching at point 0, plus a loop that meets nothing (points 6..8).
    P = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0], [0, -1, 0],
                  [5, 0, 0], [6, 0, 0], [6, 1, 0]], float)
    N = np.tile([0, 0, 1.0], (len(P), 1))
    a = Curve([1, 2, 0, 1])  # closing repeat of point 1, which is no node
    b = Curve([0, 3, 4, 5, 0])
    c = Curve([7, 8, 6, 7])  # meets nothing: its first point 7 is made a node
    net = CurveNetwork(P, N, [a, b, c])
    assert net.nodes.tolist() == [0, 7]
    assert net.nodes.dtype.kind == "i"


def test_lone_closed_curve_gets_its_first_point_as_node():
    t = 2 * np.pi * np.arange(7) / 7
    P = np.stack([np.cos(t), np.sin(t), 0 * t], 1)
    N = np.tile([0, 0, 1.0], (7, 1))
    net = CurveNetwork(P, N, [Curve([3, 4, 5, 6, 0, 1, 2, 3])])
    assert net.nodes.tolist() == [3]


def test_point_used_twice_by_one_open_curve_is_a_node():
    # A lasso 0 -> 1 -> 2 -> 3 -> 1 -> 4 passing twice through 1; a chord 4 -> 0 joins its ends.
    P = np.array([[0, 0, 0], [1, 0, 0], [2, 1, 0], [2, -1, 0], [3, 3, 0]], float)
    N = np.tile([0, 0, 1.0], (len(P), 1))
    net = CurveNetwork(P, N, [Curve([0, 1, 2, 3, 1, 4]), Curve([4, 0])])
    assert net.nodes.tolist() == [0, 1, 4]


def test_median_spacing_and_diagonal():
    P, N, curves = square(n_side=4)
    net = CurveNetwork(P, N, curves)
    # Loop steps are all 0.25; the diagonal's two steps are sqrt(0.5 + 0.01).
    assert net.median_spacing() == pytest.approx(0.25, abs=1e-15)
    assert net.bounding_box_diagonal() == pytest.approx(np.sqrt(2 + 0.01), abs=1e-15)
