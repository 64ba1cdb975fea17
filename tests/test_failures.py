"""Every failure mode through the command line: status 2, one line ``error: ...`` that says what
and where, no traceback, and no output file.

Each row of ``FAILURES`` is one broken input (the malformed files are helpers.py's, which
test_io reads too); the same input through the API raises the listed :mod:`curvejax.errors`
class. CG that does not converge is reached through the command line by a real case that takes
20 s (marked slow; the default run has tests/test_solvers.py::test_cg_not_converged_raises at
the API level). A system without constraints cannot be reached from the command line (every
network constrains its curve vertices) and is tested through surface_mesh."""

import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
from helpers import LINES, MALFORMED, VALID, bridged_squares, circle_net, edit, hanging_loop, lens

import curvejax
from curvejax import examples
from curvejax.cli import main
from curvejax.errors import FormatError, NetworkError, OptionError, SolveError
from curvejax.io import read_net, write_net
from curvejax.network import Curve, CurveNetwork
from curvejax.model import discretize


def outlier(lilium) -> CurveNetwork:
    """Lilium with its point 0 (a node) moved 252 units off (a typo in a coordinate)."""
    P = lilium.points.copy()
    P[0, 0] = 252.0
    return CurveNetwork(P, lilium.normals, lilium.curves)


def tagged_interior(lilium) -> CurveNetwork:
    """Lilium with its interior curve 1 tagged as boundary too."""
    return CurveNetwork(lilium.points, lilium.normals,
                        [Curve(c.indices, boundary=i in (0, 1)) for i, c in enumerate(lilium.curves)])


@dataclass
class Failure:
    """``make(fixture)`` gives the input: text, bytes, a network, "folder", or None for no file.
    The error line is ``error: `` then ``start`` (``{path}`` standing for the input's path), and
    holds ``contains``."""

    id: str
    make: Callable
    error: type
    start: str
    args: tuple = ()
    contains: str = ""


