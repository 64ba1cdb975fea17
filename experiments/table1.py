"""Table 1: distance from the analytic sphere and torus on the free vertices, ours against the
Laplacian baselines (paper Sections 4.2, 4.3), beside the paper's numbers.

    python experiments/table1.py [--quick] [--out DIR]

Writes DIR/table1.csv (default paper_figs/) with the columns shape, method, n_free,
n_constrained, min, max, mean, rms, and DIR/table1.md: our rows beside the paper's, the ratio of
each baseline's RMS to ours for both, and notes with the measurements behind them (the
baselines with the cotangent weights of ours, and variants of the biharmonic baseline that
approach the paper's numbers). Sizes are Table 1's (``--quick``: coarser spacing).
"""

from __future__ import annotations

import itertools
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from tqdm import tqdm

import curvejax
from curvejax import examples, metrics
from curvejax.baselines import MIN_FREE_NEIGHBOURS
from curvejax.operators import laplacian_and_areas
from curvejax.propagate import biharmonic_matrix
from curvejax.solvers import fixed_blocks

sys.path.insert(0, str(Path(__file__).resolve().parent))  # for _experiment, also under runpy
from _experiment import arguments, write_csv  # noqa: E402


@dataclass(frozen=True)
class Shape:
    make: Callable[[float], curvejax.CurveNetwork]
    distance: Callable[[np.ndarray], np.ndarray]
    spacing: float  # Table 1's size
    quick_spacing: float


SHAPES = {
    "sphere": Shape(lambda h: examples.sphere(spacing=h), metrics.sphere_distance,
                    examples.SPHERE_SPACING, 0.05),
    "torus": Shape(lambda h: examples.torus(spacing=h), metrics.torus_distance,
                   examples.TORUS_SPACING, 0.25),
}
#: Table 1's row order: "ours" is the default (with its refinement rounds), "paper" the paper's
#: one-shot surface (``refine=0``), the rest the baselines.
METHODS = ("ours", "paper", "method4", "biharmonic", "triharmonic")
#: The surface options of each row.
OPTIONS = {"paper": dict(refine=0)}
COLUMNS = ("shape", "method", "n_free", "n_constrained", "min", "max", "mean", "rms")
#: Table 1 of the paper (free / constrained vertices, distance on the free vertices).
PAPER = {
    ("sphere", "ours"): (19545, 738, 0.0004, 0.0502, 0.0319, 0.0343),
    ("sphere", "method4"): (19545, 738, 0.0001, 0.3262, 0.1412, 0.1635),
    ("sphere", "biharmonic"): (19545, 738, 0.0006, 0.2887, 0.1465, 0.1669),
    ("sphere", "triharmonic"): (19545, 738, 0.0003, 0.3994, 0.1641, 0.1918),
    ("torus", "ours"): (24321, 564, 0.0008, 0.3207, 0.1260, 0.1464),
    ("torus", "method4"): (24321, 564, 0.0021, 0.7917, 0.4095, 0.4587),
    ("torus", "biharmonic"): (24321, 564, 0.0028, 0.7967, 0.4122, 0.4624),
    ("torus", "triharmonic"): (24321, 564, 0.0016, 0.6068, 0.3255, 0.3626),
}
PAPER = {k: dict(zip(COLUMNS[2:], v)) for k, v in PAPER.items()}
PAPER.update({(shape, "paper"): PAPER[shape, "ours"] for shape in ("sphere", "torus")})  # its method


def spacing_of(shape: str, quick: bool, spacings: dict | None = None) -> float:
    if spacings and shape in spacings:
        return spacings[shape]
    return SHAPES[shape].quick_spacing if quick else SHAPES[shape].spacing


def surfaces(quick: bool = False, spacings: dict | None = None, desc: str = "table1", methods=METHODS):
    """Yield ``(shape, method, net, surface)`` for every shape and each of ``methods`` (Table 1's
    rows), with a progress bar; every method of a shape runs on the same network and spacing."""
    nets = {shape: SHAPES[shape].make(spacing_of(shape, quick, spacings)) for shape in SHAPES}
    for shape, method in tqdm(list(itertools.product(SHAPES, methods)), desc=desc):
        yield shape, method, nets[shape], curvejax.surface(nets[shape], **OPTIONS.get(method, dict(method=method)))


