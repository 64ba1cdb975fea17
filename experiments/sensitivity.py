"""Which part of the surface does one input normal move? Sensitivities on the sphere and torus.

    python experiments/sensitivity.py [--quick] [--out DIR]

For Table 1's sphere and the 4x4 torus, ``curvejax.sensitivity`` gives, for three input
normals (at a node, at the sample next to it, and in the middle of a segment), the derivative
``J (n,3,3)`` of every output vertex with respect to a rotation of that normal; its per-vertex
magnitude ``|J_v|_F`` (metres per radian, independent of the frame) is rendered on the surface
on a log scale. Writes to DIR (default paper_figs/):

- sensitivity.png: the six magnitude maps (a red ring marks the input point);
- sensitivity.csv: per normal, the largest magnitude, the radius around the point holding 90%
  of the area-weighted squared magnitude (in curve spacings), and the share of it inside the
  patches that touch the point;
- sensitivity_checks.csv: the sensitivities and the gradient of a loss against central
  differences with both solvers, on coarser meshes (CG on a CPU is slow at full size); the
  sphere only under --quick.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

import curvejax
from curvejax import examples, viz
from curvejax.geometry import tangent_basis
from curvejax.jacobians import rotate

from _experiment import arguments, write_csv

SHAPES = {
    "sphere": lambda spacing=None: examples.sphere(spacing=spacing or examples.SPHERE_SPACING),
    "torus": lambda spacing=None: examples.torus(spacing=spacing or examples.TORUS_SPACING),
}
QUICK_SPACING = {"sphere": 0.05, "torus": 0.25}
#: Coarse spacings for the central-difference checks with both solvers.
CHECK_SPACING = {"sphere": 0.2, "torus": 0.6}
#: The log-scale colour range of the maps, in decades below each map's maximum.
DECADES = 3
#: Central-difference step (radians).
EPS = 1e-5


def chosen_normals(fn) -> dict[str, int]:
    """Input point indices: a node, the sample after it along segment 0, segment 0's middle."""
    seg = fn.discretization.resampling.segments[0]
    return {"node": int(seg.samples[0]), "next to the node": int(seg.samples[1]),
            "mid-segment": int(seg.samples[len(seg.samples) // 2])}


def influence(fn, s, J, k) -> dict:
    """Numbers that say where normal ``k`` acts: its largest magnitude, the radius (in
    spacings) around the point that holds 90% of ``sum_v A_v |J_v|^2``, and the share of that
    sum inside the patches touching the point."""
    disc = fn.discretization
    m2 = np.sum(J**2, axis=(1, 2))
    mass = np.asarray(fn.model.A_star) * m2
    point = disc.network.points[k]
    r = np.linalg.norm(s.vertices - point, axis=1)
    order = np.argsort(r)
    r90 = r[order][np.searchsorted(np.cumsum(mass[order]), 0.9 * mass.sum())]
    v = int(np.argmin(np.linalg.norm(disc.resampling.points - point, axis=1)))  # its curve vertex
    F, face_patch = disc.tessellation.F, disc.tessellation.face_patch
    patches = np.unique(face_patch[(F == v).any(1)])
    inside = np.zeros(len(s.vertices), bool)
    inside[F[np.isin(face_patch, patches)].ravel()] = True
    return dict(max_magnitude=float(np.sqrt(m2.max())), r90_spacings=float(r90 / disc.resampling.spacing),
                n_patches_touching=len(patches), share_in_touching_patches=float(mass[inside].sum() / mass.sum()))


def _ring(center, normal, radius, count=48):
    """A closed polyline ``(count+1,3)``: the circle of ``radius`` about ``center`` in the plane
    of ``normal``, lifted off the surface a little so that it shows."""
    e1, e2 = (e[0] for e in tangent_basis(normal))
    t = np.linspace(0, 2 * np.pi, count + 1)[:, None]
    return center + radius * (np.cos(t) * e1 + np.sin(t) * e2) + 0.2 * radius * normal


def _view(normal):
    """``(elev, azim)`` looking at the surface along ``-normal``, from 20 degrees higher."""
    return (20 + float(np.degrees(np.arcsin(np.clip(normal[2], -1, 1)))),
            float(np.degrees(np.arctan2(normal[1], normal[0]))))


def sensitivity_maps(quick: bool, out: Path) -> list[dict]:
    rows, panels, titles = [], [], []
    for shape, make in SHAPES.items():
        net = make(QUICK_SPACING[shape] if quick else None)
        fn, n0 = curvejax.normals_to_vertices(net)
        s = fn.surface(n0)
        chosen = chosen_normals(fn)
        J = curvejax.sensitivity(net, list(chosen.values()), fn=fn)
        for (kind, k), Jk in zip(tqdm(chosen.items(), desc=f"sensitivity {shape}"), J):
            rows.append(dict(shape=shape, normal=kind, point=k, **influence(fn, s, Jk, k)))
            magnitude = np.sqrt(np.sum(Jk**2, axis=(1, 2)))
            top = np.log10(magnitude.max())
            values = np.log10(np.maximum(magnitude, 10 ** (top - DECADES)))
            normal = net.normals[k]
            ring = _ring(net.points[k], normal, 4 * fn.discretization.resampling.spacing)
            path = out / f".sensitivity_{shape}_{k}.png"
            viz.render(path, s.vertices, s.faces, values=values, clim=(top - DECADES, top), cmap="viridis",
                       curves=[ring], view=_view(normal),
                       colorbar_label="log10 |dv/dω| (length per radian)")
            panels.append(path)
            titles.append(f"{shape}: normal {kind} (max {magnitude.max():.2g})")
    viz.panel_grid(out / "sensitivity.png", panels, titles, ncols=3)
    for p in panels:
        p.unlink()
    return rows


def central_difference_checks(shapes=tuple(SHAPES)) -> list[dict]:
    """Relative differences between the JAX derivatives and central differences, both solvers."""
    rows = []
    for shape in shapes:
        make = SHAPES[shape]
        net = make(CHECK_SPACING[shape])
        rng = np.random.default_rng(0)
        for solver in ("direct", "cg"):
            fn, n0 = curvejax.normals_to_vertices(net, solver=solver)
            chosen = chosen_normals(fn)
            J = curvejax.sensitivity(net, list(chosen.values()), fn=fn)
            for (kind, k), Jk in zip(chosen.items(), J):
                turned = lambda w: fn(n0.at[k].set(rotate(n0[k], w)))  # noqa: E731
                fd = np.stack([(turned(EPS * e) - turned(-EPS * e)) / (2 * EPS) for e in np.eye(3)], -1)
                rows.append(dict(shape=shape, solver=solver, check=f"sensitivity, {kind}", n=len(Jk),
                                 relative_error=float(np.linalg.norm(Jk - fd) / np.linalg.norm(Jk))))
            # the gradient of a loss of all vertices with respect to all normals, along a direction
            w = jnp.asarray(rng.standard_normal((len(fn.model.V_star), 3)))
            d = jnp.asarray(rng.standard_normal(n0.shape))
            value_and_grad = jax.jit(jax.value_and_grad(lambda n: jnp.sum(w * fn(n))))
            g = float(jnp.sum(value_and_grad(n0)[1] * d))
            fd = float(value_and_grad(n0 + EPS * d)[0] - value_and_grad(n0 - EPS * d)[0]) / (2 * EPS)
            rows.append(dict(shape=shape, solver=solver, check="gradient of sum(w * vertices)",
                             n=len(fn.model.V_star), relative_error=abs(g - fd) / abs(g)))
    return rows


def run(quick: bool = False, out: Path = Path("paper_figs")):
    out.mkdir(parents=True, exist_ok=True)
    maps = sensitivity_maps(quick, out)
    write_csv(out / "sensitivity.csv", maps)
    checks = central_difference_checks(("sphere",) if quick else tuple(SHAPES))
    write_csv(out / "sensitivity_checks.csv", checks)
    return maps, checks


if __name__ == "__main__":
    a = arguments(__doc__)
    maps, checks = run(a.quick, a.out)
    for r in maps:
        print(f"{r['shape']:6} {r['normal']:16} point {r['point']:4d}: max |J| {r['max_magnitude']:.3g}, "
              f"90% within {r['r90_spacings']:.1f} spacings, {100 * r['share_in_touching_patches']:.1f}% "
              f"in the {r['n_patches_touching']} patches touching it")
    for r in checks:
        print(f"{r['shape']:6} {r['solver']:6} {r['check']:34} n={r['n']:5d} relative error {r['relative_error']:.2e}")
