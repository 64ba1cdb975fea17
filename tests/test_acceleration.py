"""experiments/acceleration.py: over-relaxed and Anderson-mixed refinement rounds."""

import runpy
from pathlib import Path

import numpy as np
import pytest

ACCELERATION = runpy.run_path(str(Path(__file__).resolve().parents[1] / "experiments" / "acceleration.py"))
next_surface = ACCELERATION["next_surface"]


def _iterate(scheme, G, x, rounds):
    history = []
    for _ in range(rounds):
        x = next_surface(scheme, x, G(x), history)
    return x


def test_anderson_mixing_solves_a_linear_map_in_one_round_more_than_its_depth():
    """On an affine contraction ``G(x) = A x + b`` of R^2 (one point, two coordinates),
    Anderson mixing of depth 2 is GMRES on ``(I - A) x = b``: exact after three rounds, where
    the plain rounds are still far off (A's largest eigenvalue 0.9)."""
    rng = np.random.default_rng(0)
    Q = np.linalg.qr(rng.standard_normal((2, 2)))[0]
    A, b = Q @ np.diag([0.9, -0.5]) @ Q.T, np.array([1.0, -2.0])
    G = lambda x: (A @ x.ravel() + b).reshape(x.shape)  # noqa: E731
    exact = np.linalg.solve(np.eye(2) - A, b)
    x0 = np.zeros((1, 2))
    np.testing.assert_allclose(_iterate("anderson2", G, x0, 3).ravel(), exact, rtol=1e-12)
    assert np.linalg.norm(_iterate("plain", G, x0, 3).ravel() - exact) > 1.0


def test_over_relaxation_by_one_over_one_minus_the_slope_solves_a_scalar_map_at_once():
    """``G(x) = a x + b``: ``x + w (G(x) - x)`` with ``w = 1 / (1 - a)`` is ``b / (1 - a)``."""
    a, b = 0.6, 3.0
    x = next_surface(f"relaxed{1 / (1 - a):g}", np.array([[7.0]]), np.array([[a * 7.0 + b]]), [])
    np.testing.assert_allclose(x, [[b / (1 - a)]], rtol=1e-12)


def test_the_first_round_of_every_scheme_but_over_relaxation_is_the_plain_one():
    V, G = np.zeros((3, 3)), np.ones((3, 3))
    for scheme in ("plain", "anderson1", "anderson2"):
        np.testing.assert_array_equal(next_surface(scheme, V, G, []), G)


def test_quick_run_both_schemes_reach_the_same_surface_three_times_closer(tmp_path):
    """The ellipsoid's principal sections at twice its spacing, every patch's ``N*`` fitted: the
    rounds take the paper's surface 3x closer to the ellipsoid (README: 4.1x at 1.5x the
    spacing), and Anderson mixing has the plain rounds' fixed point: their fourth rounds agree
    to 1e-6 of the RMS, their steps under 1e-3 % of the network's size."""
    rows = ACCELERATION["run"](True, tmp_path)
    at = {(r["scheme"], r["round"]): r for r in rows}
    paper = at["paper", 0]["rms"]
    for scheme in ("plain", "anderson1"):
        assert at[scheme, 4]["rms"] < paper / 3
        assert at[scheme, 4]["step"] < 1e-3
    assert [at["plain", 1][k] for k in ("rms", "max", "step")] == [at["anderson1", 1][k] for k in ("rms", "max", "step")]
    assert abs(at["plain", 4]["rms"] - at["anderson1", 4]["rms"]) < 1e-6 * paper
    assert (tmp_path / "acceleration.md").read_text().count("\n") == 4
