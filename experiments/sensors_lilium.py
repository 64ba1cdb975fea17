"""The lilium both ways: from its curve network (``lilium.net``) and from its sensor data
(``lilium.rawnet``, tangents integrated), against each other and against ``lilium.off``.

    python experiments/sensors_lilium.py [--quick] [--out DIR]

Network: the points integrated from ``lilium.rawnet`` (``sensors.integrate``, each chord rule)
against ``lilium.net``'s (the same points in the same order) after a Kabsch alignment, and the
largest relative loop misclosure. Surfaces: ``curvejax.surface`` of each network with the
default options (``--quick``: spacing 0.1), each rigidly aligned to ``lilium.off`` (which is
in another frame) by point-to-mesh ICP of its vertices (``metrics.rigid_align``), then the
distance from its vertices to ``lilium.off`` (exact point-to-triangle): mean, RMS and largest, also over the
diagonal of ``lilium.off``'s bounding box.

Writes DIR/sensors_lilium.csv.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import curvejax
from curvejax import align, metrics
from curvejax.sensors import integrate, read_sensors
from _experiment import arguments, print_rows, write_csv

DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "lilium"


def main():
    args = arguments(__doc__)
    spacing = 0.1 if args.quick else None
    V, F = curvejax.read_mesh(DATA / "lilium.off")
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    net = curvejax.read_net(DATA / "lilium.net")
    sensors = read_sensors(DATA / "lilium.rawnet")
    rows = []
    for rule in ("auto", "forward", "arc"):
        r = integrate(sensors, rule)
        R, t = align.kabsch(r.positions, net.points)
        e = np.linalg.norm(align.apply(R, t, r.positions) - net.points, axis=1)
        rows.append(dict(what="network vs lilium.net", source=f"lilium.rawnet, rule {rule} ({r.rule})",
                         mean=float(e.mean()), rms=float(np.sqrt(np.mean(e**2))), max=float(e.max()),
                         mean_over_diag=float(e.mean() / diag),
                         misclosure=float(max(c.relative for c in r.closure))))
    means = {}
    raw = curvejax.read_network(DATA / "lilium.rawnet")
    for name, network in (("lilium.net", net), ("lilium.rawnet", raw)):
        s = curvejax.surface(network, spacing)
        _, _, d = metrics.rigid_align(s.vertices, V, F)
        means[name] = float(d.mean())
        rows.append(dict(what="surface vs lilium.off", source=name, mean=float(d.mean()),
                         rms=float(np.sqrt(np.mean(d**2))), max=float(d.max()),
                         mean_over_diag=float(d.mean() / diag), n_vertices=len(s.vertices)))
    rows[-1]["mean_over_net"] = means["lilium.rawnet"] / means["lilium.net"]
    write_csv(args.out / "sensors_lilium.csv", rows)
    print_rows(rows[:3])
    print_rows(rows[3:])


if __name__ == "__main__":
    main()
