"""The ``curvejax`` command line.

    curvejax tessellate IN.net -o OUT.obj [--spacing H]        the planar patches, for a look
    curvejax surface IN.net -o OUT.{obj,ply,off} [options]     the surface
    curvejax reproduce NAME|all [--quick] [--out DIR]          experiments/NAME.py
    curvejax bench [args]                                      benchmarks/bench_pipeline.py

``--example sphere|torus`` replaces ``IN.net`` with a built-in network. A bad input prints one
line ``error: ...`` on stderr and exits with status 2, leaving no output file behind.

Only the argument parser is imported at start: JAX and the pipeline are imported by the
command that needs them, so that ``--help`` and ``--version`` answer at once.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import warnings
from pathlib import Path

from .errors import CurvejaxError, FormatError, NetworkError, OptionError
from .options import ROUNDS, Options

EXAMPLES = ("sphere", "torus")

#: What ``curvejax --help`` says (plain text: argparse prints it as written).
DESCRIPTION = """\
Surface a network of 3D curves carrying normals into a triangle mesh (Stanko et al.,
"Surfacing Curve Networks with Normal Control", C&G 2016).

  curvejax surface IN.net -o OUT.obj [options]   the surface (curvejax surface --help)
  curvejax tessellate IN.net -o OUT.obj          the planar patches, each flat on its plane
  curvejax reproduce NAME|all [--quick]          a table or figure of the paper
  curvejax bench [--quick]                       timings against libigl

