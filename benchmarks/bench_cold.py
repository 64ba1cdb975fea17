"""Time a first ``surface()`` in a fresh process, against libigl's in a fresh process.

    python benchmarks/bench_cold.py [--runs N] [--previous DIR] [--shapes sphere spot bunny] [--out DIR]

``bench_pipeline.py`` times warm calls: compiled once beforehand. A user who runs ``curvejax
surface`` once per network pays more: the imports, the compilation of the JAX programs and the
first use of every library. Each run here starts, for every shape, fresh Python processes in
turn:

- ``ours``: ``import curvejax.pipeline``, the modules a ``surface()`` needs (seconds:
  ``imports``), then the first ``surface(net)`` (``first``: compilation, the first use of every
  library, the modules imported on first use) and a second one (``warm``) on the network;
- ``previous`` (with ``--previous DIR``, a checkout of another version, e.g. made by ``git
  worktree add DIR HEAD``): the same with ``DIR`` first on ``PYTHONPATH``;
- ``igl``: ``import igl`` and ``igl.harmonic(V, F, b, bc, k=2)`` on ours' mesh and constraints
  (saved beforehand), what a libigl script would run;
- ``cli``: the wall time of the whole ``curvejax surface NET -o OUT.obj`` process.

Medians over ``--runs`` rounds; each ratio is paired, the median over the rounds of the ratio
within a round, so that the machine's drift moves both alike. The sphere is the README's Quick
start example (``--example sphere``), the others real shapes at their default spacing
(``examples.real_shape``; skipped with a line where their data or pymeshlab is missing).
Writes DIR/bench_cold.json and DIR/bench_cold.md (default: benchmarks/results/).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import curvejax
from curvejax import examples, io
from curvejax.cli import OneLineParser
from curvejax.errors import CurvejaxError

RESULTS = Path(__file__).resolve().parent / "results"

#: what a fresh process of ours runs: the times as one JSON line on stdout
_OURS = """
import json, sys, time, warnings
warnings.simplefilter("ignore")
t0 = time.perf_counter()
import curvejax, curvejax.pipeline  # the package loads its stages when first asked
t1 = time.perf_counter()
net = curvejax.read_network(sys.argv[1])
t2 = time.perf_counter()
s = curvejax.surface(net)
t3 = time.perf_counter()
curvejax.surface(net)
t4 = time.perf_counter()
print(json.dumps(dict(imports=t1 - t0, first=t3 - t2, warm=t4 - t3, vertices=len(s.vertices),
                      file=curvejax.__file__)))
"""

#: what a fresh libigl process runs on ours' mesh and constraints
_IGL = """
import json, sys, time
t0 = time.perf_counter()
import igl
import numpy as np
t1 = time.perf_counter()
d = np.load(sys.argv[1])
t2 = time.perf_counter()
igl.harmonic(d["V"], d["F"], d["b"], d["bc"], 2)
t3 = time.perf_counter()
print(json.dumps(dict(imports=t1 - t0, first=t3 - t2)))
"""


def _network(shape: str, folder: Path) -> Path:
    """The shape's network as a ``.net`` file in ``folder``."""
    if shape == "sphere":
        net = examples.sphere()
    else:
        net = examples.real_shape(shape)[0]
    path = folder / f"{shape}.net"
    io.write_net(path, net)
    return path


def _run(code: str, arg: Path, pythonpath: str | None = None) -> dict:
    """Run ``code`` in a fresh Python on ``arg``, in ``arg``'s folder (``python -c`` puts the
    working folder first on ``sys.path``, where a checkout's own package would be found)."""
    env = dict(os.environ)
    if pythonpath is not None:
        env["PYTHONPATH"] = str(Path(pythonpath).resolve()) + os.pathsep + env.get("PYTHONPATH", "")
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", code, str(arg)], capture_output=True, text=True, env=env,
                       check=True, cwd=arg.parent)
    out = json.loads(r.stdout.strip().splitlines()[-1])
    out["process"] = time.perf_counter() - t
    return out


