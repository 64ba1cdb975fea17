"""Error measures (paper Sections 4.3, 4.4): distances to analytic surfaces, summaries."""

from __future__ import annotations

import numpy as np


def sphere_distance(V: np.ndarray, radius: float = 1.0, center=(0.0, 0.0, 0.0)) -> np.ndarray:
    """``d (n,)``: distance of each point ``V (n,3)`` to the sphere."""
    return np.abs(np.linalg.norm(np.asarray(V) - center, axis=1) - radius)


def torus_distance(V: np.ndarray, R: float = 4.0, r: float = 2.0) -> np.ndarray:
    """``d (n,)``: distance of each point ``V (n,3)`` to the torus of radii ``R > r`` about z."""
    V = np.asarray(V)
    rho = np.hypot(V[:, 0], V[:, 1])
    return np.abs(np.hypot(rho - R, V[:, 2]) - r)


def summary(d: np.ndarray) -> dict:
    """Table 1's columns for distances ``d (n,)``: min, max, mean and RMS."""
    d = np.asarray(d)
    return dict(min=float(d.min()), max=float(d.max()), mean=float(d.mean()),
                rms=float(np.sqrt(np.mean(d**2))))
