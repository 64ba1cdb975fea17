"""Figure 5's panels: titled, and a row per shape with ours on its own colour scale (on the
shared one its distance and normal-angle panels are nearly uniform); grid cells left empty."""

import csv
import sys
from pathlib import Path

import matplotlib.image as mi
import numpy as np
import pytest

from curvejax import viz

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


def test_panel_grid_leaves_none_cells_empty(tmp_path):
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    a = viz.render(tmp_path / "a.png", V, np.array([[0, 1, 2]]), size=(2, 2), dpi=50)
    grid = mi.imread(str(viz.panel_grid(tmp_path / "g.png", [a, None, a, None], ncols=2, dpi=50)))
    h, w = grid.shape[0] // 2, grid.shape[1] // 2
    assert np.all(grid[:, w + 5:, :3] == 1.0)  # the right column: white
    assert np.any(grid[:h, :w - 5, :3] < 0.9) and np.any(grid[h:, :w - 5, :3] < 0.9)
    with pytest.raises(viz.OptionError):
        viz.panel_grid(tmp_path / "e.png", [None, None])


@pytest.mark.slow
def test_fig5_quick_titles_and_own_scale_row(tmp_path, monkeypatch):
    sys.path.insert(0, str(EXPERIMENTS))
    import fig5

    seen, render = {}, viz.render
    monkeypatch.setattr(viz, "render", lambda path, *a, **k: (seen.__setitem__(Path(path).name, k),
                                                             render(path, *a, **k))[1])
    files = fig5.run(quick=True, out=tmp_path)
    panels = [f for f in files if f.name != "fig5.png"]
    assert len(panels) == 2 * (4 * 4 + 3) and (tmp_path / "fig5.png").is_file()
    for f in panels:
        shape, *_ = f.stem.split("_")[1:]
        assert seen[f.name]["title"].startswith(f"{shape}, ")
    assert seen["fig5_sphere_distance_ours_own.png"]["title"] == "sphere, ours: distance (own scale)"
    rows = list(csv.DictReader(open(tmp_path / "fig5.csv")))
    for shape in ("sphere", "torus"):
        for measure in ("distance", "normal_angle"):
            row, own = (next(r for r in rows if (r["shape"], r["method"], r["measure"], r["scale"])
                             == (shape, "ours", measure, scale)) for scale in ("row", "own"))
            # ours' own upper limit is far below the shared one, and still holds 99% of it
            assert float(own["clim_hi"]) < 0.5 * float(row["clim_hi"])
            assert float(own["clim_hi"]) <= float(own["max"])
