"""The screened Poisson peer (``baselines.poisson``, ``method="poisson"``) on spheres, where the
truth is closed-form. Skipped without pymeshlab (the ``poisson`` extra, also in ``test``)."""

import sys

import numpy as np
import pytest

import curvejax
from curvejax import baselines, metrics
from curvejax import examples as ex
from curvejax.errors import OptionError


def sphere_points(n=3000, seed=0):
    rng = np.random.default_rng(seed)
    P = rng.standard_normal((n, 3))
    return P / np.linalg.norm(P, axis=1, keepdims=True)


def volume(V, F):
    return np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6


def test_missing_library_is_an_option_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "pymeshlab", None)
    with pytest.raises(OptionError, match=r"needs pymeshlab.*curvejax\[poisson\]"):
        baselines.poisson(sphere_points(10), sphere_points(10))  # valid input


def test_dense_sphere_samples_give_the_sphere_faces_outwards():
    pytest.importorskip("pymeshlab")
    P = sphere_points()
    m = baselines.poisson(P, P, depth=7)
    d = metrics.sphere_distance(m.vertices)
    assert np.sqrt(np.mean(d**2)) < 2e-3
    assert volume(m.vertices, m.faces) == pytest.approx(4 * np.pi / 3, rel=0.01)
    np.testing.assert_allclose(np.linalg.norm(m.normals, axis=1), 1.0)
    assert np.mean(np.einsum("ij,ij->i", m.normals, m.vertices) > 0.9) > 0.99


def test_trim_removes_the_made_up_part_of_an_open_cap():
    """Samples of the cap z > 0.2 only: untrimmed, the surface reaches below the equator;
    trimming the 10% least dense vertices removes that part and keeps every sample covered."""
    pytest.importorskip("pymeshlab")
    P = sphere_points()
    P = P[P[:, 2] > 0.2]
    full = baselines.poisson(P, P, depth=7)
    trimmed = baselines.poisson(P, P, depth=7, trim=0.1)
    assert full.vertices[:, 2].min() < 0
    assert trimmed.vertices[:, 2].min() > 0.05
    assert len(trimmed.vertices) == pytest.approx(0.9 * len(full.vertices), rel=0.02)
    assert metrics.point_mesh_distance(P, trimmed.vertices, trimmed.faces).max() < 0.02
    d = metrics.sphere_distance(trimmed.vertices)
    assert np.sqrt(np.mean(d**2)) < np.sqrt(np.mean(metrics.sphere_distance(full.vertices) ** 2)) / 3


def test_method_poisson_surfaces_a_network_from_its_samples():
    pytest.importorskip("pymeshlab")
    net = ex.sphere(spacing=0.1)
    s = curvejax.surface(net, method="poisson")
    assert len(s.constrained) == 0 and s.n_free == len(s.vertices)
    d = metrics.sphere_distance(s.vertices)
    # three great circles are sparse samples for Poisson: measured RMS 0.039
    assert np.sqrt(np.mean(d**2)) < 0.05
    assert volume(s.vertices, s.faces) > 0
    # it does not interpolate the curves: its distance from them is measurable
    assert metrics.point_mesh_distance(net.points, s.vertices, s.faces).max() > 1e-4


def test_method_poisson_refuses_the_options_of_ours():
    net = ex.sphere(spacing=0.1)
    with pytest.raises(OptionError, match="takes none of the options soft_weight=1.0"):
        curvejax.surface(net, method="poisson", soft_weight=1.0)
    with pytest.raises(OptionError, match="takes no spacing"):
        curvejax.surface(net, spacing=0.05, method="poisson")
    with pytest.raises(OptionError, match="no differentiable map"):
        curvejax.normals_to_vertices(net, method="poisson")


@pytest.mark.parametrize("kw, match", [(dict(depth=0), "depth"), (dict(trim=1.0), "trim"),
                                       (dict(point_weight=-1.0), "point weight")])
def test_bad_poisson_options(kw, match):
    P = sphere_points(100)
    with pytest.raises(OptionError, match=match):
        baselines.poisson(P, P, **kw)
