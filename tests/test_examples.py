"""The analytic example networks and their exact normals (curvejax.examples, paper Section 4)."""

import numpy as np
import pytest

from curvejax import examples as ex


def gaps(net):
    return np.concatenate(
        [np.linalg.norm(np.diff(net.points[c.indices], axis=0), axis=1) for c in net.curves]
    )


@pytest.fixture(scope="module")
def sphere():
    return ex.sphere()


@pytest.fixture(scope="module")
def torus():
    return ex.torus()


def torus_residual(X, R=4.0, r=2.0):
    """``(R - sqrt(x^2+y^2))^2 + z^2 - r^2``, zero on the torus."""
    rho = np.hypot(X[:, 0], X[:, 1])
    return (R - rho) ** 2 + X[:, 2] ** 2 - r**2


def torus_normal(X, R=4.0):
    """The outward unit normal of the torus at (or radially nearest to) ``X``."""
    rho = np.hypot(X[:, 0], X[:, 1])
    centre = np.stack([R * X[:, 0] / rho, R * X[:, 1] / rho, 0 * rho], 1)
    d = X - centre
    return d / np.linalg.norm(d, axis=1, keepdims=True)


# -- sphere --------------------------------------------------------------------------------


def test_sphere_structure(sphere):
    assert len(sphere.curves) == 3
    assert all(c.closed and not c.boundary for c in sphere.curves)
    assert len(sphere.nodes) == 6
    # The nodes are the six points +-e_k, each on two of the three circles.
    np.testing.assert_array_equal(
        np.sort(sphere.points[sphere.nodes], axis=0), np.sort(np.vstack([np.eye(3), -np.eye(3)]), axis=0)
    )
    for c in sphere.curves:
        # Each great circle passes through four of the nodes, in its own coordinate plane.
        assert np.isin(sphere.nodes, c.indices).sum() == 4
        plane = np.flatnonzero(np.all(np.abs(sphere.points[c.indices]) < 1e-15, axis=0))
        assert len(plane) == 1


def test_sphere_points_on_unit_sphere_with_exact_normals(sphere):
    P, N = sphere.points, sphere.normals
    assert np.abs(np.linalg.norm(P, axis=1) - 1).max() < 1e-15
    np.testing.assert_allclose(N, P, rtol=0, atol=1e-15)
    assert np.abs(np.linalg.norm(N, axis=1) - 1).max() < 1e-15


def test_sphere_radius_scales_points_not_normals():
    net = ex.sphere(radius=2.5, spacing=0.1)
    np.testing.assert_allclose(np.linalg.norm(net.points, axis=1), 2.5, rtol=0, atol=1e-14)
    np.testing.assert_allclose(net.normals, net.points / 2.5, rtol=0, atol=1e-15)


# -- torus ---------------------------------------------------------------------------------


def test_torus_structure(torus):
    assert len(torus.curves) == 8  # 4 meridians, 4 parallels
    assert all(c.closed for c in torus.curves)
    assert len(torus.nodes) == 16
    # Every node is on exactly one meridian and one parallel.
    for k in torus.nodes:
        assert sum(int(np.isin(k, c.indices[:-1])) for c in torus.curves) == 2


def test_torus_points_on_the_torus_with_exact_normals(torus):
    P, N = torus.points, torus.normals
    assert np.abs(torus_residual(P)).max() < 1e-12
    np.testing.assert_allclose(N, torus_normal(P), rtol=0, atol=1e-15)
    assert np.abs(np.linalg.norm(N, axis=1) - 1).max() < 1e-15


@pytest.mark.parametrize("grid", [(6, 3), (3, 5)])
def test_torus_grid_and_radii(grid):
    net = ex.torus(R=3.0, r=1.0, grid=grid, spacing=0.3)
    assert len(net.curves) == sum(grid)
    assert len(net.nodes) == grid[0] * grid[1]
    assert np.abs(torus_residual(net.points, 3.0, 1.0)).max() < 1e-12
    np.testing.assert_allclose(net.normals, torus_normal(net.points, 3.0), rtol=0, atol=1e-15)


