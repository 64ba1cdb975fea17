"""The claims of Figures 1, 3, 6 and 7, on coarse versions of the experiments themselves
(``experiments/fig*.py``): normals control the shape, formula (1) beats the cotan formula on an
irregular mesh, the meshes converge under refinement, soft constraints beat hard ones on noise.
"""

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest

import curvejax
from curvejax import examples, metrics

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


def experiment(name):
    """The module ``experiments/NAME.py`` (its folder on the path, as the scripts expect)."""
    if str(EXPERIMENTS) not in sys.path:
        sys.path.insert(0, str(EXPERIMENTS))
    return importlib.import_module(name)


# -- Figure 1 ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def fig1_rows():
    rows, surfaces = experiment("fig1").radii([-20.0, -10.0, 0.0, 10.0, 20.0], segments=32)
    return rows, surfaces


def test_fig1_radius_at_mid_height_is_monotone_in_the_normal_rotation(fig1_rows):
    rows, _ = fig1_rows
    r = np.array([row["mid_radius"] for row in rows])
    assert (np.diff(r) > 0.01).all()  # measured steps 0.021 to 0.039
    # cylinder at 0 (measured 0.9965: the open boundary's rows leave a 0.35% bias that does not
    # shrink with refinement), barrel outwards, bottleneck inwards
    assert r[2] == pytest.approx(1.0, abs=0.006)
    assert r[0] < 0.96 and r[-1] > 1.05
    # without normals (the biharmonic V*) the shape cannot change
    assert len({round(row["biharmonic_mid_radius"], 12) for row in rows}) == 1


def test_fig1_surface_mesh_keeps_the_circles_and_the_rotational_symmetry(fig1_rows):
    _, surfaces = fig1_rows
    V0, _, bottom, top = examples.tube(1.0, 2.0, 32)
    b = np.concatenate([bottom, top])
    for degrees, (s, ring) in surfaces.items():
        np.testing.assert_array_equal(s.vertices[b], V0[b])
        np.testing.assert_array_equal(s.constrained, b)
        np.testing.assert_allclose(s.normals[b], experiment("fig1").circle_normals(V0[b], degrees),
                                   atol=1e-14)
        r = np.hypot(s.vertices[:, 0], s.vertices[:, 1])
        assert np.ptp(r.reshape(ring.max() + 1, -1), axis=1).max() < 1e-12  # rings stay circles


# -- Figure 3 ----------------------------------------------------------------------------------


def test_fig3_formula_1_beats_the_cotan_formula_on_an_irregular_mesh():
    rows, *_ = experiment("fig3").run(1500)
    err = {r["estimate"]: r for r in rows}
    cotan = err["cotan"]
    for name in ("formula1_face_avg", "formula1_smoothed"):
        # measured RMS: cotan 1.14, face-averaged 0.60, smoothed 0.45 (2H from 1.4 to 5.8)
        assert err[name]["rms"] < 0.7 * cotan["rms"]
        assert err[name]["area_rms"] < cotan["area_rms"]
        assert err[name]["max_abs"] < 0.5 * cotan["max_abs"]
    assert err["formula1_smoothed"]["rms"] < err["formula1_face_avg"]["rms"]
    # smoothed normals come within 5% of the exact normals' accuracy
    assert err["formula1_smoothed"]["rms"] < 1.05 * err["formula1_exact_normals"]["rms"]


def test_fig3_estimates_agree_with_2H_on_a_regular_mesh():
    import gpytoolbox as gp

    V, F = gp.icosphere(4)
    V = V * np.array(experiment("fig3").AXES)
    truth = 2 * examples.ellipsoid_mean_curvature(V, experiment("fig3").AXES)
    for name, h in experiment("fig3").estimates(V, F, smoothing=(1.0,)).items():
        rel = np.median(np.abs(np.linalg.norm(h, axis=1) / truth - 1))
        assert rel < 0.03, name  # the normalisation is the same for all: |hvec| ~ 2H


