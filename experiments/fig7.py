"""Figure 7: noisy input, hard against soft constraints (Section 4.5).

    python experiments/fig7.py [--quick] [--out DIR]

Noise of 5% is added to Table 1's sphere and to the 4x4 torus (``examples.add_noise``):
positions move by a smooth random field whose RMS length is 5% of the bounding-box diagonal
(0.173 on the unit sphere, 0.87 on the torus), and every normal turns by a random tangent
vector of RMS length 0.05, i.e. by 2.9 degrees RMS; both fields have a correlation length of
10% of the diagonal (independent noise of that size leaves no usable curve tangents at the
nodes: the cycles cannot be traced). The noisy network is then surfaced with hard constraints
and with soft constraints (``surface(net, soft_weight=w)``: every curve vertex but the nodes is
soft) for a sweep of weights ``w``, and each result is compared with the surface of the
noise-free network at the same spacing: the distance from its vertices to that mesh (exact
point-to-triangle), RMS and largest, and the RMS distance to the analytic surface.

Writes DIR/fig7.csv (one row per shape, seed and weight; ``w = inf`` is hard),
DIR/fig7_summary.csv (the means over the seeds), DIR/fig7.png (noise-free, hard and soft
surfaces, shaded), DIR/fig7_distance.png (hard and soft coloured by their distance to the
noise-free surface, one scale per shape) and DIR/fig7_weights.png (that distance against w).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from tqdm import tqdm

import curvejax
from curvejax import examples, metrics, viz
from _experiment import arguments, print_rows, scratch, write_csv

NOISE = 0.05
CORRELATION = 0.1
#: the soft weights of the sweep, chosen by measurement: below 100 the result hardly moves
#: (the soft term is negligible and the nodes with the curvature target decide); at 1e6 it is
#: the hard result again.
WEIGHTS = (1.0, 10.0, 1e2, 1e3, 1e4, 1e5, 1e6)
QUICK_WEIGHTS = (10.0, 1e2, 1e3, 1e4)
#: the soft weight shown in the figures.
SHOWN = 1e2

#: name -> (network, distance to the analytic surface, spacing, quick spacing)
SHAPES = {
    "sphere": (examples.sphere, metrics.sphere_distance, 0.05, 0.1),
    "torus": (examples.torus, metrics.torus_distance, 0.2, 0.4),
}


def compare(name: str, spacing: float, seeds, weights) -> tuple[list[dict], dict]:
    """Rows for every seed and weight (hard first, as ``weight = inf``), and the surfaces of
    the first seed for the figures: ``{"clean", "noisy", inf, w...}``."""
    make, truth, _, _ = SHAPES[name]
    clean_net = make()
    clean = curvejax.surface(clean_net, spacing=spacing)
    rows, shown = [], {"clean": (clean, clean_net)}
    for seed in seeds:
        net = examples.add_noise(clean_net, NOISE, CORRELATION, seed)
        input_error = metrics.point_mesh_distance(net.points, clean.vertices, clean.faces)
        for w in tqdm((None, *weights), desc=f"fig7 {name} seed {seed}"):
            s = curvejax.surface(net, spacing=spacing, soft_weight=w)
            d = metrics.point_mesh_distance(s.vertices, clean.vertices, clean.faces)
            c = len(s.constrained)
            rows.append(dict(shape=name, seed=seed, weight=np.inf if w is None else w,
                             rms=float(np.sqrt(np.mean(d**2))), max=float(d.max()),
                             curve_rms=float(np.sqrt(np.mean(d[:c] ** 2))),
                             truth_rms=float(np.sqrt(np.mean(truth(s.vertices) ** 2))),
                             input_rms=float(np.sqrt(np.mean(input_error**2))),
                             n_vertices=len(s.vertices), folded_patches=len(s.fallback)))
            if seed == seeds[0]:
                shown[np.inf if w is None else w] = (s, net, d)
    return rows, shown


def summary(rows: list[dict]) -> list[dict]:
    """Means over the seeds per shape and weight, and each one's ratio to hard's RMS."""
    out = []
    for shape in dict.fromkeys(r["shape"] for r in rows):
        mine = [r for r in rows if r["shape"] == shape]
        hard = np.mean([r["rms"] for r in mine if r["weight"] == np.inf])
        for w in dict.fromkeys(r["weight"] for r in mine):
            sel = [r for r in mine if r["weight"] == w]
            rms = float(np.mean([r["rms"] for r in sel]))
            out.append(dict(shape=shape, constraints="hard" if w == np.inf else "soft", weight=w,
                            seeds=len(sel), rms=rms, max=float(np.mean([r["max"] for r in sel])),
                            curve_rms=float(np.mean([r["curve_rms"] for r in sel])),
                            truth_rms=float(np.mean([r["truth_rms"] for r in sel])),
                            input_rms=float(np.mean([r["input_rms"] for r in sel])),
                            rms_over_hard=rms / hard))
    return out


def _curves(net):
    return [net.points[c.indices] for c in net.curves]


def render(shown: dict, out):
    """fig7.png: per shape, the noise-free, hard and soft surfaces (shaded, their input curves
    in red); fig7_distance.png: hard and soft coloured by the distance to the noise-free one."""
    shaded, coloured, titles, dtitles = [], [], [], []
    with scratch() as tmp:
        for name, surfaces in shown.items():
            clean, clean_net = surfaces["clean"]
            view = (25, -60) if name == "sphere" else (40, -60)
            shaded.append(viz.render(tmp / f"{name}_clean.png", clean.vertices, clean.faces,
                                     curves=_curves(clean_net), view=view))
            titles.append(f"{name}: noise-free input")
            clim = (0.0, max(surfaces[k][2].max() for k in (np.inf, SHOWN)))
            for key, label in ((np.inf, "hard"), (SHOWN, f"soft, w = {SHOWN:g}")):
                s, net, d = surfaces[key]
                tag = label.split(",")[0]
                shaded.append(viz.render(tmp / f"{name}_{tag}.png", s.vertices, s.faces,
                                         curves=_curves(net), view=view))
                coloured.append(viz.render(tmp / f"{name}_{tag}_distance.png", s.vertices, s.faces,
                                           values=d, clim=clim, colorbar_label="distance to noise-free",
                                           view=view))
                titles.append(f"{name}, 5% noise: {label}")
                dtitles.append(f"{name}: {label}, RMS {np.sqrt(np.mean(d**2)):.3g}")
        viz.panel_grid(out / "fig7.png", shaded, titles, ncols=3)
        viz.panel_grid(out / "fig7_distance.png", coloured, dtitles, ncols=2)


def plot_weights(table: list[dict], out):
    """fig7_weights.png: the RMS distance to the noise-free surface against the soft weight."""
    fig = Figure(figsize=(6, 4), layout="constrained")
    ax = fig.subplots()
    for i, shape in enumerate(dict.fromkeys(r["shape"] for r in table)):
        soft = [r for r in table if r["shape"] == shape and r["constraints"] == "soft"]
        hard = next(r for r in table if r["shape"] == shape and r["constraints"] == "hard")
        color = f"C{i}"
        ax.semilogx([r["weight"] for r in soft], [r["rms"] for r in soft], "o-", color=color,
                    label=f"{shape}: soft")
        ax.axhline(hard["rms"], color=color, ls="--", label=f"{shape}: hard")
        ax.axhline(hard["input_rms"], color=color, ls=":", label=f"{shape}: noisy input curves")
    ax.set_yscale("log")
    ax.set_xlabel("soft weight w")
    ax.set_ylabel("RMS distance to the noise-free surface")
    ax.set_title(f"{NOISE:.0%} noise, mean over {table[0]['seeds']} seed(s)")
    ax.legend(fontsize=8)
    fig.savefig(out / "fig7_weights.png", dpi=130)


def main():
    args = arguments(__doc__)
    seeds, weights = ((0,), QUICK_WEIGHTS) if args.quick else ((0, 1, 2), WEIGHTS)
    rows, shown = [], {}
    for name, (_, _, spacing, quick_spacing) in SHAPES.items():
        r, shown[name] = compare(name, quick_spacing if args.quick else spacing, seeds, weights)
        rows += r
    write_csv(args.out / "fig7.csv", rows)
    table = summary(rows)
    write_csv(args.out / "fig7_summary.csv", table)
    render(shown, args.out)
    plot_weights(table, args.out)
    print_rows(table)


if __name__ == "__main__":
    main()