def test_torus_grid_too_small():
    with pytest.raises(ValueError, match="at least 2 meridians"):
        ex.torus(grid=(1, 4))


# -- sampling ------------------------------------------------------------------------------


@pytest.mark.parametrize("make, spacing", [(ex.sphere, ex.SPHERE_SPACING), (ex.torus, ex.TORUS_SPACING)])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_median_spacing_is_the_spacing_argument(make, spacing, seed):
    net = make(spacing=spacing, seed=seed)
    assert net.median_spacing() == pytest.approx(spacing, rel=0.02)
    assert np.median(gaps(net)) == net.median_spacing()


@pytest.mark.parametrize("make, spacing", [(ex.sphere, 0.08), (ex.torus, 0.3)])
def test_median_spacing_at_coarse_spacings(make, spacing):
    """Coarse samplings hold only a few gaps per segment, whose count is rounded: the median is
    then off by a few percent (sphere at 0.08: +4% on average over seeds, +7% for seed 0)."""
    net = make(spacing=spacing)
    assert net.median_spacing() == pytest.approx(spacing, rel=0.08)


@pytest.mark.parametrize("make", [ex.sphere, ex.torus])
def test_samples_are_irregular(make):
    g = gaps(make())
    cv = g.std() / g.mean()
    assert cv > 0.2
    assert g.min() > 0 and g.max() / g.min() > 3


def test_same_seed_same_network_other_seed_other_samples():
    a, b, c = ex.sphere(seed=4), ex.sphere(seed=4), ex.sphere(seed=5)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.normals, b.normals)
    assert not (a.points.shape == c.points.shape and np.array_equal(a.points, c.points))


# -- perturb_normals -----------------------------------------------------------------------


@pytest.mark.parametrize("degrees", [15.0, 1.0, 40.0])
def test_perturb_normals_rotates_by_exactly_the_angle(torus, degrees):
    net = ex.perturb_normals(torus, degrees, seed=3)
    n0, n1 = torus.normals, net.normals
    assert np.abs(np.linalg.norm(n1, axis=1) - 1).max() < 1e-15
    cos = np.clip(np.einsum("ij,ij->i", n0, n1), -1, 1)
    # arccos is ill-conditioned near 0: measure the angle with atan2 of |cross| and dot.
    angle = np.degrees(np.arctan2(np.linalg.norm(np.cross(n0, n1), axis=1), cos))
    assert np.abs(angle - degrees).max() < 1e-9
    # The points and curves are untouched.
    assert np.array_equal(net.points, torus.points)
    assert [c.indices.tolist() for c in net.curves] == [c.indices.tolist() for c in torus.curves]


def test_perturb_normals_axes_are_spread(sphere):
    """The rotation axis is random in the tangent plane: the offsets point every way."""
    net = ex.perturb_normals(sphere, 15, seed=0)
    d = net.normals - sphere.normals
    # Offsets are tangent: d . n = cos(15 deg) - 1.
    np.testing.assert_allclose(np.einsum("ij,ij->i", d, sphere.normals), np.cos(np.deg2rad(15)) - 1,
                               rtol=0, atol=1e-12)
    # Their mean is far smaller than their size (uniform azimuth).
    assert np.linalg.norm(d.mean(0)) < 0.1 * np.linalg.norm(d, axis=1).mean()


def test_perturb_normals_is_deterministic(sphere):
    a = ex.perturb_normals(sphere, 15, seed=7)
    b = ex.perturb_normals(sphere, 15, seed=7)
    c = ex.perturb_normals(sphere, 15, seed=8)
    assert np.array_equal(a.normals, b.normals)
    assert not np.array_equal(a.normals, c.normals)
    # The input network is untouched.
    np.testing.assert_allclose(sphere.normals, sphere.points, rtol=0, atol=1e-15)


def test_perturb_by_zero_is_identity_to_rounding(sphere):
    net = ex.perturb_normals(sphere, 0.0)
    np.testing.assert_allclose(net.normals, sphere.normals, rtol=0, atol=1e-15)
