"""experiments/density.py: the table, and the quick run's ranking."""

import runpy
from pathlib import Path

import pytest

DENSITY = runpy.run_path(str(Path(__file__).resolve().parents[1] / "experiments" / "density.py"))


def test_the_table_shows_both_plane_sets_and_a_failed_one_as_a_dash():
    ok = dict(shape="bunny", planes=5, offset=-0.011, curves=19, ours_rms=0.25, paper_rms=0.3,
              biharmonic_rms=0.4, poisson_rms=0.2)
    failed = dict(shape="bunny", planes=5, offset=0.013, error="a segment ...")
    md = DENSITY["markdown"]([ok, failed])
    assert md.splitlines()[2] == "| bunny | 5 | 19 / - | 0.250 / - | 0.300 / - | 0.400 / - | 0.200 / - | 1.25 / - |"


@pytest.mark.slow
def test_quick_run_more_sections_bring_every_surface_closer(tmp_path):
    """The bunny with four and six planes a side: every method closer with six, ours closer
    than the paper's surface and the biharmonic one at both, and level with Poisson at six
    (README "Real shapes": 0.212 against 0.214)."""
    rows = DENSITY["run"](True, tmp_path)
    assert [(r["planes"], "error" in r) for r in rows] == [(4, False), (6, False)]
    four, six = rows
    for m in DENSITY["METHODS"]:
        assert six[f"{m}_rms"] < four[f"{m}_rms"], m
    for r in rows:
        assert r["ours_rms"] < r["paper_rms"] < r["biharmonic_rms"]
    assert six["ours_rms"] < 1.05 * six["poisson_rms"]
    assert (tmp_path / "density.csv").is_file() and (tmp_path / "density.md").is_file()


@pytest.mark.slow
def test_the_bone_cut_by_four_planes_a_side_beats_poisson_by_twice():
    """The bone of pymeshlab's samples, four planes a side (offset 0.013): ours is 0.34x
    Poisson's RMS in the README's table, and no round is taken (ours is the paper's surface)."""
    pytest.importorskip("pymeshlab")
    from curvejax import examples

    V, F = examples.sample_mesh("bone")
    row = DENSITY["row_for"]("bone", V, F, examples._area_normals(V, F), 4, 0.013)
    assert "error" not in row
    assert row["ours_rms"] < 0.5 * row["poisson_rms"]
    assert row["ours_rms"] == row["paper_rms"] < row["biharmonic_rms"]


def test_sections_crossing_again_at_a_grazing_angle_are_refused_not_surfaced():
    """The bone cut by eight planes a side (offset 0.013): two sections cross at four nodes
    within 0.01 of each other, at grazing angles. At 0.5x and 0.75x its spacing the trace gives
    a patch whose boundary passes through two of them twice (and winds three times round,
    turning by 1081 degrees), which was laid on a circle: the rounds took that surface 4.4x
    further from the bone than the paper's (RMS 0.0341% against 0.0077% of the diagonal at
    spacing 0.0052, measured). It is refused, naming the node; at its own spacing the first
    edges leave a node in the order of curves that touch, refused too, and at 1.5x it surfaces."""
    pytest.importorskip("pymeshlab")
    from curvejax import examples
    from curvejax.errors import NetworkError
    from curvejax.model import discretize

    V, F = examples.sample_mesh("bone")
    net, _ = examples.section_network(V, F, examples.even_planes(V, 8, 0.013), examples._area_normals(V, F),
                                      every=3, name="bone")
    h = net.median_spacing()
    with pytest.raises(NetworkError, match="passes through node 352 more than once, so the patch it bounds is not a disc"):
        discretize(net, 0.75 * h)
    with pytest.raises(NetworkError, match="at node 353 curves 21 and 36 leave in the order of two curves that touch"):
        discretize(net, h)
    assert len(discretize(net, 1.5 * h).tessellation.patches) > 100
