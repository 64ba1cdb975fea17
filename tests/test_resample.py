"""Segments, cubic-spline resampling and the sparse map S (curvejax.resample, paper Section 3.3).

Measured on this code (seed 0 examples): the resampled sphere points lie on the unit sphere to
3.1e-7 (input spacing 0.0255), the torus points on the torus to 1.25e-5 and their normals within
5.1e-6 of the exact ones (input spacing 0.114): cubic-spline accuracy, ~ gap^4 curvature^3.
"""

import re

import numpy as np
import pytest
import scipy.sparse as sp

from curvejax import examples as ex
from curvejax.errors import NetworkError, OptionError
from curvejax.network import Curve, CurveNetwork
from curvejax.model import discretize
from curvejax.resample import MAX_VERTICES, resample

TABLE1_SPACING = 0.0255


@pytest.fixture(scope="module")
def sphere():
    return ex.sphere()


@pytest.fixture(scope="module")
def sphere_rs(sphere):
    return resample(sphere, TABLE1_SPACING)


@pytest.fixture(scope="module")
def torus():
    return ex.torus()


@pytest.fixture(scope="module")
def torus_rs(torus):
    return resample(torus, ex.TORUS_SPACING)


def torus_distance(X, R=4.0, r=2.0):
    """Signed distance to the torus ``(R - sqrt(x^2+y^2))^2 + z^2 = r^2``."""
    return np.hypot(R - np.hypot(X[:, 0], X[:, 1]), X[:, 2]) - r


def torus_normal(X, R=4.0):
    rho = np.hypot(X[:, 0], X[:, 1])
    d = X - np.stack([R * X[:, 0] / rho, R * X[:, 1] / rho, 0 * rho], 1)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def normalize(X):
    return X / np.linalg.norm(X, axis=1, keepdims=True)


def segment_gaps(rs, seg):
    return np.linalg.norm(np.diff(rs.points[seg.vertices], axis=0), axis=1)


# -- structure -----------------------------------------------------------------------------


def test_sphere_has_table_1s_738_curve_vertices(sphere_rs):
    assert len(sphere_rs.points) == 738
    assert sphere_rs.n_nodes == 6
    assert len(sphere_rs.segments) == 12
    # 12 quarter circles of length pi/2, each round((pi/2)/h) = 62 intervals.
    assert [len(s.vertices) - 1 for s in sphere_rs.segments] == [round(np.pi / 2 / TABLE1_SPACING)] * 12


def test_torus_intervals_per_segment_are_rounded_arc_over_spacing(torus_rs):
    h = ex.TORUS_SPACING
    meridian = 2 * np.pi * 2.0 / 4  # a quarter of a circle of radius r = 2
    parallels = [2 * np.pi * (4.0 + 2.0 * np.cos(v)) / 4 for v in np.pi / 2 * np.arange(4)]
    want = [round(meridian / h)] * 16 + [round(a / h) for a in parallels for _ in range(4)]
    assert [len(s.vertices) - 1 for s in torus_rs.segments] == want  # 28 and 83, 55, 28, 55
    assert len(torus_rs.points) == 16 + sum(w - 1 for w in want) == 1316


def test_nodes_first_and_exactly_at_their_input_positions(sphere, sphere_rs):
    rs = sphere_rs
    assert np.array_equal(rs.node_points, sphere.nodes)
    assert np.array_equal(rs.points[: rs.n_nodes], sphere.points[rs.node_points])  # bitwise
    assert np.array_equal(rs.normals[: rs.n_nodes], sphere.normals[rs.node_points])
    vid = {int(p): i for i, p in enumerate(rs.node_points)}
    for s in rs.segments:
        assert s.start == vid[int(s.samples[0])] and s.end == vid[int(s.samples[-1])]
        # Interior vertices are numbered after the nodes, consecutively per segment.
        assert np.all(s.vertices[1:-1] >= rs.n_nodes)
        assert np.array_equal(np.diff(s.vertices[1:-1]), np.ones(len(s.vertices) - 3, dtype=int))
    # Every curve vertex is in exactly one segment's interior or is a node.
    inner = np.concatenate([s.vertices[1:-1] for s in rs.segments])
    assert np.array_equal(np.sort(inner), np.arange(rs.n_nodes, len(rs.points)))


