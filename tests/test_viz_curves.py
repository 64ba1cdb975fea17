"""Curves near the silhouette: drawn at full width (a constant lift let the faces within half
a ribbon's width, which come nearer the camera there, cut bites out of them), and still hidden
where they pass behind the surface."""

import matplotlib.image as mi
import numpy as np
import pytest

from curvejax import viz


@pytest.fixture(scope="module")
def sphere():
    import gpytoolbox as gp

    return gp.icosphere(5)


def _circle(tilt_degrees, half=True, k=400):
    """A great circle of the unit sphere whose plane is ``tilt`` degrees from the screen plane
    of a camera on +x, towards the camera; its front half only if ``half``."""
    tilt = np.radians(tilt_degrees)
    a, b = np.array([np.sin(tilt), np.cos(tilt), 0.0]), np.array([0.0, 0.0, 1.0])
    t = np.linspace(-np.pi / 2, np.pi / 2, k) if half else np.linspace(-np.pi, np.pi, 2 * k)
    return np.cos(t)[:, None] * a + np.sin(t)[:, None] * b


def _red_rows(path):
    im = mi.imread(str(path))[..., :3]
    rows = ((im[..., 0] > 0.8) & (im[..., 1] < 0.3) & (im[..., 2] < 0.3)).sum(1)
    on = np.flatnonzero(rows)
    middle = rows[on[0]:on[-1]]
    return rows.sum(), middle[len(middle) // 5:-len(middle) // 5]  # away from the poles


def _draw(path, V, F, curve):
    return viz.render(path, V, F, curves=[curve], view=(0, 0), size=(4, 4), dpi=100)


def test_a_curve_near_the_silhouette_keeps_its_width(sphere, tmp_path, monkeypatch):
    V, F = sphere
    total, rows = _red_rows(_draw(tmp_path / "a.png", V, F, _circle(12)))
    assert rows.min() >= 0.75 * np.median(rows)  # measured: 3 / 4 pixels
    monkeypatch.setattr(viz, "MAX_LIFT", 0.0)  # the constant lift of before
    total_before, rows_before = _red_rows(_draw(tmp_path / "b.png", V, F, _circle(12)))
    assert rows_before.min() < 0.5 * np.median(rows_before)  # measured: 1 / 3 pixels
    assert total > 1.4 * total_before  # measured: 1842 against 1091 pixels


def test_the_back_half_stays_hidden(sphere, tmp_path):
    V, F = sphere
    for tilt in (12, 30):
        front, _ = _red_rows(_draw(tmp_path / "front.png", V, F, _circle(tilt)))
        whole, _ = _red_rows(_draw(tmp_path / "whole.png", V, F, _circle(tilt, half=False)))
        # drawn, the back half would add as much as the front; a little of it shows where it
        # meets the silhouette at the poles, as with the constant lift (at 12 degrees 1950
        # against 1842 pixels, before 1181 against 1091)
        assert whole <= 1.07 * front
