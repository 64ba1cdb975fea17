"""Figure 6: the meshes converge towards a limit surface as the spacing is halved (Section 4.4).

    python experiments/fig6.py [--quick] [--out DIR]

For each network the spacing is halved four times (twice in ``--quick``), each mesh ``M_i`` is
surfaced with the default options, and the symmetric Hausdorff distance between consecutive
meshes ``M_i, M_{i+1}`` is measured (``metrics.hausdorff``, vertex-to-triangle both ways). The
networks: Table 1's sphere (0.1 down to 0.00625, about 340k vertices), the 4x4 torus
(0.8 down to 0.05), the ellipsoid with semi-axes 1.5, 1, 0.75 (its three principal ellipses,
0.1 down to 0.00625) and, when ``../shared`` holds it, the lilium (0.1 down to 0.00625), also
as the paper's one-shot surface (``refine=0``; the default refines, ``refine.py``). ``--only NAME...`` runs some of them.
``--quick`` starts at twice the spacing and skips the lilium.

The fitted orders (``fitted_order``) are printed at the end; ``paper_figs/fig6.csv`` holds the
committed run, which the README quotes.

Writes DIR/fig6.csv (per network and level: spacing, vertices, Hausdorff distance to the next
mesh, the observed order ``log2(d_{i-1} / d_i)``, the distance to the analytic surface where
there is one, seconds) and DIR/fig6.png (the Hausdorff distances against the step, log scale).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from tqdm import tqdm

import curvejax
from curvejax import examples, metrics
from _experiment import arguments, print_rows, write_csv

LILIUM = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "lilium" / "lilium.net"

#: name -> (network builder, first (coarsest) spacing, distance to the analytic surface or None,
#: options of surface())
NETWORKS = {
    "sphere": (examples.sphere, 0.1, metrics.sphere_distance, {}),
    "torus": (examples.torus, 0.8, metrics.torus_distance, {}),
    "ellipsoid": (examples.ellipsoid, 0.1, None, {}),
    "lilium": (lambda: curvejax.read_net(LILIUM), 0.1, None, {}),
    "lilium, paper": (lambda: curvejax.read_net(LILIUM), 0.1, None, dict(refine=0)),
}


def convergence(net: curvejax.CurveNetwork, spacings, distance=None, name="", **options) -> list[dict]:
    """One row per spacing: the mesh size, the Hausdorff distance from ``M_i`` to ``M_{i+1}``
    (NaN on the last), the observed order against the previous level, the max and RMS distance
    of ``M_i``'s vertices to the analytic surface (``distance(V) -> (n,)``, if given)."""
    rows, prev = [], None
    for h in tqdm(spacings, desc=f"fig6 {name}"):
        t = time.perf_counter()
        s = curvejax.surface(net, spacing=h, **options)
        seconds = time.perf_counter() - t
        row = dict(network=name, spacing=float(h), n_vertices=len(s.vertices), hausdorff_to_next=np.nan,
                   order=np.nan, truth_max=np.nan, truth_rms=np.nan, seconds=seconds)
        if distance is not None:
            d = distance(s.vertices)
            row.update(truth_max=float(d.max()), truth_rms=float(np.sqrt(np.mean(d**2))))
        if prev is not None:
            rows[-1]["hausdorff_to_next"] = metrics.hausdorff(prev.vertices, prev.faces, s.vertices, s.faces)
        rows.append(row)
        prev = s
    d = np.array([r["hausdorff_to_next"] for r in rows])
    for r, order in zip(rows[1:-1], np.log2(d[:-2] / d[1:-1])):
        r["order"] = float(order)
    return rows


def fitted_order(rows: list[dict]) -> float:
    """The least-squares slope of ``log d`` against ``log h`` over a network's levels."""
    h = np.array([r["spacing"] for r in rows[:-1]])
    d = np.array([r["hausdorff_to_next"] for r in rows[:-1]])
    return float(np.polyfit(np.log(h), np.log(d), 1)[0])


def plot(results: dict, out: Path):
    """The Hausdorff distances against the refinement step ``i`` (log scale), as in the paper,
    with a line of order 2 (a factor 4 per halving) for comparison."""
    fig = Figure(figsize=(6, 4.5), layout="constrained")
    ax = fig.subplots()
    for name, rows in results.items():
        d = [r["hausdorff_to_next"] for r in rows[:-1]]
        ax.semilogy(np.arange(len(d)), d, "o-",
                    label=f"{name}, h from {rows[0]['spacing']:g} (order {fitted_order(rows):.2f})")
    first = next(iter(results.values()))
    i = np.arange(len(first) - 1)
    ax.semilogy(i, first[0]["hausdorff_to_next"] * 4.0**-i, "k:", label="order 2")
    ax.set_xticks(i, [f"{k}" for k in i])
    ax.set_xlabel("i (the spacing of M_i is h / 2^i)")
    ax.set_ylabel("Hausdorff distance d(M_i, M_{i+1})")
    ax.set_title("convergence under refinement")
    ax.legend(fontsize=8)
    fig.savefig(out / "fig6.png", dpi=130)


def main():
    args = arguments(__doc__, lambda ap: ap.add_argument(
        "--only", nargs="+", choices=list(NETWORKS), help="these networks only (default: all)"))
    levels, scale = (3, 2.0) if args.quick else (5, 1.0)
    results = {}
    for name, (make, h0, distance, options) in NETWORKS.items():
        if (args.only and name not in args.only) or (
                name.startswith("lilium") and (args.quick or not LILIUM.is_file())):
            continue
        spacings = scale * h0 / 2.0 ** np.arange(levels)
        results[name] = convergence(make(), spacings, distance, name, **options)
    rows = [r for rs in results.values() for r in rs]
    write_csv(args.out / "fig6.csv", rows)
    plot(results, args.out)
    print_rows(rows)
    for name, rs in results.items():
        print(f"{name}: fitted order {fitted_order(rs):.2f}")


if __name__ == "__main__":
    main()
