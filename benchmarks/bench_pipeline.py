"""Time the pipeline per stage against libigl's biharmonic solve, from 2.5k to 160k vertices.

    python benchmarks/bench_pipeline.py [--quick] [--runs N] [--out DIR] [--sizes 2500 10000 ...]
                                        [--shapes sphere torus] [--real spot bunny]
    curvejax bench [same options]

For the sphere and torus networks at spacings giving about 2.5k, 10k, 40k and 160k vertices, and for
real shapes at their default spacing (``--real``, :data:`REAL`; skipped with a line where their data
or pymeshlab is missing, and in a ``--quick`` run), where the default takes several refinement
rounds: the whole ``surface()`` (warm: compiled once beforehand) and its stages; on the same mesh
and constraints, ``igl.harmonic(V, F, b, bc, k=2)`` in the same process, and the ratio of our total
to it; the same for the paper's surface (``refine=0``: the default also tries a refinement round,
``refine.py``) and with ``laplacian="planar"`` (one factorisation); a re-solve for new normals (the
jit-compiled ``fn`` of ``normals_to_vertices``, warm); one gradient of a scalar of ``fn``; the
``cg`` path's iterations and time against ``direct`` (the analytic networks only); and the process's
peak memory. Each timing is the median of ``--runs`` rounds, each running ours, planar, the paper's,
igl, and ``BURST`` re-solves and gradients back to back (their median) in turn; each ratio is
paired, the median over the rounds of the ratio within a round (the ratio and gradient columns give
its range too), so that the machine's drift between rounds moves its two times alike.

Writes DIR/bench_pipeline.json, DIR/bench_pipeline.md and DIR/bench_scaling.png (time against
vertices, log-log). Without ``--out``, a full run updates the committed results
(benchmarks/results/, the picture in paper_figs/) and a ``--quick`` one writes to out/quick/.
"""

from __future__ import annotations

import itertools
import json
import resource
import statistics
import sys
import time
import warnings
from pathlib import Path

import igl
import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

import curvejax
from curvejax import examples
from curvejax.cli import OneLineParser
from curvejax.errors import CurvejaxError
from curvejax.model import Problem, build_model, discretize, vertices_from_normals
from curvejax.refine import MetricSolves

# the experiments' rule for default output folders (a quick run never replaces committed results)
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
from _experiment import PAPER_FIGS, QUICK_OUT, output_folder  # noqa: E402

#: The committed benchmark results.
RESULTS = Path(__file__).resolve().parent / "results"

#: (network builder, spacing that gives REF_VERTICES vertices in all); n ~ 1 / h^2.
SHAPES = {
    "sphere": (lambda h: examples.sphere(spacing=h), examples.SPHERE_SPACING, 20348),
    "torus": (lambda h: examples.torus(spacing=h), examples.TORUS_SPACING, 24887),
}


#: Real shapes timed at their default spacing (``examples.real_shape``): their default takes
#: several refinement rounds, which the analytic networks above do not (one on the sphere, none
#: on the torus).
REAL = ("spot", "bunny")

#: how many re-solves (and gradients) run back to back in each round
BURST = 5
#: the cg path is timed up to this size only: on this CPU it takes minutes beyond.
CG_MAX_VERTICES = 50_000


def _median_time(f, runs):
    out, times = None, []
    for _ in range(runs):
        t = time.perf_counter()
        out = f()
        jax.block_until_ready(out)
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def network(shape: str, target: int | None):
    """The network to time: one of :data:`SHAPES` at the spacing that gives about ``target``
    vertices, or a real shape (``examples.real_shape``; ``target`` None) at its default."""
    if shape in SHAPES:
        make, h_ref, n_ref = SHAPES[shape]
        return make(h_ref * np.sqrt(n_ref / target))
    return examples.real_shape(shape)[0]


