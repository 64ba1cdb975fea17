"""Figure 2, simulated: a cone and an ellipsoid scanned along curves by a Morphorider.

    python experiments/fig2.py [--quick] [--out DIR]

The paper's Figure 2 scans curves with normals on a cone with the Morphorider, a mouse-like
device whose microsensors measure, along the curve it rolls on, the arc length (odometer) and
its orientation: the unit tangent and the surface normal. Here the device is simulated.

**Shapes and curves.** A sector of 240 degrees of a truncated cone (half angle 30 degrees, apex
at the origin, slant distance 1 to 2 from it): 5 rulings every 60 degrees (straight lines,
geodesics of the cone) and 3 parallels (circle arcs, not geodesics); the lowest and highest
parallels and the two outer rulings bound the open surface (tagged boundary curves), 8
quadrilateral patches. A doubly curved shape: the ellipsoid with semi-axes 1.5, 1, 0.75 and
its three principal ellipses (geodesics), 8 triangular patches. The sensors sample each curve
every ``SAMPLE`` of arc length (and at its nodes).

**Noise model** (``sensors.SensorNoise``, one scalar ``level`` times the base values): white
orientation noise of ``0.5 level`` degrees RMS per sample, gyroscope drift of ``0.5 level``
degrees per unit arc length RMS (a random rate vector per curve, integrated from the curve's
start), and an odometer scale error of ``0.5 level`` percent RMS per curve. Tangent and normal
turn together. Levels 0 to 4, three seeds each.

**Reconstruction.** ``sensors.integrate`` (the whole network at once, rule ``"arc"``, which is
exact on the noise-free cone's lines and circles), the network's normals from the sensors', then
``curvejax.surface`` with hard constraints and with soft constraints (Section 4.5;
``soft_weight`` in ``WEIGHTS``). Errors against the truth after a Kabsch alignment of the
network's points to their true positions (sample correspondence; the same motion is applied to
the surface): the network's RMS point error, the surface's mean and RMS vertex distance to a
fine mesh of the true shape (exact point-to-triangle), both also over the bounding-box
diagonal, and the mean relative loop misclosure.

Writes DIR/fig2.csv (one row per shape, level, seed and constraint), DIR/fig2_summary.csv
(means over the seeds), DIR/fig2.png (errors against the noise level) and DIR/fig2_surfaces.png
(the reconstructed surfaces at the highest level, with their curves).
"""

from __future__ import annotations

import time

import numpy as np
from matplotlib.figure import Figure

import curvejax
from curvejax import align, metrics, viz
from curvejax.sensors import SensorCurve, SensorNoise, Sensors, integrate, simulate
from _experiment import arguments, print_rows, scratch, write_csv

#: the base noise: 0.5 degrees white, 0.5 degrees per unit length drift, 0.5% arc-length scale
BASE = SensorNoise(np.radians(0.5), np.radians(0.5), 0.005)
LEVELS = (0.0, 0.5, 1.0, 2.0, 4.0)
QUICK_LEVELS = (0.0, 1.0, 4.0)
#: soft weights (Section 4.5; the values of Figure 7's sweep where soft differs from hard)
WEIGHTS = (100.0, 1000.0, 10000.0)
SEEDS = (0, 1, 2)
#: arc length between sensor samples; surfaces at SPACING (quick: coarser)
SAMPLE = 0.02
SPACING, QUICK_SPACING = 0.05, 0.1
CONE_ANGLE = np.radians(30.0)


def _param_curve(f, t_nodes, node_ids, step, closed=False, boundary=False, fine=20001):
    """Exact sensor data of the curve ``f(t) -> (p (k,3), dp/dt (k,3), n (k,3))`` over
    ``[t_nodes[0], t_nodes[-1]]``: samples about ``step`` apart in arc length, the nodes among
    them; returns ``(SensorCurve, true positions (m,3))``."""
    tf = np.linspace(t_nodes[0], t_nodes[-1], fine)
    speed = np.linalg.norm(f(tf)[1], axis=1)
    sf = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(tf))])
    s_nodes = np.interp(t_nodes, tf, sf)
    s = [s_nodes[:1]]
    for a, b in zip(s_nodes[:-1], s_nodes[1:]):
        n = max(1, int(round((b - a) / step)))
        s.append(np.linspace(a, b, n + 1)[1:])
    s = np.concatenate(s)
    t = np.interp(s, sf, tf)
    t[np.searchsorted(s, s_nodes)] = t_nodes  # the nodes exactly
    p, dp, nrm = f(t)
    tangents = dp / np.linalg.norm(dp, axis=1, keepdims=True)
    at = np.searchsorted(s, s_nodes)
    return SensorCurve(s, tangents, nrm, at, np.asarray(node_ids), boundary, closed), p