def row(shape: str, method: str, s: curvejax.Surface, V: np.ndarray | None = None) -> dict:
    """Table 1's columns for the surface ``s`` (or other vertices ``V`` on its mesh)."""
    c = len(s.constrained)
    V = s.vertices if V is None else V
    return dict(shape=shape, method=method, n_free=s.n_free, n_constrained=c,
                **metrics.summary(SHAPES[shape].distance(V[c:])))


def run(quick: bool = False, out: Path = Path("paper_figs"), spacings: dict | None = None,
        notes: bool = True) -> list[dict]:
    """Compute Table 1, write ``out/table1.csv`` and ``out/table1.md`` and return the rows.

    ``spacings`` overrides the spacing per shape; ``notes=False`` leaves out the measurements
    of the notes (each method on the other weights, variants of the biharmonic)."""
    t0 = time.perf_counter()
    rows, other_weights, variants = [], [], []
    for shape, method, net, s in surfaces(quick, spacings):
        rows.append(row(shape, method, s))
        if not notes:
            continue
        if method in ("ours", "paper"):  # ours on the planar weights, the paper's
            other_weights.append(row(shape, method, curvejax.surface(net, laplacian="planar")))
        else:  # a baseline on the weights of V*, ours'
            other_weights.append(row(shape, method, _on_weights_of_v_star(s, method)))
        if method == "biharmonic":
            variants += _biharmonic_variants(shape, net, s)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "table1.csv", [{k: r[k] for k in COLUMNS} for r in rows])
    seconds = time.perf_counter() - t0
    (out / "table1.md").write_text(markdown(rows, other_weights, variants, quick, spacings, seconds))
    return rows


def _on_weights_of_v_star(s: curvejax.Surface, method: str) -> curvejax.Surface:
    """``method`` on the mesh of ``s`` with its first Laplacian's weights from ``V*`` instead of
    the planar triangulations (the weights ours uses), same curve positions and normals."""
    c = len(s.constrained)
    return curvejax.surface_mesh(s.initial_vertices, s.faces, s.constrained, s.vertices[:c],
                                 s.normals[:c], method=method)


def _biharmonic_variants(shape: str, net, s: curvejax.Surface) -> list[dict]:
    """The biharmonic baseline solved in ways that may explain the paper's larger errors, on the
    same mesh with the planar weights (rows of Table 1's columns, ``method`` naming the variant).
    """
    tess = curvejax.discretize(net).tessellation
    assert np.array_equal(tess.F, s.faces)  # the same triangulation as the table's runs
    F, c, n = tess.F, tess.n_constrained, len(tess.V0)
    X_c = s.vertices[:c]
    L, M = laplacian_and_areas(tess.uv, F, n)

    def solve_spd(Q):
        Q_ff, Q_fc = fixed_blocks(Q, c)
        return np.vstack([X_c, spla.splu(Q_ff.tocsc()).solve(-(Q_fc @ X_c))])

    # each patch alone: the curves are the boundaries of independent biharmonic patches
    Q_patches = sum(biharmonic_matrix(*_patch_operators(tess, p), 2) for p in np.unique(tess.face_patch))
    # Delta v = 0 on the curves (equation (4) with b1 = 0): the energy of the free vertices only
    free_mass = np.concatenate([np.zeros(c), 1.0 / M[c:]])
    Q_flat = sp.csr_matrix(L @ sp.diags(free_mass) @ L)
    # the curve rows of Delta replaced by identity rows before squaring, a common shortcut
    D = sp.lil_matrix(sp.diags(1.0 / M) @ L)
    D[:c] = sp.eye(c, n)
    D = sp.csr_matrix(D)
    rhs = np.zeros((n, 3))
    rhs[:c] = X_c
    V_rows = spla.splu((D @ D).tocsc()).solve(rhs)
    return [row(shape, name, s, V) for name, V in (
        ("global (the table's)", s.vertices),
        ("patches solved separately", solve_spd(Q_patches)),
        ("Delta v = 0 on the curves", solve_spd(Q_flat)),
        ("identity curve rows, squared", V_rows))]


