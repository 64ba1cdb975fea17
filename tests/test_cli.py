"""The command line: outputs, stats, and one-line errors with status 2 and no output file."""

import json
import subprocess
import sys
from pathlib import Path

import igl
import numpy as np
import pytest
import scipy.sparse.csgraph

import curvejax
from curvejax import examples, metrics
from curvejax.cli import main


def test_surface_example_writes_mesh_stats_and_picture(tmp_path):
    out, stats, png = tmp_path / "s.obj", tmp_path / "s.json", tmp_path / "s.png"
    assert main(["surface", "--example", "sphere", "--spacing", "0.1", "-o", str(out),
                 "--stats", str(stats), "--render", str(png)]) == 0
    V, F = igl.read_triangle_mesh(str(out))
    info = json.loads(stats.read_text())
    assert info["n_vertices"] == len(V) and info["n_faces"] == len(F)
    assert info["n_constrained"] + info["n_free"] == len(V)
    assert info["options"]["method"] == "ours" and info["spacing"] == 0.1
    assert set(info["timings"]) >= {"resample", "tessellate", "solve"}
    assert metrics.sphere_distance(V).max() < 5e-3
    assert png.stat().st_size > 10_000


def test_tessellate_writes_flat_patches(tmp_path):
    out = tmp_path / "t.ply"
    assert main(["tessellate", "--example", "torus", "--spacing", "0.5", "-o", str(out)]) == 0
    V, F = igl.read_triangle_mesh(str(out))
    # the torus's 4x4 grid bounds 16 patches, written apart, each flat, with the surface's faces
    _, patch = scipy.sparse.csgraph.connected_components(igl.adjacency_matrix(F), directed=False)
    assert len(np.unique(patch[np.unique(F)])) == 16
    for p in np.unique(patch[np.unique(F)]):
        X = V[patch == p] - V[patch == p].mean(0)
        sv = np.linalg.svd(X, compute_uv=False)
        assert sv[2] <= 1e-12 * sv[0] and sv[1] > 0.1 * sv[0]
    assert len(F) == len(curvejax.surface(examples.torus(), spacing=0.5).faces)


