"""Real shapes: networks cut from real meshes, surfaced by ours, the Laplacian baselines and
screened Poisson of the same oriented samples, measured against the mesh they came from.

    python experiments/realshapes.py [--quick] [--out DIR]

The networks are ``examples.REAL_SHAPES`` (``examples.real_shape``): spot and the lilium from
the project's data, and three cut here by planar sections (``examples.section_network``) from
pymeshlab's sample meshes: the bunny (closed, genus 0), the bunny with a bore (genus 1) and the
front of a cow (open, its boundary a tagged curve). Distances are from every output vertex to
the truth mesh (point-to-triangle), in % of the truth's bounding-box diagonal; the lilium's
truth is ``lilium.off`` brought into the network's frame by ICP (``metrics.rigid_align``).

"ours" is the default, with refinement rounds (``refine.py``); "paper" is the paper's one-shot
surface (``refine=0``).

Screened Poisson's depth and point weight are chosen by a sweep (depth 7-10, point weight 0, 1,
4, 16) on the three closed shapes: the smallest depth, then weight, whose mean RMS is within 1%
of the lowest, nearly the peer's best case on these very shapes. On the open shapes it is then trimmed by density (``baselines.poisson``'s
``trim``, the fraction of least dense vertices removed), the trim chosen by a second sweep
that weighs both directions: the made-up surface that the trim removes (result to truth) and
the holes it cuts (truth to result). ``--quick``: depth 9 and point weights 1, 4 only, trims
0, 0.1, 0.2, and the figure at a lower resolution.

Writes DIR/realshapes.csv (one row per shape: sizes, RMS and max distance of each method,
the roughness of four (:data:`ANGLES_OF`), the error inside and outside the patches whose projection
folded (:func:`folded_split`), Poisson's distance from the curves, seconds), realshapes_poisson_sweep.csv,
realshapes_trim_sweep.csv, realshapes_roughness.md (:func:`roughness_markdown`) and
realshapes.png (rows: shapes; columns: ours, paper,
biharmonic, triharmonic, Poisson; distance maps on one colour scale per row, set by ours, biharmonic and
Poisson, the curves drawn in red).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _experiment import arguments, print_rows, scratch, write_csv  # noqa: E402

import curvejax  # noqa: E402
from curvejax import baselines, examples, metrics, viz  # noqa: E402

METHODS = ("ours", "paper", "biharmonic", "triharmonic", "poisson")
#: surface()'s options per method name
OPTIONS = {"paper": dict(refine=0)}
CLOSED = ("spot", "bunny", "bunny-bored")
OPEN = ("lilium", "cow-front")
DEPTHS, WEIGHTS = (7, 8, 9, 10), (0.0, 1.0, 4.0, 16.0)
QUICK_DEPTHS, QUICK_WEIGHTS = (9,), (1.0, 4.0)
#: how far above the sweep's lowest mean RMS a cheaper (depth, point weight) may be
TOLERANCE = 0.01
TRIMS, QUICK_TRIMS = (0.0, 0.02, 0.05, 0.1, 0.2, 0.3), (0.0, 0.1, 0.2)
#: the methods whose roughness is measured: the median angle between adjacent face normals,
#: and its median difference, edge by edge, from the truth's on the same triangles (each vertex
#: moved to its nearest point on the truth; ``truth_angle`` is that truth's median on ours')
ANGLES_OF = ("ours", "paper", "biharmonic", "poisson")
#: the methods whose distances set a row's colour scale: triharmonic explodes on the bunny's
#: folded patches (distances past the whole shape) and would wash its row out
SCALE_FROM = ("ours", "paper", "biharmonic", "poisson")
#: per shape: a rotation of the coordinates for the picture (matplotlib's vertical is z) as
#: (source axis of x, y, z), and the camera (elevation, azimuth)
VIEWS = {"spot": ((2, 0, 1), (15, -130)), "lilium": ((0, 1, 2), (55, -60)),
         "bunny": ((2, 0, 1), (15, -120)), "bunny-bored": ((2, 0, 1), (12, -15)),
         "cow-front": ((2, 0, 1), (20, -60))}


def rms(d) -> float:
    return float(np.sqrt(np.mean(np.square(d))))


def poisson_sweep(shapes: dict, depths, weights) -> tuple[list[dict], tuple[int, float]]:
    """RMS and max distance (% diagonal) of Poisson over ``depths x weights`` on the closed
    shapes; returns the rows and the cheapest ``(depth, weight)`` whose mean RMS is within
    :data:`TOLERANCE` of the lowest."""
    rows = []
    for depth in depths:
        for w in weights:
            for name in CLOSED:
                net, truth = shapes[name]
                t = time.perf_counter()
                m = baselines.poisson(net.points, net.normals, depth=depth, point_weight=w)
                seconds = time.perf_counter() - t
                d = metrics.percent_distance(m.vertices, truth.vertices, truth.faces)
                rows.append(dict(shape=name, depth=depth, point_weight=w, vertices=len(m.vertices),
                                 rms=rms(d), max=float(d.max()), seconds=seconds))
    mean = {(r["depth"], r["point_weight"]): np.mean([q["rms"] for q in rows if
                                                       (q["depth"], q["point_weight"]) == (r["depth"], r["point_weight"])])
            for r in rows}
    # the optimum is flat (from depth 9 on, the RMS moves in the fourth digit): the cheapest
    # pair within TOLERANCE of the best, smallest depth first, then smallest weight
    best = min(mean.values())
    return rows, min(k for k, v in mean.items() if v <= (1 + TOLERANCE) * best)


def trim_sweep(shapes: dict, depth: int, weight: float, trims=TRIMS) -> tuple[list[dict], dict]:
    """Poisson on the open shapes trimmed by ``trims``: distance result -> truth (what the trim
    removes of the made-up surface) and truth -> result (the holes it cuts), both in % of the
    diagonal; returns the rows and the trim with the lowest mean of the two RMS per shape."""
    rows, best = [], {}
    for name in OPEN:
        net, truth = shapes[name]
        for trim in trims:
            m = baselines.poisson(net.points, net.normals, depth=depth, point_weight=weight, trim=trim or None)
            there = metrics.percent_distance(m.vertices, truth.vertices, truth.faces)
            back = 100 * metrics.point_mesh_distance(truth.vertices, m.vertices, m.faces) / truth.diagonal
            rows.append(dict(shape=name, trim=trim, vertices=len(m.vertices), rms_to_truth=rms(there),
                             max_to_truth=float(there.max()), rms_from_truth=rms(back),
                             max_from_truth=float(back.max()), score=(rms(there) + rms(back)) / 2))
        mine = [r for r in rows if r["shape"] == name]
        best[name] = min(mine, key=lambda r: r["score"])["trim"]
    return rows, best


def surfaces(shapes: dict, depth: int, weight: float, trims: dict):
    """``{(shape, method): (V, F, seconds)}`` for every shape and method."""
    out = {}
    for name, (net, truth) in tqdm(shapes.items(), desc="realshapes surfaces"):
        for method in METHODS:
            t = time.perf_counter()
            if method == "poisson":
                m = baselines.poisson(net.points, net.normals, depth=depth, point_weight=weight,
                                      trim=trims.get(name) or None)
                V, F = m.vertices, m.faces
            else:
                s = curvejax.surface(net, **OPTIONS.get(method, dict(method=method)))
                V, F = s.vertices, s.faces
            out[name, method] = (V, F, time.perf_counter() - t)
    return out


def table(shapes: dict, results: dict, trims: dict) -> list[dict]:
    rows = []
    for name, (net, truth) in shapes.items():
        row = dict(shape=name, kind="open" if name in OPEN else "closed", curves=len(net.curves),
                   samples=len(net.points), vertices=len(results[name, "ours"][0]))
        for method in METHODS:
            V, F, _ = results[name, method]
            d = metrics.percent_distance(V, truth.vertices, truth.faces)
            row[f"{method}_rms"], row[f"{method}_max"] = rms(d), float(d.max())
        for method in ANGLES_OF:
            V, F, _ = results[name, method]
            a = metrics.adjacent_face_angles(V, F)
            t = metrics.projected_face_angles(V, F, truth.vertices, truth.faces)
            row[f"{method}_angle"], row[f"{method}_angle_error"] = np.median(a), np.median(np.abs(a - t))
            if method == "ours":
                row["truth_angle"] = np.median(t)
        row.update(folded_split(net, truth, results[name, "ours"], results[name, "poisson"]))
        V, F, _ = results[name, "poisson"]
        c = 100 * metrics.point_mesh_distance(net.points, V, F) / truth.diagonal
        row["poisson_curves_rms"], row["poisson_curves_max"] = rms(c), float(c.max())
        row["poisson_trim"] = float(trims.get(name, 0.0))
        for method in METHODS:
            row[f"{method}_seconds"] = results[name, method][2]
        row["left_out"] = len(truth.left_out)
        rows.append(row)
    return rows


def folded_split(net, truth, ours, poisson) -> dict:
    """Where the patches whose projection folded (``Tessellation.fallback``, laid flat
    otherwise) take the error: the share of ours' free vertices inside them
    (``folded_vertices``), and for ours and Poisson the RMS distance (% of the diagonal) of
    the vertices there and elsewhere (``{method}_folded_rms``, ``{method}_other_rms``; a
    Poisson vertex is where its nearest vertex of ours is)."""
    from scipy.spatial import cKDTree

    from curvejax.model import discretize

    tess = discretize(net).tessellation
    (V, F, _), (P, G, _) = ours, poisson
    folded = np.zeros(len(V), bool)
    for patch in tess.fallback:
        folded[F[tess.face_patch == patch].ravel()] = True
    folded[: tess.n_constrained] = False
    out = dict(folded_vertices=float(folded[tess.n_constrained:].mean()))
    for method, X, inside in (("ours", V, folded), ("poisson", P, folded[cKDTree(V).query(P)[1]])):
        d = metrics.percent_distance(X, truth.vertices, truth.faces)
        out[f"{method}_folded_rms"] = rms(d[inside]) if inside.any() else float("nan")
        out[f"{method}_other_rms"] = rms(d[~inside])
    return out


def roughness_markdown(rows: list[dict]) -> str:
    """The roughness table (README, "Real shapes"): per shape, the truth's median angle between
    adjacent face normals on ours' triangles, then each of :data:`ANGLES_OF`'s median angle and,
    in brackets, its median difference from the truth's, edge by edge, in degrees."""
    lines = ["| network | truth on ours' triangles | " + " | ".join(ANGLES_OF) + " |",
             "|---|---|" + "---|" * len(ANGLES_OF)]
    for r in rows:
        cells = [f"{float(r[f'{m}_angle']):.2f} ({float(r[f'{m}_angle_error']):.2f})" for m in ANGLES_OF]
        lines.append(f"| {r['shape']} | {float(r['truth_angle']):.2f} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def figure(shapes: dict, results: dict, out: Path, quick: bool) -> Path:
    """Distance maps, one row per shape on one colour scale (0 to the 99th percentile of the
    distances of :data:`SCALE_FROM` together; triharmonic's panels saturate where it explodes),
    the curves drawn."""
    dpi = 60 if quick else 100
    panels, titles = [], []
    with scratch() as folder:
        for name, (net, truth) in tqdm(shapes.items(), desc="realshapes panels"):
            axes, view = VIEWS[name]
            maps = {m: metrics.percent_distance(results[name, m][0], truth.vertices, truth.faces) for m in METHODS}
            hi = float(np.percentile(np.concatenate([maps[m] for m in SCALE_FROM]), 99))
            curves = [net.points[c.indices][:, axes] for c in net.curves]
            for method in METHODS:
                V, F, _ = results[name, method]
                path = folder / f"{name}_{method}.png"
                viz.render(path, V[:, axes], F, values=maps[method], cmap="viridis", clim=(0.0, hi),
                           colorbar=True, colorbar_label="% of diagonal", curves=curves, view=view,
                           size=(4.0, 3.4), dpi=dpi,
                           title=f"{name}, {method}: RMS {rms(maps[method]):.3f}%")
                panels.append(path)
                titles.append(None)
        return viz.panel_grid(out / "realshapes.png", panels, ncols=len(METHODS), dpi=dpi)


def run(quick: bool = False, out: Path = Path("paper_figs")) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    shapes = {}
    for name in tqdm(examples.REAL_SHAPES, desc="realshapes networks"):
        shapes[name] = examples.real_shape(name)
        for line in shapes[name][1].left_out:
            print(f"{name}: left out {line}")
    sweep, (depth, weight) = poisson_sweep(shapes, *((QUICK_DEPTHS, QUICK_WEIGHTS) if quick else (DEPTHS, WEIGHTS)))
    print(f"Poisson: depth {depth}, point weight {weight} (the cheapest within {TOLERANCE:.0%} of the "
          f"lowest mean RMS on {', '.join(CLOSED)}); "
          f"baselines.POISSON_DEPTH, POISSON_POINT_WEIGHT = {baselines.POISSON_DEPTH}, "
          f"{baselines.POISSON_POINT_WEIGHT}")
    trims_rows, trims = trim_sweep(shapes, depth, weight, QUICK_TRIMS if quick else TRIMS)
    print_rows(trims_rows)
    print("trim:", ", ".join(f"{k} {v}" for k, v in trims.items()))
    results = surfaces(shapes, depth, weight, trims)
    rows = table(shapes, results, trims)
    print_rows(rows)
    files = [write_csv(out / "realshapes.csv", rows), write_csv(out / "realshapes_poisson_sweep.csv", sweep),
             write_csv(out / "realshapes_trim_sweep.csv", trims_rows)]
    (out / "realshapes_roughness.md").write_text(roughness_markdown(rows))
    files.append(out / "realshapes_roughness.md")
    files.append(figure(shapes, results, out, quick))
    return files


if __name__ == "__main__":
    a = arguments(__doc__)
    for f in run(a.quick, a.out):
        print("wrote", f)
