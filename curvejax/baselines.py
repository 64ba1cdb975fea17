"""Laplacian baselines (paper Sections 4.2, 4.3) and libigl-style k-harmonic interpolation."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .errors import OptionError, SolveError
from .operators import LaplacianPattern, cotangent_laplacian, to_scipy, voronoi_areas
from .propagate import biharmonic_matrix
from .solvers import default_backend, spd_system, solve


def harmonic(V: np.ndarray, F: np.ndarray, b: np.ndarray, bc: np.ndarray, k: int = 2,
             solver: str = "auto") -> np.ndarray:
    """k-harmonic interpolation ``W (n,d)`` of the values ``bc (len(b),d)`` at vertices ``b``.

    Minimises ``W^T Q W`` with ``Q = (-1)^k L_s (M^-1 L_s)^(k-1)`` (3D cotangent weights of
    ``V (n,3)``, ``F (m,3)``, mixed-Voronoi mass ``M``) subject to ``W[b] = bc``: the semantics
    of libigl's ``igl.harmonic(V, F, b, bc, k)``, for ``k`` = 1, 2, 3.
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
    free = np.setdiff1d(np.arange(n), b)
    C = jnp.asarray(V[F])
    L = to_scipy(cotangent_laplacian(C, LaplacianPattern.of(F, n)))
    M = np.asarray(voronoi_areas(C, jnp.asarray(F), n))
    Q = biharmonic_matrix(L, M, power=k)
    keep: list = []
    system = spd_system(Q[free][:, free], default_backend() if solver == "auto" else solver, keep)
    W = np.empty((n, bc.shape[1]))
    W[b] = bc
    W[free] = np.asarray(solve(system, jnp.asarray(-(Q[free][:, b] @ bc))))
    return W[:, 0] if vector else W