@pytest.mark.parametrize("argv, message", [
    (["surface", "missing.net", "-o", "{tmp}/x.obj"], "no such file"),
    (["surface", "--example", "sphere", "-o", "{tmp}/x.stl"], "must end in one of"),
    (["surface", "--example", "sphere", "-o", "{tmp}/nodir/x.obj"], "does not exist"),
    (["surface", "--example", "sphere", "-o", "{tmp}/x.obj/"], "x.obj/: ends in a slash"),  # not x.obj
    # the library's checks, in the flags' names
    (["surface", "--example", "sphere", "--spacing", "-1", "-o", "{tmp}/x.obj"], "error: --spacing must be"),
    (["tessellate", "--example", "sphere", "--spacing", "0", "-o", "{tmp}/x.obj"], "error: --spacing must be"),
    (["surface", "--example", "sphere", "--soft-weight", "0", "-o", "{tmp}/x.obj"],
     "error: --soft-weight must be a positive number (leave it out for hard constraints)"),
    (["surface", "--example", "sphere", "--soft-weight", "1", "--method", "biharmonic", "-o", "{tmp}/x.obj"],
     "soft constraints (--soft-weight) apply to method 'ours' only"),
    (["surface", "--example", "sphere", "--refine", "-1", "-o", "{tmp}/x.obj"], "error: --refine must be"),
    (["surface", "-o", "{tmp}/x.obj"], "either an input"),
    (["surface", "--example", "cube", "-o", "{tmp}/x.obj"], "invalid choice"),
    (["surface", "--example", "sphere", "-o", "{tmp}/" + "a" * 300 + ".obj"], "longer than the 255"),
    (["surface", "/dev/zero", "-o", "{tmp}/x.obj"], "not a text file"),  # refused, not read forever
])
def test_bad_input_is_one_error_line_and_status_2(tmp_path, capsys, argv, message):
    assert _status([a.format(tmp=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0]
    assert list(tmp_path.rglob("*")) == []


def test_output_that_is_a_folder_is_refused_before_any_work(tmp_path, capsys):
    (tmp_path / "s.json").mkdir()
    argv = ["surface", "--example", "sphere", "-o", str(tmp_path / "x.obj"), "--stats", str(tmp_path / "s.json")]
    assert _status(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "s.json: this is a folder" in err[0]
    assert [p.name for p in tmp_path.rglob("*")] == ["s.json"]  # the mesh was not written either


def test_an_error_about_inferred_normals_says_they_were_inferred(tmp_path, capsys):
    # four corners of a square, no normals: its inferred normals flip at the first corner
    (tmp_path / "sq.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nl 1 2 3 4 1\n")
    assert _status(["surface", str(tmp_path / "sq.obj"), "-o", str(tmp_path / "x.obj")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the normals flip" in err[0]
    assert err[0].endswith("(the normals were inferred from the curves, which the input gave without "
                           "them: give them, one vn line per v, or tag the boundary curves with g boundary)")
    assert not (tmp_path / "x.obj").exists()


def test_output_name_at_the_limit_is_written(tmp_path):
    # the temporary file beside it has a longer name, which must still fit
    out = tmp_path / ("a" * 251 + ".obj")
    assert _status(["surface", "--example", "sphere", "--spacing", "0.3", "-o", str(out)]) == 0
    assert [p.name for p in tmp_path.iterdir()] == [out.name] and len(igl.read_triangle_mesh(str(out))[1]) > 0


def _status(argv) -> int:
    """The exit status of ``curvejax argv...`` (argparse itself exits on usage errors)."""
    try:
        return main(argv)
    except SystemExit as e:
        return e.code


def test_entry_point_status_and_no_traceback(tmp_path):
    bad = tmp_path / "bad.net"
    bad.write_text("3\n0 0 0 0 0 1\n")
    r = subprocess.run([sys.executable, "-m", "curvejax.cli", "surface", str(bad), "-o",
                        str(tmp_path / "x.obj")], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.startswith("error: ") and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.obj").exists()


def test_bench_passes_its_options_on(monkeypatch):
    """``curvejax bench --quick --sizes 2500`` hands every option to the benchmark script (the
    options come first, which argparse's REMAINDER alone does not take)."""
    from curvejax import cli

    seen = []
    monkeypatch.setattr(cli, "_run_script", lambda path, rest: seen.append((path.name, rest)))
    assert main(["bench", "--quick", "--sizes", "2500", "--out", "x"]) == 0
    assert seen == [("bench_pipeline.py", ["--quick", "--sizes", "2500", "--out", "x"])]
    with pytest.raises(SystemExit) as e:
        main(["surface", "--example", "sphere", "--no-such-option"])
    assert e.value.code == 2


def test_messages_name_the_flags():
    from curvejax.cli import _as_flags

    assert (_as_flags("use solver='direct', or fewer rounds (refine); soft_weight=None")
            == "use --solver direct, or fewer rounds (--refine); --soft-weight=None")
    assert _as_flags("refine must be an integer") == "--refine must be an integer"
    # words of a sentence stay
    assert _as_flags("the method of the spacing refine") == "the method of the spacing refine"


@pytest.mark.parametrize("argv", [["bench", "--bogus"], ["reproduce", "table1", "--bogus"]])
def test_scripts_refuse_an_unknown_option_in_one_line(capsys, argv):
    """The scripts behind ``bench`` and ``reproduce`` parse as the command does: one line, no
    usage block."""
    assert _status(argv) == 2
    err = [line for line in capsys.readouterr().err.strip().splitlines() if not line.startswith("== ")]
    assert err == [f"error: {argv[-2] if argv[0] == 'reproduce' else 'bench_pipeline'}.py: "
                   "unrecognized arguments: --bogus (see --help)"]


def test_scripts_without_tqdm_say_what_to_install(monkeypatch, capsys):
    """tqdm, which the scripts' progress bars need, is the optional extra ``experiments``:
    without it ``reproduce`` is one error line (status 2) naming it, before the script runs."""
    monkeypatch.setitem(sys.modules, "tqdm", None)  # find_spec("tqdm") is then None
    assert main(["reproduce", "table1", "--quick", "--out", "x"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "== reproduce table1",
        "error: table1.py needs tqdm, the optional extra of the scripts: pip install -e '.[experiments]'"]


def _script_module(folder: str, name: str):
    """``folder/name.py`` of the repository as a module (its folder on the path, as scripts have it)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / folder / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"_{folder}_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_quick_runs_never_replace_committed_results(tmp_path, monkeypatch, capsys):
    """``bench --quick`` and ``reproduce NAME --quick`` write to out/quick/ unless given --out; a
    full run writes the committed results; the benchmark's picture follows --out; no n^nan."""
    monkeypatch.chdir(tmp_path)
    bench = _script_module("benchmarks", "bench_pipeline")
    pictures, timed = [], []
    monkeypatch.setattr(bench, "bench_one",
                        lambda shape, n, runs: timed.append((shape, n)) or {"shape": shape, "n_vertices": n})
    monkeypatch.setattr(bench, "markdown", lambda rows: "| table |\n")
    monkeypatch.setattr(bench, "plot", lambda rows, path: pictures.append(path))
    monkeypatch.setattr(bench, "RESULTS", tmp_path / "committed")
    bench.main(["--quick"])
    assert timed == [(s, n) for s in bench.SHAPES for n in (2500, 10000)]  # no real shape
    quick = tmp_path / "out" / "quick"
    assert sorted(p.name for p in quick.iterdir()) == ["bench_pipeline.json", "bench_pipeline.md"]
    assert pictures == [bench.QUICK_OUT / "bench_scaling.png"]
    assert not (tmp_path / "committed").exists()
    assert "nan" not in capsys.readouterr().out + (quick / "bench_pipeline.md").read_text()
    bench.main(["--quick", "--out", "elsewhere"])
    assert pictures[-1] == tmp_path.joinpath("elsewhere", "bench_scaling.png").relative_to(tmp_path)
    assert (tmp_path / "elsewhere" / "bench_pipeline.md").is_file()
    timed.clear()
    bench.main(["--sizes", "2500"])  # a full run: the committed folders, the real shapes too
    assert timed == [(s, 2500) for s in bench.SHAPES] + [(s, None) for s in bench.REAL]
    assert (tmp_path / "committed" / "bench_pipeline.md").is_file()
    assert pictures[-1] == bench.PAPER_FIGS / "bench_scaling.png"

    experiment = _script_module("experiments", "_experiment")
    assert experiment.arguments("doc", argv=["--quick"]).out == experiment.QUICK_OUT
    assert experiment.arguments("doc", argv=[]).out == experiment.PAPER_FIGS
    assert experiment.PAPER_FIGS == Path(__file__).resolve().parents[1] / "paper_figs"
    assert experiment.arguments("doc", argv=["--quick", "--out", "mine"]).out == Path("mine")


def test_bench_skips_a_real_shape_whose_data_is_missing(tmp_path, monkeypatch, capsys):
    """A real shape whose data is missing is skipped with a line that says why, and the rest of
    the run is timed and written."""
    monkeypatch.chdir(tmp_path)
    bench = _script_module("benchmarks", "bench_pipeline")
    real_shape = bench.examples.real_shape
    monkeypatch.setattr(bench.examples, "real_shape",
                        lambda name, data=None: real_shape(name, tmp_path / "absent"))
    timed = []

    def bench_one(shape, n, runs):
        if n is None:  # a real shape: its network, from the absent data
            bench.network(shape, n)
        timed.append(shape)
        return {"shape": shape, "n_vertices": n}

    monkeypatch.setattr(bench, "bench_one", bench_one)
    monkeypatch.setattr(bench, "markdown", lambda rows: "| table |\n")
    monkeypatch.setattr(bench, "plot", lambda rows, path: None)
    bench.main(["--sizes", "2500", "--shapes", "sphere", "--real", "spot", "--out", "out"])
    printed = capsys.readouterr().out
    assert f"skipped spot: the data folder {tmp_path / 'absent'} is missing" in printed
    assert timed == ["sphere"]
    rows = json.loads((tmp_path / "out" / "bench_pipeline.json").read_text())["rows"]
    assert rows == [{"shape": "sphere", "n_vertices": 2500}]


def test_bench_cold_pairs_each_ratio_within_a_run(tmp_path, monkeypatch):
    """``bench_cold``'s ratios are medians of the ratios within each run, not ratios of
    medians, and a ``--previous`` that loads this checkout's package is refused."""
    import itertools

    bench = _script_module("benchmarks", "bench_cold")
    firsts = itertools.cycle([(2.0, 1.0, 4.0), (3.0, 1.0, 3.0), (9.0, 3.0, 9.0)])  # ours, igl, previous
    state = {}

    def run(code, arg, pythonpath=None):
        if pythonpath is None and "igl" not in code:
            state["now"] = next(firsts)
        ours, igl, previous = state["now"]
        if "igl" in code:
            return dict(imports=0.1, first=igl, process=igl + 1.0)
        first = ours if pythonpath is None else previous
        return dict(imports=1.0, first=first, warm=0.5, vertices=10, process=first + 2.0,
                    file=f"/{pythonpath or 'here'}/curvejax/__init__.py")

    monkeypatch.setattr(bench, "_run", run)
    monkeypatch.setattr(bench, "_cli", lambda net, folder: 5.0)
    monkeypatch.setattr(bench, "_network", lambda shape, folder: folder / "x.net")
    s = type("S", (), dict(constrained=np.array([0]), vertices=np.zeros((2, 3)), faces=np.zeros((1, 3), int)))
    monkeypatch.setattr(curvejax, "read_network", lambda path: None)
    monkeypatch.setattr(curvejax, "surface", lambda net: s)
    row = bench.bench_shape("sphere", 3, "old", tmp_path)
    assert row["first"] == 3.0 and row["igl_first"] == 1.0
    assert row["first_over_igl"] == 3.0  # ratios 2, 3, 3: their median, where medians give 3 / 1 too
    assert row["first_over_previous"] == 1.0  # ratios 0.5, 1, 1; medians alone would give 3 / 4
    assert "| sphere | 10 |" in bench.markdown([row])
    monkeypatch.setattr(bench, "_run", lambda code, arg, pythonpath=None: {
        **run(code, arg), "file": "/here/curvejax/__init__.py"})
    with pytest.raises(SystemExit, match="does not hold a curvejax package"):
        bench.bench_shape("sphere", 1, "old", tmp_path)