def test_segments_follow_their_curves(sphere, sphere_rs):
    for s in sphere_rs.segments:
        c = sphere.curves[s.curve]
        assert not s.boundary
        body = list(c.indices[:-1])
        i = body.index(int(s.samples[0]))
        # The samples are a consecutive run of the (closed) curve.
        assert s.samples.tolist() == [body[(i + j) % len(body)] for j in range(len(s.samples))]
    assert [s.curve for s in sphere_rs.segments] == [0] * 4 + [1] * 4 + [2] * 4


# -- geometry on the sphere ----------------------------------------------------------------


def test_sphere_points_on_the_sphere_to_spline_accuracy(sphere_rs):
    dev = np.abs(np.linalg.norm(sphere_rs.points, axis=1) - 1).max()
    assert dev < 5e-7  # measured 3.1e-7
    assert dev > 1e-9  # a spline, not the circle itself: the check can see errors


def test_sphere_normals_unit_and_exact(sphere_rs):
    N = sphere_rs.normals
    assert np.abs(np.linalg.norm(N, axis=1) - 1).max() < 1e-15
    assert np.abs(N - normalize(sphere_rs.points)).max() < 1e-6


def test_sphere_spacing_uniform_along_each_segment(sphere_rs):
    for s in sphere_rs.segments:
        g = segment_gaps(sphere_rs, s)
        assert g.max() / g.min() < 1 + 1e-4  # measured 1 + 2.4e-6
        # The chord of an arc pi/2 / n of the unit circle.
        n = len(g)
        np.testing.assert_allclose(g, 2 * np.sin(np.pi / 4 / n), rtol=1e-5)


def test_S_maps_points_and_is_a_partition_of_unity(sphere, sphere_rs):
    S = sphere_rs.S
    assert sp.issparse(S) and S.shape == (738, len(sphere.points))
    assert np.array_equal(S @ sphere.points, sphere_rs.points)
    assert np.abs(np.asarray(S.sum(axis=1)).ravel() - 1).max() < 1e-12
    # Node rows are exactly unit rows.
    nodes = S[: sphere_rs.n_nodes].toarray()
    assert np.array_equal(nodes, np.eye(len(sphere.points))[sphere.nodes])


def test_S_rows_use_their_segments_samples_only(sphere_rs):
    S = sphere_rs.S.tocsr()
    for s in sphere_rs.segments:
        for v in s.vertices[1:-1]:
            cols = S.indices[S.indptr[v] : S.indptr[v + 1]]
            assert set(cols.tolist()) <= set(s.samples.tolist())


def test_S_is_linear_in_the_normals(sphere, sphere_rs):
    """Perturbed normals resample through the same S: normalize(S @ n) is the result."""
    bent = ex.perturb_normals(sphere, 15, seed=2)
    rs = resample(bent, TABLE1_SPACING)
    assert (rs.S != sphere_rs.S).nnz == 0  # S depends on the positions only
    assert np.array_equal(rs.points, sphere_rs.points)
    np.testing.assert_array_equal(rs.normals, normalize(sphere_rs.S @ bent.normals))
    assert np.abs(np.linalg.norm(rs.normals, axis=1) - 1).max() < 1e-15


# -- the torus -----------------------------------------------------------------------------


def test_torus_points_on_the_torus_to_spline_accuracy(torus_rs):
    d = np.abs(torus_distance(torus_rs.points)).max()
    assert d < 2e-5  # measured 1.25e-5
    assert d > 1e-8


def test_torus_normals_unit_and_exact(torus_rs):
    N = torus_rs.normals
    assert np.abs(np.linalg.norm(N, axis=1) - 1).max() < 1e-15
    assert np.abs(N - torus_normal(torus_rs.points)).max() < 1e-5  # measured 5.1e-6


def test_torus_spacing_uniform_and_S(torus, torus_rs):
    for s in torus_rs.segments:
        g = segment_gaps(torus_rs, s)
        assert g.max() / g.min() < 1 + 1e-4  # measured 1 + 7.9e-6
    S = torus_rs.S
    assert np.array_equal(S @ torus.points, torus_rs.points)
    np.testing.assert_array_equal(torus_rs.normals, normalize(S @ torus.normals))
    assert np.abs(np.asarray(S.sum(axis=1)).ravel() - 1).max() < 1e-12