--example sphere|torus replaces IN.net with a built-in network. Bad input prints one line
"error: ..." and exits with status 2, writing no output."""

# The choices of the surface options with their help, written out here; tests/test_cli_help.py
# checks them against the library's (options.METHODS, ...). The defaults are Options()'s.
METHOD_HELP = {
    "ours": "energy (2) with formula (1)'s curvature from the propagated normals (the paper's method)",
    "biharmonic": "the propagated V* itself (Section 4.2 baseline)",
    "triharmonic": "triharmonic interpolation of the curves (baseline)",
    "method4": "equation (4), k = 2, as a KKT system, solved with SciPy (baseline; not differentiable)",
    "poisson": "screened Poisson of the input samples (pymeshlab, optional extra; a peer, its own mesh)",
}
SOLVER_HELP = {
    "auto": "direct on the CPU, cg on an accelerator",
    "direct": "sparse Cholesky/LDL^T (PARDISO or cholespy), factorised once",
    "cg": "conjugate gradients with a multilevel preconditioner (for accelerators)",
}
LAPLACIAN_HELP = {
    "initial": "cotangent weights of ours from the propagated surface V*",
    "planar": "from the per-patch planar triangulations, as in the paper",
}
CURVATURE_HELP = {
    "signed": "h = hvec . N*, keeps the sign in concave and saddle regions",
    "norm": "h = |hvec|, the paper's choice",
    "vector": "the target is hvec itself, its tangential part kept (what the refinement rounds take)",
}
ENERGY_HELP = {
    "area": "energy (2) weighted by the vertex areas (one factorisation fewer)",
    "uniform": "energy (2) as printed (matrix L M^-2 L)",
}
NORMALS_HELP = {
    "auto": "the input's own normals, or inferred as by initial when it has none (OBJ "
            "polylines without vn lines)",
    "given": "the input's own normals (an error if it has none)",
    "infer": "inferred from the curves (node planes, rotation-minimising frames), then optimised "
             "for a fair surface (curvejax.infer_normals); the input's own are ignored",
    "initial": "inferred from the curves alone, with no optimisation",
}
NORMALS_DEFAULT = "auto"
#: The defaults of ``curvejax surface``: :class:`~curvejax.options.Options`'s (a module without
#: JAX, so that the parser stays light).
SURFACE_DEFAULTS = Options().as_dict()


def _choice_help(what: str, choices: dict, default: str) -> str:
    return (f"{what}: " + "; ".join(f"{k}: {v}" for k, v in choices.items())
            + f" (default: {default})")


def _load(args, options: dict | None = None):
    """The network of ``args``, its normals inferred if asked (``--normals``); ``options``: the
    surface options (``_surface_options``) that ``--normals infer`` optimises through, so that the
    normals are optimised for the map that makes the output (None: the defaults)."""
    from . import examples
    from .io import read_network

    normals = args.normals
    if args.join and (args.example or Path(args.input).suffix.lower() != ".obj"):
        raise OptionError("--join applies to OBJ polyline input only")
    if args.example:
        net = getattr(examples, args.example)()
    elif Path(args.input).suffix.lower() == ".obj":
        from .polylines import read_polylines

        net = read_polylines(args.input, tolerance=args.join)
        if normals == "given" or (normals == "auto" and net.normals is not None):
            return net.network()
        # the curves' own frames: with the refinement rounds the optimised normals give surfaces
        # no closer to the shape on any network measured (README, "Polylines without normals")
        normals = "initial" if normals == "auto" else normals
    else:
        net = read_network(args.input)
    if normals in ("given", "auto"):
        return net
    from .normal_inference import INFER_STEPS, infer_normals

    if normals == "infer" and options and (reason := Options(**options).without_map()):
        raise OptionError(f"--normals infer optimises the normals through the surface's "
                          f"differentiable map, but {reason}; use --normals initial (the curves' "
                          "own frames), or options that have the map")
    # an error about the normals from here on is about normals the input did not give: say so
    args.inferred = True
    result = infer_normals(net, steps=0 if normals == "initial" else INFER_STEPS, spacing=args.spacing,
                           **(options or {}))
    print(result.describe())
    return result.network


def _add_input(p: argparse.ArgumentParser):
    p.add_argument("input", nargs="?", help="the curve network (.net), sensor data (.rawnet: "
                   "arc lengths, tangents, normals; the tangents are integrated), or OBJ polylines "
                   "(.obj with v and l lines, normals optional as one vn per v)")
    p.add_argument("--example", choices=EXAMPLES, help="a built-in network instead of a file")
    p.add_argument("-o", "--output", required=True, help="output mesh (.obj, .ply or .off)")
    p.add_argument("--spacing", type=float, default=None,
                   help="resampling distance (default: the median input sample spacing)")
    p.add_argument("--normals", choices=tuple(NORMALS_HELP), default=NORMALS_DEFAULT,
                   help=_choice_help("the input normals", NORMALS_HELP, NORMALS_DEFAULT))
    p.add_argument("--join", type=float, default=0.0, metavar="TOL",
                   help="OBJ polylines: merge vertices closer than TOL and join segments that pass "
                        "within TOL of each other into nodes (default 0: nodes only where "
                        "polylines share a vertex index)")


def _check_input(args):
    if bool(args.input) == bool(args.example):
        raise OptionError("give either an input .net file or --example, not both or neither")


def _check_outputs(*paths):
    """Refuse, before any work, outputs that cannot be written."""
    for path, suffixes in paths:
        if path is None:
            continue
        if path.endswith(("/", os.sep)):  # pathlib drops the slash: X.obj/ would write X.obj
            raise OptionError(f"{path}: ends in a slash, which names a folder; give the path of the "
                              "file to write")
        if Path(path).suffix.lower() not in suffixes:
            raise OptionError(f"{path}: the output must end in one of {', '.join(suffixes)}")
        folder = Path(path).resolve().parent
        if not folder.is_dir():
            raise OptionError(f"{path}: the folder {folder} does not exist; create it first")
        limit = _name_max(folder)
        if len(os.fsencode(Path(path).name)) > limit:
            raise OptionError(f"{path}: the file name is {len(os.fsencode(Path(path).name))} bytes long, "
                              f"longer than the {limit} that its folder allows; give a shorter name")
        if os.path.isdir(path):
            raise OptionError(f"{path}: this is a folder; give the path of the file to write")


def _name_max(folder: Path) -> int:
    """The longest file name, in bytes, that ``folder``'s file system allows (255 where it does
    not say)."""
    try:
        return os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError, AttributeError):  # not POSIX, or no such limit
        return 255


def _input_name(args) -> str:
    return Path(args.input).name if args.input else f"example {args.example}"


def _tessellate(args):
    from .io import MESH_FORMATS, write_mesh
    from .pipeline import discretize

    _check_input(args)
    _check_outputs((args.output, MESH_FORMATS), (args.render, (".png",)))
    net = _load(args)
    disc = discretize(net, args.spacing)
    V, F = disc.tessellation.flat_patches()
    outputs = [(args.output, lambda path: write_mesh(path, V, F))]
    if args.render:
        from .viz import render

        outputs.append((args.render, lambda path: render(
            path, V, F, title=f"{_input_name(args)}: planar patches, spacing "
                              f"{disc.resampling.spacing:.4g}\n{len(V)} vertices, {len(F)} faces")))
    _write_all(outputs)
    t = disc.tessellation
    print(f"{args.output}: {len(disc.cycles.loops)} patches, {t.n_constrained} curve vertices, "
          f"{len(t.V0) - t.n_constrained} free, {len(t.F)} faces")


def _surface_options(args) -> dict:
    """The options of ``curvejax surface`` that :func:`curvejax.surface` takes, by name."""
    return dict(method=args.method, solver=args.solver, soft_weight=args.soft_weight,
                laplacian=args.laplacian, curvature=args.curvature, energy=args.energy,
                refine=args.refine)


def _surface(args):
    from .io import MESH_FORMATS, write_mesh, write_text
    from .pipeline import surface

    _check_input(args)
    _check_outputs((args.output, MESH_FORMATS), (args.stats, (".json",)), (args.render, (".png",)))
    options = _surface_options(args)
    net = _load(args, options)
    s = surface(net, spacing=args.spacing, **options)
    outputs = [(args.output, lambda path: write_mesh(path, s.vertices, s.faces))]
    if args.stats:
        stats = {"input": args.input or f"example:{args.example}", "output": args.output, **s.stats()}
        outputs.append((args.stats, lambda path: write_text(path, json.dumps(stats, indent=2) + "\n")))
    if args.render:
        from .viz import render

        outputs.append((args.render, lambda path: render(
            path, s.vertices, s.faces, curves=[net.points[c.indices] for c in net.curves],
            title=f"{_input_name(args)}: {args.method}, spacing {s.spacing:.4g}\n"
                  f"{len(s.vertices)} vertices ({len(s.constrained)} on the curves), "
                  f"{len(s.faces)} faces")))
    _write_all(outputs)
    print(f"{args.output}: {len(s.vertices)} vertices ({len(s.constrained)} on the curves), "
          f"{len(s.faces)} faces, {sum(s.timings.values()):.2f} s")


def _write_all(outputs):
    """Run each ``(path, write)``, ``write`` writing to a temporary file beside ``path`` (same
    extension), and move them all onto their paths only once every one succeeded: a command that
    fails leaves no output behind, and the files it would have replaced untouched. (Each write is
    atomic itself, through ``io._atomic``; this makes the set of them all-or-nothing.)"""
    from .io import _beside

    done = []
    try:
        for path, write in outputs:
            target = Path(path)
            tmp = _beside(target, target.suffix)  # the writers read the format off the suffix
            done.append((tmp, target))
            try:
                write(tmp)
            except (CurvejaxError, OSError) as e:
                why = e.message if isinstance(e, CurvejaxError) else f"cannot write the file ({e})"
                raise FormatError(why, str(path)) from e
        for tmp, target in done:
            try:
                tmp.replace(target)
            except OSError as e:
                raise FormatError(f"cannot write the file ({e.strerror})", str(target)) from e
    finally:
        for tmp, _ in done:
            try:
                tmp.unlink(missing_ok=True)
            except OSError:  # it was never made (its name was refused): nothing to remove
                pass


#: The source checkout's folders of scripts behind ``reproduce`` and ``bench``.
_ROOT = Path(__file__).resolve().parents[1]


def scripts(folder: str) -> dict[str, Path]:
    """The runnable scripts of ``experiments/`` or ``benchmarks/``, by name."""
    return {p.stem: p for p in sorted((_ROOT / folder).glob("*.py")) if not p.stem.startswith("_")}


def _run_script(path: Path, argv: list[str]):
    """Run a script as ``__main__`` with ``argv``, as ``python path argv...`` would."""
    import importlib.util
    import runpy

    if importlib.util.find_spec("tqdm") is None:  # the scripts' progress bars
        raise OptionError(f"{path.name} needs tqdm, the optional extra of the scripts: "
                          "pip install -e '.[experiments]'")

    saved = sys.argv, list(sys.path)
    sys.argv = [str(path), *argv]
    sys.path.insert(0, str(path.parent))
    try:
        runpy.run_path(str(path), run_name="__main__")
    except SystemExit as e:
        if e.code not in (0, None):
            raise
    finally:
        sys.argv, sys.path[:] = saved


def _reproduce(args):
    found = scripts("experiments")
    if not found:
        raise OptionError(f"no experiments found in {_ROOT / 'experiments'}; reproduce runs from a "
                          "source checkout (pip install -e .)")
    names = list(found) if args.name == "all" else [args.name]
    for name in names:
        if name not in found:
            raise OptionError(f"unknown experiment {name!r}; choose one of {', '.join(found)} or all")
        print(f"== reproduce {name}", file=sys.stderr)
        _run_script(found[name], args.rest)


def _bench(args):
    found = scripts("benchmarks")
    if "bench_pipeline" not in found:
        raise OptionError(f"no benchmarks/bench_pipeline.py in {_ROOT}; bench runs from a source checkout")
    _run_script(found["bench_pipeline"], args.rest)


class OneLineParser(argparse.ArgumentParser):
    """Usage errors as one line ``error: ...`` and status 2, like every other bad input (the
    experiments' and benchmarks' scripts parse with it too, so that ``reproduce`` and ``bench``
    say so the same way)."""

    def error(self, message):
        print(f"error: {self.prog}: {message} (see --help)", file=sys.stderr)
        sys.exit(2)


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = OneLineParser(prog="curvejax", description=DESCRIPTION,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"curvejax {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("tessellate", help="the tessellated patches, each flat on its plane")
    _add_input(p)
    p.add_argument("--render", help="write a picture of the patches to this .png file")
    p.set_defaults(run=_tessellate)

    p = sub.add_parser("surface", help="surface a curve network")
    _add_input(p)
    d = SURFACE_DEFAULTS
    p.add_argument("--method", choices=tuple(METHOD_HELP), default=d["method"],
                   help=_choice_help("what to solve", METHOD_HELP, d["method"]))
    p.add_argument("--solver", choices=tuple(SOLVER_HELP), default=d["solver"],
                   help=_choice_help("linear solver", SOLVER_HELP, d["solver"]))
    p.add_argument("--soft-weight", type=float, default=d["soft_weight"],
                   help="soft curve constraints with this weight (Section 4.5); default hard")
    p.add_argument("--laplacian", choices=tuple(LAPLACIAN_HELP), default=d["laplacian"],
                   help=_choice_help("weights of energy (2) and of N*'s propagation", LAPLACIAN_HELP,
                                     d["laplacian"]))
    p.add_argument("--curvature", choices=tuple(CURVATURE_HELP), default=d["curvature"],
                   help=_choice_help("mean curvature h of formula (1)", CURVATURE_HELP,
                                     d["curvature"]))
    p.add_argument("--energy", choices=tuple(ENERGY_HELP), default=d["energy"],
                   help=_choice_help("weighting of energy (2)", ENERGY_HELP, d["energy"]))
    p.add_argument("--refine", type=int, default=d["refine"], metavar="ROUNDS",
                   help="at most this many refinement rounds after the paper's solve, each taking "
                        "the metric, N* and formula (1) from the current surface; none where the "
                        "first moves the surface little for the network's size, and they stop "
                        "once a round's step is out of proportion to the one before (0: the paper's "
                        f"surface; default: {ROUNDS} where they apply, method ours with laplacian "
                        "initial, none elsewhere)")
    p.add_argument("--stats", help="write sizes, timings and options to this .json file")
    p.add_argument("--render", help="write a picture of the surface to this .png file")
    p.set_defaults(run=_surface)

    p = sub.add_parser("reproduce", help="run a table or figure of the paper (experiments/NAME.py)")
    p.add_argument("name", help=f"one of {', '.join(scripts('experiments'))}, or all")
    p.add_argument("rest", nargs=argparse.REMAINDER, help="passed on, e.g. --quick --out DIR")
    p.set_defaults(run=_reproduce)

    p = sub.add_parser("bench", help="time the pipeline against libigl (benchmarks/bench_pipeline.py)")
    p.add_argument("rest", nargs=argparse.REMAINDER, help="passed on to the benchmark")
    p.set_defaults(run=_bench)
    return parser


def _as_flags(message: str) -> str:
    """``message`` with :func:`curvejax.surface`'s keywords as the command's flags:
    ``solver='direct'`` as ``--solver direct``, ``(refine)`` as ``(--refine)``, ``soft_weight``
    anywhere as ``--soft-weight`` (no word of a sentence), any other where it is the subject of
    a check's "NAME must ...". The checks are the library's, and name its keywords."""
    for name in (*SURFACE_DEFAULTS, "spacing"):
        flag = "--" + name.replace("_", "-")
        message = re.sub(rf"\b{name}='([^']*)'", rf"{flag} \1", message)
        message = message.replace(f"({name})", f"({flag})")
        message = re.sub(rf"\b{name}\b" if "_" in name else rf"^{name}(?= must)", flag, message)
    return message


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    print(f"warning: {message}", file=sys.stderr)


def main(argv=None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args, unknown = parser.parse_known_args(argv)
    if args.command == "bench":
        # argparse's REMAINDER does not take options that come first: pass on all that follows
        args.rest = argv[argv.index("bench") + 1:]
    elif unknown:
        parser.error(f"unrecognized arguments: {' '.join(unknown)}")
    warnings.showwarning = _one_line_warning
    previous = _on_terminate(_terminate)
    try:
        if args.command in ("surface", "tessellate"):
            # a failed run prints its error alone; one that succeeds, each warning once, after it
            with warnings.catch_warnings(record=True) as caught:
                args.run(args)
            for message in dict.fromkeys(str(w.message) for w in caught):
                print(f"warning: {message}", file=sys.stderr)
        else:  # the scripts run for minutes: their warnings as they come
            args.run(args)
    except CurvejaxError as e:
        text = str(e)
        if args.command in ("surface", "tessellate"):
            text = text.replace(e.message, _as_flags(e.message))
        note = ""
        if getattr(args, "inferred", False) and isinstance(e, NetworkError) and "normal" in e.message:
            note = (" (the normals were inferred from the curves, which the input gave without "
                    "them: give them, one vn line per v, or tag the boundary curves with g boundary)")
        print(f"error: {text}{note}", file=sys.stderr)
        return 2
    finally:
        _on_terminate(previous)
    return 0


def _terminate(signum, frame):
    # as an exception, so that the writers' clean-up runs: a killed run leaves no temporary file
    raise SystemExit(128 + signum)


def _on_terminate(handler):
    """Make ``handler`` SIGTERM's and return the one before (None, and nothing done, where
    signals cannot be set: outside the main thread)."""
    import signal

    if handler is None:
        return None
    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:
        return None


if __name__ == "__main__":
    sys.exit(main())
