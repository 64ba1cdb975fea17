"""Sensor input (``sensors.py``): the ``.rawnet`` reader and its errors, positions from tangents
against closed-form truth, the loop closure, and derivatives of the surface in the tangents."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from curvejax import align, metrics, sensors
from curvejax.cli import main
from curvejax.errors import FormatError, NetworkError
from curvejax.io import read_net, read_network
from curvejax.sensor_fit import SensorsToVertices, correct_sensors
from curvejax.sensors import SensorCurve, Sensors, integrate, read_sensors, write_rawnet

from helpers import SHARED

RAWNET = SHARED / "data" / "lilium" / "lilium.rawnet"


def great_circles(radius=2.0, samples=40, seed=0, curves=(0, 1, 2)):
    """The sphere's three great circles as exact sensor data, irregularly sampled: ``(Sensors,
    positions (P,3))``, the positions in the Sensors' point order. Nodes ``+-e_k`` are ids
    ``2k, 2k+1``."""
    rng = np.random.default_rng(seed)
    E = np.eye(3)
    out = []
    for i, j in ((0, 1), (1, 2), (2, 0))[: len(curves)]:
        quarters = np.arange(5) * np.pi / 2
        inner = [np.sort(rng.uniform(a + 0.02, a + np.pi / 2 - 0.02, samples // 4)) for a in quarters[:4]]
        theta = np.sort(np.concatenate([quarters] + inner))
        p = np.outer(np.cos(theta), E[i]) + np.outer(np.sin(theta), E[j])
        t = np.outer(-np.sin(theta), E[i]) + np.outer(np.cos(theta), E[j])
        at = np.searchsorted(theta, quarters)
        ids = np.array([2 * i, 2 * j, 2 * i + 1, 2 * j + 1, 2 * i])
        out.append(SensorCurve(radius * theta, t, p, at, ids, closed=True))
    sn = Sensors(tuple(out))
    X = np.zeros((sn.n_points, 3))
    start = 0
    for c in sn.curves:
        X[sn.point[start:start + len(c.s)]] = radius * c.normals
        start += len(c.s)
    return sn, X


# -- integration -------------------------------------------------------------------------------


def test_exact_tangents_give_exact_positions():
    sn, X = great_circles()
    r = integrate(sn, "arc", origin=X[0])
    assert r.rule == "arc"
    assert np.abs(r.positions - X).max() < 1e-8
    assert np.abs(r.residuals).max() < 1e-12
    # 12 quarter arcs between 6 nodes: 12 - 6 + 1 independent loops, each closing exactly
    assert len(sn.segments()) == 12 and len(r.closure) == 7
    assert max(c.relative for c in r.closure) < 1e-13
    # three quarter arcs around an octant
    assert all(len(c.segments) == 3 and np.isclose(c.length, 3 * np.pi) for c in r.closure)
    # 'auto' prefers the rule that closes (forward Euler leaves O(h) misclosures)
    assert integrate(sn).rule == "arc"
    assert min(c.relative for c in integrate(sn, "forward").closure) > 1e-4


def test_closure_of_one_stretched_segment():
    sn, X = great_circles(radius=1.0)
    k = 5  # stretch the arc lengths of one quarter arc by 1 + eps: its chords grow by eps
    eps = 1e-3
    chords_of = sn.segments()[k]
    d = np.array(sensors.chords(sn.tangents, sn.ds, sn.edges, "arc"))
    d[chords_of] *= 1 + eps
    cl = sensors.closure(sn, d)
    quarter = np.sqrt(2.0)  # the chord of a quarter of the unit circle
    for c in cl:
        expect = eps * quarter if k in c.segments else 0.0
        assert abs(np.linalg.norm(c.misclosure) - expect) < 1e-12


def test_misclosure_is_spread_by_arc_length():
    # one closed curve (a unit circle), arc lengths off by random factors: the chords no longer
    # close, and the weighted fit spreads the misclosure m as residual -m ds_e / L per chord
    rng = np.random.default_rng(1)
    theta = np.linspace(0, 2 * np.pi, 33)
    p = np.stack([np.cos(theta), np.sin(theta), 0 * theta], 1)
    t = np.stack([-np.sin(theta), np.cos(theta), 0 * theta], 1)
    s = np.concatenate([[0.0], np.cumsum(np.diff(theta) * rng.uniform(0.9, 1.1, 32))])
    sn = Sensors((SensorCurve(s, t, p, np.array([0, 32]), np.array([0, 0]), closed=True),))
    r = integrate(sn, "arc")
    (c,) = r.closure
    assert np.linalg.norm(c.misclosure) > 1e-3 and np.isclose(c.length, s[-1])
    expect = -c.misclosure[None] * sn.ds[:, None] / c.length
    assert np.abs(r.residuals - expect).max() < 1e-12


def test_positions_are_a_differentiable_map_of_the_tangents():
    sn, X = great_circles(samples=16)
    integ = sensors.TangentIntegration(sn, "arc")
    w = jnp.asarray(np.random.default_rng(2).normal(size=(sn.n_points, 3)))
    loss = lambda T: jnp.sum(w * integ(T))  # noqa: E731
    T0 = jnp.asarray(sn.tangents)
    g = jax.grad(loss)(T0)
    dT = jnp.asarray(np.random.default_rng(3).normal(size=T0.shape))
    h = 1e-6
    fd = (loss(T0 + h * dT) - loss(T0 - h * dT)) / (2 * h)
    assert abs(float(jnp.sum(g * dT)) - float(fd)) < 1e-6 * max(1.0, abs(float(fd)))


# -- the lilium ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def lilium_sensors():
    if not RAWNET.is_file():
        pytest.skip(f"{RAWNET} is absent")
    return read_sensors(RAWNET)


def test_lilium_rawnet_matches_lilium_net(lilium_sensors):
    net = read_net(SHARED / "data" / "lilium" / "lilium.net")
    raw = read_network(RAWNET)
    assert raw.points.shape == net.points.shape
    assert all(np.array_equal(a.indices, b.indices) and a.boundary == b.boundary
               for a, b in zip(raw.curves, net.curves))
    R, t = align.kabsch(raw.points, net.points)
    err = np.linalg.norm(align.apply(R, t, raw.points) - net.points, axis=1)
    # the chords of lilium.net agree with the rawnet's arc lengths and tangents to within
    # 1e-2 of a step (measured 2.7e-3)
    assert err.max() < 1e-3 * net.median_spacing() * 10
    r = integrate(lilium_sensors)
    assert r.rule == "forward" and len(r.closure) == 4  # 8 segments, 5 nodes
    assert max(c.relative for c in r.closure) < 1e-6


def test_rawnet_round_trip(tmp_path, lilium_sensors):
    path = tmp_path / "copy.rawnet"
    write_rawnet(path, lilium_sensors)
    back = read_sensors(path)
    assert np.array_equal(back.tangents, lilium_sensors.tangents)
    assert np.array_equal(back.s, lilium_sensors.s) and np.array_equal(back.point, lilium_sensors.point)


# -- reader errors ------------------------------------------------------------------------------


def _edit(lines, fn):
    lines = list(lines)
    fn(lines)
    return "\n".join(lines) + "\n"


# each: an edit of lilium.rawnet's lines (0-based), the error, the line it names, and a phrase
# of the message saying what is wrong or what to do
BAD = [
    ("empty", lambda L: L.clear(), FormatError, 1, "empty"),
    ("curve count", lambda L: L.__setitem__(0, "three"), FormatError, 1, "number of curves"),
    ("boundary flag", lambda L: L.__setitem__(1, "2"), FormatError, 2, "must be 0 or 1"),
    ("node ids short", lambda L: L.__setitem__(5, "0 4 1 2"), FormatError, 6, "announces 5 nodes"),
    ("node position past the end", lambda L: L.__setitem__(4, "1 46 92 139 188"), FormatError, 5,
     "the curve has 187 samples"),
    ("sample row short", lambda L: L.__setitem__(10, " 0.1 0.2 0.3 0.4 0.5 0.6"), FormatError, 11,
     "seven numbers"),
    ("not a number", lambda L: L.__setitem__(10, L[10].replace("+", "x", 1)), FormatError, 11,
     "is not a number"),
    ("sample count too large", lambda L: L.__setitem__(6, "188"), FormatError, 195,
     "sample count on line 7 is too large"),
    ("sample count too small", lambda L: L.__setitem__(6, "186"), FormatError, 5,
     "the curve has 186 samples (line 7); fix the node positions or the sample count"),
    ("sample count too small, last sample no node",
     lambda L: (L.__setitem__(4, "1 46 92 139"), L.__setitem__(5, "0 4 1 2"), L.__setitem__(2, "0"),
                L.__setitem__(3, "4"), L.__setitem__(6, "186")),
     FormatError, 194, "more sample rows than its count"),
    ("truncated", lambda L: L.__delitem__(slice(300, None)), FormatError, 300, "the file ends"),
    ("extra data", lambda L: L.append("1 2 3"), FormatError, 427, "unexpected data"),
    ("arc length decreasing", lambda L: L.__setitem__(9, L[9].replace("+0.07988699", "+0.01")),
     NetworkError, 10, "does not increase"),
    ("zero tangent", lambda L: L.__setitem__(9, " +0.07988699 0 0 0 0 0 1"), NetworkError, 10,
     "tangent is zero"),
    ("reversed tangent", lambda L: L.__setitem__(9, " +0.07988699 +0.25904487 -0.96586528 +0.00016231"
                                                  " -0.93263775 -0.22777608 +0.27982995"),
     NetworkError, 10, "turns by 90 degrees or more"),
    ("not closed", lambda L: L.__setitem__(5, "0 4 1 2 3"), NetworkError, 2, "closed"),
    ("normal along the tangent", lambda L: L.__setitem__(9, " +0.07988699 -0.25904487 +0.96586528 -0.00016231"
                                                          " -0.25904487 +0.96586528 -0.00016231"),
     NetworkError, 10, "the normal is 0 degrees from the tangent"),
    ("node normals opposite", lambda L: L.__setitem__(7, " ".join(
        L[7].split()[:4] + [f"{-float(x):+.8f}" for x in L[7].split()[4:]])),
     NetworkError, 8, "on opposite sides of the surface"),
]


@pytest.mark.parametrize("name, edit, kind, line, phrase", BAD, ids=[b[0] for b in BAD])
def test_reader_errors_name_the_line_and_the_fix(tmp_path, shared, name, edit, kind, line, phrase):
    path = tmp_path / "bad.rawnet"
    path.write_text(_edit(RAWNET.read_text().split("\n")[:-1], edit))
    with pytest.raises(kind) as e:
        read_network(path)
    assert e.value.path == str(path) and e.value.line == line, str(e.value)
    assert phrase in e.value.message, str(e.value)


def test_node_normals_apart_warn_and_a_closed_curve_needs_three_samples(tmp_path):
    # a closed curve of two samples, both node 0: one distinct point
    path = tmp_path / "two.rawnet"
    path.write_text("1\n0\n1\n2\n1 2\n0 0\n2\n0 1 0 0 0 0 1\n1 1 0 0 0 0 1\n")
    with pytest.raises(NetworkError, match="curve 0 is closed but has 1 distinct sample"):
        read_network(path)
    # two great circles that measure their nodes' normals 40 degrees apart at one node
    sn, _ = great_circles(curves=(0, 1))
    c = sn.curves[0]
    N = c.normals.copy()
    k = int(c.node_at[0])
    N[k] = np.cos(np.radians(40)) * N[k] + np.sin(np.radians(40)) * np.cross(c.tangents[k], N[k])
    curves = (dataclasses.replace(c, normals=N),) + sn.curves[1:]
    with pytest.warns(UserWarning, match="measure one node with normals 40 degrees apart"):
        dataclasses.replace(sn, curves=curves)


def test_non_unit_tangents_warn_and_are_normalised(tmp_path, shared):
    lines = RAWNET.read_text().split("\n")[:-1]
    lines[9] = " +0.07988699  -0.51808974  +1.93173056  -0.00032462  -0.93263775  -0.22777608  +0.27982995"
    path = tmp_path / "long.rawnet"
    path.write_text("\n".join(lines) + "\n")
    with pytest.warns(UserWarning, match="tangents are not unit"):
        net = read_network(path)
    ref = read_network(RAWNET)
    assert np.abs(net.points - ref.points).max() < 1e-7


def test_network_errors_of_a_rawnet_name_its_lines(tmp_path, shared):
    # an open curve whose end meets no other curve: found by CurveNetwork, located in the file
    lines = RAWNET.read_text().split("\n")[:-1]
    lines[194], lines[196], lines[197], lines[198] = "0", "2", "1 52", "2 3"
    path = tmp_path / "dangling.rawnet"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(NetworkError) as e:
        read_network(path)
    assert e.value.path == str(path) and e.value.line == 195 and "dangling" in e.value.message


def test_cli_surfaces_a_rawnet_and_reports_bad_ones(tmp_path, shared, capsys):
    out = tmp_path / "lily.obj"
    assert main(["surface", str(RAWNET), "-o", str(out), "--spacing", "0.1"]) == 0
    assert out.stat().st_size > 0
    bad = tmp_path / "bad.rawnet"
    bad.write_text(_edit(RAWNET.read_text().split("\n")[:-1], lambda L: L.__setitem__(1, "2")))
    assert main(["surface", str(bad), "-o", str(tmp_path / "x.obj")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: {bad}, line 2:")
    assert not (tmp_path / "x.obj").exists()


# -- the surface as a function of the sensor data ---------------------------------------------


def test_surface_gradients_in_the_sensor_data_match_central_differences():
    sn, _ = great_circles(radius=1.0, samples=24)
    fn = SensorsToVertices(sn, spacing=0.15, rule="arc")
    V0 = fn(fn.t0, fn.n0)
    # at the measured data it is the pipeline's own surface
    assert float(jnp.abs(V0 - fn.normals_map(jnp.asarray(sn.network_normals()))).max()) < 1e-12
    rng = np.random.default_rng(0)
    w = jnp.asarray(rng.normal(size=V0.shape))
    loss = jax.jit(lambda T, N: jnp.sum(w * fn(T, N)))
    gT, gN = jax.grad(loss, argnums=(0, 1))(fn.t0, fn.n0)
    dT, dN = (jnp.asarray(rng.normal(size=fn.t0.shape)) for _ in range(2))
    h = 1e-5
    fd_T = (loss(fn.t0 + h * dT, fn.n0) - loss(fn.t0 - h * dT, fn.n0)) / (2 * h)
    fd_N = (loss(fn.t0, fn.n0 + h * dN) - loss(fn.t0, fn.n0 - h * dN)) / (2 * h)
    assert abs(float(jnp.sum(gT * dT) - fd_T)) < 1e-6 * abs(float(fd_T))
    assert abs(float(jnp.sum(gN * dN) - fd_N)) < 1e-6 * abs(float(fd_N))


# -- simulated sensors and their calibration ------------------------------------------------------


def _one_circle(radius=1.5, m=64):
    theta = np.linspace(0, 2 * np.pi, m + 1)
    p = radius * np.stack([np.cos(theta), np.sin(theta), 0 * theta], 1)
    t = np.stack([-np.sin(theta), np.cos(theta), 0 * theta], 1)
    n = np.stack([np.cos(theta), np.sin(theta), 0 * theta], 1)
    curve = SensorCurve(radius * theta, t, n, np.array([0, m]), np.array([0, 0]), closed=True)
    return Sensors((curve,)), p[:-1]


def test_simulated_scale_error_scales_the_curve():
    sn, X = _one_circle()
    noisy = sensors.simulate(sn, sensors.SensorNoise(scale=0.01), seed=4)
    k = noisy.curves[0].s[-1] / sn.curves[0].s[-1] - 1
    assert 1e-4 < abs(k) < 0.05
    r = integrate(noisy, "arc", origin=X[0])
    # exact tangents, arc lengths (1 + k) times too long: the circle grows about its first point
    assert np.abs(r.positions - (X[0] + (1 + k) * (X - X[0]))).max() < 1e-10


def test_simulated_angle_noise_has_its_rms():
    sn, _ = _one_circle(m=20000)
    noisy = sensors.simulate(sn, sensors.SensorNoise(angle=0.01), seed=5)
    cos = np.einsum("ij,ij->i", noisy.tangents, sn.tangents)
    ncos = np.einsum("ij,ij->i", noisy.normals, sn.normals)
    # both turn by the same rotation of RMS angle 0.01; a unit vector turned by a random
    # rotation vector w moves by |w x t|, whose mean square is 2/3 |w|^2
    assert abs(np.sqrt(np.mean(np.arccos(np.clip(cos, -1, 1)) ** 2)) - 0.01 * np.sqrt(2 / 3)) < 3e-4
    assert abs(np.sqrt(np.mean(np.arccos(np.clip(ncos, -1, 1)) ** 2)) - 0.01 * np.sqrt(2 / 3)) < 3e-4
    assert np.abs(np.einsum("ij,ij->i", noisy.tangents, noisy.normals)).max() < 1e-12


def test_correct_sensors_undoes_drift():
    sn, _ = great_circles(samples=24)
    noisy = sensors.simulate(sn, sensors.SensorNoise(drift=0.05), seed=6)
    # the drift is a rotation of rate r per curve: find it from the data and turn it back
    rates = []
    for c, c0 in zip(noisy.curves, sn.curves):
        R, _ = Rotation.align_vectors(np.stack([c.tangents[-2], c.normals[-2]]),
                                      np.stack([c0.tangents[-2], c0.normals[-2]]))
        rates.append(-R.as_rotvec() / (c.s[-2] - c.s[0]))
    fixed = correct_sensors(noisy, np.array(rates), np.ones(len(rates)))
    assert np.abs(fixed.tangents - sn.tangents).max() < 1e-10


@pytest.mark.slow
def test_calibrate_sensors_removes_drift_and_scale():
    import curvejax
    from curvejax import calibrate_sensors

    sn, X = great_circles(radius=1.0, samples=48)
    noisy = sensors.simulate(sn, sensors.SensorNoise(drift=np.radians(2.0), scale=0.01), seed=7)
    net = noisy.network(integrate(noisy, "arc", origin=X[0]).positions)
    rng = np.random.default_rng(8)
    targets = rng.normal(size=(40, 3))
    targets /= np.linalg.norm(targets, axis=1, keepdims=True)
    r = calibrate_sensors(noisy, targets, spacing=0.1, steps=60, rule="arc", origin=X[0])
    before = np.sqrt(np.mean(np.sum((net.points - X) ** 2, 1)))
    after = np.sqrt(np.mean(np.sum((r.network.points - X) ** 2, 1)))
    assert r.loss < 0.1 * r.loss0
    assert after < 0.3 * before
    plain = curvejax.surface(net, spacing=0.1)
    assert metrics.point_mesh_distance(X, r.surface.vertices, r.surface.faces).mean() < \
        0.3 * metrics.point_mesh_distance(X, plain.vertices, plain.faces).mean()


@pytest.mark.slow
def test_lilium_from_sensors_is_as_close_to_lilium_off(shared):
    from curvejax import read_mesh, surface

    V, F = read_mesh(SHARED / "data" / "lilium" / "lilium.off")
    d = {}
    for name in ("lilium.net", "lilium.rawnet"):
        s = surface(read_network(SHARED / "data" / "lilium" / name))
        d[name] = metrics.rigid_align(s.vertices, V, F)[2].mean()
    assert d["lilium.rawnet"] <= 1.5 * d["lilium.net"]


def test_forward_rule_integrates_polylines_exactly(lilium):
    sn = sensors.sensors_from_network(lilium)
    r = integrate(sn)
    assert r.rule == "forward"
    X = np.concatenate([lilium.points[c.indices] for c in lilium.curves])
    Y = r.positions[sn.point]
    # positions are fixed up to the translation only: the first point sits at the origin
    assert np.abs(Y - (X - X[0])).max() < 1e-12 * lilium.bounding_box_diagonal()
    assert max(c.relative for c in r.closure) < 1e-13
