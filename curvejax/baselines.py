"""Laplacian baselines (paper Sections 4.2, 4.3) and libigl-style k-harmonic interpolation.

The baselines of Table 1 and Figure 5 run on the same mesh and curve constraints as "ours",
with the cotangent weights of the per-patch planar triangulations (the paper's, and those of
``V*``). With ``L_s (n,n)`` the cotangent matrix, ``M (n,)`` the vertex areas and the ``c``
curve vertices first, at positions ``X_c``:

- ``"biharmonic"``: ``Delta^2 V = 0`` on the free vertices, curve positions fixed:
  ``Q = L_s M^-1 L_s``; with the planar weights this is ``V*`` itself.
- ``"triharmonic"``: ``Delta^3 V = 0``, curve positions fixed: ``Q = -L_s M^-1 L_s M^-1 L_s``.
- ``"method4"``: equation (4) with ``k = 2`` (:func:`method4`): ``Delta^2 S = 0`` inside,
  ``S = b0`` and ``Delta S = b1`` on the curves, ``b1`` cast as equality constraints.

The first two are SPD systems of the same shape as the final solve of ours
(``Q_ff V_f = -Q_fc X_c``, :func:`baseline_matrices`), so the pipeline eliminates, factorises
and solves them with the same differentiable solvers. ``method4`` is an indefinite KKT system,
factorised with SciPy's sparse LU on the host: it is not part of the differentiable map.

A peer of another kind, :func:`poisson`: screened Poisson reconstruction (Kazhdan and Hoppe,
ACM ToG 2013) of the network's oriented samples, the surface a user would get from the same
input (points and normals) with a standard tool. It does not interpolate the curves and makes
its own mesh; it runs through pymeshlab, an optional extra (``pip install 'curvejax[poisson]'``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .errors import OptionError, SolveError
from .operators import LaplacianPattern, laplacian_and_areas
from .options import BASELINES, check_choice
from .propagate import biharmonic_matrix
from .solvers import CG, Direct, fixed_blocks, known_first, min_quad_with_fixed, solver_of

#: Screened Poisson's octree depth and point (screening) weight, chosen by the sweep of
#: ``experiments/realshapes.py`` (``paper_figs/realshapes_poisson_sweep.csv``; README).
POISSON_DEPTH = 9
POISSON_POINT_WEIGHT = 4.0
#: ``Delta v = b1`` is imposed at a curve vertex only when at least this many of its neighbours
#: are free (see :func:`method4`).
MIN_FREE_NEIGHBOURS = 4


def baseline_matrices(method: str, L: sp.spmatrix, M: np.ndarray, biharmonic: sp.spmatrix | None = None
                      ) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """``(Q (n,n), G (n,n))`` of a positions-only baseline in the form of the final solve
    (``energy.py``): ``Q_ff V_f = -Q_fc X_c - (G H)_f`` with ``G = 0``. ``L (n,n)`` is ``L_s``,
    ``M (n,)`` the vertex areas; ``biharmonic``: ``L M^-1 L`` when the caller has it.
    ``"method4"`` shares the biharmonic operator here; its curvature constraints are added by
    :func:`method4`."""
    powers = {"biharmonic": 2, "triharmonic": 3, "method4": 2}
    check_choice("baseline", method, BASELINES)
    n = L.shape[0]
    if powers[method] == 2 and biharmonic is not None:
        return biharmonic, sp.csr_matrix((n, n))
    return biharmonic_matrix(L, M, powers[method]), sp.csr_matrix((n, n))


def method4(L: sp.spmatrix, M: np.ndarray, F: np.ndarray, X_c: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """``V (n,3)``: equation (4) with ``k = 2``, the curve vertices ``0..c-1`` fixed at
    ``X_c (c,3)`` and their Laplacian prescribed as ``b1 (c,3)``.

    Minimises the biharmonic energy ``sum_v A_v |Delta v|^2 = V^T L_s M^-1 L_s V`` (whose
    Euler-Lagrange equations are ``Delta^2 V = 0`` on the free vertices) subject to
    ``v = b0`` and ``(M^-1 L_s V)_v = b1_v`` at the curve vertices: the paper's "b1 cast as
    equality constraints of the linear system", solved as the KKT system

        [Q_ff  C^T] [V_f]   [-Q_fc X_c                 ]
        [C     0  ] [ Λ ] = [M_c b1 - (L_s)_cc X_c      ]   with  C = (L_s)_cf,

    with SciPy's sparse LU. ``L (n,n)`` is ``L_s``, ``M (n,)`` the vertex areas, ``F (m,3)``
    the faces.

    **Which rows.** The Laplacian of a curve vertex moves only through its free neighbours. A
    curve vertex with none (a node whose corner triangles lie on the curves) cannot meet ``b1``;
    one with few has its first ring pinned by ``b1`` together with its neighbours'
    constraints, which is the "fixing of 1-ring positions" the paper avoids. Measured on the
    torus example (spacing 0.25), 12 curve vertices have no free neighbour and 38 two, and
    keeping the latter makes the system near-singular (RMS distance 1.9e5 instead of 0.07). At
    Table 1's sizes, requiring 3, 4 or 5 free neighbours gives RMS 0.0183, 0.0178, 0.0180 on
    the sphere (5: no row left, the biharmonic) and 0.0746, 0.0704, 0.0747 on the torus, so
    ``Delta v = b1`` is imposed at the curve vertices with at least
    :data:`MIN_FREE_NEIGHBOURS` = 4 free neighbours that are not on the mesh boundary (where
    the cotangent Laplacian is one-sided and not a mean curvature normal); every other curve
    vertex keeps its position constraint only.

    **What b1 is** (the paper does not say): the pipeline passes ``b1 = -h n*``, the mean
    curvature normal of formula (1) (halved, ``hvec ~ -Delta v``, see ``curvature.py``) on
    ``V*`` with the propagated normals ``N*``, reduced to its scalar ``h`` as for ours
    (``curvature="signed"``: ``h = hvec . n*``): exactly the value energy (2) asks ``Delta v``
    to take at the curve vertices.

    **Another reading, measured and not kept**: the mixed (Ciarlet-Raviart) splitting, where
    ``b1`` is the value of ``U = Delta V`` on the curves in ``(L_s U)_f = 0``, is SPD and
    well-posed but lets ``Delta V`` decay into the patches: RMS distance 0.040 on the sphere and
    0.16 on the torus example (spacings 0.05 and 0.25), twice the biharmonic's 0.018 and 0.077,
    where this KKT form gives 0.017 and 0.071.
    """
    L = sp.csr_matrix(L)
    M = np.asarray(M, float)
    X_c, b1 = np.asarray(X_c, float), np.asarray(b1, float)
    c, n = len(X_c), L.shape[0]
    Q_ff, Q_fc = fixed_blocks(biharmonic_matrix(L, M), c)
    C_all = L[:c, c:]
    border = LaplacianPattern.of(F, n).open_boundary()
    rows = np.flatnonzero((np.diff(C_all.indptr) >= MIN_FREE_NEIGHBOURS) & ~border[:c])
    C = C_all[rows]
    d = M[rows, None] * b1[rows] - L[rows][:, :c] @ X_c
    # Constraint rows scaled to the energy's magnitude, for the LU's pivoting; the solution is
    # unchanged (only the multipliers scale).
    scale = np.abs(Q_ff.diagonal()).mean() / max(abs(C).max() if C.nnz else 1.0, 1e-300)
    K = sp.bmat([[Q_ff, scale * C.T], [scale * C, None]], format="csc")
    rhs = np.vstack([-(Q_fc @ X_c), scale * d])
    try:
        x = spla.splu(K).solve(rhs)
    except RuntimeError as e:
        raise SolveError(f"method (4)'s KKT system is singular ({e}); the curvature constraints "
                         "over-determine the first ring of the curves: use a finer spacing") from e
    V_f = x[: n - c]
    residual = np.abs(C @ V_f - d).max(initial=0.0) / max(np.abs(d).max(initial=0.0), 1e-300)
    if not np.isfinite(x).all() or residual > 1e-6:
        raise SolveError(f"method (4)'s KKT solve is inaccurate (constraint residual {residual:.3g})")
    return np.vstack([X_c, V_f])


def harmonic(V: np.ndarray, F: np.ndarray, b: np.ndarray, bc: np.ndarray, k: int = 2,
             solver: str | Direct | CG = "auto") -> np.ndarray:
    """k-harmonic interpolation ``W (n,d)`` of the values ``bc (len(b),d)`` at vertices ``b``.

    Minimises ``W^T Q W`` with ``Q = (-1)^k L_s (M^-1 L_s)^(k-1)`` (3D cotangent weights of
    ``V (n,3)``, ``F (m,3)``, mixed-Voronoi mass ``M``) subject to ``W[b] = bc``
    (``solvers.min_quad_with_fixed``): the semantics of libigl's ``igl.harmonic(V, F, b, bc,
    k)``, for ``k`` = 1, 2, 3. ``solver`` as for ``curvejax.surface``.
    """
    if k not in (1, 2, 3):
        raise OptionError(f"k must be 1, 2 or 3; got {k}")
    V, F = np.asarray(V, float), np.asarray(F, np.int64)
    b = np.asarray(b, np.int64)
    bc = np.asarray(bc, float)
    vector = bc.ndim == 1
    bc = bc.reshape(len(b), -1)
    n = len(V)
    if len(b) == 0:
        raise SolveError("harmonic needs at least one constrained vertex in b")
    order, rank = known_first(b, n)
    Q = biharmonic_matrix(*laplacian_and_areas(V[F], F, n), power=k)
    quadratic = min_quad_with_fixed(Q[order][:, order], len(b), solver_of(solver))
    W = np.vstack([bc, quadratic.solve(bc)])[rank]
    return W[:, 0] if vector else W


class PoissonMesh(NamedTuple):
    """:func:`poisson`'s surface: ``vertices (n,3)``, ``faces (m,3)``, unit vertex ``normals
    (n,3)`` and the ``density (n,)`` of the samples around each vertex."""

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    density: np.ndarray


def poisson(points: np.ndarray, normals: np.ndarray, depth: int = POISSON_DEPTH,
            point_weight: float = POISSON_POINT_WEIGHT, trim: float | None = None,
            threads: int = 1) -> PoissonMesh:
    """Screened Poisson reconstruction of oriented points ``(k,3)``: a :class:`PoissonMesh`.

    Solves for the indicator function ``chi`` whose gradient fits the normal field of
    ``points (k,3)``, ``normals (k,3)``, screened by ``point_weight * sum_i chi(p_i)^2`` (Kazhdan
    and Hoppe 2013, the screening term), on an octree of at most ``depth`` levels over 1.1 times
    the points' bounding cube, and returns its 1/2 level set (pymeshlab's
    ``generate_surface_reconstruction_screened_poisson``, one thread by default so that the
    result does not depend on scheduling). ``density`` is MeshLab's per-vertex estimate of the
    samples' density (its vertex quality): low far from the samples.

    Where the samples leave the surface open, the level set closes it up inside that box (and
    is cut by the box's faces beyond). ``trim``: for open networks, remove the fraction ``trim``
    of the vertices that are least dense (below the ``trim``-quantile of ``density``) with
    their faces, as Poisson users do; None keeps them.
    """
    P = np.array(points, dtype=np.float64, order="C")
    N = np.array(normals, dtype=np.float64, order="C")
    if P.ndim != 2 or P.shape[1] != 3 or N.shape != P.shape or len(P) < 4:
        raise OptionError(f"poisson needs points and normals (k,3), k >= 4; got {P.shape} and {N.shape}")
    if int(depth) != depth or not 1 <= depth <= 16 or not point_weight >= 0:
        raise OptionError(f"poisson needs an integer depth in 1..16 and a point weight >= 0; got "
                          f"{depth} and {point_weight}")
    if trim is not None and not 0 <= trim < 1:
        raise OptionError(f"poisson's trim is a fraction of the vertices in [0, 1); got {trim}")
    try:
        import pymeshlab
    except ImportError as e:
        raise OptionError("method 'poisson' needs pymeshlab, an optional extra: "
                          "pip install 'curvejax[poisson]'") from e
    N = N / np.linalg.norm(N, axis=1, keepdims=True)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=P, v_normals_matrix=N))
    ms.generate_surface_reconstruction_screened_poisson(depth=int(depth), pointweight=float(point_weight),
                                                        threads=int(threads))
    m = ms.current_mesh()
    V, F = m.vertex_matrix().astype(float), m.face_matrix().astype(np.int64)
    density = m.vertex_scalar_array().astype(float)
    normals_out = m.vertex_normal_matrix().astype(float)
    if trim is not None:
        keep = density >= np.quantile(density, trim)
        F = F[keep[F].all(1)]
        used = np.unique(F)
        remap = np.full(len(V), -1)
        remap[used] = np.arange(len(used))
        V, F, density, normals_out = V[used], remap[F], density[used], normals_out[used]
    if not len(F):
        raise SolveError(f"screened Poisson left no triangle (depth {depth}, point weight {point_weight}, "
                         f"trim {trim}); lower the trim, or give more samples")
    normals_out /= np.linalg.norm(normals_out, axis=1, keepdims=True)
    return PoissonMesh(V, F, normals_out, density)