FAILURES = [
    # -- files: test_io's malformed files, and two more
    Failure("missing", lambda get: None, FormatError, "{path}: no such file; check the path"),
    Failure("folder", lambda get: "folder", FormatError, "{path}: this is a folder, not a file"),
    *(Failure(name, lambda get, c=content: c, FormatError, f"{{path}}, line {line}: ", contains=phrase)
      for name, content, line, phrase in MALFORMED),
    # -- values
    Failure("nan-position", lambda get: edit(3, " 1 0 nan  0 0 1"), NetworkError,
            "{path}, line 3: point 1 has a position that is not finite"),
    Failure("infinite-normal", lambda get: edit(4, " 1 1 0  inf 0 1"), NetworkError,
            "{path}, line 4: point 2 has a normal that is not finite"),
    Failure("zero-normal", lambda get: edit(4, " 1 1 0  0 0 0"), NetworkError,
            "{path}, line 4: point 2 has a zero normal"),
    Failure("duplicated-point", lambda get: edit(9, " 0 1 1 2 3 0"), NetworkError,
            "{path}, line 9: curve 0, positions 1 and 2 (points 1 and 1) are the same point twice"),
    Failure("index-out-of-range", lambda get: edit(11, " 0 4 5"), NetworkError,
            "{path}, line 11: curve 1, position 2: point index 5 is out of range"),
    Failure("negative-index", lambda get: edit(11, " 0 -4 2"), NetworkError,
            "{path}, line 11: curve 1, position 1: point index -4 is out of range"),
    Failure("mistyped-coordinate", lambda get: edit(6, " 0.5 0.5 250000  0 0 1"), NetworkError,
            "{path}, line 6: curve 1, position 1: point 4 lies 2.5e+05 from its neighbours on the "
            "curve, which lie 1.41 apart (the median sample spacing is 1): a spike out and back"),
    Failure("coordinate-out-of-range", lambda get: edit(3, " 1e200 0 0  0 0 1"), NetworkError,
            "{path}, line 3: point 1 has a coordinate of magnitude 1e+200, beyond the 1e+100",
            contains="rescale the network"),
    Failure("network-too-small", lambda get: "".join(
        " ".join(f"{float(x) * 1e-150:.17g}" for x in ln.split()[:3]) + " " + " ".join(ln.split()[3:]) + "\n"
        if 2 <= i <= 6 else ln + "\n" for i, ln in enumerate(LINES, 1)), NetworkError,
            "{path}: the network spans only 1e-150, below the 1e-100", contains="rescale it"),
    Failure("one-point-curve", lambda get: edit(7, "3") + "0\n 2\n", NetworkError,
            "{path}, line 13: curve 2 has 1 point(s); a curve needs at least two"),
    # -- structure
    Failure("dangling-curve", lambda get: edit(11, " 0 4"), NetworkError,
            "{path}, line 11: curve 1 is open and its end point 4 meets no other curve"),
    Failure("flipped-normals", lambda get: edit(6, " 0.5 0.5 0.25  0 0 -1"), NetworkError,
            "{path}, line 6: curve 1: the normals flip between positions 0 and 1 (points 0 and 4"),
    Failure("sample-far-off-its-curve", lambda get: outlier(get("lilium")), NetworkError,
            "{path}, line 405: curve 0 between nodes 0 and 4: the spline through its samples is 72 "
            "times as long as they are"),
    Failure("ambiguous-node", lambda get: lens(0.0), NetworkError,
            "{path}, line 2: at node 0, curves 1 and 0 leave in the same direction", ("--spacing", "0.0012")),
    Failure("loop-hanging-from-one-node", lambda get: hanging_loop(), NetworkError,
            "{path}, line 2: the cycle through nodes 0, 0 along curves 0, 1 passes through node 0 more "
            "than once, so the patch it bounds is not a disc", ("--spacing", "0.03")),
    Failure("interior-curve-tagged-boundary", lambda get: tagged_interior(get("lilium")), NetworkError,
            "{path}, line 407: a boundary segment of curve 1 (between nodes 2 and 3) borders 2 patch(es) "
            "instead of 1"),
    Failure("curve-bridging-two-patches", lambda get: bridged_squares(), NetworkError,
            "{path}, line 43: a segment of curve 2 (between nodes 6 and 30) has the same patch on both "
            "sides", ("--spacing", "0.1")),
    Failure("spacing-too-fine-for-curves", lambda get: examples.sphere(spacing=0.3), OptionError,
            "spacing 1e-05 would put about 1.89e+06 vertices on the curves alone; use a spacing of "
            "0.00355 or more", ("--spacing", "1e-5")),
    Failure("spacing-too-fine-for-patches", lambda get: examples.sphere(spacing=0.3), OptionError,
            "spacing 0.0017 would make about 4.43e+06 vertices, more than the 4e+06 curvejax builds; "
            "use a spacing of 0.00358 or more", ("--spacing", "1.7e-3")),
    # the loop itself is sampled more finely (a triangle); then nothing is left inside it
    Failure("spacing-too-coarse-for-a-loop", lambda get: circle_net(True), OptionError,
            "spacing 10 leaves no vertex inside the patches", ("--spacing", "10")),
    # no spacing given: the message says it is the default, which the user did not choose
    Failure("default-spacing-too-coarse", lambda get: VALID, OptionError,
            "the default spacing 1 (the input's median sample spacing) leaves no vertex inside the patches"),
    Failure("spacing-zero", lambda get: examples.sphere(spacing=0.3), OptionError,
            "--spacing must be a positive number; got 0.0. Leave it out for the default, the median "
            "input sample spacing (0.318 for this network)", ("--spacing", "0")),
    Failure("mesh-given-as-network", lambda get: "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", FormatError,
            "{path}, line 1: this is a triangle mesh (OFF), not a curve network: give a .net",
            contains="curvejax.surface_mesh(V0, F, b, positions, normals)"),
    Failure("spacing-leaves-no-free-vertex", lambda get: examples.sphere(spacing=0.3), OptionError,
            "spacing 100 leaves no vertex inside the patches", ("--spacing", "100")),
]


def _write_input(tmp_path, failure: Failure, get) -> str:
    path = tmp_path / f"{failure.id}.net"
    content = failure.make(get)
    if content == "folder":
        path.mkdir()
    elif isinstance(content, CurveNetwork):
        write_net(path, content)
    elif isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    return str(path)


