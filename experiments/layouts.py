"""What the patches' planar layout costs: the same networks laid flat three ways.

    python experiments/layouts.py [--quick] [--out DIR]

The paper lays each patch flat by projecting it on its mean plane (Section 3.3), and takes the
planar Laplacian of ``V*`` from that layout; curvejax develops the boundary only where the
projection folds (``tessellate._developed``). Projection shrinks a curved patch towards its
rim, so the layout is a distorted picture of the surface, and ``V*`` and everything computed on
it inherit that. This script measures by how much, with ``model.discretize``'s ``layout``
hook (:func:`curvejax.tessellate.tessellate`'s), at the default spacing:

- ``projected``: curvejax's rule (what every other table uses);
- ``developed``: every patch developed by its boundary's turning, the Gauss-Bonnet deficit
  spread by arc length (``tessellate._developed``), the rule kept where that folds;
- ``conformal``: each patch laid flat by a least-squares conformal map (``igl.lscm``) of its part
  of the paper's one-shot surface on the projected layout, scaled to that part's area: the
  layout the surface itself suggests, and a second tessellation solved from scratch.

Writes DIR/layouts.csv and DIR/layouts.md: for each network and layout, the vertices, and the
RMS and max distance to the truth in % of its bounding-box diagonal of the paper's surface
(``refine=0``) and of the default (``refine=None``), with the rounds it took. ``--quick``: the
sphere, torus and spot only.
"""

from __future__ import annotations

import igl
import numpy as np
from tqdm import tqdm

from curvejax import tessellate as tess_module
from curvejax.model import Discretization, Problem, discretize, solve_problem
from curvejax.options import Options
from _experiment import ANALYTIC, arguments, with_truth, write_csv

def conformal(disc: Discretization, V: np.ndarray):
    """The ``layout`` hook laying patch ``i`` of ``disc`` flat as the LSCM of its faces on the
    surface ``V (n,3)`` (two boundary vertices pinned, scaled to the part's area)."""
    tess = disc.tessellation

    def lay(i, X, N):
        loop = disc.cycles.loops[i]
        ids, local = np.unique(tess.F[tess.face_patch == i], return_inverse=True)
        F, P = local.reshape(-1, 3), V[ids]
        rim = np.searchsorted(ids, loop)
        far = rim[np.argmax(np.linalg.norm(P[rim] - P[rim[0]], axis=1))]
        pins = np.array([[0.0, 0.0], [np.linalg.norm(P[far] - P[rim[0]]), 0.0]])
        uv = igl.lscm(P, F, np.array([rim[0], far]), pins)[0][rim]
        if tess_module._signed_area(uv) < 0:  # LSCM's orientation is its own
            uv[:, 1] *= -1
        area = 0.5 * igl.doublearea(P, F).sum()
        return (uv - uv.mean(0)) * np.sqrt(area / abs(tess_module._signed_area(uv)))

    return lay


def developed(i, X, N):
    return tess_module._developed(X, N)


def rows_of(name, net, distance) -> list[dict]:
    rows = []
    projected = discretize(net)
    paper = solve_problem(Problem.of(projected), net.normals, Options(refine=0)).vertices
    hooks = {"projected": None, "developed": developed, "conformal": conformal(projected, paper)}
    for layout, hook in hooks.items():
        disc = projected if hook is None else discretize(net, layout=hook)
        row = dict(network=name, layout=layout, n_vertices=len(disc.tessellation.V0))
        for key, refine in (("paper", 0), ("default", None)):
            s = solve_problem(Problem.of(disc), net.normals, Options(refine=refine))
            d = distance(s.vertices)
            row.update({f"{key}_rms": float(np.sqrt(np.mean(d**2))), f"{key}_max": float(d.max())})
        row["rounds"] = s.rounds[0]  # every network here is one component
        rows.append(row)
    return rows


def markdown(rows) -> str:
    out = ["| network | layout | vertices | paper RMS % | max % | default RMS % | max % | rounds |",
           "|---|---|---|---|---|---|---|---|"]
    out += [f"| {r['network']} | {r['layout']} | {r['n_vertices']} | {r['paper_rms']:.4f} | "
            f"{r['paper_max']:.3f} | {r['default_rms']:.4f} | {r['default_max']:.3f} | {r['rounds']} |"
            for r in rows]
    return "\n".join(out) + "\n"


def run(quick: bool, out):
    from curvejax import examples

    names = ("sphere", "torus", "spot") if quick else ANALYTIC + ("tilted-ellipsoid",) + examples.REAL_SHAPES
    found = with_truth(names)
    rows = [r for name, (net, d) in tqdm(found.items(), desc="layouts") for r in rows_of(name, net, d)]
    write_csv(out / "layouts.csv", rows)
    (out / "layouts.md").write_text(markdown(rows))
    return rows


if __name__ == "__main__":
    args = arguments(__doc__)
    run(args.quick, args.out)
    print((args.out / "layouts.md").read_text())
