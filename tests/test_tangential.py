"""experiments/tangential.py: the share of the rounds' tangential update, on the airplane's
sparsest plane set and on a fitted network."""

import runpy
from pathlib import Path

import pytest

TANGENTIAL = runpy.run_path(str(Path(__file__).resolve().parents[1] / "experiments" / "tangential.py"))


@pytest.mark.slow
def test_quick_run_half_the_tangential_part_turns_the_airplane_loss_into_a_gain(tmp_path):
    """Three planes a side (offset -0.011): today's rounds end 1.17x the one-shot RMS, with half
    the tangential part kept 0.95x (README, "A lead"); the sphere, every patch fitted, keeps no
    share and is the same surface."""
    pytest.importorskip("pymeshlab")
    from curvejax import refine

    sphere, airplane = TANGENTIAL["run"](True, tmp_path)
    assert refine.TANGENTIAL == 0.0  # put back
    assert sphere["network"] == "sphere" and sphere["share0"] == sphere["share0.5"]
    assert airplane["share0"] > 1.1 * airplane["one_shot"]
    assert airplane["share0.5"] < 0.97 * airplane["one_shot"]
    assert (tmp_path / "tangential.md").read_text().count("\n") == 4