def run_cli(argv, tmp_path, capsys):
    """``curvejax argv...`` in this process: ``(status, stderr lines)``, checking that nothing
    was written to ``tmp_path`` (beyond what was there) and that no traceback was printed."""
    before = set(tmp_path.rglob("*"))
    try:
        status = main(argv)
    except SystemExit as e:  # argparse's own exits
        status = e.code
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    assert set(tmp_path.rglob("*")) == before, "an output (or temporary) file was left behind"
    return status, err.strip().splitlines()


@pytest.mark.parametrize("failure", FAILURES, ids=[f.id for f in FAILURES])
def test_failure_is_one_error_line_status_2_and_no_output(tmp_path, capsys, request, failure):
    path = _write_input(tmp_path, failure, request.getfixturevalue)
    out = tmp_path / "out.obj"
    status, err = run_cli(["surface", path, "-o", str(out), *failure.args], tmp_path, capsys)
    assert status == 2
    assert len(err) == 1, err
    assert err[0].startswith("error: " + failure.start.format(path=path)), err[0]
    assert failure.contains in err[0]
    # The same input through the API raises the listed class.
    spacing = float(failure.args[1]) if failure.args else None
    with pytest.raises(failure.error):
        discretize(read_net(path), spacing)


def long_normal_lilium(tmp_path, lilium) -> Path:
    """``lilium.net`` with point 7's normal three times as long, written to ``tmp_path``."""
    lines = open(lilium.source).read().split("\n")
    row = lines[8].split()  # point 7
    lines[8] = " ".join(row[:3] + [repr(3 * float(v)) for v in row[3:]])
    path = tmp_path / "long.net"
    path.write_text("\n".join(lines))
    return path


def test_non_unit_normals_are_normalised_with_a_one_line_warning(tmp_path, capsys, lilium):
    """Normals of any non-zero length are data: normalised, with one warning line past 1e-3."""
    path = long_normal_lilium(tmp_path, lilium)
    with pytest.warns(UserWarning, match="point 7 has length 3"):
        np.testing.assert_allclose(read_net(path).normals, lilium.normals, rtol=0, atol=1e-15)
    out = tmp_path / "long.obj"
    assert main(["surface", str(path), "--spacing", "0.08", "-o", str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"warning: {path}: normals are not unit (point 7 has length 3); normalising them"]
    assert out.stat().st_size > 0


def test_a_failed_run_prints_its_error_alone(tmp_path, capsys, lilium):
    """A warning before the failure (non-unit normals, then a spacing far too fine) is not
    printed: the one line is the error's."""
    path = long_normal_lilium(tmp_path, lilium)
    status, err = run_cli(["surface", str(path), "--spacing", "1e-7", "-o", str(tmp_path / "x.obj")], tmp_path, capsys)
    assert status == 2 and len(err) == 1 and err[0].startswith("error: ") and "spacing 1e-07" in err[0], err


def test_failed_write_leaves_no_output(tmp_path, capsys, monkeypatch, lilium):
    """The outputs are written to temporary files, moved into place only once all are written:
    when the mesh cannot be written, no stats file is left either. (Lilium at the spacing of the
    test above: the same shapes, so nothing is compiled again.)"""
    import curvejax.io

    def refuse(path, V, F):
        raise curvejax.errors.FormatError("cannot write the file (No space left on device)", str(path))

    monkeypatch.setattr(curvejax.io, "write_mesh", refuse)
    stats = tmp_path / "s.json"
    status, err = run_cli(["surface", lilium.source, "--spacing", "0.08", "-o",
                           str(tmp_path / "s.obj"), "--stats", str(stats)], tmp_path, capsys)
    assert status == 2 and err == [f"error: {tmp_path / 's.obj'}: cannot write the file (No space "
                                   "left on device)"]


def test_terminated_run_leaves_no_temporary_file(tmp_path, capsys, monkeypatch, lilium):
    """SIGTERM halfway through writing the mesh: status 143 and nothing left behind (the
    writers' clean-up runs), and the handler before the run is back after it."""
    import os
    import signal

    import curvejax.io

    write = curvejax.io.write_mesh

    def write_then_terminate(path, V, F):
        write(path, V, F)  # the temporary file exists now
        os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(curvejax.io, "write_mesh", write_then_terminate)
    before = signal.getsignal(signal.SIGTERM)
    status, _ = run_cli(["surface", lilium.source, "--spacing", "0.08", "-o", str(tmp_path / "s.obj")],
                        tmp_path, capsys)
    assert status == 143
    assert signal.getsignal(signal.SIGTERM) is before


# -- failures the command line cannot reach ------------------------------------------------


def test_system_without_constraints():
    """surface_mesh with no constrained vertex: nothing fixes the surface in space."""
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.0]])
    F = np.array([[0, 1, 2], [1, 3, 2]])
    empty = np.zeros((0, 3))
    with pytest.raises(SolveError, match="surface_mesh needs constrained vertices: b is empty"):
        curvejax.surface_mesh(V, F, np.zeros(0, int), empty, empty)


