"""Property tests that try to break the pipeline (hypothesis).

- Mutated and truncated ``.net`` files raise only :mod:`curvejax.errors` exceptions, through
  reading and the whole discrete part (resampling, cycles, Triangle).
- The surface moves with a rigid motion of the input and scales with it.
- Reversing curves or reordering them leaves the surface unchanged (vertices matched by
  position): the cycles start at a canonical half-edge (cycles.py), so Triangle sees the same
  polygons.
- A network of several components is surfaced as each component alone.
- The same input twice gives the same bytes out.

The examples are drawn deterministically (``derandomize``), so the suite does not flake; set
``CURVEJAX_FUZZ=N`` to draw N fresh random examples per test instead.
"""

import os
import subprocess
import sys
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

import curvejax
from curvejax import examples
from curvejax.cli import main
from curvejax.errors import CurvejaxError
from curvejax.io import read_net, write_net
from curvejax.network import Curve, CurveNetwork
from curvejax.model import discretize

_FUZZ = int(os.environ.get("CURVEJAX_FUZZ", "0"))


def fuzz_settings(examples_: int, deadline_ms: int):
    """``examples_`` deterministic examples, or ``CURVEJAX_FUZZ`` random ones."""
    return settings(max_examples=_FUZZ or examples_, derandomize=not _FUZZ, database=None,
                    deadline=deadline_ms, suppress_health_check=[HealthCheck.too_slow])


# -- mutated and truncated files -------------------------------------------------------------

#: Replacement tokens that still read: indices, counts and coordinates near and far.
NUMBERS = st.one_of(st.integers(-3, 450).map(str), st.floats(-1e3, 1e3).map(repr))
#: Replacement tokens: numbers of every kind, and garbage.
TOKENS = st.one_of(
    st.sampled_from(["0", "1", "2", "-1", "+3", "0.5", "nan", "-inf", "inf", "1e308", "-1e308",
                     "1e-320", "99999999999999999999", "x", "1,5", "0x10", "", "\u00e9", "\0"]),
    NUMBERS,
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)


@st.composite
def mutations(draw, text: str) -> bytes:
    """``text`` with one to three random edits of its lines and tokens, a quarter of them cut
    short anywhere, a tenth with random bytes inserted."""
    lines = [line.split() for line in text.split("\n")]
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(lines) - 1))
        kind = draw(st.sampled_from(["number", "number", "token", "token", "drop-token",
                                     "add-token", "drop-line", "copy-line", "swap-lines", "count"]))
        row = lines[i]
        if kind in ("number", "token") and row:
            row[draw(st.integers(0, len(row) - 1))] = draw(NUMBERS if kind == "number" else TOKENS)
        elif kind == "drop-token" and row:
            del row[draw(st.integers(0, len(row) - 1))]
        elif kind == "add-token":
            row.insert(draw(st.integers(0, len(row))), draw(TOKENS))
        elif kind == "drop-line":
            del lines[i]
        elif kind == "copy-line":
            lines.insert(i, list(row))
        elif kind == "swap-lines":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif kind == "count":  # a count or a flag (a line of one integer), off by a little
            counts = [j for j, r in enumerate(lines) if len(r) == 1 and r[0].isdigit()]
            if counts:
                j = draw(st.sampled_from(counts))
                lines[j] = [str(max(0, int(lines[j][0]) + draw(st.integers(-2, 2))))]
        if not lines:
            lines = [[]]
    data = "\n".join(" ".join(r) for r in lines).encode("utf-8", "surrogatepass")
    if draw(st.integers(0, 3)) == 0:
        data = data[: draw(st.integers(0, len(data)))]  # truncated anywhere
    if draw(st.integers(0, 9)) == 0:
        at = draw(st.integers(0, len(data)))
        data = data[:at] + draw(st.binary(min_size=1, max_size=3)) + data[at:]
    return data


def _net_text(tmp_path_factory, net, name):
    path = tmp_path_factory.mktemp("valid") / f"{name}.net"
    write_net(path, net)
    return path.read_text()


@pytest.fixture(scope="module")
def valid_texts(tmp_path_factory, lilium):
    """Valid ``.net`` texts: written by write_net from the examples, and lilium as shipped."""
    return {
        "sphere": _net_text(tmp_path_factory, examples.sphere(spacing=0.35), "sphere"),
        "torus": _net_text(tmp_path_factory, examples.torus(grid=(3, 3), spacing=0.9), "torus"),
        "lilium": open(lilium.source).read(),
    }


