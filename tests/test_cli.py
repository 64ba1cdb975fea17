"""The command line: outputs, stats, and one-line errors with status 2 and no output file."""

import json
import subprocess
import sys

import igl
import numpy as np
import pytest

from curvejax import metrics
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
    assert len(F) > 100 and np.isfinite(V).all()


@pytest.mark.parametrize("argv, message", [
    (["surface", "missing.net", "-o", "{tmp}/x.obj"], "no such file"),
    (["surface", "--example", "sphere", "-o", "{tmp}/x.stl"], "must end in one of"),
    (["surface", "--example", "sphere", "-o", "{tmp}/nodir/x.obj"], "does not exist"),
    (["surface", "--example", "sphere", "--spacing", "-1", "-o", "{tmp}/x.obj"], "spacing must be"),
    (["surface", "--example", "sphere", "--soft-weight", "0", "-o", "{tmp}/x.obj"], "soft_weight"),
    (["surface", "-o", "{tmp}/x.obj"], "either an input"),
    (["surface", "--example", "cube", "-o", "{tmp}/x.obj"], "invalid choice"),
])
def test_bad_input_is_one_error_line_and_status_2(tmp_path, capsys, argv, message):
    assert _status([a.format(tmp=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0]
    assert list(tmp_path.rglob("*")) == []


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