@pytest.mark.slow
def test_cg_not_converged_through_the_cli(tmp_path, capsys):
    """A lens whose curves meet at 0.6 degrees: its sliver triangles make the biharmonic system
    so ill-conditioned that Jacobi-preconditioned CG stops at its iteration limit (measured:
    relative residual 0.0128 after 15320 iterations, 20 s); the direct solver copes."""
    path = tmp_path / "lens.net"
    write_net(path, lens(0.6, k=35))
    argv = ["surface", str(path), "--spacing", "0.025", "-o", str(tmp_path / "lens.obj")]
    status, err = run_cli(argv + ["--solver", "cg"], tmp_path, capsys)
    # the lens's back patch folds when projected and is developed: its warning is not printed
    # with the error, which is the one line
    assert status == 2 and len(err) == 1, err
    # CG raises inside the compiled solve, before the host could check the residual
    assert re.match(r"error: the CG solve did not converge: it stopped at its limit of [0-9]+ "
                    r"iterations \(relative tolerance 1e-12\); use --solver direct", err[0]), err[0]
    assert main(argv + ["--solver", "direct"]) == 0
    assert "patches [1] folded when projected" in capsys.readouterr().err  # a run that succeeds warns


def test_biharmonic_surface_far_outside_its_curves_is_refused(tmp_path, capsys, monkeypatch):
    """``V*`` of the tilted ellipsoid's sections leaves their bounding box by 0.00896 of its
    diagonal at spacing 0.1 (measured), far under ``model.MAX_OVERSHOOT`` (0.25), and surfaces. With the bound
    set under that, the same network is refused as a degenerate layout would be: one error
    line naming the patches, status 2, no output (the real case, a squeezed projection that
    ``tessellate`` now lays flat otherwise, is in tests/test_tessellate.py, slow)."""
    from curvejax import model

    net = examples.tilted_ellipsoid()[0]
    path = tmp_path / "tilted.net"
    write_net(path, net)
    out = tmp_path / "out.obj"
    argv = ["surface", str(path), "--spacing", "0.1", "--refine", "0", "-o", str(out)]
    assert main(argv) == 0 and out.exists()
    out.unlink()
    monkeypatch.setattr(model, "MAX_OVERSHOOT", 0.005)
    status, err = run_cli(argv, tmp_path, capsys)
    assert status == 2 and len(err) == 1 and not out.exists()
    assert re.match(r"error: the biharmonic surface V\* leaves the curves' bounding box by 0\.00896 of its "
                    r"diagonal at a free vertex of patch \d, so no surface made from it would be right; the "
                    r"narrowest triangle laid flat, 30 degrees, is in patch \d: check the curves", err[0]), err[0]
    with pytest.raises(SolveError, match="leaves the curves' bounding box"):
        curvejax.normals_to_vertices(net, spacing=0.1)


# -- files cut short, meshes, paths ------------------------------------------------------------


def cut_lilium(tmp_path, lilium, ending: str):
    """The lilium's file cut just after ``ending``, the last place it occurs (no line break)."""
    text = open(lilium.source).read()
    path = tmp_path / "cut.net"
    path.write_text(text[: text.rindex(ending) + len(ending)])
    return path


