"""Small vector helpers shared by several stages (numpy)."""

from __future__ import annotations

import numpy as np


def tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors ``e1, e2 (k,3)`` such that ``(e1, e2, n)`` is a right-handed orthonormal frame.

    ``n (k,3)`` or ``(3,)`` must be unit vectors.
    """
    n = np.atleast_2d(n)
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    e1 = np.cross(helper, n)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(n, e1)
