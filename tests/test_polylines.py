"""OBJ polyline networks (curvejax.polylines): reading, writing, nodes, joining, and errors."""

import numpy as np
import pytest

from curvejax.errors import FormatError, OptionError
from curvejax.io import read_network
from curvejax.network import Curve, CurveNetwork
from curvejax.polylines import read_polylines, write_polylines

# A square loop (boundary group) and an open diagonal 1-5-3 that ends on its corners.
# Line numbers matter below: 2-6 v, 7-11 vn, 12 g, 13 l, 14 g, 15 l.
SQUARE = """\
# a square and a diagonal
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0.5 0.5 0.25
vn 0 0 1
vn 0 0 1
vn 0 0 1
vn 0 0 1
vn 0 0 1
g boundary
l 1 2 3 4 1
g curves
l 1 5 3
"""


def write(tmp_path, text, name="c.obj"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_reads_points_normals_curves_nodes_and_boundary(tmp_path):
    p = read_polylines(write(tmp_path, SQUARE))
    assert p.points.shape == (5, 3) and np.array_equal(p.normals, np.tile([0, 0, 1.0], (5, 1)))
    assert [c.indices.tolist() for c in p.curves] == [[0, 1, 2, 3, 0], [0, 4, 2]]
    assert [c.boundary for c in p.curves] == [True, False]
    net = p.network()
    assert net.nodes.tolist() == [0, 2]  # where the polylines share a vertex
    assert net.lines.points.tolist() == [2, 3, 4, 5, 6] and net.lines.curves.tolist() == [13, 15]
    assert read_network(tmp_path / "c.obj").nodes.tolist() == [0, 2]


def test_without_normals_negative_indices_and_unused_vertices(tmp_path):
    text = "v 9 9 9\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nl -4 -3 -2 -1 -4\n"
    p = read_polylines(write(tmp_path, text))
    assert p.normals is None
    assert np.array_equal(p.points, [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])  # v 1 unused: dropped
    assert p.curves[0].indices.tolist() == [0, 1, 2, 3, 0]
    with pytest.raises(OptionError, match="no normals .*--normals infer"):
        p.network()


def test_write_then_read_is_bit_exact(tmp_path):
    rng = np.random.default_rng(1)
    P = rng.random((5, 3))
    N = np.tile([0.0, 0.0, 1.0], (5, 1))
    net = CurveNetwork(P, N, (Curve([0, 1, 2, 3, 0], boundary=True), Curve([0, 4, 2])))
    write_polylines(tmp_path / "w.obj", net)
    back = read_polylines(tmp_path / "w.obj")
    assert np.array_equal(back.points, P) and np.array_equal(back.normals, N)
    assert [(c.indices.tolist(), c.boundary) for c in back.curves] == [(c.indices.tolist(), c.boundary)
                                                                      for c in net.curves]
    write_polylines(tmp_path / "n.obj", net, normals=False)
    assert read_polylines(tmp_path / "n.obj").normals is None


def test_tolerance_merges_endpoints_and_joins_crossings(tmp_path):
    # two open polylines whose ends are 1e-4 apart, and two crossing segments (the plus sign)
    text = ("v 0 0 0\nv 1 0 0\nv 1.0001 0 0\nv 2 0 0\n"      # 1-2 and 3-4: ends to merge
            "v 0.5 -1 0\nv 0.5 1 0\n")                       # 5-6 crosses 1-2 at (0.5, 0, 0)
    text += "l 1 2\nl 3 4\nl 5 6\n"
    apart = read_polylines(write(tmp_path, text))
    assert len(apart.points) == 6
    p = read_polylines(write(tmp_path, text), tolerance=1e-3)
    assert len(p.points) == 6  # 2 and 3 merged, the crossing added
    first, second, third = (c.indices for c in p.curves)
    assert second[0] == first[-1]  # merged endpoint: a shared vertex
    (shared,) = set(first) & set(third)
    assert np.allclose(p.points[shared], [0.5, 0, 0])
    assert len(first) == 3 and len(third) == 3  # each split at the crossing


@pytest.mark.parametrize("text, line, message", [
    ("v 0 0 0\nv 1 0\nl 1 2\n", 2, "a v line has three coordinates"),
    ("v 0 0 0\nv 1 0 x\nl 1 2\n", 2, "'x' (field 3) is not a number"),
    ("v 0 0 0\nv 1 0 0\nl 1\n", 3, "needs at least two vertex indices"),
    ("v 0 0 0\nv 1 0 0\nl 1 3\n", 3, "vertex index 3 (field 2) is out of range: the file has 2 v lines"),
    ("v 0 0 0\nv 1 0 0\nl 1 a\n", 3, "'a' (field 2) is not a vertex index"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", 4, "this is a triangle mesh (OBJ with f lines and no l lines)"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nl 1 2\n", 4, "mixes faces (f lines) and polylines"),
    ("v 0 0 0\nv 1 0 0\nvn 0 0 1\nl 1 2\n", 3, "1 vn lines for 2 v lines"),
    ("v 0 0 0\nv 1 0 0\nvn 0 1\nl 1 2\n", 3, "a vn line has three numbers"),
    ("v 0 0 0\nv 1 0 0\n", 2, "no polylines (l lines)"),
    ("v 0 0 0\ncurv 0 1 1 2\n", 2, "free-form geometry ('curv')"),
    ("v 0 0 0\nv 1 0 0\nfoo 1\nl 1 2\n", 3, "unknown OBJ statement 'foo'"),
])
def test_errors_name_file_line_and_fix(tmp_path, text, line, message):
    path = write(tmp_path, text)
    with pytest.raises(FormatError) as e:
        read_polylines(path)
    assert e.value.path == str(path) and e.value.line == line
    assert message in str(e.value) and f"{path}, line {line}: " in str(e.value)


def test_dangling_polyline_is_a_network_error_naming_its_line(tmp_path):
    path = write(tmp_path, SQUARE.replace("l 1 5 3", "l 1 5"))
    with pytest.raises(Exception, match=r"line 15: .*dangling"):
        read_polylines(path).network()


def test_mesh_obj_through_read_network_still_says_mesh(tmp_path):
    path = write(tmp_path, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(FormatError, match="triangle mesh"):
        read_network(path)
