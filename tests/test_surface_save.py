"""Saving and printing results: Surface.save (PLY properties or a side file), write_mesh of a
Surface, and reprs that show sizes and figures instead of arrays."""

import subprocess
import sys

import numpy as np
import pytest

import curvejax
from curvejax import examples
from curvejax.errors import OptionError
from curvejax.io import read_mesh, write_mesh


@pytest.fixture(scope="module")
def sphere():
    return curvejax.surface(examples.sphere(), spacing=0.1)


def _ply_vertex_table(path):
    """``(names, rows (n,k))`` of an ASCII PLY's vertex element, read independently of curvejax."""
    lines = path.read_text().splitlines()
    end = lines.index("end_header")
    names = [ln.split()[-1] for ln in lines[:end] if ln.startswith("property ") and "list" not in ln]
    n = int(next(ln for ln in lines if ln.startswith("element vertex")).split()[-1])
    return names, np.loadtxt(lines[end + 1:end + 1 + n], ndmin=2)


def test_save_ply_reads_back_mesh_and_vertex_data_exactly(sphere, tmp_path):
    path = tmp_path / "s.ply"
    assert sphere.save(path) == [path]
    V, F = read_mesh(path)
    assert np.array_equal(V, sphere.vertices) and np.array_equal(F, sphere.faces)
    names, rows = _ply_vertex_table(path)
    assert names == ["x", "y", "z", "constrained", "nx", "ny", "nz", "mean_curvature"]
    flag = np.zeros(len(V), bool)
    flag[sphere.constrained] = True
    assert np.array_equal(rows[:, 3] == 1, flag) and set(np.unique(rows[:, 3])) == {0.0, 1.0}
    assert np.array_equal(rows[:, 4:7], sphere.normals)  # 17 digits: bit-exact
    assert np.array_equal(rows[:, 7], sphere.mean_curvature)
    # libigl reads it (its reader aborts the process on extra properties of mixed types, hence
    # all double, and a subprocess here)
    assert all(ln.startswith("property double") for ln in path.read_text().splitlines()
               if ln.startswith("property ") and "list" not in ln)
    code = (f"import igl, numpy as np; V, F = igl.read_triangle_mesh({str(path)!r}); "
            f"print(len(V), len(F), np.abs(V - np.loadtxt({str(path)!r}, skiprows=15, "
            f"max_rows={len(V)})[:, :3]).max())")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr[-500:]
    assert r.stdout.split() == [str(len(V)), str(len(F)), "0.0"]


@pytest.mark.parametrize("suffix", [".obj", ".off"])
def test_save_obj_off_writes_the_mesh_and_an_npz_side_file(sphere, tmp_path, suffix):
    path = tmp_path / f"s{suffix}"
    side = tmp_path / "s.npz"
    assert sphere.save(path) == [path, side]
    V, F = read_mesh(path)
    assert np.array_equal(V, sphere.vertices) and np.array_equal(F, sphere.faces)
    data = np.load(side)
    assert np.array_equal(np.flatnonzero(data["constrained"]), np.sort(sphere.constrained))
    assert np.array_equal(np.stack([data["nx"], data["ny"], data["nz"]], 1), sphere.normals)
    assert np.array_equal(data["mean_curvature"], sphere.mean_curvature)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([path.name, side.name])


def test_write_mesh_takes_a_surface(sphere, tmp_path):
    write_mesh(tmp_path / "a.obj", sphere)
    write_mesh(tmp_path / "b.obj", sphere.vertices, sphere.faces)
    assert (tmp_path / "a.obj").read_bytes() == (tmp_path / "b.obj").read_bytes()
    with pytest.raises(OptionError, match="needs the faces F"):
        write_mesh(tmp_path / "c.obj", sphere.vertices)
    with pytest.raises(OptionError, match="only be written to .ply"):
        write_mesh(tmp_path / "d.obj", sphere, vertex_data={"h": sphere.mean_curvature})
    with pytest.raises(OptionError, match="one per vertex"):
        write_mesh(tmp_path / "e.ply", sphere, vertex_data={"h": sphere.mean_curvature[:-1]})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.obj", "b.obj"]


def test_save_to_a_missing_folder_is_a_format_error(sphere, tmp_path):
    with pytest.raises(curvejax.errors.FormatError, match="nofolder"):
        sphere.save(tmp_path / "nofolder" / "s.ply")
    with pytest.raises(OptionError, match="unknown mesh format"):
        sphere.save(tmp_path / "s.stl")


def test_surface_repr_shows_sizes_and_figures_not_arrays(sphere):
    r = repr(sphere)
    n, c, m = len(sphere.vertices), len(sphere.constrained), len(sphere.faces)
    assert r.startswith(f"Surface({n} vertices ({c} on the curves, {n - c} free), {m} faces, "
                        "method 'ours'")
    h = sphere.mean_curvature
    assert f"mean curvature h {h.min():.4g} to {h.max():.4g}" in r and "spacing 0.1" in r
    assert f"vertices ({n}, 3)" in r and f"constrained ({c},)" in r
    assert "array(" not in r and "[" not in r and "..." not in r and len(r) < 600


def test_normals_to_vertices_repr():
    fn, n0 = curvejax.normals_to_vertices(examples.sphere(), spacing=0.1)
    r = repr(fn)
    n = len(fn.discretization.tessellation.V0)
    assert r.startswith(f"NormalsToVertices(normals ({len(n0)},3) -> vertices ({n},3); ")
    assert "spacing 0.1" in r and "method 'ours'" in r and "object at" not in r
