"""The command line explains itself: plain-text help, help for every option, a version, and no
JAX import before a command needs one; pictures titled with the input, spacing and sizes."""

import importlib.metadata
import subprocess
import sys

import pytest

from curvejax import cli
from curvejax.cli import main


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "curvejax.cli", *args], capture_output=True,
                          text=True, timeout=120)


def test_help_is_plain_text_and_lists_the_commands():
    r = _cli("--help")
    assert r.returncode == 0 and "``" not in r.stdout
    assert "Surface a network of 3D curves" in r.stdout
    for command in ("surface", "tessellate", "reproduce", "bench", "--version"):
        assert command in r.stdout


def test_version_is_the_installed_one():
    r = _cli("--version")
    assert r.returncode == 0
    assert r.stdout.strip() == f"curvejax {importlib.metadata.version('curvejax')}"


def test_the_parser_imports_no_jax():
    """``--help`` paid for JAX, SciPy and matplotlib before (3-4 s); the parser needs none."""
    code = ("import sys, curvejax.cli; curvejax.cli.build_parser(); "
            "print(sorted({m.split('.')[0] for m in sys.modules} & "
            "{'jax', 'jaxlib', 'scipy', 'matplotlib', 'igl', 'pypardiso', 'numpy'}))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "[]", r.stdout + r.stderr


@pytest.mark.parametrize("option, choices", [
    ("--method", cli.METHOD_HELP), ("--solver", cli.SOLVER_HELP), ("--laplacian", cli.LAPLACIAN_HELP),
    ("--curvature", cli.CURVATURE_HELP), ("--energy", cli.ENERGY_HELP)])
def test_every_surface_option_has_help_naming_its_choices(option, choices):
    parser = cli.build_parser()
    surface = parser._subparsers._group_actions[0].choices["surface"]
    (action,) = [a for a in surface._actions if option in a.option_strings]
    assert action.help and all(f"{c}:" in action.help for c in choices)
    assert f"(default: {action.default})" in action.help


def test_the_parser_choices_and_defaults_are_the_library_ones():
    """The parser's choices are the library's, and its defaults, ``Options()``'s, are those of
    ``surface``'s keywords (written out in its signature for the reader)."""
    import inspect

    from curvejax.options import CURVATURES, ENERGIES, LAPLACIANS, METHODS, Options
    from curvejax.pipeline import surface
    from curvejax.solvers import SOLVER_NAMES

    assert tuple(cli.METHOD_HELP) == METHODS
    assert tuple(cli.SOLVER_HELP) == SOLVER_NAMES
    assert tuple(cli.LAPLACIAN_HELP) == LAPLACIANS
    assert tuple(cli.CURVATURE_HELP) == CURVATURES
    assert tuple(cli.ENERGY_HELP) == ENERGIES
    assert cli.SURFACE_DEFAULTS == Options().as_dict()
    keywords = {k: p.default for k, p in inspect.signature(surface).parameters.items()
                if k not in ("net", "spacing")}
    assert keywords == Options().as_dict()
    surface_parser = cli.build_parser()._subparsers._group_actions[0].choices["surface"]
    for action in surface_parser._actions:
        name = action.dest
        if name in Options().as_dict():
            assert action.default == Options().as_dict()[name], name


@pytest.fixture
def titles(monkeypatch):
    """The titles the commands give their pictures (``viz.render`` still draws them)."""
    from curvejax import viz

    seen, render = [], viz.render
    monkeypatch.setattr(viz, "render", lambda *a, **k: (seen.append(k.get("title")), render(*a, **k))[1])
    return seen


def test_surface_render_title_names_input_spacing_and_sizes(tmp_path, titles):
    import json

    out, png, stats = tmp_path / "s.obj", tmp_path / "s.png", tmp_path / "s.json"
    assert main(["surface", "--example", "sphere", "--spacing", "0.1", "-o", str(out),
                 "--render", str(png), "--stats", str(stats)]) == 0
    info = json.loads(stats.read_text())
    (title,) = titles
    assert title == (f"example sphere: ours, spacing 0.1\n{info['n_vertices']} vertices "
                     f"({info['n_constrained']} on the curves), {info['n_faces']} faces")
    assert png.stat().st_size > 10_000


def test_tessellate_render(tmp_path, titles):
    net = tmp_path / "torus.net"
    from curvejax import examples
    from curvejax.io import read_mesh, write_net

    write_net(net, examples.torus())
    out, png = tmp_path / "t.ply", tmp_path / "t.png"
    assert main(["tessellate", str(net), "--spacing", "0.5", "-o", str(out), "--render", str(png)]) == 0
    V, F = read_mesh(out)
    (title,) = titles
    assert title == f"torus.net: planar patches, spacing 0.5\n{len(V)} vertices, {len(F)} faces"
    assert png.stat().st_size > 10_000


def test_tessellate_render_wrong_suffix_is_an_error_before_any_work(tmp_path, capsys):
    status = main(["tessellate", "--example", "torus", "-o", str(tmp_path / "t.obj"),
                   "--render", str(tmp_path / "t.jpg")])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and err[0].startswith("error: ") and ".png" in err[0]
    assert list(tmp_path.iterdir()) == []