@pytest.mark.parametrize("base", ["sphere", "torus", "lilium"])
@fuzz_settings(60, 20_000)
@given(data=st.data())
def test_mutated_files_raise_only_curvejax_errors(tmp_path_factory, valid_texts, base, data):
    content = data.draw(mutations(valid_texts[base]), label="file")
    path = tmp_path_factory.getbasetemp() / f"mutated-{base}.net"
    path.write_bytes(content)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # non-unit normals are data, normalised with a warning
        try:
            discretize(read_net(path))
        except CurvejaxError as e:
            assert str(e).startswith(str(path)) or "spacing" in str(e), str(e)


# -- rigid motions and scaling ---------------------------------------------------------------


QUATERNIONS = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 0.1)


@pytest.fixture(scope="module")
def lilium_surfaces(lilium):
    """Lilium at a coarse spacing, with hard and with soft constraints."""
    h = 0.08
    return {w: curvejax.surface(lilium, spacing=h, soft_weight=w) for w in (None, 1.0)}, h


@pytest.mark.parametrize("soft_weight", [None, 1.0])
@fuzz_settings(4, None)
@given(q=QUATERNIONS, t=st.lists(st.floats(-10, 10), min_size=3, max_size=3),
       k=st.floats(0.05, 20))
def test_surface_moves_and_scales_with_the_input(lilium, lilium_surfaces, soft_weight, q, t, k):
    surfaces, h = lilium_surfaces
    a = surfaces[soft_weight]
    R = Rotation.from_quat(q).as_matrix()  # normalises q
    moved = CurveNetwork(k * lilium.points @ R.T + t, lilium.normals @ R.T, lilium.curves)
    b = curvejax.surface(moved, spacing=k * h, soft_weight=soft_weight)
    np.testing.assert_array_equal(b.faces, a.faces)  # the same triangulation
    size = k * lilium.bounding_box_diagonal()
    np.testing.assert_allclose(b.vertices, k * a.vertices @ R.T + t, rtol=0,
                               atol=1e-9 * size)
    # N* comes from the last round's metric: a vertex off by e turns its faces' normals by about
    # e / spacing (with soft constraints and rounds measured 1.2e-9 here, positions 2.3e-10 of
    # the size, for k = 1/16 and a shift of 4.3: rounding of the shifted coordinates)
    np.testing.assert_allclose(b.normals, a.normals @ R.T, rtol=0,
                               atol=1e-9 * lilium.bounding_box_diagonal() / h)


# -- curve order and direction ---------------------------------------------------------------


def assert_same_mesh(a, b, size, tol=1e-9, normal_tol=None):
    """The meshes ``a = (V, F, N*)`` and ``b`` are the same up to vertex numbering: every vertex
    of ``a`` has one of ``b`` within ``tol * size``, one to one, with the same normal N* (within
    ``normal_tol``, default ``tol``), and the faces correspond, orientation included."""
    (Va, Fa, Na), (Vb, Fb, Nb) = a, b
    assert Va.shape == Vb.shape and Fa.shape == Fb.shape
    d, match = cKDTree(Vb).query(Va)
    assert d.max() <= tol * size, d.max()
    assert len(np.unique(match)) == len(match)
    np.testing.assert_allclose(Nb[match], Na, rtol=0, atol=tol if normal_tol is None else normal_tol)

    def oriented(F):  # each face rotated to start at its smallest vertex
        turn = (np.arange(3) + np.argmin(F, axis=1)[:, None]) % 3
        return set(map(tuple, np.take_along_axis(F, turn, axis=1).tolist()))

    assert oriented(match[Fa]) == oriented(Fb)


def mesh(s):
    return s.vertices, s.faces, s.normals


def rearranged(net: CurveNetwork, order, reverse) -> CurveNetwork:
    curves = [net.curves[i] for i in order]
    curves = [c.reversed() if r else c for c, r in zip(curves, reverse)]
    return CurveNetwork(net.points, net.normals, curves)


@pytest.fixture(scope="module")
def reference_networks(lilium):
    """Networks with open and closed curves, boundary and interior ones, and their surfaces."""
    nets = {"lilium": (lilium, 0.08), "torus": (examples.torus(grid=(3, 3), spacing=0.6), 0.6)}
    return {name: (net, h, curvejax.surface(net, spacing=h)) for name, (net, h) in nets.items()}


@pytest.mark.parametrize("name", ["lilium", "torus"])
@fuzz_settings(5, None)
@given(data=st.data())
def test_curve_order_and_direction_do_not_change_the_surface(reference_networks, name, data):
    net, h, s = reference_networks[name]
    n = len(net.curves)
    order = data.draw(st.permutations(range(n)), label="order")
    reverse = data.draw(st.lists(st.booleans(), min_size=n, max_size=n), label="reverse")
    t = curvejax.surface(rearranged(net, order, reverse), spacing=h)
    assert_same_mesh(mesh(s), mesh(t), net.bounding_box_diagonal())