def _patch_operators(tess, p):
    """``(L_s, M)`` of patch ``p`` alone (its faces' planar corners), over all vertices; the
    vertices outside it get unit area so that ``M^-1`` exists (their rows are empty)."""
    faces = tess.face_patch == p
    L, M = laplacian_and_areas(tess.uv[faces], tess.F[faces], len(tess.V0))
    return L, np.where(M > 0, M, 1.0)


# -- the markdown ------------------------------------------------------------------------------


def _ratio(rows, shape, method, key="rms"):
    ours = next(r for r in rows if (r["shape"], r["method"]) == (shape, "ours"))
    this = next(r for r in rows if (r["shape"], r["method"]) == (shape, method))
    return this[key] / ours[key]


def _paper_ratio(shape, method):
    return PAPER[shape, method]["rms"] / PAPER[shape, "ours"]["rms"]


def markdown(rows, other_weights, variants, quick, spacings, seconds) -> str:
    """``table1.md``: the table beside the paper's, then the notes and their measurements."""
    sizes = ", ".join(f"{shape} spacing {spacing_of(shape, quick, spacings):g}" for shape in SHAPES)
    lines = [
        "# Table 1: distance from the analytic ground truth, on the free vertices",
        "",
        f"`python experiments/table1.py{' --quick' if quick else ''}` ({sizes}; {seconds:.0f} s "
        "with the notes). Sphere r = 1 (three great circles), torus R = 4, r = 2 (a 4x4 grid of "
        "meridians and parallels); every method on the same mesh and curve constraints.",
        "",
        "| shape | method | free / curve | min | max | mean | RMS | paper: free / curve | min | max "
        "| mean | RMS | RMS / ours | paper: RMS / ours |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        p = PAPER[r["shape"], r["method"]]
        lines.append(
            f"| {r['shape']} | {r['method']} | {r['n_free']} / {r['n_constrained']} | "
            + " | ".join(f"{r[k]:.5f}" for k in ("min", "max", "mean", "rms"))
            + f" | {p['n_free']} / {p['n_constrained']} | "
            + " | ".join(f"{p[k]:.4f}" for k in ("min", "max", "mean", "rms"))
            + f" | {_ratio(rows, r['shape'], r['method']):.1f}x | {_paper_ratio(r['shape'], r['method']):.1f}x |")
    lines += ["", f"Lowest RMS: {_best(rows)}.", "", *NOTES]
    if other_weights:
        lines += [
            "", "**Weights.** RMS of each method with the planar weights of the per-patch "
            "triangulations (the paper's; the table's baselines) and with the weights of `V*` "
            "(the table's ours; a baseline runs through `surface_mesh` on `V*`, so that its first "
            "Laplacian comes from `V*`):", "",
            "| shape | method | planar weights | weights of `V*` |", "|---|---|---|---|"]
        on_v_star = [r if r["method"] in ("ours", "paper") else o for r, o in zip(rows, other_weights)]
        planar = [o if r["method"] in ("ours", "paper") else r for r, o in zip(rows, other_weights)]
        lines += [f"| {a['shape']} | {a['method']} | {a['rms']:.5f} | {b['rms']:.5f} |"
                  for a, b in zip(planar, on_v_star)]
        sphere_ours = next(r for r in planar if (r["shape"], r["method"]) == ("sphere", "ours"))
        lines += ["", f"Lowest RMS with the planar weights: {_best(planar)}; with the weights of "
                  f"`V*`: {_best(on_v_star)}. With the planar weights, as in the paper, the "
                  f"paper's sphere RMS of ours is still {PAPER['sphere', 'ours']['rms'] / sphere_ours['rms']:.1f}x "
                  "ours: its solves lose accuracy elsewhere too (next note)."]
    if variants:
        lines += [
            "", "**Why our baselines are better than the paper's.** Our biharmonic is one "
            "global solve over the whole mesh with the curve positions fixed, so the surface "
            "stays smooth across the curves. Ways of solving it that let the patches flatten, "
            "measured on the same mesh with the planar weights (none is what the paper "
            "states):", "",
            "| shape | biharmonic variant | min | max | mean | RMS | paper's biharmonic RMS |",
            "|---|---|---|---|---|---|---|"]
        lines += [f"| {r['shape']} | {r['method']} | "
                  + " | ".join(f"{r[k]:.4f}" for k in ("min", "max", "mean", "rms"))
                  + f" | {PAPER[r['shape'], 'biharmonic']['rms']:.4f} |" for r in variants]
        closest = [min((r for r in variants if r["shape"] == shape),
                       key=lambda r: abs(r["rms"] - PAPER[shape, "biharmonic"]["rms"])) for shape in SHAPES]
        lines += ["", "Closest to the paper's biharmonic: " + "; ".join(
            f"{r['shape']}: {r['method']} (RMS {r['rms']:.4f}, max {r['max']:.4f}; paper "
            f"{PAPER[r['shape'], 'biharmonic']['rms']:.4f}, {PAPER[r['shape'], 'biharmonic']['max']:.4f})"
            for r in closest) + ". " + VARIANT_NOTE]
    return "\n".join(lines) + "\n"


def _best(rows) -> str:
    return ", ".join(f"{shape}: {min((r for r in rows if r['shape'] == shape), key=lambda r: r['rms'])['method']}"
                     for shape in SHAPES)


NOTES = [
    "Notes.",
    "",
    "- *Sizes.* The sphere has Table 1's sizes. The paper does not give its torus grid; ours "
    "(4x4, the `examples.torus()` default) has about the paper's number of free vertices but more "
    "curve vertices (the paper's 564 suggest a coarser grid, and coarser grids are much harder "
    "for every method: see the README's torus grid table).",
    "- *Rows.* \"ours\" is the default: the paper's surface, then the refinement rounds it takes "
    "(here one, with `N*` fitted by a polynomial on every patch, `algebraic.py`); \"paper\" is the "
    "paper's one-shot surface (`refine=0`), beside the paper's own figures for its method.",
    "- *Weights.* Ours takes its cotangent weights from the propagated `V*` (the default "
    "`laplacian=\"initial\"`); the three baselines take the planar weights of the per-patch "
    "triangulations, the paper's, with which the biharmonic baseline is `V*` itself. Both "
    "choices for every method are below.",
    "- *method4* is equation (4) with k = 2: the biharmonic energy minimised with the curve "
    "positions fixed and the Laplacian of each curve vertex prescribed as b1, as equality "
    "constraints of a KKT system (`baselines.method4`). **b1 is our reading**: b1 = `-h n*`, the "
    "mean curvature normal of formula (1) (halved, `hvec ~ -Delta v`) on `V*` with the propagated "
    "normals, with the signed scalar h of ours: the value energy (2) asks Delta v to take on the "
    f"curves. It is imposed at the curve vertices with at least {MIN_FREE_NEIGHBOURS} free "
    "neighbours (most of them; the best of 3, 4, 5 on both shapes): at the others b1 would pin "
    "the first ring, and the system turns singular or ill-posed (on the torus 12 node vertices "
    "have no free neighbour at all). Our KKT method4 is not differentiable in the normals "
    "(SciPy LU); the other baselines do not depend on them.",
]
VARIANT_NOTE = (
    "Squaring a Laplacian whose curve rows were replaced by identity rows (instead of "
    "eliminating the curve vertices from the squared operator) is a common shortcut; it treats "
    "the positions of the curve vertices as their Laplacians. On the torus no variant need match: "
    "the paper's grid is unknown and probably coarser than ours, which by itself raises every "
    "error. The ratios baseline / ours are the comparable figures.")


if __name__ == "__main__":
    a = arguments(__doc__)
    t = time.perf_counter()
    run(a.quick, a.out)
    print((a.out / "table1.md").read_text())
    print(f"wrote {a.out / 'table1.csv'} and {a.out / 'table1.md'} in {time.perf_counter() - t:.0f} s")