def test_coarser_spacing_keeps_the_geometry(sphere):
    rs = resample(sphere, 0.1)
    assert len(rs.points) == 6 + 12 * (round(np.pi / 2 / 0.1) - 1)
    assert np.abs(np.linalg.norm(rs.points, axis=1) - 1).max() < 5e-7


# -- a lone circle: one node, periodic spline ----------------------------------------------


def lone_circle(k=48, seed=0, boundary=True):
    rng = np.random.default_rng(seed)
    gaps = np.exp(0.3 * rng.standard_normal(k))
    t = 2 * np.pi * np.concatenate([[0.0], np.cumsum(gaps)[:-1]]) / gaps.sum()
    P = np.stack([np.cos(t), np.sin(t), 0 * t], 1)
    N = np.tile([0.0, 0.0, 1.0], (k, 1))
    return CurveNetwork(P, N, [Curve(np.r_[np.arange(k), 0], boundary=boundary)])


def test_lone_circle_resamples_periodically():
    net = lone_circle()
    rs = resample(net, 0.05)
    assert rs.n_nodes == 1 and len(rs.segments) == 1
    s = rs.segments[0]
    assert s.start == s.end == 0
    assert len(rs.points) == round(2 * np.pi / 0.05)  # 126 intervals, the node once
    r = np.hypot(rs.points[:, 0], rs.points[:, 1])
    # Measured 1.43e-5 (in the largest input gap, 0.22 rad, which ends at the node); a
    # not-a-knot spline through the same samples is off by 6.8e-5 there.
    assert np.abs(r - 1).max() < 3e-5
    assert np.abs(rs.points[:, 2]).max() == 0
    g = segment_gaps(rs, s)
    assert g.max() / g.min() < 1 + 1e-4


# -- bad spacings and the oversize guard ---------------------------------------------------


@pytest.mark.parametrize("spacing", [0.0, -0.1, np.nan, np.inf])
def test_bad_spacing(sphere, spacing):
    with pytest.raises(OptionError, match="spacing must be a positive number"):
        resample(sphere, spacing)


def test_oversize_guard_suggests_a_spacing(sphere):
    with pytest.raises(OptionError) as e:
        resample(sphere, 1e-5)
    m = re.search(r"use a spacing of ([0-9.e+-]+) or more", str(e.value))
    assert m, str(e.value)
    suggested = float(m.group(1))
    length = sum(np.linalg.norm(np.diff(sphere.points[c.indices], axis=0), axis=1).sum() for c in sphere.curves)
    assert length == pytest.approx(6 * np.pi, rel=1e-3)
    # The suggestion is (to its 3 digits) the smallest spacing the guard lets through.
    assert length / (suggested * 1.01) <= MAX_VERTICES / 8 < length / (suggested * 0.99)
    # discretize stops at the same guard (that it does so before building anything is
    # tests/test_tessellate.py::test_discretize_at_a_tiny_spacing_is_refused_before_resampling).
    with pytest.raises(OptionError, match="use a spacing of"):
        discretize(sphere, 1e-5)


def test_spline_far_longer_than_its_samples_is_refused():
    """A node far off its curve makes the chord-length spline overshoot wildly (found by the
    property tests: a lilium node moved 252 units made 2e6 curve vertices in a minute, past the
    size guard, which then measured chords). The guard now measures the splines, and a spline
    over twice its samples' length is an error naming the curve and its longest step.

    A unit circle as two half circles, nodes 0 and 20; node 0 moved to x = 5 stretches the upper
    half's spline 1.3 times (allowed), to x = 20 3.1 times (measured)."""
    t = np.linspace(0, 2 * np.pi, 41)[:-1]
    P = np.stack([np.cos(t), np.sin(t), 0 * t], 1)
    N = np.tile([0, 0, 1.0], (40, 1))
    halves = [Curve(np.arange(21), boundary=True), Curve(np.r_[np.arange(20, 40), 0], boundary=True)]
    for far, ok in [(5.0, True), (20.0, False)]:
        P[0] = [far, 0, 0]
        net = CurveNetwork(P, N, halves)
        if ok:
            resample(net, 0.1)
            continue
        with pytest.raises(NetworkError, match=r"^curve 0 between nodes 0 and 20: the spline through "
                                               r"its samples is 3.12 times as long as they are.*longest "
                                               r"step is from point 0 to point 1: check those"):
            resample(net, 0.1)


