"""What limits the refinement: the propagated normals ``N*``, measured by swapping them.

    python experiments/refinement_normals.py [--quick] [--out DIR]

A refinement round (``refine.refine_round``) propagates the curves' normals into ``N*`` with the
current surface's biharmonic operator ``Q = L_s M^-1 L_s`` and normalises them; formula (1) and
energy (2) then follow ``N*``. On the analytic networks rounds make the surface worse
(``paper_figs/refinement_rounds.csv``). This script runs six rounds from the paper's surface at
the default spacing, on the analytic networks, the tilted ellipsoid and the real shapes, with
``N*`` made in several ways, everything else as in ``refine.py`` (the normal part of each update
kept), host-side with SciPy's LU, each with the ``h n*`` of the paper's surface as energy
(2)'s target (``signed``, the rounds' target before), :data:`VECTOR_VARIANTS` also with
formula (1)'s vector (``vector``, ``refine.ROUND_CURVATURE``) and :data:`VECTOR_ONLY` with it
alone:

- ``biharmonic``: the paper's propagation, ``Q_ff N_f = -Q_fc N_c``, normalised (``refine.py``'s
  where no patch is fitted);
- ``algebraic``: ``refine.py``'s ``N*``: ``biharmonic``, with the free vertices of each patch whose
  boundary normals a polynomial fits taking its gradient (``curvejax/algebraic.py``);
- ``exact``: the truth's own normals at the free vertices, an oracle no input gives: closed form
  on the sphere, torus and ellipsoid, elsewhere the truth mesh's vertex normals interpolated at
  each vertex's nearest point on it (:func:`truth_normals`). Where even these leave the
  surface short of a target, a better ``N*`` cannot reach it;
- ``exact-near`` / ``exact-far``: the oracle only within :data:`ORACLE_HOPS` edges of the curves /
  only beyond, ``biharmonic`` elsewhere: where ``N*`` has to be right;
- ``exact-ring``: the oracle on the ring of free vertices one edge from the curves only, then
  ``N*`` beyond it propagated from the curves and that ring (``Q_uu N_u = -Q_uk N_k``, ``k`` the
  curves and the ring): a biharmonic field given the normal's derivative across the curves
  (Hermite data) as well as its values;
- ``cross-truth`` / ``cross-nodes``: ``exact-ring`` with the ring's normals from a first-order
  extension of the curves' instead, ``n_j - S_j (x - x_j)`` (tangential offset) averaged over
  the ring vertex's curve neighbours ``j``, ``S_j`` the shape operator at ``j``
  (:func:`curve_shape_operators`). Along a curve its normals give ``S t = -dn/ds``; the
  curvature across, ``b . S b`` (``b = n x t``), is the truth's (``cross-truth``, an oracle) or,
  as input alone can give it, interpolated along each segment between its end nodes, where the
  crossing curves determine ``S`` (``cross-nodes``);
- ``gauss``: three fixed-point steps of ``Q_ff N_f = -Q_fc N_c + (L_s T)_f`` with
  ``T = (N . Delta N) N``, the normal part of the field's own Laplacian: energy (2)'s form,
  with the field's curvature target taken from itself. A sphere's normal field is then an
  exact fixed point (``Delta n = -(2/R^2) n``), as is any surface's whose mean curvature is
  constant (``Delta n = -2 grad H - |A|^2 n``);
- ``gauss-far``: ``gauss`` with ``T = 0`` within two rings of the curves, where the field's
  Laplacian is largest (the curves' normals need not join smoothly);
- ``gauss-clip``: ``gauss`` with ``N . Delta N`` (``-|grad N|^2`` for a unit field, so at most
  0) clipped to ``[its 5th percentile, 0]``, which bounds those outliers instead;
- ``gauss-ext``: ``gauss`` with ``N . Delta N`` within two rings of the curves replaced by the
  harmonic extension of its values farther in (a control: exact on the sphere, like ``gauss``);
- ``codazzi``: ``gauss`` with the tangential part of the target too: a surface's unit normals
  have ``Delta n = grad (2H) - |A|^2 n`` (the tangential part is the gradient of the mean
  curvature, by Codazzi's equations; ``Delta`` with ``L_s``'s sign, ``H`` positive where the
  surface bends away from ``n``), taken here as ``T = (N . Delta N) N + grad h``, ``h = 2H``
  formula (1)'s on the current field, the gradient the area-weighted mean of the faces' and
  made tangent to ``N``;
- ``mismatch``: the surface's own vertex normals plus the propagation of their mismatch with the
  curves' normals, ``n_V + Q_ff^-1 (-Q_fc (N_c - n_V,c))``, normalised: every surface whose
  normals meet the curves' is then a fixed point;
- ``quadric``: a local quadric's normals plus the propagation of their mismatch with the
  curves'. At each vertex of a patch, the linear field ``g(y) = a + B (y - x)`` with ``B``
  symmetric (the gradient of a quadric) is fitted to the normals of the patch's boundary
  vertices, parallel to each (``|g(x_j) x N_j|^2``, weighted by ``exp(-(d_j / s)^2)``, ``d_j``
  the distance to the vertex and ``s`` their median, times ``(N_j . n)^2`` for ``n`` the
  surface's vertex normal, zero where they disagree) under ``a . n = 1``: ``a``, normalised,
  is the vertex's field (:func:`quadric_normals`; curve vertices take the mean of their
  patches'). Exact on every quadric (the sphere, the ellipsoids), a model, not a smoothing.

Writes DIR/refinement_normals.csv: network, variant, target, round (0: the paper's surface), RMS
and max distance to the truth in % of its diagonal, the largest move of the round in % of the
network's size (``refine.network_size``; round 0: the paper's step from ``V*``), and
``curve_angle``, a measure that needs no truth: the RMS angle in degrees between the surface's
vertex normals and the input normals at the curve vertices off the open boundary (the normal
control that the method is for); and
DIR/refinement_normals_angles.csv: on the paper's surface, the RMS angle between the truth's
normals and ``N*`` (:data:`ANGLE_FIELDS`) or the surface's own vertex normals, by distance from
the curves in edges (:func:`angle_rows`). ``--quick``: sphere, torus and spot only.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spl

from curvejax.curvature import mean_curvature_vectors, targets_from_hvec
from curvejax.geometry import tangent_basis
from curvejax.operators import LaplacianPattern, laplacian_and_areas
from curvejax.model import Problem, build_model, discretize, evaluate
from curvejax.propagate import biharmonic_matrix
from curvejax.solvers import fixed_blocks
from curvejax.refine import ROUND_CURVATURE, largest_move, network_size, normal_update
from _experiment import ANALYTIC, arguments, print_rows, with_truth, write_csv

VARIANTS = ("biharmonic", "algebraic", "exact", "exact-near", "exact-far", "exact-ring", "cross-truth",
            "cross-nodes", "gauss", "gauss-far", "gauss-clip", "gauss-ext", "codazzi", "mismatch", "quadric")
ROUNDS, STEPS, RINGS, PERCENTILE = 6, 3, 2, 5
#: energy (2)'s target in each round (``options.CURVATURES``): the ``h n*`` that ``refine.py``
#: took before, for every variant, and its own (formula (1)'s vector) for these: the shipped
#: fields, the oracle, and the two closest to it on the real shapes with ``h n*``
VECTOR_VARIANTS = ("biharmonic", "algebraic", "exact", "mismatch", "quadric")
#: variants run with formula (1)'s vector only
VECTOR_ONLY = ("exact-near", "exact-far", "exact-ring", "cross-truth", "cross-nodes")
#: the band of ``exact-near``, in edges from the curves
ORACLE_HOPS = 3
#: the fields whose angles to the truth's normals ``refinement_normals_angles.csv`` holds
ANGLE_FIELDS = ("biharmonic", "gauss", "exact-ring", "cross-truth", "cross-nodes")
#: the distances from the curves, in edges, that the angles are binned by
HOP_BINS = ((0, 0), (1, 1), (2, 2), (3, 5), (6, 10), (11, 10**6))


def unit(X):
    return X / np.linalg.norm(X, axis=1, keepdims=True)


def near_curves(F, n, c, rings):
    """``(n,)``: the vertices within ``rings`` edges of the constrained ones ``0..c-1``."""
    A = sp.csr_matrix((np.ones(F.size), (F.ravel(), np.roll(F, 1, 1).ravel())), shape=(n, n))
    near = np.arange(n) < c
    for _ in range(rings):
        near |= (A + A.T) @ near > 0
    return near


def truth_normals(name):
    """``normals(V (k,3)) -> (k,3)``: the unit normals of the truth of network ``name`` at (or,
    for a mesh, nearest to) the points ``V``."""
    import igl

    from curvejax import examples

    if name == "sphere":
        return unit
    if name == "torus":  # examples.torus: R = 4, r = 2 about the z axis
        return lambda V: unit(V - 4.0 * unit(V * [1.0, 1.0, 0.0]))
    if name == "ellipsoid":  # the gradient of sum (x_i / a_i)^2
        return lambda V: unit(V / np.array([1.5, 1.0, 0.75]) ** 2)
    truth = examples.tilted_ellipsoid()[1] if name == "tilted-ellipsoid" else examples.real_shape(name)[1]
    T, F = truth.vertices, truth.faces
    VN = igl.per_vertex_normals(T, F, igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE)

    def normals(V):
        _, face, nearest = igl.point_mesh_squared_distance(V, T, F)
        corners = F[face]
        weights = igl.barycentric_coordinates(nearest, *(T[corners[:, k]] for k in range(3)))
        return unit(np.einsum("ij,ijk->ik", weights, VN[corners]))

    return normals


def vertex_gradient(V, F, f):
    """``(n,3)``: the gradient of the piecewise-linear ``f (n,)`` on the mesh ``V, F``, each
    vertex's the area-weighted mean of its faces'."""
    import igl

    n, area = len(V), igl.doublearea(V, F)
    g = (igl.grad(V, F) @ f).reshape(3, -1).T
    corners, weights = F.ravel(), np.repeat(area, 3)
    return np.stack([np.bincount(corners, np.repeat(g[:, k] * area, 3), n) for k in range(3)], 1) \
        / np.bincount(corners, weights, n)[:, None]


def _quadric_directions(D, N_j, w, n):
    """``a (k,3)``: for each of ``k`` points, the value at the point of the linear field
    ``a + B y`` (``B`` symmetric) most nearly parallel to the normals ``N_j (k,s,3)`` at the
    offsets ``D (k,s,3)`` from it, weighted by ``w (k,s)``, under ``a . n = 1``, ``n (k,3)``
    (``min t' A t`` under ``c' t = 1``: ``t = A^-1 c / (c' A^-1 c)``, the scale dropped)."""
    k, s = w.shape
    J = np.zeros((k, s, 3, 9))  # d g(x_j) / d (a, B's six entries)
    J[..., [0, 1, 2], [0, 1, 2]] = 1.0
    for row, cols in enumerate(((3, 4, 5), (4, 6, 7), (5, 7, 8))):
        J[..., row, cols] = D
    PJ = J - N_j[..., :, None] * np.einsum("ksd,ksdq->ksq", N_j, J)[..., None, :]  # (I - N N') J
    A = np.einsum("ks,ksdp,ksdq->kpq", w, J, PJ)
    A += 1e-10 * np.trace(A, axis1=1, axis2=2)[:, None, None] * np.eye(9)
    rhs = np.concatenate([n, np.zeros((k, 6))], 1)[..., None]
    return np.linalg.solve(A, rhs)[:, :3, 0]


def quadric_normals(V, F, face_patch, N_c, c):
    """``(n,3)``: the ``quadric`` variant's field before its mismatch is propagated (module
    docstring): each patch's vertices fitted to the normals ``N_c (c,3)`` of its boundary's
    curve vertices, a curve vertex the mean of its patches' fits; the surface's own vertex
    normal where a fit has no sample that agrees with it."""
    from curvejax.geometry import vertex_normals

    own = vertex_normals(V, F)
    total, count = np.zeros_like(V), np.zeros(len(V))
    vertex_patch = np.empty(len(V), dtype=np.int64)
    vertex_patch[F.ravel()] = np.repeat(face_patch, 3)
    for q in np.unique(face_patch):
        at = np.unique(F[face_patch == q])
        b, at = at[at < c], at[(at < c) | (vertex_patch[at] == q)]
        D = V[b][None] - V[at][:, None]
        d = np.linalg.norm(D, axis=2)
        agree = np.clip(own[at] @ N_c[b].T, 0.0, None) ** 2
        w = np.exp(-(d / np.median(d, axis=1, keepdims=True)) ** 2) * agree
        fitted = w.sum(1) > 0
        a = _quadric_directions(D[fitted], np.broadcast_to(N_c[b], D.shape)[fitted], w[fitted], own[at][fitted])
        total[at[fitted]] += unit(a)
        count[at[fitted]] += 1
    return np.where(count[:, None] > 0, total / np.maximum(count, 1)[:, None], own)


def _node_operators(res):
    """``{node vertex: S (3,3)}``: at each node of the resampled network ``res``
    (``resample.Resampling``), the symmetric tangent-plane ``S`` with ``S t = -dn/ds`` nearest
    (least squares) for the one-sided differences along every segment that starts or ends
    there; left out where those tangents do not span the plane."""
    X, N = res.points, res.normals
    rows: dict = {}
    for seg in res.segments:
        v = seg.vertices
        for a, b in ((v[0], v[1]), (v[-1], v[-2])):
            length = np.linalg.norm(X[b] - X[a])
            rows.setdefault(int(a), []).append(((X[b] - X[a]) / length, (N[b] - N[a]) / length))
    S = {}
    for k, pairs in rows.items():
        e1, e2 = (e[0] for e in tangent_basis(N[k]))
        A, y = [], []
        for t, dn in pairs:
            a, b = t @ e1, t @ e2
            A += [[a, b, 0.0], [0.0, a, b]]  # S = [[p, q], [q, r]] in (e1, e2)
            y += [-dn @ e1, -dn @ e2]
        if np.linalg.matrix_rank(np.array(A)) == 3:
            p, q, r = np.linalg.lstsq(np.array(A), np.array(y), rcond=None)[0]
            E = np.stack([e1, e2], 1)
            S[k] = E @ np.array([[p, q], [q, r]]) @ E.T
    return S


def curve_shape_operators(res, exact=None):
    """``S (c,3,3)``: a shape operator at each curve vertex of ``res`` (``resample.Resampling``),
    ``S t = -dn/ds`` along its segment (central differences of the curve's normals), in the
    frame ``(t, b = n x t)``; the cross curvature ``b . S b`` from the truth's normals
    ``exact`` (central differences half a spacing across), or, with ``exact`` None, interpolated
    in arc length between the segment's end nodes, whose ``S`` the crossing curves give
    (:func:`_node_operators`; the other end's value where only one end has one, ``t . S t``,
    the curvature along, where neither). Nodes take their own ``S`` (zero where undetermined)."""
    X, N = res.points, res.normals
    nodes = _node_operators(res)
    S = np.zeros((len(X), 3, 3))
    for k, node in nodes.items():
        S[k] = node
    for seg in res.segments:
        v = seg.vertices
        if len(v) < 3:
            continue
        i = v[1:-1]
        d = X[v[2:]] - X[v[:-2]]
        t = unit(d - np.sum(d * N[i], 1, keepdims=True) * N[i])
        b = np.cross(N[i], t)
        dn = (N[v[2:]] - N[v[:-2]]) / np.linalg.norm(d, axis=1, keepdims=True)
        along, twist = -np.sum(dn * t, 1), -np.sum(dn * b, 1)
        if exact is not None:
            h = 0.5 * res.spacing
            cross = -np.sum((exact(X[i] + h * b) - exact(X[i] - h * b)) * b, 1) / (2 * h)
        else:
            ends = []
            for node, nxt in ((v[0], v[1]), (v[-1], v[-2])):
                if int(node) in nodes:
                    e = unit(np.cross(N[node], X[nxt] - X[node])[None])[0]
                    ends.append(e @ nodes[int(node)] @ e)
                else:
                    ends.append(np.nan)
            arc = np.cumsum(np.linalg.norm(np.diff(X[v], axis=0), axis=1))
            w = arc[:-1] / arc[-1]
            r0, r1 = ends
            r0, r1 = (r1, r1) if np.isnan(r0) else (r0, r0) if np.isnan(r1) else (r0, r1)
            cross = along if np.isnan(r0) else (1 - w) * r0 + w * r1
        frame = np.stack([t, b], 2)  # (k,3,2)
        S2 = np.stack([np.stack([along, twist], 1), np.stack([twist, cross], 1)], 1)
        S[i] = frame @ S2 @ frame.transpose(0, 2, 1)
    return S


def first_order_ring(V, F, c, N_c, S, ring):
    """``(r,3)``: unit normals at the vertices ``ring (n,)`` (free, each next to a curve
    vertex): the mean over the curve neighbours ``j`` of ``n_j - S_j (x - x_j)``, the offset
    made tangent to ``n_j``, each normalised; ``S (c,3,3)`` as :func:`curve_shape_operators`."""
    E = np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    E = np.unique(np.vstack([E, E[:, ::-1]]), axis=0)
    i, j = E[(E[:, 1] < c) & ring[E[:, 0]]].T
    d = V[i] - V[j]
    d -= np.sum(d * N_c[j], 1, keepdims=True) * N_c[j]
    total = np.zeros_like(V)
    np.add.at(total, i, unit(N_c[j] - np.einsum("kab,kb->ka", S[j], d)))
    return unit(total[ring])


def propagated(variant, V, N_c, L, M, lu, Q_fc, c, near, exact=None, F=None, face_patch=None,
               hops=None, cross=None):
    """``N* (n,3)`` on the surface ``V`` (faces ``F``, their patches ``face_patch``) by
    ``variant`` (module docstring); ``exact``: the truth's normals (:func:`truth_normals`) for
    the ``exact`` variants, ``hops (n,)`` each vertex's distance in edges from the curves
    (:func:`hops_from_curves`), ``cross``: ``{variant: S (c,3,3)}`` for the ``cross`` ones
    (:func:`curve_shape_operators`)."""
    N = unit(np.vstack([N_c, lu.solve(-(Q_fc @ N_c))]))
    if variant in ("exact", "exact-near", "exact-far"):
        band = hops <= ORACLE_HOPS
        on = np.ones(len(V), bool) if variant == "exact" else band if variant == "exact-near" else ~band
        on = on & (np.arange(len(V)) >= c)
        N[on] = exact(V[on])
    if variant in ("exact-ring", "cross-truth", "cross-nodes"):
        ring = hops == 1
        N[ring] = (exact(V[ring]) if variant == "exact-ring"
                   else first_order_ring(V, F, c, N_c, cross[variant], ring))
        Q, known = sp.csr_matrix(biharmonic_matrix(L, M)), hops <= 1
        N[~known] = spl.splu(Q[~known][:, ~known].tocsc()).solve(-(Q[~known][:, known] @ N[known]))
        N = unit(N)
    if variant == "algebraic":
        import jax.numpy as jnp

        from curvejax.algebraic import fitted_normals, patch_fits

        fits = patch_fits(V[:c], N_c, F, face_patch, len(V))
        N = np.asarray(fitted_normals(fits, jnp.asarray(V), jnp.asarray(N_c), jnp.asarray(N)))
    if variant in ("mismatch", "quadric"):
        from curvejax.geometry import vertex_normals

        own = vertex_normals(V, F) if variant == "mismatch" else quadric_normals(V, F, face_patch, N_c, c)
        N = unit(np.vstack([N_c, own[c:] + lu.solve(-(Q_fc @ (N_c - own[:c])))]))
    for _ in range(STEPS if variant.startswith(("gauss", "codazzi")) else 0):
        D = (L @ N) / M[:, None]
        e = np.sum(D * N, 1)
        if variant == "gauss-clip":
            e = np.clip(e, np.percentile(e, PERCENTILE), 0.0)
        if variant == "gauss-ext":
            Ln = sp.csr_matrix(L)[near]
            e[near] = spl.spsolve(Ln[:, near].tocsc(), -(Ln[:, ~near] @ e[~near]))
        T = e[:, None] * N
        if variant == "codazzi":
            h = np.sum(np.asarray(mean_curvature_vectors(V, N, F, M, len(V))) * N, 1)
            g = vertex_gradient(V, F, h)
            T += g - np.sum(g * N, 1, keepdims=True) * N
        if variant == "gauss-far":
            T[near] = 0.0
        N = unit(np.vstack([N_c, lu.solve(-(Q_fc @ N_c) + (L @ T)[c:])]))
    return N


def one_round(variant, target, V, problem, N_c, pattern, rim, near, exact=None, face_patch=None, hops=None,
              cross=None):
    F, n, c = problem.F, problem.n, len(problem.X_c)
    L, M = laplacian_and_areas(V[F], F, n, pattern)
    Q_ff, Q_fc = fixed_blocks(biharmonic_matrix(L, M), c)
    lu = spl.splu(Q_ff.tocsc())
    N = propagated(variant, V, N_c, L, M, lu, Q_fc, c, near, exact, F, face_patch, hops, cross)
    hvec = np.asarray(mean_curvature_vectors(V, N, F, M, n))
    H = np.asarray(targets_from_hvec(hvec, N, target, rim))
    X = np.vstack([problem.X_c, lu.solve(-(Q_fc @ problem.X_c) - (L @ H)[c:])])
    return normal_update(V, X, F)


def hops_from_curves(F, n, c):
    """``(n,)``: each vertex's distance in edges from the constrained ones ``0..c-1``."""
    A = sp.csr_matrix((np.ones(F.size), (F.ravel(), np.roll(F, 1, 1).ravel())), shape=(n, n))
    A = A + A.T
    hops, front = np.where(np.arange(n) < c, 0, -1), np.arange(n) < c
    while front.any():
        front = (A @ front > 0) & (hops < 0)
        hops[front] = hops.max() + 1
    return hops


def angle_rows(name, V, problem, N_c, pattern, exact, hops, cross):
    """On the paper's surface ``V``: the RMS angle (degrees) between the truth's normals and
    ``N*`` (:data:`ANGLE_FIELDS`; ``hops`` and ``cross`` as for :func:`propagated`) and the
    surface's own vertex normals (``surface``), by distance from the curves in edges
    (:data:`HOP_BINS`)."""
    from curvejax.geometry import vertex_normals

    F, n, c = problem.F, problem.n, len(problem.X_c)
    L, M = laplacian_and_areas(V[F], F, n, pattern)
    Q_ff, Q_fc = fixed_blocks(biharmonic_matrix(L, M), c)
    lu = spl.splu(Q_ff.tocsc())
    fields = {v: propagated(v, V, N_c, L, M, lu, Q_fc, c, None, exact, F, None, hops, cross)
              for v in ANGLE_FIELDS}
    fields["surface"] = vertex_normals(V, F)
    truth = exact(V)
    rows = []
    for field, N in fields.items():
        a = np.degrees(np.arccos(np.clip(np.sum(N * truth, 1), -1.0, 1.0)))
        for lo, hi in HOP_BINS:
            inside = (hops >= lo) & (hops <= hi)
            if inside.any():
                rows.append(dict(network=name, field=field, hops=f"{lo}-{hi}", vertices=int(inside.sum()),
                                 rms_angle=float(np.sqrt(np.mean(a[inside] ** 2)))))
    return rows


def curve_angle(V, F, N_c, rim):
    """The RMS angle in degrees between the vertex normals of ``V, F`` and the unit input
    normals ``N_c (c,3)`` at the curve vertices off the open boundary (``rim (n,)``)."""
    from curvejax.geometry import vertex_normals
    from curvejax.metrics import normal_angle

    c = len(N_c)
    N = np.concatenate([N_c, vertex_normals(V, F)[c:]])  # the free vertices' angles are 0
    return float(np.sqrt(np.mean(normal_angle(N, V, F)[:c][~rim[:c]] ** 2)))


def rows_for(name, net, distance):
    disc = discretize(net)
    problem = Problem.of(disc)
    F, n, c = problem.F, problem.n, len(problem.X_c)
    size = network_size(problem.X_c)
    model, _ = build_model(problem)
    V0, _, V_star, _, _ = evaluate(model, net.normals, {}, problem)
    N_c = unit(np.asarray(problem.S @ net.normals))
    pattern = LaplacianPattern.of(F, n)
    rim, near = pattern.open_boundary(), near_curves(F, n, c, RINGS)
    rows, exact = [], truth_normals(name)
    cross = {"cross-truth": curve_shape_operators(disc.resampling, exact),
             "cross-nodes": curve_shape_operators(disc.resampling)}
    hops = hops_from_curves(F, n, c)
    angles = angle_rows(name, V0, problem, N_c, pattern, exact, hops, cross)
    targets = {v: (ROUND_CURVATURE, "signed") if v in VECTOR_VARIANTS else
               (ROUND_CURVATURE,) if v in VECTOR_ONLY else ("signed",) for v in VARIANTS}
    for variant, target in ((v, t) for v in VARIANTS for t in targets[v]):
        V, move = V0, 100 * largest_move(V_star, V0, size)
        for k in range(ROUNDS + 1):
            if k:
                X = one_round(variant, target, V, problem, N_c, pattern, rim, near, exact,
                              disc.tessellation.face_patch, hops, cross)
                V, move = X, 100 * largest_move(V, X, size)
            d = distance(V)
            rows.append(dict(network=name, variant=variant, target=target, round=k,
                             rms=float(np.sqrt(np.mean(d**2))),
                             max=float(d.max()), move=move, curve_angle=curve_angle(V, F, N_c, rim)))
    return rows, angles


def run(quick: bool, out):
    from curvejax import examples

    names = ("sphere", "torus", "spot") if quick else ANALYTIC + ("tilted-ellipsoid",) + examples.REAL_SHAPES
    rows, angles = [], []
    for name, (net, d) in with_truth(names).items():
        r, a = rows_for(name, net, d)
        rows += r
        angles += a
    write_csv(out / "refinement_normals.csv", rows)
    write_csv(out / "refinement_normals_angles.csv", angles)
    print_rows(angles)
    return rows


if __name__ == "__main__":
    args = arguments(__doc__)
    print_rows(run(args.quick, args.out))