# -- Figure 6 ----------------------------------------------------------------------------------


def test_fig6_hausdorff_between_consecutive_sphere_meshes_decreases():
    rows = experiment("fig6").convergence(examples.sphere(), [0.2, 0.1, 0.05],
                                          metrics.sphere_distance, "sphere")
    d = np.array([r["hausdorff_to_next"] for r in rows[:-1]])
    # measured 0.0124, 0.0033 (then 0.00099, 0.00025, 0.000062: order 1.9, 1.7, 2.0, 2.0)
    assert d[1] < d[0] / 3
    # with the round on the fitted N* the meshes converge to the exact sphere: the largest
    # distance to it falls 3x per halving (measured 0.0055, 0.0015, 0.0006)
    m = np.array([r["truth_max"] for r in rows])
    assert (m[1:] < m[:-1] / 2).all() and m[-1] < 1e-3


def test_fig6_finest_meshes_have_four_times_the_vertices():
    # Triangle's area bound in "%g" had an exponent below 1e-4, which Triangle cuts off: the
    # bound vanished and the sphere at 0.00625 got 14626 vertices instead of about 340k.
    n = [len(curvejax.discretize(examples.sphere(), h).tessellation.V0) for h in (0.0125, 0.00625)]
    assert n[1] / n[0] == pytest.approx(4, rel=0.05)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sphere", "torus", "ellipsoid"])
def test_fig6_hausdorff_decreases_over_three_halvings(name):
    make, h0, distance, options = experiment("fig6").NETWORKS[name]
    rows = experiment("fig6").convergence(make(), h0 / 2.0 ** np.arange(4), distance, name, **options)
    d = np.array([r["hausdorff_to_next"] for r in rows[:-1]])
    assert (np.diff(d) < 0).all()  # measured: torus 0.091, 0.034, 0.011; ellipsoid 0.0044, 0.0022, 0.00043


# -- Figure 7 ----------------------------------------------------------------------------------


def test_fig7_soft_constraints_beat_hard_ones_on_noisy_input():
    fig7 = experiment("fig7")
    rows, shown = fig7.compare("sphere", 0.1, seeds=(0,), weights=(1e2, 1e3))
    rms = {r["weight"]: r["rms"] for r in rows}
    # measured: hard 0.083, soft 0.062 (w = 100) and 0.062 (w = 1000), input curves 0.097
    assert rms[1e2] < 0.85 * rms[np.inf] and rms[1e3] < 0.85 * rms[np.inf]
    assert all(r["rms"] < r["input_rms"] for r in rows)
    hard, net, _ = shown[np.inf]
    c = len(hard.constrained)
    # hard constraints interpolate the noisy curves; soft ones leave them but keep the nodes
    np.testing.assert_array_equal(hard.vertices[:c], curvejax.discretize(net, 0.1).resampling.points)
    soft = shown[1e2][0]
    n_nodes = len(net.nodes)
    np.testing.assert_array_equal(soft.vertices[:n_nodes], hard.vertices[:n_nodes])
    assert np.abs(soft.vertices[n_nodes:c] - hard.vertices[n_nodes:c]).max() > 0.01


@pytest.mark.slow
def test_fig7_soft_beats_hard_on_the_torus_over_the_seeds():
    """The README's Figure 7 claim for the torus: over Figure 7's three seeds, soft constraints
    (w = 100) bring the RMS distance to 0.89-0.91 of the hard result's (measured: 0.425 against
    0.470, 0.904). Not seed by seed: on seed 0 the two are within 0.2% (0.4294 against 0.4287),
    as in ``paper_figs/fig7.csv``."""
    rows, _ = experiment("fig7").compare("torus", 0.2, seeds=(0, 1, 2), weights=(1e2,))
    mean = {w: np.mean([r["rms"] for r in rows if r["weight"] == w]) for w in (1e2, np.inf)}
    assert mean[1e2] < 0.92 * mean[np.inf]