def test_nodes_far_closer_than_the_spacing_are_joined_into_one():
    """Three curves crossing a flat square pairwise at nodes 1e-4 to 2.2e-4 apart: at spacing
    0.1 (NODE_MERGE of it: 1e-3) the three are one node, the smallest input point among them,
    every curve through it; the surface is the plane to the last bit and no face is degenerate.
    At spacing 0.005 (tolerance 5e-5) they stay three nodes."""
    from helpers import near_triple_crossing

    import curvejax
    from curvejax.resample import NODE_MERGE

    net = near_triple_crossing(d=1e-4)
    P = net.points
    close = [i for i in net.nodes if np.linalg.norm(P[i, :2] - [1, 1]) < 1e-3]
    apart = [np.linalg.norm(P[i] - P[j]) for i in close for j in close if i < j]
    assert len(close) == 3 and NODE_MERGE * 0.005 < min(apart) and max(apart) < NODE_MERGE * 0.1
    rs = resample(net, 0.1)
    assert rs.n_nodes == len(net.nodes) - 2
    kept = min(close)
    assert kept in rs.node_points and not set(close) - {kept} & set(rs.node_points)
    k = int(np.flatnonzero(rs.node_points == kept)[0])
    assert np.array_equal(rs.points[k], P[kept])
    through = {s.curve for s in rs.segments if k in (s.start, s.end)}
    assert through == {1, 2, 3}
    assert all(np.isin(s.samples[[0, -1]], rs.node_points).all() for s in rs.segments)

    s = curvejax.surface(net, spacing=0.1)
    assert np.abs(s.vertices[:, 2]).max() == 0.0
    e1 = s.vertices[s.faces[:, 1]] - s.vertices[s.faces[:, 0]]
    e2 = s.vertices[s.faces[:, 2]] - s.vertices[s.faces[:, 0]]
    assert np.abs(np.cross(e1, e2)[:, 2]).min() > 1e-3 * 0.1**2
    # the square's area (the ring's splines round its corners outwards, by up to 6e-4)
    assert np.isclose(np.abs(np.cross(e1, e2)[:, 2]).sum() / 2, 4.0, rtol=1e-4)

    assert resample(net, 0.005).n_nodes == len(net.nodes)


def test_the_differentiable_map_of_a_network_with_joined_nodes():
    """The three near-concurrent crossings of the flat square, joined at spacing 0.1: the map
    from input normals gives ``surface``'s vertices, its gradient matches central differences,
    and the two joined nodes' own normals (which no resampled vertex uses) get none of it."""
    from helpers import gradient_against_central_differences, near_triple_crossing

    import curvejax

    net = near_triple_crossing(d=1e-4)
    fn, n0 = curvejax.normals_to_vertices(net, spacing=0.1)
    np.testing.assert_array_equal(np.asarray(fn(n0)), curvejax.surface(net, spacing=0.1).vertices)
    g, _, gap = gradient_against_central_differences(fn, n0, 1e-5)
    assert gap < 1e-6
    close = sorted(i for i in net.nodes if np.linalg.norm(net.points[i, :2] - [1, 1]) < 1e-3)
    g = np.abs(np.asarray(g)[close]).sum(1)
    assert g[0] > 1e-3 and g[1] == g[2] == 0.0


# -- samples far closer together than their neighbours (a sensor that pauses) ------------------


