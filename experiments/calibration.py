"""Calibration of noisy input normals against points sampled on the true surface.

    python experiments/calibration.py [--quick] [--out DIR] [--steps N]

For Table 1's sphere and the 4x4 torus, every input normal is turned by exactly 5, 15 and 30
degrees (``examples.perturb_normals``) and then calibrated by ``curvejax.calibrate_normals``
against points sampled uniformly (by area) on the analytic surface. Writes to DIR (default
paper_figs/):

- calibration.csv: per shape and noise level, the RMS distance of the free vertices to the
  analytic surface with exact, noisy and calibrated normals (and after 60 steps), the fit to the
  targets before and after, the mean angle between the normals and the exact ones, the steps
  taken and the seconds (the first noise level of a shape includes compilation);
- calibration_convergence.csv and calibration.png: the RMS distance to the truth and the fit
  per step;
- calibration_errors.png: the distance to the truth over the sphere at 15 degrees, before and
  after.

It ends by checking the issue's bar: on the sphere at 15 degrees the RMS distance to the truth
falls at least 3x within 60 steps.
"""

from __future__ import annotations

from pathlib import Path

import jax.numpy as jnp
import numpy as np
from matplotlib.figure import Figure
from tqdm import tqdm

import curvejax
from curvejax import examples, metrics, viz
from curvejax.calibrate import calibrate_normals

from _experiment import arguments, write_csv

NOISE_DEGREES = (5.0, 15.0, 30.0)
#: The issue's bar: at least this improvement on the sphere at 15 degrees within BAR_STEPS.
BAR, BAR_STEPS = 3.0, 60


def sphere_samples(count: int, rng, radius: float = 1.0) -> np.ndarray:
    """``(count,3)`` points uniform by area on the sphere of ``radius`` about the origin."""
    X = rng.standard_normal((count, 3))
    return radius * X / np.linalg.norm(X, axis=1, keepdims=True)


def torus_samples(count: int, rng, R: float = 4.0, r: float = 2.0) -> np.ndarray:
    """``(count,3)`` points uniform by area on the torus of ``examples.torus``: the area element
    is ``r (R + r cos v) du dv``, so ``v`` is drawn by rejection with that weight."""
    v = np.empty(0)
    while len(v) < count:
        trial = rng.uniform(0, 2 * np.pi, 2 * count)
        keep = rng.uniform(0, R + r, 2 * count) < R + r * np.cos(trial)
        v = np.concatenate([v, trial[keep]])
    v = v[:count]
    u = rng.uniform(0, 2 * np.pi, count)
    return np.stack([(R + r * np.cos(v)) * np.cos(u), (R + r * np.cos(v)) * np.sin(u), r * np.sin(v)], 1)


SHAPES = {
    "sphere": (lambda quick: examples.sphere(spacing=0.05 if quick else examples.SPHERE_SPACING),
               sphere_samples, metrics.sphere_distance),
    "torus": (lambda quick: examples.torus(spacing=0.25 if quick else examples.TORUS_SPACING),
              torus_samples, metrics.torus_distance),
}


def _angle(a, b):
    """Mean angle in degrees between the unit rows of ``a`` and ``b``."""
    return float(np.degrees(np.arccos(np.clip(np.sum(a * b, 1), -1, 1))).mean())


def run(quick: bool = False, out: Path = Path("paper_figs"), steps: int | None = None,
        targets: int | None = None, seed: int = 0):
    steps = steps or (BAR_STEPS if quick else 100)
    count = targets or (2000 if quick else 5000)
    rng = np.random.default_rng(seed)
    rows, curves, pictures = [], [], {}
    for shape, (make, sample, distance) in SHAPES.items():
        net = make(quick)
        fn, n0 = curvejax.normals_to_vertices(net)
        c = len(fn.discretization.tessellation.constrained)
        X = sample(count, rng)
        rms = lambda V: metrics.summary(distance(np.asarray(V)[c:]))["rms"]  # noqa: E731
        fit = lambda s: float(np.sqrt(np.mean(metrics.point_mesh_distance(X, s.vertices, s.faces) ** 2)))  # noqa: E731
        exact = rms(fn(n0))
        for i, degrees in enumerate(tqdm(NOISE_DEGREES, desc=f"calibrate {shape}")):
            noisy = examples.perturb_normals(net, degrees, seed)
            before = fn.surface(noisy.normals)
            result = calibrate_normals(noisy, X, steps=steps, fn=fn)
            per_step = [rms(fn(jnp.asarray(n))) for n in result.trajectory]
            at = min(BAR_STEPS, result.steps) - 1
            rows.append(dict(
                shape=shape, degrees=degrees, n_free=len(before.vertices) - c, targets=count,
                rms_exact=exact, rms_before=rms(before.vertices), rms_after=rms(result.surface.vertices),
                rms_at_60=per_step[at], improvement=rms(before.vertices) / rms(result.surface.vertices),
                improvement_at_60=rms(before.vertices) / per_step[at],
                fit_before=fit(before), fit_after=result.fit_rms,
                angle_before=_angle(noisy.normals, net.normals), angle_after=_angle(result.normals, net.normals),
                steps=result.steps, seconds=result.seconds, includes_compile=i == 0))
            curves += [dict(shape=shape, degrees=degrees, step=k, rms_truth=r, fit_rms=float(np.sqrt(f)))
                       for k, (r, f) in enumerate(zip(per_step, result.history))]
            if (shape, degrees) == ("sphere", 15.0):
                pictures = dict(before=before, after=result.surface, distance=distance, net=net)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "calibration.csv", rows)
    write_csv(out / "calibration_convergence.csv", curves)
    _plot_convergence(out / "calibration.png", rows, curves)
    _render_errors(out, **pictures)
    return rows


