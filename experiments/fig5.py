"""Figure 5: isophotes, mean curvature, distance to the ground truth and the angle between the
propagated and the computed normals, on the sphere and the torus, for the biharmonic,
triharmonic, method (4) and our surfaces (paper Section 4.3).

    python experiments/fig5.py [--quick] [--out DIR]

Writes into DIR (default paper_figs/) one PNG a panel, ``fig5_{shape}_{measure}_{method}.png``,
the combined ``fig5.png`` (rows: the four measures of the sphere, then of the torus; columns:
the methods in the paper's order) and ``fig5.csv``, a summary of every map. The surfaces are
Table 1's (``table1.py``, same networks and spacings). Colour bars are shared by the four
methods of a row, so that the panels of a row compare.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _experiment import write_csv  # noqa: E402
from table1 import SHAPES, surfaces  # noqa: E402

from curvejax import metrics, viz  # noqa: E402

#: Figure 5's columns, left to right.
ORDER = ("biharmonic", "triharmonic", "method4", "ours")
#: measure: (colour map, colour bar label); isophotes are grey stripes without a bar.
MEASURES = {
    "isophotes": ("gray", None),
    "mean_curvature": ("coolwarm", "H (cotan)"),
    "distance": ("viridis", "distance"),
    "normal_angle": ("magma", "angle (deg)"),
}
#: camera (elevation, azimuth) and isophote light per shape: oblique, so that the stripes cross
#: the curves instead of running along them.
VIEWS = {"sphere": (25, -60), "torus": (40, -60)}
LIGHT = (0.35, -0.55, 1.0)
BANDS = {"sphere": 8, "torus": 6}


def maps(shape: str, s) -> dict[str, np.ndarray]:
    """The four per-vertex (isophotes: per-face) maps of Figure 5 for the surface ``s``."""
    V, F = s.vertices, s.faces
    return dict(isophotes=viz.isophotes(V, F, light=LIGHT, bands=BANDS[shape]),
                mean_curvature=metrics.mean_curvature(V, F),
                distance=SHAPES[shape].distance(V),
                normal_angle=metrics.normal_angle(s.normals, V, F))


def colour_limits(values: list[np.ndarray], measure: str) -> tuple[float, float]:
    """Shared limits of one row: the 1st to 99th percentile of the four methods' values
    together (a few extreme vertices, at the nodes, would otherwise wash out the rest); the
    distance and the angle start at 0."""
    v = np.concatenate([x[np.isfinite(x)] for x in values])
    if measure == "isophotes":
        return 0.0, 1.0
    lo, hi = np.percentile(v, [1, 99])
    return (0.0, hi) if measure in ("distance", "normal_angle") else (lo, hi)


def run(quick: bool = False, out: Path = Path("paper_figs")) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for shape, method, net, s in surfaces(quick, desc="fig5 surfaces"):
        curves = [net.points[c.indices] for c in net.curves]
        results[shape, method] = (s, maps(shape, s), curves)
    panels, titles, summary = [], [], []
    jobs = [(shape, measure, method) for shape in SHAPES for measure in MEASURES for method in ORDER]
    limits = {(shape, measure): colour_limits([results[shape, m][1][measure] for m in ORDER], measure)
              for shape in SHAPES for measure in MEASURES}
    for shape, measure, method in tqdm(jobs, desc="fig5 panels"):
        s, values, curves = results[shape, method]
        cmap, label = MEASURES[measure]
        path = out / f"fig5_{shape}_{measure}_{method}.png"
        viz.render(path, s.vertices, s.faces, values=values[measure], cmap=cmap,
                   clim=limits[shape, measure], colorbar=label is not None, colorbar_label=label,
                   curves=None if measure == "isophotes" else curves, view=VIEWS[shape],
                   size=(4.6, 3.4), dpi=100)
        panels.append(path)
        titles.append(f"{shape}, {method}: {measure.replace('_', ' ')}")
        v = values[measure]
        v = v[np.isfinite(v)]
        summary.append(dict(shape=shape, method=method, measure=measure, min=v.min(), max=v.max(),
                            mean=v.mean(), std=v.std()))
    combined = viz.panel_grid(out / "fig5.png", panels, titles, ncols=len(ORDER), dpi=100)
    write_csv(out / "fig5.csv", summary)
    return [*panels, combined]


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="coarser spacing (under two minutes)")
    ap.add_argument("--out", type=Path, default=Path("paper_figs"))
    a = ap.parse_args()
    files = run(a.quick, a.out)
    print(f"wrote {len(files)} PNGs and {a.out / 'fig5.csv'}; combined: {files[-1]}")
