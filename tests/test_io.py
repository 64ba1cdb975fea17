"""Reading and writing .net curve networks and .obj/.off/.ply meshes (curvejax.io)."""

import os

import numpy as np
import pytest
from helpers import LINES, MALFORMED, VALID, edit

import curvejax.io as cio
from curvejax.errors import FormatError, NetworkError, OptionError
from curvejax.io import read_mesh, read_net, write_mesh, write_net
from curvejax.network import Curve, CurveNetwork

# The `shared` fixture (the shared data folder) lives in conftest.py; VALID (a small network
# whose line numbers the tests name), edit and MALFORMED in helpers.py (test_failures uses them).


def small_net(rng_seed=0) -> CurveNetwork:
    """VALID's network with coordinates that have no short decimal form, and tilted normals that
    are fixed points of normalisation (CurveNetwork renormalises what it reads, and x/|x| is
    not always bit-identical to x even when |x| rounds to 1)."""
    rng = np.random.default_rng(rng_seed)
    P = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0.25]]) / 3
    P = P + rng.normal(scale=1e-3, size=P.shape)
    N = []
    while len(N) < 5:
        n = np.array([*rng.normal(scale=0.1, size=2), 1.0])
        n /= np.linalg.norm(n)
        if np.array_equal(n / np.linalg.norm(n), n):
            N.append(n)
    curves = [Curve([0, 1, 2, 3, 0], boundary=True), Curve([0, 4, 2])]
    return CurveNetwork(P, np.array(N), curves)


def assert_same_network(a, b, atol=0.0):
    if atol:
        np.testing.assert_allclose(a.points, b.points, rtol=0, atol=atol)
        np.testing.assert_allclose(a.normals, b.normals, rtol=0, atol=2 * atol)
    else:
        assert np.array_equal(a.points, b.points) and np.array_equal(a.normals, b.normals)
    assert len(a.curves) == len(b.curves)
    for ca, cb in zip(a.curves, b.curves):
        assert np.array_equal(ca.indices, cb.indices) and ca.boundary == cb.boundary


# -- read_net on real and valid files ------------------------------------------------------


def test_lilium_reads(shared):
    path = shared / "data" / "lilium" / "lilium.net"
    net = read_net(path)
    assert net.points.shape == net.normals.shape == (401, 3)
    assert len(net.curves) == 3
    assert net.curves[0].boundary and net.curves[0].closed
    assert not net.curves[1].boundary and not net.curves[2].boundary
    np.testing.assert_allclose(np.linalg.norm(net.normals, axis=1), 1.0, atol=1e-6)
    assert net.source == str(path)
    assert net.points[0].tolist() == [-0.50791813, 0.27170929, -0.37311965]


def test_lilium_rewritten_with_8_digits_keeps_its_layout(shared, tmp_path):
    """Only the normals differ (CurveNetwork normalises them): all else is the same text."""
    path = shared / "data" / "lilium" / "lilium.net"
    write_net(tmp_path / "l.net", read_net(path), digits=8)
    old = path.read_text().split("\n")
    new = (tmp_path / "l.net").read_text().split("\n")
    assert len(new) == len(old)
    assert [r.split()[:3] for r in new[1:402]] == [r.split()[:3] for r in old[1:402]]
    assert new[402:] == old[402:] and new[0] == old[0]


def test_valid_file_reads(tmp_path):
    (tmp_path / "a.net").write_text(VALID)
    net = read_net(tmp_path / "a.net")
    assert net.points[4].tolist() == [0.5, 0.5, 0.25]
    assert [c.indices.tolist() for c in net.curves] == [[0, 1, 2, 3, 0], [0, 4, 2]]
    assert [c.boundary for c in net.curves] == [True, False]
    assert net.nodes.tolist() == [0, 2]


@pytest.mark.parametrize(
    "text",
    [
        "\n\n" + "\n\n".join(LINES) + "\n\n\n",  # blank lines anywhere
        VALID.replace("\n", "\r\n"),  # Windows line ends
        "\ufeff" + VALID,  # a UTF-8 byte-order mark
        VALID.replace("  ", "\t"),  # tabs
    ],
    ids=["blank-lines", "crlf", "bom", "tabs"],
)
def test_tolerated_variants_read_the_same(tmp_path, text):
    (tmp_path / "a.net").write_text(VALID)
    (tmp_path / "b.net").write_bytes(text.encode("utf-8"))
    assert_same_network(read_net(tmp_path / "a.net"), read_net(tmp_path / "b.net"))


# -- malformed files -------------------------------------------------------------------------


@pytest.mark.parametrize("content, line, phrase", [m[1:] for m in MALFORMED],
                         ids=[m[0] for m in MALFORMED])
