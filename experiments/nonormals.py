"""Networks without normals: normals inferred from the curves, then by optimising the surface.

    python experiments/nonormals.py [--quick] [--out DIR]

On every network with a known truth (Table 1's sphere, the 4x4 torus, Figure 6's ellipsoid,
and the real shapes of ``examples.real_shape``: spot and the lilium from ``../shared``, the
others when pymeshlab is installed), the normals are withheld and inferred
(``curvejax.infer_normals``): from the curves alone (node planes, rotation-minimising frames,
``steps=0``), then by L-BFGS on each fairness objective of ``normal_inference.OBJECTIVES``.

**Table** (DIR/nonormals.csv, DIR/nonormals.md): per network and normal source, the angle
between the inferred and the true normals (mean and max, degrees, up to one global flip, which
leaves the surface unchanged) and the distance from the surface's vertices to the truth in %
of the truth's bounding-box diagonal (RMS), against the surface from the true normals and the
biharmonic surface (which needs none); ``vs_biharmonic`` = biharmonic RMS / this RMS (target
>= 1.5), ``vs_true`` = this RMS / true-normals RMS (target <= 1.5). That RMS is of the
differentiable map made for the true normals (``normals_to_vertices``: the rounds that
``surface`` takes for them); ``surface_rms`` is of ``surface()`` given the inferred normals
(the command line's path: its rounds decided for them) and ``one_shot_rms`` of the paper's
surface from them (``refine=0``). All at twice the median input spacing (the optimisation runs
the map and its gradient once per step).

**Figure** (DIR/nonormals.png): those RMS distances per network, and the mean angle errors.
``--quick``: the sphere, spot and the lilium, two objectives, 15 steps.
"""

from __future__ import annotations

import inspect
import time

import jax
import numpy as np
from tqdm import tqdm

import curvejax
from curvejax import examples
from curvejax.normal_inference import INFER_STEPS, OBJECTIVES, infer_normals
from _experiment import ANALYTIC, arguments, print_rows, with_truth, write_csv

#: The objective that infer_normals (and curvejax surface --normals infer) uses by default.
DEFAULT_OBJECTIVE = inspect.signature(infer_normals).parameters["objective"].default
#: Spacing of every surface here, in median input spacings.
SPACING = 2.0




def angles(N: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """``(P,)`` degrees between ``N`` and ``truth`` (both ``(P,3)``), up to one global flip."""
    c = np.sum(N * truth, 1)
    c = c * np.sign(np.sum(c))
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def rms(d) -> float:
    return float(np.sqrt(np.mean(np.square(d))))


def network_rows(name, net, distance, objectives, steps) -> list[dict]:
    h = SPACING * net.median_spacing()
    fn, _ = curvejax.normals_to_vertices(net, spacing=h)
    true_rms = rms(distance(np.asarray(fn(net.normals))))
    bih_rms = rms(distance(curvejax.surface(net, spacing=h, method="biharmonic").vertices))
    base = dict(network=name, spacing=h, vertices=len(fn.model.V_star), true_rms=true_rms,
                biharmonic_rms=bih_rms)
    rows = []
    for objective in ("initial", *objectives):
        t = time.perf_counter()
        if objective == "initial":
            r = infer_normals(net, steps=0)
        else:
            r = infer_normals(net, objective, steps=steps, fn=fn)
        a = angles(r.normals, net.normals)
        d = rms(distance(np.asarray(fn(r.normals))))
        seconds = time.perf_counter() - t
        given = net.with_normals(r.normals)
        rows.append(dict(**base, normals=objective, steps=r.steps, angle_mean=float(a.mean()),
                         angle_max=float(a.max()), rms=d, vs_biharmonic=bih_rms / d, vs_true=d / true_rms,
                         surface_rms=rms(distance(curvejax.surface(given, spacing=h).vertices)),
                         one_shot_rms=rms(distance(curvejax.surface(given, spacing=h, refine=0).vertices)),
                         seconds=seconds))
    return rows


def markdown(rows) -> str:
    head = ("| network | normals | steps | angle mean | angle max | RMS % | true normals RMS % | "
            "biharmonic RMS % | biharmonic / this | this / true | surface() RMS % | one-shot RMS % |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    return head + "".join(
        f"| {r['network']} | {r['normals']} | {r['steps']} | {r['angle_mean']:.2f} | {r['angle_max']:.1f} | "
        f"{r['rms']:.4f} | {r['true_rms']:.4f} | {r['biharmonic_rms']:.4f} | {r['vs_biharmonic']:.2f}x | "
        f"{r['vs_true']:.2f}x | {r['surface_rms']:.4f} | {r['one_shot_rms']:.4f} |\n" for r in rows)


def figure(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["network"] for r in rows))
    sources = list(dict.fromkeys(r["normals"] for r in rows))
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 4.5))
    x = np.arange(len(names))
    bars = ["biharmonic", "true normals", *sources]
    colour = {b: f"C{k}" for k, b in enumerate(bars)}  # one colour per source in both panels
    label = {b: f"{b} (default)" if b == DEFAULT_OBJECTIVE else b for b in bars}
    width = 0.8 / len(bars)
    for k, what in enumerate(bars):
        vals = []
        for n in names:
            rs = [r for r in rows if r["network"] == n]
            vals.append(rs[0]["biharmonic_rms"] if what == "biharmonic" else rs[0]["true_rms"]
                        if what == "true normals" else next(r["rms"] for r in rs if r["normals"] == what))
        ax.bar(x + (k - len(bars) / 2 + 0.5) * width, vals, width, label=label[what], color=colour[what])
    ax.set_yscale("log")
    ax.set_xticks(x, names, rotation=20)
    ax.set_ylabel("RMS distance to the truth (% of diagonal)")
    ax.set_title("surfaces: biharmonic, true normals, inferred normals")
    ax.legend(fontsize=7)
    width = 0.8 / len(sources)
    for k, what in enumerate(sources):
        vals = [next(r["angle_mean"] for r in rows if r["network"] == n and r["normals"] == what)
                for n in names]
        bx.bar(x + (k - len(sources) / 2 + 0.5) * width, vals, width, label=label[what],
               color=colour[what])
    bx.set_yscale("log")
    bx.set_xticks(x, names, rotation=20)
    bx.set_ylabel("mean angle to the true normals (degrees)")
    bx.set_title("inferred normals")
    bx.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def run(quick: bool, out):
    objectives = ("residual", "normals") if quick else OBJECTIVES
    steps = 15 if quick else INFER_STEPS
    names = ("sphere", "spot", "lilium") if quick else ANALYTIC + examples.REAL_SHAPES
    rows = []
    for name, (net, d) in tqdm(with_truth(names).items(), desc="nonormals"):
        rows += network_rows(name, net, d, objectives, steps)
        # Every network's programs are compiled for its sizes and not used again; kept, their
        # code's memory maps (about 2000 per objective) reached the kernel's limit of 65530 at
        # the eighth network, where LLVM failed with "Cannot allocate memory".
        jax.clear_caches()
    write_csv(out / "nonormals.csv", rows)
    (out / "nonormals.md").write_text(markdown(rows))
    figure(rows, out / "nonormals.png")
    return rows


if __name__ == "__main__":
    args = arguments(__doc__)
    rows = run(args.quick, args.out)
    print((args.out / "nonormals.md").read_text())
    print_rows([{k: r[k] for k in ("network", "normals", "angle_mean", "rms", "vs_biharmonic", "vs_true",
                                   "seconds")} for r in rows])
