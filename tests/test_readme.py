"""The README's code blocks, run as a reader would run them, so that they cannot rot.

Every ```` ```python ```` block of README.md runs on its own in a fresh interpreter, from a
stand-in for the repository root: a temporary folder holding links to the root's entries, with
``../shared`` beside it when the shared data folder exists. Files a block writes at its top level
land in that folder, not in the checkout. A block that reads ``../shared`` is skipped when the
folder is absent. Every ``curvejax ...`` line of the ```` ```bash ```` blocks must parse with the
real parser (options that no longer exist fail here); running them is the slow test.
"""

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from curvejax.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SHARED = ROOT.parent / "shared"
#: one README block: ```LANG newline BODY ``` (the fence at the start of a line)
FENCE = re.compile(r"^```(\w*)[ \t]*\n(.*?)^```[ \t]*$", re.S | re.M)


def blocks(lang: str) -> list[tuple[str, str]]:
    """``(heading, body)`` of each README block fenced as ``lang``, in order; ``heading`` is
    the title of the section it is in, plus its index, for the test ids."""
    text = README.read_text(encoding="utf-8")
    found = []
    for i, m in enumerate(FENCE.finditer(text)):
        if m.group(1) == lang:
            headings = re.findall(r"^#+ (.+)$", text[:m.start()], re.M)
            found.append((f"{i}: {headings[-1] if headings else 'top'}", m.group(2)))
    return found


PYTHON = blocks("python")


@pytest.fixture
def root(tmp_path):
    """A stand-in for the repository root (see the module docstring)."""
    here = tmp_path / "repo"
    here.mkdir()
    for entry in ROOT.iterdir():
        if entry.name not in (".git", ".venv"):
            (here / entry.name).symlink_to(entry)
    if SHARED.is_dir():
        (tmp_path / "shared").symlink_to(SHARED.resolve())
    return here


def _run(argv, cwd, timeout=300):
    env = {**os.environ, "MPLBACKEND": "Agg", "TQDM_DISABLE": "1"}
    return subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def test_the_readme_has_python_blocks():
    """The fence pattern still finds the usage block (else the test below would test nothing)."""
    assert PYTHON and any("curvejax.surface(" in body for _, body in PYTHON)


@pytest.mark.parametrize("body", [b for _, b in PYTHON], ids=[h for h, _ in PYTHON])
def test_python_block_runs_as_written(root, body):
    code = "\n".join(line.split("#")[0] for line in body.splitlines())
    if "../shared" in code and not SHARED.is_dir():
        pytest.skip(f"the block reads {SHARED}, which is absent")
    r = _run([sys.executable, "-c", body], cwd=root)
    assert r.returncode == 0, f"the README block failed:\n{body}\n--- stderr:\n{r.stderr[-3000:]}"
    if 's.save("sphere.ply")' in body:
        _check_usage_block(r.stdout, root / "sphere.ply")
    if "calibrate_sensors" in body:
        _check_sensors_block(r.stdout)


def _check_sensors_block(stdout: str):
    """The sensors block's line: the lilium's sensor loops close to rounding (their positions
    are integrated from exact tangents), the gradient has one row per sensor sample, and its own
    surface's points are fitted from the start (loss 0)."""
    import curvejax

    rule, closure, rows, cols, loss0, loss = re.fullmatch(
        r"(\w+) \[(.*)\] \((\d+), (\d+)\) (\S+) (\S+)", stdout.strip().splitlines()[-1]).groups()
    closure = [float(x.strip("' ")) for x in closure.split(",")]
    assert rule == "forward"
    assert len(closure) == 4 and max(closure) < 1e-6
    sensors = curvejax.read_sensors(SHARED / "data" / "lilium" / "lilium.rawnet")
    assert (int(rows), int(cols)) == (len(sensors.s), 3)
    assert float(loss0) == 0.0 and float(loss) == 0.0


def _check_usage_block(stdout: str, ply: Path):
    """The usage block's outputs agree with each other: the Surface it printed (sizes, not an
    array dump) is the mesh it saved, whose vertex data read back as the PLY properties."""
    from curvejax import metrics
    from curvejax.io import read_mesh

    first = stdout.splitlines()[0]
    n, c, m = map(int, re.match(r"Surface\((\d+) vertices \((\d+) on the curves, \d+ free\), "
                                r"(\d+) faces", first).groups())
    assert "array(" not in stdout and "[[" not in stdout
    V, F = read_mesh(ply)
    assert (len(V), len(F)) == (n, m)
    lines = ply.read_text().splitlines()
    start = lines.index("end_header") + 1
    data = np.loadtxt(lines[start:start + n])  # x y z constrained nx ny nz mean_curvature
    assert data[:, 3].sum() == c and np.all(data[:c, 3] == 1)  # curve vertices come first
    np.testing.assert_allclose(np.linalg.norm(data[:, 4:7], axis=1), 1.0, atol=1e-9)
    # on the unit sphere h of formula (1) is ~2 (README, "Formula (1) normalisation")
    assert abs(np.median(data[:, 7]) - 2.0) < 0.05
    assert metrics.sphere_distance(V).max() < 0.01
    fit = re.search(r"fit RMS ([\d.e+-]+) -> ([\d.e+-]+) in (\d+) steps", stdout)
    assert fit and float(fit.group(2)) < 0.5 * float(fit.group(1))


def _cli_lines() -> list[str]:
    """The ``curvejax ...`` commands of the bash blocks (each ``&&`` part on its own)."""
    lines = []
    for _, body in blocks("bash"):
        for line in body.splitlines():
            for part in line.split("#")[0].split("&&"):
                if part.strip().startswith("curvejax "):
                    lines.append(part.strip())
    return lines


def test_bash_blocks_curvejax_lines_parse():
    lines = _cli_lines()
    assert lines, "the Quick start's curvejax line is gone"
    parser = build_parser()
    for line in lines:
        args, unknown = parser.parse_known_args(shlex.split(line)[1:])
        assert not unknown or args.command == "bench", f"{line}: unknown {unknown}"


@pytest.mark.slow
def test_bash_blocks_curvejax_lines_run(root):
    """Runs them for real (the Quick start's surfaces Table 1's sphere at full size)."""
    for line in _cli_lines():
        r = _run(shlex.split(line), cwd=root, timeout=600)
        assert r.returncode == 0, f"{line}:\n{r.stderr[-3000:]}"
        for flag in ("-o", "--render", "--stats"):
            words = shlex.split(line)
            if flag in words:
                assert (root / words[words.index(flag) + 1]).stat().st_size > 0
