"""experiments/table1.py: the CSV schema, and ours ranked first on both shapes."""

import csv
import runpy
from pathlib import Path

import pytest

TABLE1 = runpy.run_path(str(Path(__file__).resolve().parents[1] / "experiments" / "table1.py"))


def _check(rows, out):
    with open(out / "table1.csv", newline="") as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames) == ("shape", "method", "n_free", "n_constrained", "min",
                                            "max", "mean", "rms")
        read = list(reader)
    assert [(r["shape"], r["method"]) for r in read] == [
        (s, m) for s in ("sphere", "torus") for m in ("ours", "paper", "method4", "biharmonic", "triharmonic")]
    for r in read:
        assert int(r["n_free"]) > 0 and int(r["n_constrained"]) > 0
        assert 0 <= float(r["min"]) <= float(r["mean"]) <= float(r["rms"]) <= float(r["max"])
    md = (out / "table1.md").read_text()
    for shape in ("sphere", "torus"):
        mine = {r["method"]: float(r["rms"]) for r in read if r["shape"] == shape}
        # the baselines at least 8x further off; the sphere's fitted round gains on the
        # paper's surface, the torus takes none (measured at the coarse spacings: 1.16x, 1.0x)
        assert all(mine[m] >= 8 * mine["ours"] for m in ("method4", "biharmonic", "triharmonic")), (shape, mine)
        assert mine["ours"] <= (0.9 if shape == "sphere" else 1.0) * mine["paper"], (shape, mine)
        # the markdown's ratios are the CSV's
        ratio = mine["biharmonic"] / mine["ours"]
        assert f"| {shape} | biharmonic |" in md and f"| {ratio:.1f}x |" in md, (shape, ratio)
    assert "paper: RMS / ours" in md
    return {(r["shape"], r["method"]): float(r["rms"]) for r in read}


def test_coarse_table_schema_and_ranking(tmp_path):
    # coarser than --quick, without the notes' extra runs: the schema, and ours first
    rows = TABLE1["run"](out=tmp_path, spacings={"sphere": 0.1, "torus": 0.4}, notes=False)
    assert len(rows) == 10
    _check(rows, tmp_path)


@pytest.mark.slow
def test_full_table(tmp_path):
    rms = _check(TABLE1["run"](out=tmp_path), tmp_path)
    # within the paper's figures for ours, and the paper's surface (refine=0) unchanged
    assert rms["sphere", "ours"] <= 0.0343 and rms["torus", "ours"] <= 0.1464
    assert rms["sphere", "paper"] == pytest.approx(0.00044, abs=5e-6)
    assert rms["torus", "paper"] == pytest.approx(0.00449, abs=5e-6)
    # the sphere's fitted round (algebraic.py) takes it 12.8x closer (0.0000341, measured); no
    # polynomial its curves determine fits the torus's patches, whose first round is refused, so
    # ours is the paper's surface there to the bit (README, "Refinement beyond V*")
    assert rms["sphere", "ours"] < rms["sphere", "paper"] / 5
    assert rms["torus", "ours"] == rms["torus", "paper"]
