"""Rigid alignment of corresponding points (Kabsch), for comparing a result with a reference in
another frame; without correspondences, points onto a mesh: ``metrics.rigid_align`` (ICP).

``lilium.off`` is a rigid motion away from ``lilium.net`` (``net-format.md``), and positions
integrated from tangents are known up to one (the sensors do not see the translation, nor the
frame in which a reference was measured), so every comparison with a reference aligns first.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from .errors import OptionError


def kabsch(A, B, weights=None) -> tuple[np.ndarray, np.ndarray]:
    """``(R (3,3), t (3,))`` minimising ``sum_i w_i |R a_i + t - b_i|^2`` for corresponding
    points ``A, B (k,3)`` (Kabsch; SciPy's ``Rotation.align_vectors`` on the centred points)."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    if A.shape != B.shape or A.ndim != 2 or A.shape[1] != 3 or len(A) < 3:
        raise OptionError(f"kabsch needs two (k,3) arrays of corresponding points, k >= 3; got "
                          f"{A.shape} and {B.shape}")
    w = np.ones(len(A)) if weights is None else np.asarray(weights, float)
    ca, cb = np.average(A, 0, w), np.average(B, 0, w)
    rot, _ = Rotation.align_vectors(B - cb, A - ca, weights=w)
    R = rot.as_matrix()
    return R, cb - R @ ca


def apply(R, t, X) -> np.ndarray:
    """``X R^T + t (k,3)``: the rigid motion applied to the points ``X (k,3)``."""
    return np.asarray(X, float) @ np.asarray(R).T + t