def bench_one(shape: str, target: int | None, runs: int) -> dict:
    net = network(shape, target)
    s = curvejax.surface(net)  # compile for this size
    curvejax.surface(net, laplacian="planar")
    b = np.asarray(s.constrained)
    fn, n0 = curvejax.normals_to_vertices(net)
    # more sets than a refinement round keeps factors for: each re-solve meets a new metric
    sets = [jnp.asarray(examples.perturb_normals(net, 5.0, seed=k).normals) for k in range(1, MetricSolves.KEEP + 2)]
    fn(n0).block_until_ready()
    # the model as an argument, as fn passes it: closed over, XLA would fold it as constants
    grad = jax.jit(jax.grad(lambda n, model: jnp.sum(vertices_from_normals(model, n)[:, 2] ** 2)))
    grad(n0, fn.model).block_until_ready()
    surfaces = []
    jobs = {
        "total": lambda: surfaces.append(curvejax.surface(net)) or surfaces[-1],
        "planar": lambda: curvejax.surface(net, laplacian="planar"),
        "paper": lambda: curvejax.surface(net, refine=0),
        "igl": lambda: igl.harmonic(s.vertices, s.faces, b, s.vertices[b], 2),
        "resolve": lambda: fn(next(normals)),
        "gradient": lambda: grad(next(normals), fn.model),
    }
    normals = itertools.cycle(sets)
    # Each job in turn, so that the machine's drift over time (here up to 30%) moves the
    # numerator and denominator of every ratio alike; re-solves and gradients BURST times back
    # to back with other normals each time, as in an optimisation loop.
    times = {k: [] for k in jobs}
    for _ in range(runs):
        for k, f in jobs.items():
            times[k].append(_median_time(f, BURST if k in ("resolve", "gradient") else 1)[0])
    med = {k: statistics.median(v) for k, v in times.items()}

    def paired(a, b):  # the median over rounds of the ratio within a round, and its range
        r = [x / y for x, y in zip(times[a], times[b])]
        return statistics.median(r), (min(r), max(r))

    stages = {k: statistics.median(x.timings[k] for x in surfaces) for k in surfaces[0].timings}
    row = dict(shape=shape, spacing=s.spacing, n_vertices=len(s.vertices), n_constrained=len(b),
               refinement_rounds=int(sum(s.rounds)),
               total=med["total"], igl_harmonic=med["igl"], planar_total=med["planar"],
               paper_total=med["paper"], resolve=med["resolve"], gradient=med["gradient"],
               stages=stages)
    for key, (a, base) in dict(ratio=("total", "igl"), planar_ratio=("planar", "igl"),
                               paper_ratio=("paper", "igl"), resolve_ratio=("resolve", "igl"),
                               gradient_per_resolve=("gradient", "resolve")).items():
        row[key], row[f"{key}_range"] = paired(a, base)
    if shape in SHAPES and len(s.vertices) <= CG_MAX_VERTICES:
        row.update(_cg_against_direct(net, runs))
    row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return row


def _cg_against_direct(net, runs) -> dict:
    """The final system solved by ``cg`` (cold and warm-started) and by ``direct``."""
    problem = Problem.of(discretize(net))
    out = {}
    for backend in ("direct", "cg"):
        model, _ = build_model(problem, curvejax.Options(solver=backend), many_solves=True)
        n0 = jnp.asarray(net.normals)
        # the model is an argument, not a closed-over constant that XLA would fold at compile time
        fn = lambda: vertices_from_normals(model, n0)  # noqa: E731
        fn().block_until_ready()
        out[f"{backend}_fn"], V = _median_time(fn, runs)
        if backend == "cg":
            solution = model.energy.solution
            b = solution.r  # the constant part of the final system's right-hand side
            x, steps = solution.system.iterations(b)
            _, warm_steps = solution.system.iterations(b * 1.01, x)
            out.update(cg_iterations=int(steps), cg_warm_iterations=int(warm_steps))
        model = fn = None  # frees the model's factors before the next solver's
    return out


def markdown(rows) -> str:
    head = ("| shape | vertices | constrained | refinement rounds | total (s) | igl.harmonic (s) | ratio "
            "| paper ratio | planar ratio | re-solve / igl | gradient / re-solve | cg fn (s) "
            "| direct fn (s) | cg iters (warm) | peak RSS (MB) |\n|" + "---|" * 15)
    lines = [head]
    for r in rows:
        lines.append(
            f"| {r['shape']} | {r['n_vertices']} | {r['n_constrained']} | {r.get('refinement_rounds', '-')} "
            f"| {r['total']:.3f} "
            f"| {r['igl_harmonic']:.3f} | {_ratio(r, 'ratio')} | {r['paper_ratio']:.2f} | {r['planar_ratio']:.2f} "
            f"| {r['resolve_ratio']:.3f} | {_ratio(r, 'gradient_per_resolve')} | {_get(r, 'cg_fn')} "
            f"| {_get(r, 'direct_fn')} | {r.get('cg_iterations', '-')} ({r.get('cg_warm_iterations', '-')}) "
            f"| {r['peak_rss_mb']:.0f} |")
    stages = sorted({k for r in rows for k in r["stages"]}, key=list(rows[0]["stages"]).index)
    lines += ["", "Stages (s): | shape | vertices | " + " | ".join(stages) + " |",
              "|" + "---|" * (len(stages) + 2)]
    for r in rows:
        lines.append(f"| {r['shape']} | {r['n_vertices']} | "
                     + " | ".join(f"{r['stages'].get(k, 0):.3f}" for k in stages) + " |")
    return "\n".join(lines) + "\n"


