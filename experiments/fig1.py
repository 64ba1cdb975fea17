"""Figure 1: the input normals control the shape (cylinder, barrel, bottleneck).

    python experiments/fig1.py [--quick] [--out DIR]

Two parallel circles of the cylinder of radius 1 (at z = -1 and z = +1) are the constraints,
surfaced on a tube mesh (``examples.tube``) with :func:`curvejax.surface_mesh`; the cycle
tracer cannot produce this annulus. Their normals are the cylinder's, rotated by an angle
``alpha`` in the plane of the axis: ``n = cos(alpha) e_r + sin(alpha) sign(z) e_z``, so that
``alpha > 0`` turns them outwards, away from the middle (a barrel), and ``alpha < 0`` inwards (a
bottleneck). Writes DIR/fig1.csv (the radius at mid-height for alpha from -30 to +30 degrees),
DIR/fig1.png (the three shapes) and DIR/fig1_profiles.png (the radius along the axis).
"""

from __future__ import annotations

import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure
from tqdm import tqdm

import curvejax
from curvejax import examples, viz
from _experiment import arguments, print_rows, scratch, write_csv

RADIUS, HEIGHT = 1.0, 2.0


def circle_normals(P: np.ndarray, degrees: float) -> np.ndarray:
    """``(k,3)``: the cylinder's normals at ``P (k,3)`` turned by ``degrees`` away from z = 0."""
    radial = P * [1.0, 1.0, 0.0]
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    a = np.deg2rad(degrees)
    return np.cos(a) * radial + np.sin(a) * np.sign(P[:, 2:3]) * np.array([0.0, 0.0, 1.0])


def surface_tube(degrees: float, segments: int) -> tuple[curvejax.Surface, np.ndarray]:
    """The surface for normals turned by ``degrees``, and each vertex's ring ``(n,)`` (0 at the
    bottom circle; the middle ring lies at mid-height)."""
    V, F, bottom, top = examples.tube(RADIUS, HEIGHT, segments)
    b = np.concatenate([bottom, top])
    s = curvejax.surface_mesh(V, F, b, V[b], circle_normals(V[b], degrees))
    return s, np.arange(len(V)) // segments


def radii(angles, segments: int) -> tuple[list[dict], dict]:
    """One row per angle: the radius at mid-height (the mean over its ring), the largest and
    smallest radius of any vertex, the mid-height radius of ``V*``; and the surfaces with their
    rings, by angle."""
    rows, surfaces = [], {}
    for deg in tqdm(angles, desc="fig1 angles"):
        s, ring = surface_tube(deg, segments)
        mid = ring == ring.max() // 2
        r = np.hypot(s.vertices[:, 0], s.vertices[:, 1])
        r_star = np.hypot(s.initial_vertices[mid, 0], s.initial_vertices[mid, 1])
        rows.append(dict(angle_deg=float(deg), mid_radius=float(r[mid].mean()),
                         max_radius=float(r.max()), min_radius=float(r.min()),
                         biharmonic_mid_radius=float(r_star.mean()), n_vertices=len(r)))
        surfaces[float(deg)] = (s, ring)
    return rows, surfaces


def render_shapes(surfaces: dict, out, extreme: float):
    """The bottleneck, cylinder and barrel side by side, the two circles in red."""
    images, titles = [], []
    with scratch() as tmp:
        for deg, name in ((-extreme, "bottleneck"), (0.0, "cylinder"), (extreme, "barrel")):
            s = surfaces[deg][0]
            circles = [np.concatenate([s.vertices[ring], s.vertices[ring[:1]]])
                       for ring in np.split(s.constrained, 2)]
            images.append(viz.render(tmp / f"{name}.png", s.vertices, s.faces, curves=circles,
                                     view=(12, -60), size=(4.0, 5.0)))
            titles.append(f"{name}: normals turned {deg:+.0f} deg")
        return viz.panel_grid(out / "fig1.png", images, titles, ncols=3)


def plot_profiles(rows, surfaces, out):
    """Radius against height for every angle, and the mid-height radius against the angle."""
    fig = Figure(figsize=(10, 4), layout="constrained")
    ax, bx = fig.subplots(1, 2)
    colors = colormaps["coolwarm"](np.linspace(0, 1, len(surfaces)))
    for c, (deg, (s, ring)) in zip(colors, sorted(surfaces.items())):
        r = np.hypot(s.vertices[:, 0], s.vertices[:, 1])
        count = np.bincount(ring)
        ax.plot(np.bincount(ring, r) / count, np.bincount(ring, s.vertices[:, 2]) / count, color=c,
                label=f"{deg:+.0f}")
    ax.axvline(RADIUS, color="gray", lw=0.5)
    ax.set_xlabel("radius")
    ax.set_ylabel("z")
    ax.set_title("mean radius of each ring (legend: rotation, degrees)")
    ax.legend(fontsize=7, ncols=2)
    a = [r["angle_deg"] for r in rows]
    bx.plot(a, [r["mid_radius"] for r in rows], "o-", label="ours")
    bx.plot(a, [r["biharmonic_mid_radius"] for r in rows], "s--", label="biharmonic V* (no normals)")
    bx.axhline(RADIUS, color="gray", lw=0.5)
    bx.set_xlabel("normal rotation (degrees; > 0 outwards)")
    bx.set_ylabel("radius at mid-height")
    bx.legend()
    fig.savefig(out / "fig1_profiles.png", dpi=120)


def main():
    args = arguments(__doc__)
    step, segments = (10, 32) if args.quick else (5, 128)
    angles = np.arange(-30, 31, step, dtype=float)
    rows, surfaces = radii(angles, segments)
    write_csv(args.out / "fig1.csv", rows)
    render_shapes(surfaces, args.out, float(angles.max()))
    plot_profiles(rows, surfaces, args.out)
    print_rows(rows)


if __name__ == "__main__":
    main()
