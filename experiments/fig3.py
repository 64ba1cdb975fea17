"""Figure 3: mean curvature on an irregular mesh, by the cotan formula and by formula (1).

    python experiments/fig3.py [--quick] [--out DIR]

The mesh is ``examples.irregular_ellipsoid`` (semi-axes 1, 0.75, 0.5; random, non-uniform
vertices exactly on the ellipsoid, their Delaunay triangulation: slivers and tiny triangles
next to large ones), standing in for the paper's irregular horse, because its mean curvature
is known in closed form. Three estimates of the mean curvature vector, all normalised to
``~ 2 H n`` (see ``curvature.py``), are compared with the analytic ``2H``:

- ``cotan``: ``-Delta v`` with the mesh's own cotangent Laplacian (positions only, [42]);
- ``formula1_face_avg``: formula (1) with vertex normals the average of the unit normals of the
  faces around each vertex (the paper's middle image);
- ``formula1_smoothed``: formula (1) with those normals smoothed: one implicit heat step
  ``(M - t L_s) N = M N_0`` with ``t`` the mean edge length squared, then normalised (the
  paper's right image; the CSV also lists other ``t``);
- and, for reference, formula (1) with the area-weighted vertex normals and with the exact normals.

The scalar compared is ``|hvec|`` (the paper's ``h``; the ellipsoid is convex, so ``2H > 0``).
Writes DIR/fig3.csv (RMS, area-weighted RMS, median and largest error, and RMS relative error
of each estimate) and DIR/fig3.png (the analytic map and the three estimates, one colour scale).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import factorized
from tqdm import tqdm

from curvejax import examples, viz
from curvejax.curvature import cotan_mean_curvature_vectors, mean_curvature_vectors
from curvejax.operators import laplacian_and_areas, voronoi_areas
from _experiment import arguments, print_rows, scratch, write_csv

AXES = (1.0, 0.75, 0.5)
#: smoothing times of the sweep, in units of the mean edge length squared (1 is the figure's).
SMOOTHING = (0.25, 0.5, 1.0, 2.0, 4.0)


def unit(X: np.ndarray) -> np.ndarray:
    return X / np.linalg.norm(X, axis=1, keepdims=True)


def face_averaged_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """``(n,3)``: the normalised mean of the unit normals of the faces around each vertex."""
    fn = unit(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]))
    incidence = sp.csr_matrix((np.ones(F.size), (F.ravel(), np.repeat(np.arange(len(F)), 3))),
                              shape=(len(V), len(F)))
    return unit(incidence @ fn)


def smoothed_normals(V: np.ndarray, F: np.ndarray, N: np.ndarray, t: float) -> np.ndarray:
    """``(n,3)``: ``N`` after one implicit heat step of time ``t`` (``(M - t L_s) X = M N``),
    normalised; backward Euler, so stable for any ``t``."""
    C = jnp.asarray(V[F])
    L, M = laplacian_and_areas(C, F, len(V))
    M = sp.diags(M)
    return unit(factorized(sp.csc_matrix(M - t * L))(M @ N))


def mean_edge_length(V: np.ndarray, F: np.ndarray) -> float:
    E = np.unique(np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), 1), axis=0)
    return float(np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1).mean())


def estimates(V: np.ndarray, F: np.ndarray, smoothing=SMOOTHING) -> dict[str, np.ndarray]:
    """Every mean curvature vector estimate ``(n,3)`` of the experiment, by name."""
    n = len(V)
    A = voronoi_areas(jnp.asarray(V[F]), jnp.asarray(F), n)
    formula1 = lambda N: np.asarray(mean_curvature_vectors(  # noqa: E731
        jnp.asarray(V), jnp.asarray(N), jnp.asarray(F), A, n))
    N0 = face_averaged_normals(V, F)
    h2 = mean_edge_length(V, F) ** 2
    out = {"cotan": np.asarray(cotan_mean_curvature_vectors(V, F)), "formula1_face_avg": formula1(N0)}
    for t in tqdm(smoothing, desc="fig3 smoothing"):
        out["formula1_smoothed" + ("" if t == 1.0 else f"_t{t:g}")] = formula1(smoothed_normals(V, F, N0, t * h2))
    out["formula1_area_weighted"] = formula1(viz.vertex_normals(V, F))
    out["formula1_exact_normals"] = formula1(examples.ellipsoid_normals(V, AXES))
    return out


def errors(hvec: np.ndarray, truth: np.ndarray, A: np.ndarray) -> dict:
    """Errors of ``|hvec| (n,)`` against ``truth = 2H (n,)``; ``A (n,)`` vertex areas."""
    e = np.linalg.norm(hvec, axis=1) - truth
    return dict(rms=float(np.sqrt(np.mean(e**2))), area_rms=float(np.sqrt(np.sum(A * e**2) / A.sum())),
                median_abs=float(np.median(np.abs(e))), max_abs=float(np.abs(e).max()),
                rel_rms=float(np.sqrt(np.mean((e / truth) ** 2))))


def run(n_vertices: int, seed: int = 0):
    """``(rows, V, F, truth, estimates)`` for the irregular ellipsoid with ``n_vertices``."""
    V, F = examples.irregular_ellipsoid(AXES, n_vertices, seed=seed)
    truth = 2 * examples.ellipsoid_mean_curvature(V, AXES)
    A = np.asarray(voronoi_areas(jnp.asarray(V[F]), jnp.asarray(F), len(V)))
    est = estimates(V, F)
    rows = [dict(estimate=name, n_vertices=len(V), **errors(h, truth, A)) for name, h in est.items()]
    return rows, V, F, truth, est


def render_maps(V, F, truth, est, out):
    clim = (truth.min(), truth.max())
    panels = [("analytic 2H", truth), ("cotan formula", est["cotan"]),
              ("formula (1), face-averaged normals", est["formula1_face_avg"]),
              ("formula (1), smoothed normals", est["formula1_smoothed"])]
    images = []
    with scratch() as tmp:
        for i, (title, h) in enumerate(panels):
            values = h if h.ndim == 1 else np.linalg.norm(h, axis=1)
            images.append(viz.render(tmp / f"{i}.png", V, F, values=values, clim=clim, cmap="jet",
                                     colorbar_label="2H", view=(20, -35), size=(6.0, 3.6)))
        return viz.panel_grid(out / "fig3.png", images, [t for t, _ in panels], ncols=2)


def main():
    args = arguments(__doc__)
    rows, V, F, truth, est = run(1500 if args.quick else 4000)
    write_csv(args.out / "fig3.csv", rows)
    render_maps(V, F, truth, est, args.out)
    print_rows(rows)


if __name__ == "__main__":
    main()