def _assemble(parts):
    sensors = Sensors(tuple(c for c, _ in parts))
    X = np.zeros((sensors.n_points, 3))
    X[sensors.point] = np.concatenate([p for _, p in parts])
    return sensors, X


def cone(step=SAMPLE, rulings=5, sector=np.radians(240.0), heights=(1.0, 1.5, 2.0)):
    """The cone sector's exact sensor data and its true mesh: ``(Sensors, X (P,3), V, F)``.
    Node ids: parallel ``j``, ruling ``k`` -> ``j * rulings + k``. The lowest and highest
    parallels and the first and last rulings bound the open surface (a disc: the pipeline's
    boundary cycles need one boundary loop)."""
    sa, ca = np.sin(CONE_ANGLE), np.cos(CONE_ANGLE)

    def point(u, phi):
        return np.stack([u * sa * np.cos(phi), u * sa * np.sin(phi), u * ca + 0 * phi], -1)

    def normal(phi):
        return np.stack([ca * np.cos(phi), ca * np.sin(phi), -sa + 0 * phi], -1)

    phis = np.linspace(0.0, sector, rulings)
    parts = []
    for j, u in enumerate(heights):
        def f(t, u=u):
            return point(u, t), np.stack([-u * sa * np.sin(t), u * sa * np.cos(t), 0 * t], -1), normal(t)

        parts.append(_param_curve(f, phis, [j * rulings + k for k in range(rulings)], step,
                                  boundary=j in (0, len(heights) - 1)))
    for k, phi in enumerate(phis):
        d = point(1.0, phi)

        def f(t, d=d, phi=phi):
            return t[:, None] * d, np.repeat(d[None], len(t), 0), np.repeat(normal(phi)[None], len(t), 0)

        parts.append(_param_curve(f, np.asarray(heights), [j * rulings + k for j in range(len(heights))],
                                  step, boundary=k in (0, rulings - 1)))
    sensors, X = _assemble(parts)
    u, phi = np.meshgrid(np.linspace(heights[0], heights[-1], 201), np.linspace(0, sector, 601),
                         indexing="ij")
    return (sensors, X, *_grid_mesh(point(u, phi), periodic=False))


def ellipsoid(step=SAMPLE, axes=(1.5, 1.0, 0.75)):
    """The ellipsoid's three principal ellipses as exact sensor data, and its true mesh."""
    a = np.asarray(axes, float)
    E = np.eye(3)
    parts = []
    for i, j in ((0, 1), (1, 2), (2, 0)):
        def f(t, i=i, j=j):
            p = np.outer(a[i] * np.cos(t), E[i]) + np.outer(a[j] * np.sin(t), E[j])
            dp = np.outer(-a[i] * np.sin(t), E[i]) + np.outer(a[j] * np.cos(t), E[j])
            n = p / a**2
            return p, dp, n / np.linalg.norm(n, axis=1, keepdims=True)
        parts.append(_param_curve(f, np.arange(5) * np.pi / 2, [2 * i, 2 * j, 2 * i + 1, 2 * j + 1, 2 * i],
                                  step, closed=True))
    sensors, X = _assemble(parts)
    th, ph = np.meshgrid(np.linspace(0, np.pi, 601), np.linspace(0, 2 * np.pi, 1201), indexing="ij")
    G = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1) * a
    return (sensors, X, *_grid_mesh(G, periodic=True))


def _grid_mesh(G, periodic):
    """A triangle mesh ``(V, F)`` of the grid of points ``G (a,b,3)`` (the second index wraps
    when ``periodic``; its last column then repeats the first and is dropped)."""
    if periodic:
        G = G[:, :-1]
    a, b = G.shape[:2]
    idx = np.arange(a * b).reshape(a, b)
    nxt = np.roll(idx, -1, 1) if periodic else idx[:, 1:]
    cur = idx if periodic else idx[:, :-1]
    q = np.stack([cur[:-1], nxt[:-1], nxt[1:], cur[1:]], -1).reshape(-1, 4)
    F = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    return G.reshape(-1, 3), F


SHAPES = {"cone": cone, "ellipsoid": ellipsoid}


