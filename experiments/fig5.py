"""Figure 5: isophotes, mean curvature, distance to the ground truth and the angle between the
propagated and the computed normals, on the sphere and the torus, for the biharmonic,
triharmonic, method (4) and our surfaces (paper Section 4.3).

    python experiments/fig5.py [--quick] [--out DIR]

Writes into DIR (default paper_figs/) one titled PNG a panel,
``fig5_{shape}_{measure}_{method}.png``, the combined ``fig5.png`` (rows: the four measures of
the sphere, then ours on its own colour scale, then the same for the torus; columns: the methods
in the paper's order) and ``fig5.csv``, a summary of every map with its panel's colour limits.
The surfaces are Table 1's (``table1.py``, same networks and spacings). Colour bars are shared
by the four methods of a row, so that the panels of a row compare; ours is so much closer to
the truth that on that scale its distance and normal-angle panels are nearly uniform, hence the
extra row, ``fig5_{shape}_{measure}_ours_own.png``, with limits from ours alone.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _experiment import arguments, write_csv  # noqa: E402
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
#: the measures of the extra row: ours on its own colour scale (isophotes have no scale).
OWN_SCALE = ("mean_curvature", "distance", "normal_angle")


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
    for shape, method, net, s in surfaces(quick, desc="fig5 surfaces", methods=ORDER):
        curves = [net.points[c.indices] for c in net.curves]
        results[shape, method] = (s, maps(shape, s), curves)
    panels, summary = [], []
    # (shape, measure, method, own): the panels row by row; own: ours on its own scale, the
    # extra row's empty cells None
    jobs = []
    for shape in SHAPES:
        jobs += [(shape, measure, method, False) for measure in MEASURES for method in ORDER]
        own = [(shape, measure, "ours", True) for measure in OWN_SCALE]
        jobs += own + [None] * (len(ORDER) - len(own))
    limits = {(shape, measure): colour_limits([results[shape, m][1][measure] for m in ORDER], measure)
              for shape in SHAPES for measure in MEASURES}
    limits.update({(shape, measure, "own"): colour_limits([results[shape, "ours"][1][measure]], measure)
                   for shape in SHAPES for measure in OWN_SCALE})
    for job in tqdm(jobs, desc="fig5 panels"):
        if job is None:
            panels.append(None)
            continue
        shape, measure, method, own = job
        s, values, curves = results[shape, method]
        cmap, label = MEASURES[measure]
        clim = limits[(shape, measure, "own") if own else (shape, measure)]
        path = out / f"fig5_{shape}_{measure}_{method}{'_own' if own else ''}.png"
        title = f"{shape}, {method}: {measure.replace('_', ' ')}" + (" (own scale)" if own else "")
        viz.render(path, s.vertices, s.faces, values=values[measure], cmap=cmap, clim=clim,
                   colorbar=label is not None, colorbar_label=label,
                   curves=None if measure == "isophotes" else curves, view=VIEWS[shape],
                   size=(4.6, 3.4), dpi=100, title=title)
        panels.append(path)
        v = values[measure]
        v = v[np.isfinite(v)]
        summary.append(dict(shape=shape, method=method, measure=measure,
                            scale="own" if own else "row", min=v.min(), max=v.max(), mean=v.mean(),
                            std=v.std(), clim_lo=float(clim[0]), clim_hi=float(clim[1])))
    # the panels carry their titles
    combined = viz.panel_grid(out / "fig5.png", panels, ncols=len(ORDER), dpi=100)
    write_csv(out / "fig5.csv", summary)
    return [*(p for p in panels if p is not None), combined]


if __name__ == "__main__":
    a = arguments(__doc__)
    files = run(a.quick, a.out)
    print(f"wrote {len(files)} PNGs and {a.out / 'fig5.csv'}; combined: {files[-1]}")