def test_malformed_file_names_its_line(tmp_path, content, line, phrase):
    path = tmp_path / "bad.net"
    (path.write_bytes if isinstance(content, bytes) else path.write_text)(content)
    with pytest.raises(FormatError) as info:
        read_net(path)
    e = info.value
    assert (e.path, e.line) == (str(path), line)
    assert str(e).startswith(f"{path}, line {line}: ")
    assert phrase in str(e)


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(FormatError, match="no such file") as info:
        read_net(tmp_path / "nope.net")
    assert str(tmp_path / "nope.net") in str(info.value)
    with pytest.raises(FormatError, match="folder, not a file") as info:
        read_net(tmp_path)
    assert str(info.value).startswith(f"{tmp_path}: ")


@pytest.mark.parametrize(
    "content, where, phrase",
    [
        (edit(3, " 1 0 nan  0 0 1"), ", line 3: ", "point 1 has a position that is not finite"),
        (edit(4, " 1 1 0  inf 0 1"), ", line 4: ", "point 2 has a normal that is not finite"),
        (edit(11, " 0 4 5"), ", line 11: ", "curve 1, position 2: point index 5 is out of range"),
        (edit(6, " 0.5 0.5 0.25  0 0 -1"), ", line 6: ", "curve 1: the normals flip between positions 0 and 1"),
        ("\n" + edit(11, " 0 4"), ", line 12: ", "curve 1 is open and its end point 4 meets no other"),
        ("0\n0\n", ": ", "the network has no points"),
    ],
    ids=["nan", "inf", "index-range", "flip", "dangling", "no-points"],
)
def test_bad_values_raise_network_error_naming_the_file_and_line(tmp_path, content, where, phrase):
    """Errors about a point name its row, errors about a curve its index line."""
    (tmp_path / "v.net").write_text(content)
    with pytest.raises(NetworkError) as info:
        read_net(tmp_path / "v.net")
    assert str(info.value).startswith(f"{tmp_path / 'v.net'}{where}{phrase}")


# -- write_net -------------------------------------------------------------------------------


def test_round_trip_is_bit_exact(tmp_path):
    net = small_net()
    write_net(tmp_path / "r.net", net)
    back = read_net(tmp_path / "r.net")
    assert_same_network(net, back)
    assert back.source == str(tmp_path / "r.net")


def test_written_file_holds_the_exact_bits(tmp_path):
    """Whatever the normals, the file holds their exact bits (read_net then renormalises)."""
    rng = np.random.default_rng(3)
    net = small_net()
    N = net.normals + rng.normal(scale=0.05, size=(5, 3))
    net = net.with_normals(N / np.linalg.norm(N, axis=1)[:, None])
    write_net(tmp_path / "r.net", net)
    rows = (tmp_path / "r.net").read_text().splitlines()[1:6]
    values = np.array([[float(s) for s in r.split()] for r in rows])
    assert np.array_equal(values[:, :3], net.points) and np.array_equal(values[:, 3:], net.normals)
    assert np.abs(read_net(tmp_path / "r.net").normals - net.normals).max() <= 2e-16


def test_round_trip_with_8_digits(tmp_path):
    net = small_net()
    write_net(tmp_path / "r8.net", net, digits=8)
    text = (tmp_path / "r8.net").read_text()
    assert text.splitlines()[1].startswith(" %+.8f  " % net.points[0, 0])
    # 8 decimals: 5e-9 rounding per value, about as much again for the renormalised normals
    assert_same_network(net, read_net(tmp_path / "r8.net"), atol=1e-8)


@pytest.mark.parametrize("digits", [-1, 2.5, "8", True])
def test_bad_digits(tmp_path, digits):
    with pytest.raises(OptionError, match="digits"):
        write_net(tmp_path / "x.net", small_net(), digits=digits)
    assert list(tmp_path.iterdir()) == []


# -- meshes ----------------------------------------------------------------------------------


def grid_mesh():
    """A 4x3 vertex grid, 12 triangles, with coordinates over eight orders of magnitude."""
    rng = np.random.default_rng(7)
    x, y = np.meshgrid(np.arange(4.0), np.arange(3.0))
    V = np.c_[x.ravel() / 3, y.ravel() * 1e4, rng.normal(scale=1e-4, size=12)]
    q = np.array([[i * 4 + j, i * 4 + j + 1, i * 4 + j + 5, i * 4 + j + 4]
                  for i in range(2) for j in range(3)])
    F = np.r_[q[:, [0, 1, 2]], q[:, [0, 2, 3]]]
    return V, F