def test_cut_file_that_still_surfaces_warns(tmp_path, capsys, lilium):
    """Cut between two indices, curve 2 stops at 34, a sample of curve 0: a valid-looking network,
    surfaced (status 0), with one warning: the folded patch was put on a circle (its boundary's
    development folds too, since the sensor's pauses on curve 2 are fitted as single samples;
    before that the development held), and the last line has no line break, the curve on it
    maybe incomplete."""
    path = cut_lilium(tmp_path, lilium, " 344 34")
    out = tmp_path / "cut.obj"
    assert main(["surface", str(path), "-o", str(out)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    cut = ("line 409, the file's last, ends without a line break, as a file cut short does: if it "
           "was, curve 2 on that line is incomplete; check the end of the file")
    assert err == [f"warning: {path}: patches [0] folded when projected on their planes and were "
                   f"embedded on a circle instead; the surface there may be poor ({cut})"]
    assert out.stat().st_size > 0


def test_cut_file_error_points_at_the_cut(tmp_path, capsys, lilium):
    """Cut mid-number, curve 2's last index (34 of 345) is a sample of curve 0: the error is about
    curve 0 (line 405), and its one line names the cut on line 409 and curve 2 as well."""
    path = cut_lilium(tmp_path, lilium, " 338 339 34")
    status, err = run_cli(["surface", str(path), "-o", str(tmp_path / "c.obj")], tmp_path, capsys)
    assert status == 2 and len(err) == 1
    assert err[0].startswith(f"error: {path}, line 405: a segment of curve 0 (between nodes 0 and 34)")
    assert err[0].endswith("(note: line 409, the file's last, ends without a line break, as a file "
                           "cut short does: if it was, curve 2 on that line is incomplete; check "
                           "the end of the file)")


def test_file_without_a_line_break_at_its_end_warns(tmp_path, lilium):
    """Complete but for its last line break: the same network, and a warning when surfaced (the
    lilium's own file, with it, none)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        discretize(read_net(lilium.source), 0.08)
    path = tmp_path / "unterminated.net"
    path.write_text(open(lilium.source).read().rstrip("\n"))
    net = read_net(path)
    np.testing.assert_array_equal(net.points, lilium.points)
    with pytest.warns(UserWarning, match="line 409, the file's last, ends without a line break"):
        discretize(net, 0.08)


def test_too_fine_spacing_suggests_one_that_passes_every_size_guard():
    """The curves-alone guard alone would suggest 3.77e-05, which the patches' guard refuses; the
    suggestion is the spacing that passes both, rounded up so that as printed it still does."""
    from curvejax.cycles import find_cycles
    from curvejax.errors import SpacingError
    from curvejax.resample import MAX_VERTICES, resample
    from curvejax.tessellate import _AREA_PER_VERTEX, patches_area

    net = examples.sphere()
    with pytest.raises(SpacingError, match=r"use a spacing of (\S+) or more") as e:
        discretize(net, 1e-5)
    h = float(re.search(r"use a spacing of (\S+) or more", str(e.value)).group(1))
    assert h >= e.value.least
    rs = resample(net, h)  # the curves' guard passes
    area = patches_area(rs, find_cycles(rs))
    assert area / (_AREA_PER_VERTEX * h**2) <= MAX_VERTICES  # and so does the patches'
    assert area / (_AREA_PER_VERTEX * (0.99 * h) ** 2) > MAX_VERTICES / 4.2  # not far too coarse


def test_a_mesh_beyond_the_machines_memory_is_refused_before_it_is_built(monkeypatch):
    """Under the vertex bound, a spacing whose mesh would not fit in memory (here a machine of
    1 GiB; about 9e5 vertices at 8 KiB each) is refused with a spacing that fits in about half."""
    from curvejax import tessellate
    from curvejax.errors import SpacingError

    monkeypatch.setattr(tessellate, "machine_memory", lambda: 2**30)
    with pytest.raises(SpacingError, match=r"more than this machine's 1 GiB; use a spacing of (\S+) or more") as e:
        discretize(examples.sphere(), 0.004)
    h = float(re.search(r"use a spacing of (\S+) or more", str(e.value)).group(1))
    n = len(discretize(examples.sphere(), h).tessellation.V0)
    assert 0.25 * 2**30 < n * tessellate.BYTES_PER_VERTEX <= 0.6 * 2**30  # about half, curve vertices too


def test_surface_takes_a_path(lilium, tmp_path):
    s = curvejax.surface(lilium.source, spacing=0.08)
    t = curvejax.surface(lilium, spacing=0.08)
    np.testing.assert_array_equal(s.vertices, t.vertices)
    with pytest.raises(OptionError, match="a curve network must be a CurveNetwork .* or the path of "
                                          "a .net file; got int"):
        curvejax.surface(3)
