"""``metrics.rigid_align``: ICP of a network's points onto a reference mesh in another frame."""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import curvejax
from curvejax import examples as ex
from curvejax import metrics
from curvejax.errors import OptionError

SHARED = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


@pytest.mark.parametrize("degrees", [5.0, 40.0, 150.0])
def test_a_known_motion_is_undone(degrees):
    """Points on an ellipsoid mesh (distinct axes, so that its principal axes are defined),
    moved by a known rotation and translation: ICP finds the inverse motion."""
    V, F = ex.irregular_ellipsoid(axes=(1.0, 0.7, 0.45), n=2000)
    rng = np.random.default_rng(0)
    P = V[rng.choice(len(V), 300, replace=False)]
    axis = np.array([0.3, -0.5, 0.81]) / np.linalg.norm([0.3, -0.5, 0.81])
    R0 = Rotation.from_rotvec(np.deg2rad(degrees) * axis).as_matrix()
    t0 = np.array([0.4, -1.2, 2.0])
    moved = P @ R0.T + t0
    R, t, d = metrics.rigid_align(moved, V, F)
    np.testing.assert_allclose(R, R0.T, atol=1e-6)
    np.testing.assert_allclose(t, -R0.T @ t0, atol=1e-6)
    assert d.max() < 1e-6


def test_too_few_points_are_refused():
    V, F = ex.irregular_ellipsoid(n=100)
    with pytest.raises(OptionError, match="at least three points"):
        metrics.rigid_align(V[:2], V, F)


@pytest.mark.skipif(not (SHARED / "lilium").is_dir(), reason="needs ../shared/data/lilium")
def test_lilium_network_lies_on_its_reference_once_aligned():
    """net-format.md: lilium.off is a rigid motion away from lilium.net, residual about 1e-4."""
    net = curvejax.read_net(SHARED / "lilium" / "lilium.net")
    V, F = curvejax.read_mesh(SHARED / "lilium" / "lilium.off")
    assert metrics.point_mesh_distance(net.points, V, F).mean() > 0.1  # apart before
    R, t, d = metrics.rigid_align(net.points, V, F)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert d.max() < 2e-4
