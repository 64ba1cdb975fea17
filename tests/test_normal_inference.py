"""Normals inferred from the curves (curvejax.infer_normals): rotation-minimising frames against
a helix's closed form, initial normals on analytic networks, the parametrisation, recovery of
a sphere's normals by gradient descent, and the command line on polylines without normals."""

import numpy as np
import pytest

from curvejax import examples, metrics
from curvejax.normal_inference import frames, infer_normals, initial_normals, rotation_minimising_frames


def helix(n, a=1.0, b=0.5, turns=2.0):
    """Points, unit tangents and the closed-form RMF vector along the helix ``(a cos t, a sin t,
    b t)``: with the Frenet frame ``(T, N, B)`` and torsion ``tau = b / c^2`` (``c^2 = a^2 +
    b^2``, arc length ``s = c t``), ``r(s) = cos(tau s) N - sin(tau s) B`` (``r' || T``)."""
    t = np.linspace(0, 2 * np.pi * turns, n)
    c = np.hypot(a, b)
    X = np.stack([a * np.cos(t), a * np.sin(t), b * t], 1)
    T = np.stack([-a * np.sin(t), a * np.cos(t), np.full_like(t, b)], 1) / c
    N = np.stack([-np.cos(t), -np.sin(t), np.zeros_like(t)], 1)
    B = np.cross(T, N)
    tau_s = b / c**2 * c * t
    return X, T, np.cos(tau_s)[:, None] * N - np.sin(tau_s)[:, None] * B


def test_rmf_on_a_helix_matches_the_closed_form_with_fourth_order_error():
    errors = []
    for n in (50, 100, 200):
        X, T, R = helix(n)
        got = rotation_minimising_frames(X, T, R[0])
        assert np.allclose(np.sum(got * T, 1), 0, atol=1e-12)  # orthogonal to the tangents
        assert np.allclose(np.linalg.norm(got, axis=1), 1, atol=1e-12)  # reflections keep length
        errors.append(np.max(np.linalg.norm(got - R, axis=1)))  # ~ the angle, radians
    assert errors[-1] < 1e-5
    order = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(order > 3.5), errors  # Wang et al. 2008: O(h^4) per unit length


def angles(N, truth):
    c = np.sum(N * truth, 1)
    return np.degrees(np.arccos(np.clip(c * np.sign(c.sum()), -1, 1)))


@pytest.mark.parametrize("make, bound", [(examples.sphere, 0.01), (examples.torus, 0.05)])
def test_initial_normals_of_analytic_networks_are_the_surface_normals(make, bound):
    """Great circles and the torus's meridians and parallels are lines of curvature or planar:
    the RMF blend between node planes is their exact normal field."""
    net = make()
    N = initial_normals(net)
    assert np.allclose(np.linalg.norm(N, axis=1), 1)
    assert angles(N, net.normals).max() < bound


def test_parameters_keep_normals_unit_and_orthogonal_to_the_curves():
    net = examples.sphere(spacing=0.3)
    fr = frames(net)
    u, c = fr.zeros()
    rng = np.random.default_rng(0)
    N = np.asarray(fr.normals((rng.normal(0, 0.3, u.shape), rng.normal(0, 0.3, c.shape))))
    assert np.allclose(np.linalg.norm(N, axis=1), 1)
    # off the nodes, the normals stay orthogonal to the circles' tangents, i.e. to z x p etc.:
    # on a great circle the tangent is orthogonal to the true normal p and the circle's axis
    inner = np.asarray(fr.inner)
    P = net.points[inner]
    axis = np.eye(3)[np.argmin(np.abs(P), axis=1)]  # the circle each point lies on
    T = np.cross(axis, P)
    T /= np.linalg.norm(T, axis=1, keepdims=True)
    assert np.abs(np.sum(N[inner] * T, 1)).max() < 0.02  # the discrete tangents, O(h^2)
    assert angles(N, net.normals).max() > 10  # the parameters did turn them


def test_gradient_descent_recovers_a_spheres_normals_from_a_perturbed_start():
    net = examples.sphere(spacing=0.1)
    fr = frames(net)
    u, c = fr.zeros()
    rng = np.random.default_rng(0)
    start = np.asarray(fr.normals((rng.normal(0, 0.1, u.shape), rng.normal(0, 0.1, c.shape))))
    before = angles(start, net.normals)
    r = infer_normals(net, "normals", steps=25, start=start, prior=0.0, spacing=0.15)
    after = angles(r.normals, net.normals)
    assert before.mean() > 4 and after.mean() < before.mean() / 5 and after.max() < before.max() / 3
    assert r.loss < r.loss0
    assert np.allclose(r.initial, start)


