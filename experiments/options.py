"""Every option combination of the variational stage on Table 1's sphere and the torus example.

    python experiments/options.py [--quick] [--out DIR]

Writes DIR/options.csv (default paper_figs/): shape, laplacian, curvature, energy, n_free, and
the distance to the analytic surface on the free vertices (min, max, mean, rms), for "ours"
and, once per shape, the biharmonic V*. This is the measurement behind surface()'s defaults.
"""

from __future__ import annotations

import itertools
from pathlib import Path

from tqdm import tqdm

import curvejax
from curvejax import examples, metrics
from curvejax.options import CURVATURES
from _experiment import arguments, write_csv

SHAPES = {
    "sphere": (lambda quick: examples.sphere(spacing=0.05 if quick else 0.0255), metrics.sphere_distance),
    "torus": (lambda quick: examples.torus(spacing=0.25 if quick else examples.TORUS_SPACING),
              metrics.torus_distance),
}


def run(quick: bool = False, out: Path = Path("paper_figs")) -> list[dict]:
    rows = []
    combos = list(itertools.product(SHAPES, ("initial", "planar"), CURVATURES, ("area", "uniform")))
    for shape, laplacian, curvature, energy in tqdm(combos, desc="options"):
        make, dist = SHAPES[shape]
        net = make(quick)
        s = curvejax.surface(net, laplacian=laplacian, curvature=curvature, energy=energy)
        c = len(s.constrained)
        base = dict(shape=shape, laplacian=laplacian, curvature=curvature, energy=energy, n_free=s.n_free)
        rows.append({**base, "method": "ours", **metrics.summary(dist(s.vertices[c:]))})
        if (curvature, energy) == ("signed", "area"):
            rows.append({**base, "method": "biharmonic", **metrics.summary(dist(s.initial_vertices[c:]))})
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "options.csv", rows)
    return rows


if __name__ == "__main__":
    a = arguments(__doc__)
    for r in run(a.quick, a.out):
        print(f"{r['shape']:6} {r['laplacian']:7} {r['curvature']:6} {r['energy']:7} {r['method']:10} "
              f"n_free={r['n_free']:6} rms={r['rms']:.5f} max={r['max']:.5f}")
