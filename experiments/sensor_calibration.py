"""Calibration from sensors: drift and odometer scale fitted to a few target points.

    python experiments/sensor_calibration.py [--quick] [--out DIR]

The simulated Morphorider of ``fig2.py`` (cone sector and ellipsoid, its noise model at the
levels ``LEVELS``) measures the curves; ``TARGETS`` points of the true surface (random vertices
of its fine mesh) are measured too, say by a touch probe, in the same frame, and the start
point of the scan (the network's first point) is known. ``curvejax.calibrate_sensors`` fits
per curve a frame rotation rate (drift) and an arc-length factor (scale) so that the surface
passes through the targets. Errors against the truth, no alignment (the targets fix the frame):
the network's RMS point error and the surface's mean vertex distance to the true shape, before
and after, with the optimiser's steps and seconds (compilation included).

Writes DIR/sensor_calibration.csv (one row per shape, level and seed).
"""

from __future__ import annotations

import numpy as np

import curvejax
from curvejax import metrics
from curvejax.sensors import integrate, simulate
from _experiment import arguments, print_rows, write_csv
from fig2 import BASE, SHAPES

LEVELS = (1.0, 2.0, 4.0)
TARGETS = 20
STEPS = 60
SPACING, QUICK_SPACING = 0.1, 0.15


def errors(net, surface, X_true, V_true, F_true):
    e = np.linalg.norm(net.points - X_true, axis=1)
    d = metrics.point_mesh_distance(surface.vertices, V_true, F_true)
    return float(np.sqrt(np.mean(e**2))), float(d.mean())


def main():
    args = arguments(__doc__)
    levels, seeds, spacing = (((4.0,), (0,), QUICK_SPACING) if args.quick
                              else (LEVELS, (0, 1), SPACING))
    rows = []
    for name, make in SHAPES.items():
        sensors0, X_true, V_true, F_true = make()
        rng = np.random.default_rng(123)
        targets = V_true[rng.choice(len(V_true), TARGETS, replace=False)]
        for level in levels:
            for seed in seeds:
                measured = simulate(sensors0, BASE.scaled(level), seed)
                net = measured.network(integrate(measured, "arc", X_true[0]).positions)
                before = errors(net, curvejax.surface(net, spacing), X_true, V_true, F_true)
                r = curvejax.calibrate_sensors(measured, targets, spacing, steps=STEPS, rule="arc",
                                               origin=X_true[0])
                after = errors(r.network, r.surface, X_true, V_true, F_true)
                rows.append(dict(shape=name, level=level, seed=seed,
                                 angle_deg=float(np.degrees(BASE.angle) * level),
                                 drift_deg_per_length=float(np.degrees(BASE.drift) * level),
                                 scale_pct=100 * BASE.scale * level, targets=TARGETS,
                                 network_rms_before=before[0], network_rms_after=after[0],
                                 surface_mean_before=before[1], surface_mean_after=after[1],
                                 fit_rms_before=float(np.sqrt(r.loss0)), fit_rms_after=float(np.sqrt(r.loss)),
                                 steps=r.steps, seconds=r.seconds))
                print_rows(rows[-1:])
    write_csv(args.out / "sensor_calibration.csv", rows)
    print_rows(rows)


if __name__ == "__main__":
    main()
