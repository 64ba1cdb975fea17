"""Progress of calibrate_normals: ``callback(step, loss)`` after every step with the losses of
``history``; ``verbose=True`` a tqdm bar on stderr; silent by default."""

import numpy as np
import pytest

import curvejax
from curvejax import examples


@pytest.fixture(scope="module")
def problem():
    net = examples.perturb_normals(examples.sphere(spacing=0.1), 15)
    X = np.random.default_rng(1).standard_normal((300, 3))
    fn, _ = curvejax.normals_to_vertices(net)
    return net, X / np.linalg.norm(X, axis=1, keepdims=True), fn


def test_callback_and_bar_report_every_step_with_its_loss(problem, capsys):
    net, targets, fn = problem
    seen = []
    r = curvejax.calibrate_normals(net, targets, steps=4, fn=fn, verbose=True,
                                   callback=lambda step, loss: seen.append((step, loss)))
    assert [s for s, _ in seen] == list(range(1, r.steps + 1)) and r.steps == 4
    np.testing.assert_array_equal([loss for _, loss in seen], r.history)
    assert r.history[-1] < 0.5 * r.history[0]
    err = capsys.readouterr().err
    assert "calibrate_normals" in err and "4/4" in err and f"loss={r.history[-1]:.4g}" in err
    # the same result as without reporting
    quiet = curvejax.calibrate_normals(net, targets, steps=4, fn=fn)
    np.testing.assert_array_equal(quiet.history, r.history)
    np.testing.assert_array_equal(quiet.normals, r.normals)
    assert capsys.readouterr().err == ""


def test_verbose_without_tqdm_says_what_to_install(problem, monkeypatch):
    """tqdm is an optional extra (``curvejax[experiments]``): without it, verbose=True is an
    OptionError that names it, raised before any work."""
    import sys

    from curvejax.errors import OptionError

    net, targets, fn = problem
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)  # import tqdm.auto raises ImportError
    with pytest.raises(OptionError, match=r"tqdm is not installed: pip install tqdm"):
        curvejax.calibrate_normals(net, targets, steps=1, fn=fn, verbose=True)