@pytest.mark.parametrize("ext", [".obj", ".off", ".ply"])
def test_write_mesh_reads_back_with_libigl_and_read_mesh(tmp_path, ext):
    igl = pytest.importorskip("igl")
    V, F = grid_mesh()
    path = tmp_path / f"m{ext}"
    write_mesh(path, V, F)
    Vi, Fi = igl.read_triangle_mesh(str(path))
    np.testing.assert_allclose(Vi, V, rtol=1e-15, atol=0)
    assert np.array_equal(Fi, F)
    Vr, Fr = read_mesh(path)
    assert np.array_equal(Vr, V) and np.array_equal(Fr, F)
    assert Vr.dtype == np.float64 and Fr.dtype == np.int64 and Fr.shape == (12, 3)


def test_mesh_file_layouts(tmp_path):
    V, F = grid_mesh()
    for ext in (".obj", ".off", ".ply"):
        write_mesh(tmp_path / f"m{ext}", V, F)
    obj = (tmp_path / "m.obj").read_text().splitlines()
    assert obj[0] == "v %.17g %.17g %.17g" % tuple(V[0]) and obj[12] == "f 1 2 6"
    assert (tmp_path / "m.off").read_text().splitlines()[:2] == ["OFF", "12 12 0"]
    ply = (tmp_path / "m.ply").read_text()
    assert "element vertex 12\nproperty double x\n" in ply
    assert "element face 12\nproperty list uchar int vertex_indices\nend_header\n" in ply


def test_lilium_off_reads_like_libigl(shared):
    igl = pytest.importorskip("igl")
    path = shared / "data" / "lilium" / "lilium.off"
    V, F = read_mesh(path)
    assert V.shape == (3389, 3) and F.shape == (6590, 3)
    Vi, Fi = igl.read_triangle_mesh(str(path))
    assert np.array_equal(V, Vi) and np.array_equal(F, Fi)


def test_unknown_mesh_extension(tmp_path):
    V, F = grid_mesh()
    for call in (lambda: write_mesh(tmp_path / "m.stl", V, F), lambda: read_mesh(tmp_path / "m")):
        with pytest.raises(OptionError, match=r"use one of \.obj, \.off, \.ply"):
            call()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "name, content, line, phrase",
    [
        ("quad.off", "OFF\n4 1 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n", 7, "with 4 vertices"),
        ("quad.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n\nf 1 2 3 4\n", 6, "with 4 vertices"),
        ("range.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\nf 1 2 4\n", 5, "out of range"),
        ("short.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n", 4, "ends after 2 of the 3 vertex rows"),
        ("word.off", "OFF\n3 1 0\n0 0 0\n1 zero 0\n1 1 0\n3 0 1 2\n", 4, "'zero'"),
        ("noheader.off", "3 1 0\n0 0 0\n", 1, "starts with the line OFF"),
        ("binary.ply", "ply\nformat binary_little_endian 1.0\nend_header\n", 2, "only ASCII"),
    ],
)
def test_malformed_mesh(tmp_path, name, content, line, phrase):
    (tmp_path / name).write_text(content)
    with pytest.raises(FormatError, match=phrase) as info:
        read_mesh(tmp_path / name)
    assert str(info.value).startswith(f"{tmp_path / name}, line {line}: ")


# -- atomic writes ---------------------------------------------------------------------------


def test_write_into_missing_folder_raises_format_error(tmp_path):
    target = tmp_path / "no" / "such" / "x.net"
    with pytest.raises(FormatError, match="cannot write the file") as info:
        write_net(target, small_net())
    assert str(info.value).startswith(f"{target}: ")
    assert isinstance(info.value.__cause__, FileNotFoundError)
    assert list(tmp_path.iterdir()) == []


def test_failure_mid_write_leaves_the_old_file_and_no_temp(tmp_path, monkeypatch):
    target = tmp_path / "x.net"
    write_net(target, small_net())
    before = target.read_bytes()

    def failing_lines(net, fmt):
        yield "5\n"
        yield " 0 0 0  0 0 1\n" * 1000
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(cio, "_net_lines", failing_lines)
    with pytest.raises(RuntimeError, match="disk on fire"):
        write_net(target, small_net())
    assert target.read_bytes() == before
    assert list(tmp_path.iterdir()) == [target]


def test_failed_rename_leaves_no_temp(tmp_path, monkeypatch):
    def refuse(src, dst):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(cio.os, "replace", refuse)
    V, F = grid_mesh()
    with pytest.raises(FormatError, match="Permission denied"):
        write_mesh(tmp_path / "m.ply", V, F)
    assert list(tmp_path.iterdir()) == []


def test_written_file_mode_follows_the_umask(tmp_path):
    umask = os.umask(0o022)
    try:
        write_net(tmp_path / "x.net", small_net())
    finally:
        os.umask(umask)
    assert (tmp_path / "x.net").stat().st_mode & 0o777 == 0o644