# -- several components ----------------------------------------------------------------------


def union(*nets: CurveNetwork) -> CurveNetwork:
    """The networks side by side as one network of several components."""
    offsets = np.cumsum([0] + [len(n.points) for n in nets])
    curves = [Curve(c.indices + o, c.boundary) for n, o in zip(nets, offsets) for c in n.curves]
    return CurveNetwork(np.concatenate([n.points for n in nets]),
                        np.concatenate([n.normals for n in nets]), curves)


def sphere_beside_petal(lilium, h, **options):
    """A sphere and the lily petal (of another size) side by side: the network, its surface and
    each one's surface alone, with ``options``."""
    sphere = examples.sphere(radius=0.5, spacing=h)
    petal = CurveNetwork(lilium.points + [2.0, 0, 0], lilium.normals, lilium.curves)
    net = union(sphere, petal)
    alone = [curvejax.surface(n, spacing=h, **options) for n in (sphere, petal)]
    return net, curvejax.surface(net, spacing=h, **options), alone


def assert_surfaced_as_each_alone(both, alone, h, tol=1e-9):
    """The one mesh ``both`` is the meshes ``alone`` side by side (size 4: the pair's extent),
    to ``tol`` of it."""
    V = np.concatenate([s.vertices for s in alone])
    offsets = np.cumsum([0] + [len(s.vertices) for s in alone])
    F = np.concatenate([s.faces + o for s, o in zip(alone, offsets)])
    N = np.concatenate([s.normals for s in alone])
    # after rounds N* is the last round's, from the metric of a surface that the two solves
    # round differently: a vertex off by e turns the normals by about e / h (measured 3e-9)
    assert_same_mesh((V, F, N), mesh(both), size=4.0, tol=tol, normal_tol=tol * 4.0 / h)


def test_components_are_surfaced_as_each_alone(lilium, lilium_surfaces):
    """A sphere and a lily petal (of another size) side by side: the one mesh is the two
    surfaces of each alone. Soft constraints and the uniform energy take their scales (the
    area of V*, the mean vertex area) per component for this."""
    _, h = lilium_surfaces  # the petal alone has the shapes of lilium_surfaces: jit compiles less
    _, both, alone = sphere_beside_petal(lilium, h, soft_weight=1.0, energy="uniform")
    # soft constraints round more: the petal moved by 2 (as here) and moved back differs by
    # 1.1e-10 on the paper's surface and up to 4.3e-9 after its rounds with these options, against
    # 1.6e-13 with hard ones (a script outside the package); so the petal beside the sphere,
    # whose coordinates are moved so, differs from the petal alone by 2.7e-9 and, with the
    # splines of make_interp_spline (the same to 1e-15), 1.1e-8
    assert_surfaced_as_each_alone(both, alone, h, tol=1e-8)


def test_components_take_their_own_refinement_rounds(lilium, lilium_surfaces):
    """The sphere takes its one round with the fitted ``N*`` (``algebraic.py``; none after it
    could be taken) and the petal more: side by side, each takes its own, by its own steps,
    size and fits, in ``surface`` and in the differentiable map alike."""
    _, h = lilium_surfaces
    net, both, alone = sphere_beside_petal(lilium, h)
    counts = list(both.rounds)
    assert counts == [s.rounds[0] for s in alone]
    assert counts[0] == 1 and counts[1] > 1
    assert_surfaced_as_each_alone(both, alone, h)
    fn, n0 = curvejax.normals_to_vertices(net, spacing=h)
    assert fn.model.rounds.rounds == counts[1]
    assert fn.model.rounds.propagate  # the petal's N* is propagated, the sphere's fitted
    np.testing.assert_allclose(np.asarray(fn(n0)), both.vertices, rtol=0, atol=1e-11)


# -- determinism -----------------------------------------------------------------------------


def test_same_input_gives_the_same_bytes(tmp_path, lilium):
    """Twice in this process and once in a fresh one: the same mesh file, byte for byte."""
    argv = ["surface", lilium.source, "--spacing", "0.08", "--soft-weight", "1", "-o"]
    outs = [tmp_path / f"{k}.obj" for k in range(3)]
    for out in outs[:2]:
        assert main(argv + [str(out)]) == 0
    subprocess.run([sys.executable, "-m", "curvejax.cli", *argv, str(outs[2])], check=True,
                   capture_output=True)
    data = [p.read_bytes() for p in outs]
    assert data[0] == data[1] == data[2]
    assert len(data[0]) > 10_000