def _ratio(row, key):
    """A paired ratio and, where the run has it, its range over the rounds."""
    lo, hi = row.get(f"{key}_range", (None, None))
    return f"{row[key]:.2f}" + (f" ({lo:.2f}-{hi:.2f})" if lo is not None else "")


def _get(row, key):
    return f"{row[key]:.3f}" if key in row else "-"


def plot(rows, path: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    for shape in sorted({r["shape"] for r in rows}):
        rs = [r for r in rows if r["shape"] == shape]
        n = [r["n_vertices"] for r in rs]
        for key, style in (("total", "-o"), ("igl_harmonic", "--s"), ("resolve", ":^")):
            ax.loglog(n, [r[key] for r in rs], style, label=f"{shape}: {key.replace('_', ' ')}")
    ax.set_title("Time against vertices: our surface() (total), igl.harmonic k=2, a re-solve\n"
                 "(warm, median of the rounds; curvejax bench)", fontsize=9)
    ax.set_xlabel("vertices")
    ax.set_ylabel("seconds (median)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    plt.close(fig)


def growth_exponent(rows, shape, key="total") -> float:
    """Least-squares slope of log time against log vertices from 10k vertices on."""
    rs = [r for r in rows if r["shape"] == shape and r["n_vertices"] >= 8000]
    if len(rs) < 2:
        return float("nan")
    return float(np.polyfit(np.log([r["n_vertices"] for r in rs]), np.log([r[key] for r in rs]), 1)[0])


def main(argv=None):
    ap = OneLineParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="2.5k and 10k vertices, 3 runs")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--sizes", type=int, nargs="+", default=[2500, 10000, 40000, 160000])
    ap.add_argument("--shapes", nargs="+", default=list(SHAPES), choices=list(SHAPES))
    ap.add_argument("--real", nargs="*", default=list(REAL), choices=examples.REAL_SHAPES,
                    help="real shapes, each at its default spacing (none in a --quick run)")
    ap.add_argument("--out", type=Path, default=None,
                    help="output folder (default: benchmarks/results/ for a full run, out/quick/ for --quick)")
    a = ap.parse_args(argv)
    picture = (a.out or (QUICK_OUT if a.quick else PAPER_FIGS)) / "bench_scaling.png"
    a.out = output_folder(a.out, a.quick, RESULTS)
    sizes, runs = ([2500, 10000], 3) if a.quick else (a.sizes, a.runs)
    rows = [bench_one(shape, n, runs) for shape in a.shapes
            for n in tqdm(sizes, desc=f"bench {shape}")]
    for name in [] if a.quick else tqdm(a.real, desc="bench real shapes"):
        try:
            with warnings.catch_warnings():  # folded patches: timed as they are
                warnings.simplefilter("ignore", UserWarning)
                rows.append(bench_one(name, None, runs))
        except CurvejaxError as e:  # its data or pymeshlab missing
            print(f"skipped {name}: {e}")
    info = dict(rows=rows, backend=jax.default_backend(), devices=[str(d) for d in jax.devices()],
                growth_exponent={s: growth_exponent(rows, s) for s in a.shapes})
    (a.out / "bench_pipeline.json").write_text(json.dumps(info, indent=2) + "\n")
    md = markdown(rows)
    growth = [f"{s} n^{e:.2f}" for s, e in info["growth_exponent"].items() if np.isfinite(e)]
    if growth:  # a slope needs two sizes from 10k vertices on
        md += "\nGrowth exponent of the total from 10k vertices on: " + ", ".join(growth) + "\n"
    (a.out / "bench_pipeline.md").write_text(md)
    plot(rows, picture)
    print(md)


if __name__ == "__main__":
    main()