def test_cli_surfaces_polylines_without_normals(tmp_path, capsys):
    import igl

    from curvejax.cli import main
    from curvejax.polylines import write_polylines

    net = examples.sphere(spacing=0.1)
    write_polylines(tmp_path / "curves.obj", net, normals=False)
    out = tmp_path / "out.obj"
    assert main(["surface", str(tmp_path / "curves.obj"), "--spacing", "0.15", "-o", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and lines[0].startswith("normals inferred from the curves alone")
    V, _ = igl.read_triangle_mesh(str(out))
    # the sphere from inferred normals: far closer than the biharmonic surface (~0.02 RMS)
    assert np.sqrt(np.mean(metrics.sphere_distance(V) ** 2)) < 2e-3
    assert main(["surface", str(tmp_path / "curves.obj"), "--spacing", "0.15", "-o", str(out),
                 "--normals", "infer"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2 and lines[0].startswith("normals inferred:") and "L-BFGS" in lines[0]
    V, _ = igl.read_triangle_mesh(str(out))
    assert np.sqrt(np.mean(metrics.sphere_distance(V) ** 2)) < 2e-3
    assert main(["surface", str(tmp_path / "curves.obj"), "--normals", "given", "-o", str(out)]) == 2
    assert "no normals" in capsys.readouterr().err
    write_polylines(tmp_path / "given.obj", net)  # with vn lines: used as they are
    assert main(["surface", str(tmp_path / "given.obj"), "--spacing", "0.15", "-o", str(out)]) == 0
    assert len(capsys.readouterr().out.splitlines()) == 1


def test_cli_infers_normals_through_the_map_of_the_surface_options(tmp_path, capsys):
    """``--normals infer`` optimises the normals for the surface it writes: with
    ``--laplacian planar`` the CLI's mesh is ``infer_normals(..., laplacian="planar")`` then
    ``surface(..., laplacian="planar")``, and the optimisation differs from the default map's;
    options without a differentiable map (a method solved outside JAX, refinement rounds with
    soft constraints) are refused in one line naming what to use, and nothing is written."""
    import igl

    import curvejax
    from curvejax.cli import main
    from curvejax.polylines import read_polylines, write_polylines

    net = examples.sphere(spacing=0.1)
    write_polylines(tmp_path / "curves.obj", net, normals=False)
    out = tmp_path / "out.obj"
    argv = ["surface", str(tmp_path / "curves.obj"), "--spacing", "0.15", "--normals", "infer", "-o", str(out)]
    assert main(argv) == 0
    default_line = capsys.readouterr().out.splitlines()[0]
    assert main(argv + ["--laplacian", "planar"]) == 0
    planar_line = capsys.readouterr().out.splitlines()[0]
    # another map, another objective's values (all but the seconds)
    assert planar_line.rsplit(", ", 1)[0] != default_line.rsplit(", ", 1)[0]
    V, _ = igl.read_triangle_mesh(str(out))
    polylines = read_polylines(tmp_path / "curves.obj")
    r = infer_normals(polylines, spacing=0.15, laplacian="planar")
    assert r.describe().rsplit(", ", 1)[0] == planar_line.rsplit(", ", 1)[0]  # all but the seconds
    s = curvejax.surface(r.network, spacing=0.15, laplacian="planar")
    np.testing.assert_allclose(V, s.vertices, rtol=0, atol=1e-8)  # the file's digits
    out.unlink()
    for refused in (["--method", "method4"], ["--soft-weight", "10", "--refine", "1"]):
        assert main(argv + refused) == 2
        err = capsys.readouterr()
        assert err.err.startswith("error: --normals infer") and len(err.err.splitlines()) == 1
        assert "--normals initial" in err.err and "surface()" not in err.err and not err.out
        assert not out.exists()


def test_normals_option_has_help_naming_its_choices_and_exports_are_lazy():
    import curvejax
    from curvejax import cli

    parser = cli.build_parser()
    for command in ("surface", "tessellate"):
        sub = parser._subparsers._group_actions[0].choices[command]
        (action,) = [a for a in sub._actions if "--normals" in a.option_strings]
        assert tuple(action.choices) == tuple(cli.NORMALS_HELP)
        assert all(f"{c}:" in action.help for c in cli.NORMALS_HELP)
        assert f"(default: {action.default})" in action.help
    assert curvejax.infer_normals is infer_normals and curvejax.initial_normals is initial_normals