def paused_circle(pause_turn_deg=3.0, k=60):
    """The unit circle in the xy-plane, ``k`` evenly spaced samples, normals tilted from +z
    towards the outward radial by ``phi(t) = 0.3 sin 2t``; at sample 20 the sensor pauses:
    two more samples 1e-4 rad further along, their normals turned by -+``pause_turn_deg``
    about the tangent from the exact ones (the first at -, the last at +)."""

    def normal(t, phi):
        return np.stack([np.sin(phi) * np.cos(t), np.sin(phi) * np.sin(t), np.cos(phi)], 1)

    t = 2 * np.pi * np.arange(k) / k
    t = np.sort(np.concatenate([t, t[20] + np.array([1e-4, 2e-4])]))
    phi = 0.3 * np.sin(2 * t)
    phi[20:23] += np.deg2rad(pause_turn_deg) * np.array([-1.0, 0.0, 1.0])
    P = np.stack([np.cos(t), np.sin(t), 0 * t], 1)
    return CurveNetwork(P, normal(t, phi), [Curve(np.r_[np.arange(k + 2), 0], boundary=True)]), normal


def test_a_sensor_pause_does_not_swing_the_resampled_normals(monkeypatch):
    """Three samples 1e-4 rad apart, normals 3 degrees apart each, between neighbours 0.1 rad
    away: fitted as one sample (their mean, whose normal is the exact one), the resampled
    normals stay within 0.01 degrees of the exact field everywhere (measured 0.0008). The cubic
    spline through all three swung by 86.8 degrees beside them (``SAMPLE_MERGE`` 0)."""
    import curvejax.resample as R

    net, normal = paused_circle()

    def worst_degrees():
        rs = resample(net, 0.05)
        t = np.arctan2(rs.points[:, 1], rs.points[:, 0])
        exact = normal(t, 0.3 * np.sin(2 * t))
        return np.degrees(np.arccos(np.clip(np.sum(rs.normals * exact, 1), -1, 1))).max()

    assert worst_degrees() < 0.01
    monkeypatch.setattr(R, "SAMPLE_MERGE", 0.0)
    assert worst_degrees() > 30


def test_merged_samples_keep_the_ends_and_leave_even_runs():
    """``_merged_samples``: a cluster far tighter than the steps beside it is one row, the mean; a
    cluster at an end (a node) is that end alone; a run of evenly close samples, however close,
    is left as it is; rows sum to one; reversing the samples reverses the groups."""
    from curvejax.resample import _fitted, _merged_samples

    x = np.concatenate([[0.0, 0.001], [0.5, 0.501, 0.502], 1.0 + 0.015 * np.arange(20), [1.6, 1.6005]])
    X = np.stack([x, 0 * x, 0 * x], 1)
    A = _merged_samples(X)
    np.testing.assert_allclose(A.sum(1), 1.0)
    assert A.shape == (23, len(x))
    assert A[0, 0] == 1.0 and A[-1, -1] == 1.0  # the end nodes exact, their close neighbours dropped
    np.testing.assert_allclose((A @ X)[1, 0], 0.501)  # the three around 0.5: their mean
    np.testing.assert_array_equal((A @ X)[2:-1, 0], x[5:25])  # the even run: every sample
    np.testing.assert_array_equal(_merged_samples(X[::-1]), A[::-1, ::-1])
    np.testing.assert_allclose(_fitted(A, X), A @ X, rtol=0, atol=1e-15)
    even = X[5:25]  # evenly sampled: every sample its own group, fitted as it is
    np.testing.assert_array_equal(_merged_samples(even), np.eye(len(even)))
    np.testing.assert_array_equal(_fitted(_merged_samples(even), even), even)


def test_lilium_curve_normals_follow_its_samples(lilium):
    """The lilium's sensor paused at a few points: three samples 0.5% of the median spacing
    apart, normals 4-5 degrees apart, between steps of 1.3 spacings. Fitted as one, every
    resampled normal is within 16 degrees of one of its two nearest input samples' normals
    (measured 10.3 at the default spacing and 14.8 at half of it, beside node 0, where a step of
    0.13 spacings lies between steps of 1.6 and 0.25); the spline through the pauses' samples had
    put normals 70.7 and 71.2 degrees off both."""
    from scipy.spatial import cKDTree

    N = normalize(np.asarray(lilium.normals))
    tree = cKDTree(lilium.points)
    for h in (lilium.median_spacing(), 0.5 * lilium.median_spacing()):
        rs = resample(lilium, h)
        nearest = tree.query(rs.points, k=2)[1]
        cos = np.einsum("ikj,ij->ik", N[nearest], rs.normals).max(1)
        assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 16.0