def _plot_convergence(path, rows, curves):
    fig = Figure(figsize=(11, 4.2), dpi=120, layout="constrained")
    axes = fig.subplots(1, len(SHAPES))
    colors = dict(zip(NOISE_DEGREES, ("tab:blue", "tab:orange", "tab:red")))
    for ax, shape in zip(axes, SHAPES):
        for degrees in NOISE_DEGREES:
            pts = [c for c in curves if c["shape"] == shape and c["degrees"] == degrees]
            k = [c["step"] for c in pts]
            ax.semilogy(k, [c["rms_truth"] for c in pts], color=colors[degrees], label=f"{degrees:g} deg: to the truth")
            ax.semilogy(k, [c["fit_rms"] for c in pts], color=colors[degrees], ls="--", lw=1,
                        label=f"{degrees:g} deg: fit to the targets")
        exact = next(r["rms_exact"] for r in rows if r["shape"] == shape)
        ax.axhline(exact, color="k", lw=0.8, ls=":", label="exact normals, to the truth")
        ax.axvline(BAR_STEPS, color="0.6", lw=0.6)
        ax.set(title=f"{shape}: RMS distance per step", xlabel="optimiser step (one loss evaluation)",
               ylabel="RMS distance")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.savefig(path)


def _render_errors(out, before, after, distance, net):
    d0, d1 = distance(before.vertices), distance(after.vertices)
    clim = (0.0, float(d0.max()))
    curves = [net.points[c.indices] for c in net.curves]
    paths = []
    for name, s, d in (("before", before, d0), ("after", after, d1)):
        paths.append(viz.render(out / f"calibration_errors_{name}.png", s.vertices, s.faces, values=d,
                                clim=clim, cmap="magma", curves=curves, colorbar_label="distance to the sphere"))
    viz.panel_grid(out / "calibration_errors.png", paths,
                   ["noisy normals (15 deg)", "calibrated normals"], ncols=2)
    for p in paths:
        Path(p).unlink()


def bar_row(rows) -> dict:
    """The row the issue's bar is about: the sphere at 15 degrees."""
    return next(r for r in rows if (r["shape"], r["degrees"]) == ("sphere", 15.0))


if __name__ == "__main__":
    a = arguments(__doc__, lambda ap: ap.add_argument(
        "--steps", type=int, default=None, help="optimiser steps (default 100; quick 60)"))
    rows = run(a.quick, a.out, a.steps)
    print(f"{'shape':6} {'deg':>4} {'n_free':>6} {'exact':>9} {'before':>9} {'at 60':>9} {'after':>9} "
          f"{'gain':>6} {'fit0':>9} {'fit1':>9} {'ang0':>5} {'ang1':>5} {'steps':>5} {'s':>6}")
    for r in rows:
        print(f"{r['shape']:6} {r['degrees']:4.0f} {r['n_free']:6d} {r['rms_exact']:9.6f} {r['rms_before']:9.6f} "
              f"{r['rms_at_60']:9.6f} {r['rms_after']:9.6f} {r['improvement']:6.2f} {r['fit_before']:9.6f} "
              f"{r['fit_after']:9.6f} {r['angle_before']:5.1f} {r['angle_after']:5.1f} {r['steps']:5d} "
              f"{r['seconds']:6.1f}")
    gain = bar_row(rows)["improvement_at_60"]
    ok = gain >= BAR
    print(f"sphere at 15 degrees: the RMS distance to the truth falls {gain:.2f}x within {BAR_STEPS} "
          f"steps (bar: {BAR:g}x): {'PASS' if ok else 'FAIL'}")
    raise SystemExit(0 if ok else 1)