def run(name, levels, seeds, spacing):
    sensors0, X_true, V_true, F_true = SHAPES[name]()
    diag = float(np.linalg.norm(X_true.max(0) - X_true.min(0)))
    rows, shown = [], {}
    for level in levels:
        for seed in seeds if level > 0 else seeds[:1]:
            measured = simulate(sensors0, BASE.scaled(level), seed)
            t = time.perf_counter()
            r = integrate(measured, "arc")
            net = measured.network(r.positions)
            seconds = time.perf_counter() - t
            R, tr = align.kabsch(net.points, X_true)
            e = np.linalg.norm(align.apply(R, tr, net.points) - X_true, axis=1)
            for w in (None, *WEIGHTS):
                s = curvejax.surface(net, spacing=spacing, soft_weight=w)
                d = metrics.point_mesh_distance(align.apply(R, tr, s.vertices), V_true, F_true)
                rows.append(dict(
                    shape=name, level=level, seed=seed,
                    constraints="hard" if w is None else f"soft {w:g}",
                    angle_deg=float(np.degrees(BASE.angle) * level),
                    drift_deg_per_length=float(np.degrees(BASE.drift) * level),
                    scale_pct=100 * BASE.scale * level,
                    misclosure=float(np.mean([c.relative for c in r.closure])),
                    network_rms=float(np.sqrt(np.mean(e**2))), network_max=float(e.max()),
                    surface_mean=float(d.mean()), surface_rms=float(np.sqrt(np.mean(d**2))),
                    surface_max=float(d.max()), surface_mean_over_diag=float(d.mean() / diag),
                    network_rms_over_diag=float(np.sqrt(np.mean(e**2)) / diag),
                    integrate_seconds=seconds, n_vertices=len(s.vertices)))
                if seed == seeds[0] and level == levels[-1]:
                    shown[rows[-1]["constraints"]] = (align.apply(R, tr, s.vertices), s.faces,
                                                      [align.apply(R, tr, net.points[c.indices])
                                                       for c in net.curves], d)
    return rows, shown


def summary(rows):
    out = []
    keys = dict.fromkeys((r["shape"], r["level"], r["constraints"]) for r in rows)
    for shape, level, cons in keys:
        sel = [r for r in rows if (r["shape"], r["level"], r["constraints"]) == (shape, level, cons)]
        mean = lambda k: float(np.mean([r[k] for r in sel]))  # noqa: E731
        out.append(dict(shape=shape, level=level, constraints=cons, seeds=len(sel),
                        angle_deg=sel[0]["angle_deg"], drift_deg_per_length=sel[0]["drift_deg_per_length"],
                        scale_pct=sel[0]["scale_pct"], misclosure=mean("misclosure"),
                        network_rms=mean("network_rms"), surface_mean=mean("surface_mean"),
                        surface_rms=mean("surface_rms"),
                        surface_mean_over_diag=mean("surface_mean_over_diag")))
    return out


def plot(table, out):
    shapes = list(dict.fromkeys(r["shape"] for r in table))
    fig = Figure(figsize=(5 * len(shapes), 4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(shapes)))
    for ax, shape in zip(axes, shapes):
        mine = [r for r in table if r["shape"] == shape and r["level"] > 0]
        net = [r for r in mine if r["constraints"] == "hard"]
        ax.loglog([r["level"] for r in net], [r["network_rms"] for r in net], "k:o", label="network RMS")
        for i, cons in enumerate(dict.fromkeys(r["constraints"] for r in mine)):
            sel = [r for r in mine if r["constraints"] == cons]
            ax.loglog([r["level"] for r in sel], [r["surface_mean"] for r in sel], "o-", color=f"C{i}",
                      label=f"surface mean, {cons}")
        clean = [r for r in table if r["shape"] == shape and r["level"] == 0 and r["constraints"] == "hard"]
        if clean:
            ax.axhline(clean[0]["surface_mean"], color="C0", ls="--", lw=0.8, label="surface mean, no noise")
        ax.set_xlabel("noise level (x 0.5 deg, 0.5 deg / length, 0.5 %)")
        ax.set_ylabel("distance to the truth")
        ax.set_title(f"{shape}: simulated Morphorider")
        ax.legend(fontsize=7)
    fig.savefig(out / "fig2.png", dpi=130)


def render(shown, out, level):
    images, titles = [], []
    with scratch() as tmp:
        for name, surfaces in shown.items():
            for cons, (V, F, curves, d) in surfaces.items():
                tag = cons.replace(" ", "_")
                images.append(viz.render(tmp / f"{name}_{tag}.png", V, F, values=d, curves=curves,
                                         colorbar_label="distance to the truth", view=(25, -60)))
                titles.append(f"{name}, level {level:g}: {cons}, mean {d.mean():.3g}")
        viz.panel_grid(out / "fig2_surfaces.png", images, titles, ncols=len(WEIGHTS) + 1)


def main():
    args = arguments(__doc__)
    levels, seeds, spacing = ((QUICK_LEVELS, SEEDS[:1], QUICK_SPACING) if args.quick
                              else (LEVELS, SEEDS, SPACING))
    rows, shown = [], {}
    for name in SHAPES:
        r, shown[name] = run(name, levels, seeds, spacing)
        rows += r
    write_csv(args.out / "fig2.csv", rows)
    table = summary(rows)
    write_csv(args.out / "fig2_summary.csv", table)
    plot(table, args.out)
    render(shown, args.out, levels[-1])
    print_rows(table)


if __name__ == "__main__":
    main()