def _cli(net: Path, folder: Path) -> float:
    exe = Path(sys.executable).with_name("curvejax")
    t = time.perf_counter()
    subprocess.run([str(exe), "surface", str(net), "-o", str(folder / "out.obj")], capture_output=True,
                   check=True, cwd=folder)
    return time.perf_counter() - t


def bench_shape(shape: str, runs: int, previous: str | None, folder: Path) -> dict:
    net = _network(shape, folder)
    with warnings.catch_warnings():  # folded patches: timed as they are
        warnings.simplefilter("ignore", UserWarning)
        s = curvejax.surface(curvejax.read_network(net))
    b = np.asarray(s.constrained)
    mesh = folder / f"{shape}.npz"
    np.savez(mesh, V=s.vertices, F=s.faces, b=b, bc=s.vertices[b])
    rounds = []
    for _ in range(runs):
        r = dict(ours=_run(_OURS, net), igl=_run(_IGL, mesh), cli=dict(process=_cli(net, folder)))
        if previous is not None:
            r["previous"] = _run(_OURS, net, previous)
            if Path(r["previous"]["file"]).resolve() == Path(r["ours"]["file"]).resolve():
                raise SystemExit(f"--previous {previous} does not hold a curvejax package of its own")
        rounds.append(r)

    def med(who, key):
        return statistics.median(r[who][key] for r in rounds)

    def paired(who, base, key):  # the median of the ratios within each run
        return statistics.median(r[who][key] / r[base][key] for r in rounds)

    row = dict(shape=shape, vertices=rounds[0]["ours"]["vertices"], runs=runs,
               **{k: med("ours", k) for k in ("imports", "first", "warm", "process")},
               cli=med("cli", "process"),
               **{f"igl_{k}": med("igl", k) for k in ("imports", "first", "process")},
               first_over_igl=paired("ours", "igl", "first"),
               process_over_igl=paired("ours", "igl", "process"))
    if previous is not None:
        row.update(**{f"previous_{k}": med("previous", k) for k in ("imports", "first", "process")},
                   first_over_previous=paired("ours", "previous", "first"),
                   process_over_previous=paired("ours", "previous", "process"))
    return row


def markdown(rows: list[dict]) -> str:
    prev = any("previous_first" in r for r in rows)
    head = ("| shape | vertices | imports (s) | first surface (s) | warm (s) | first / warm "
            "| igl: import, harmonic (s) | first / igl harmonic | process / igl process | CLI wall (s) |")
    if prev:
        head += " previous: import, first (s) | first / previous | process / previous |"
    lines = ["Fresh processes, medians of each run's; ratios paired within a run "
             f"({rows[0]['runs'] if rows else 0} runs).", "", head, "|" + "---|" * (head.count("|") - 1)]
    for r in rows:
        line = (f"| {r['shape']} | {r['vertices']} | {r['imports']:.2f} | {r['first']:.2f} | {r['warm']:.2f} "
                f"| {r['first'] / r['warm']:.1f} | {r['igl_imports']:.2f}, {r['igl_first']:.3f} "
                f"| {r['first_over_igl']:.1f} | {r['process_over_igl']:.2f} | {r['cli']:.2f} |")
        if prev:
            line += (f" {r['previous_imports']:.2f}, {r['previous_first']:.2f} | {r['first_over_previous']:.2f} "
                     f"| {r['process_over_previous']:.2f} |")
        lines.append(line)
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = OneLineParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--shapes", nargs="+", default=["sphere", "spot", "bunny"],
                    choices=["sphere", *examples.REAL_SHAPES])
    ap.add_argument("--previous", default=None,
                    help="a checkout of another version, timed beside this one (PYTHONPATH)")
    ap.add_argument("--out", type=Path, default=RESULTS)
    a = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for shape in a.shapes:
            try:
                rows.append(bench_shape(shape, a.runs, a.previous, Path(tmp)))
            except CurvejaxError as e:  # its data or pymeshlab missing
                print(f"skipped {shape}: {e}")
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "bench_cold.json").write_text(json.dumps(dict(rows=rows), indent=2) + "\n")
    md = markdown(rows)
    (a.out / "bench_cold.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
