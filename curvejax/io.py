"""Reading and writing curve networks (``.net``) and triangle meshes (``.obj``, ``.off``, ``.ply``).

The ``.net`` format is described in ``net-format.md``: a point count, that many rows
``x y z nx ny nz``, a curve count, then per curve a boundary-flag line (0 or 1) and one line of
0-based point indices. Blank lines are skipped anywhere.

Readers raise :class:`~curvejax.errors.FormatError` naming the file and the 1-based line of every
malformed input. Writers are atomic: they write a temporary file beside the target and
``os.replace`` it onto the target, so a failure never leaves a partial file (the target keeps
whatever it held before). A write that the operating system refuses (missing folder, no
permission, full disk) is raised as a FormatError naming the target, chained to the OSError.
"""

from __future__ import annotations

import codecs
import gc
import os
import re
import secrets
from itertools import chain
from pathlib import Path

import numpy as np

from .errors import FormatError, OptionError
from .network import Curve, CurveNetwork, SourceLines

#: mesh file extensions that :func:`write_mesh` and :func:`read_mesh` understand.
MESH_FORMATS = (".obj", ".off", ".ply")

_COUNT = re.compile(r"\+?[0-9]+")


# -- reading ---------------------------------------------------------------------------------


def read_network(path) -> CurveNetwork:
    """Read a curve network by its suffix: ``.rawnet`` sensor data (tangents integrated,
    :func:`curvejax.sensors.read_rawnet`), ``.obj`` polylines with ``vn`` normals
    (:func:`curvejax.polylines.read_polylines`; without normals it says how to infer them),
    anything else as ``.net`` (:func:`read_net`)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".rawnet":
        from .sensors import read_rawnet  # sensors.py builds on this module's readers

        return read_rawnet(path)
    if suffix == ".obj":
        from .polylines import read_polylines  # polylines.py builds on this module's readers

        return read_polylines(path).network()
    return read_net(path)


def read_net(path) -> CurveNetwork:
    """Read a ``.net`` curve network: points ``(P,3)``, normals ``(P,3)`` and its curves.

    The network gets ``source=str(path)`` and the line numbers of its point rows and curves, so
    that its validation errors (:class:`~curvejax.errors.NetworkError`: non-finite values,
    indices out of range, dangling curves...) and those of later stages name the file and line.
    """
    name = str(path)
    rows = _read_rows(path, "a .net curve network")
    _refuse_mesh(rows, name)
    expected = "the number of {} must be one non-negative integer"
    (n_points,) = _counts(rows[0], 1, expected.format("points"), name)
    count_line = rows[0][0]

    def check_point_row(k, row):
        ln, t = row
        if len(t) == 1:  # most likely the curve count: the point count is too large
            raise FormatError(
                f"found only {k} point rows where line {count_line} announces {n_points}: this "
                "line has one number, a point row has six (x y z nx ny nz). Add the missing rows "
                "or fix the point count", name, ln)
        if len(t) != 6:
            raise FormatError(
                f"a point row has six numbers (x y z nx ny nz) but this one has {len(t)}; fix it",
                name, ln)

    block = _block(rows, 1, n_points, "point rows", count_line, name, check_point_row)
    xyzn = _numbers(block, np.float64, "a number", name).reshape(-1, 6)

    at = 1 + n_points
    if at == len(rows):
        raise FormatError(
            f"the file ends after the {n_points} point rows: the number of curves is missing. "
            "Add it, then the curves", name, rows[-1][0])
    if len(rows[at][1]) == 6:
        raise FormatError(
            "expected the number of curves (one integer) but found a row of six numbers: the file "
            f"has more point rows than the {n_points} announced on line {count_line}. Fix the "
            "point count or remove the extra rows", name, rows[at][0])
    (n_curves,) = _counts(rows[at], 1, expected.format("curves"), name)
    curves_line = rows[at][0]

    curves, curve_lines = [], []
    for c in range(n_curves):
        at += 2
        if at >= len(rows):
            raise FormatError(
                f"the file ends after {c} of the {n_curves} curves announced on line {curves_line} "
                "(each curve is a boundary-flag line and an index line). Add the missing curves "
                "or fix the curve count", name, rows[-1][0])
        (flag_line, flag), index_row = rows[at - 1], rows[at]
        if flag not in (["0"], ["1"]):
            raise FormatError(
                f"the boundary flag of curve {c} must be 0 or 1, found {_show(flag)}; fix it",
                name, flag_line)
        idx = _numbers([index_row], np.int64, "a point index (a non-negative integer)", name)[0]
        curves.append(Curve(idx, boundary=flag == ["1"]))
        curve_lines.append(index_row[0])
    if at + 1 < len(rows):
        ln = rows[at + 1][0]
        raise FormatError(
            f"unexpected data from line {ln} on, after the last of the {n_curves} curves announced "
            f"on line {curves_line}; remove it or fix the curve count", name, ln)

    lines = SourceLines(np.array([ln for ln, _ in block], dtype=np.int64),
                        np.array(curve_lines, dtype=np.int64),
                        rows[-1][0] if _ends_unterminated(path) else None)
    # a cut between two indices can leave a valid-looking curve that stops short: errors then
    # say so (CurveNetwork.locate), and so does a warning of model.discretize
    return CurveNetwork(xyzn[:, :3], xyzn[:, 3:], tuple(curves), source=name, lines=lines)


def _ends_unterminated(path) -> bool:
    """Whether the file's last byte is not a line break (every writer ends its last line)."""
    with open(path, "rb") as f:
        f.seek(0, os.SEEK_END)
        if f.tell() == 0:
            return False
        f.seek(-1, os.SEEK_END)
        return f.read(1) not in (b"\n", b"\r")


#: How the triangle meshes read_mesh knows start (an OBJ may start with any of its statements).
_MESH_STARTS = {"OFF": "OFF", "ply": "PLY", **{k: "OBJ" for k in ("v", "vn", "vt", "f", "o", "g", "s",
                                                                     "mtllib", "usemtl", "#")}}


def _refuse_mesh(rows, name):
    """A triangle mesh given where a curve network belongs: say so, and what to use instead."""
    first = rows[0][1][0]
    if first.startswith("#") and not any(t[0] in ("v", "f") for _, t in rows):
        raise FormatError("this line is a comment, and a curve network file holds none: remove it "
                          "and any other line that starts with #", name, rows[0][0])
    kind = _MESH_STARTS.get(first)
    if kind is None and Path(name).suffix.lower() in MESH_FORMATS:
        kind = Path(name).suffix[1:].upper()
    if kind is not None:
        raise FormatError(
            f"this is a triangle mesh ({kind}), not a curve network: give a .net (or .rawnet) file, "
            "or OBJ polylines (l lines) through read_network. "
            "To surface a mesh of your own with constrained vertices, call "
            "curvejax.surface_mesh(V0, F, b, positions, normals)", name, rows[0][0])


def read_mesh(path) -> tuple[np.ndarray, np.ndarray]:
    """Read a triangle mesh ``.obj``, ``.off`` or ``.ply`` (ASCII): ``V (n,3)`` float64 and
    ``F (m,3)`` int64, 0-based.

    Meant for the meshes :func:`write_mesh` writes and for reference meshes such as
    ``lilium.off``; faces that are not triangles raise :class:`~curvejax.errors.FormatError`.
    """
    name = str(path)
    parse = _MESH_READERS[_mesh_format(path)]
    # each parser gives vertex rows "x y z ..." and face rows "3 i j k ..." and its index base
    vertex_rows, face_rows, base = parse(_read_rows(path, "a triangle mesh"), name)
    for ln, t in vertex_rows:
        if len(t) < 3:
            raise FormatError(f"a vertex needs three coordinates, found {_show(t)}", name, ln)
    for ln, t in face_rows:
        if t[0] != "3":
            raise FormatError(f"a face with {t[0]} vertices: only triangle meshes can be read",
                              name, ln)
        if len(t) < 4:
            raise FormatError(f"a triangle needs three vertex indices, found {_show(t[1:])}",
                              name, ln)
    V = _numbers([(ln, t[:3]) for ln, t in vertex_rows], np.float64, "a number", name)
    F = _numbers([(ln, t[1:4]) for ln, t in face_rows], np.int64, "a vertex index", name)
    V, F = V.reshape(-1, 3), F.reshape(-1, 3) - base
    bad = np.flatnonzero(((F < 0) | (F >= len(V))).any(axis=1))
    if bad.size:
        raise FormatError(
            f"this face has a vertex index out of range (the mesh has {len(V)} vertices, numbered "
            f"from {base}); fix it", name, face_rows[bad[0]][0])
    return V, F


def _read_obj(rows, name):
    vertex_rows = [(ln, t[1:]) for ln, t in rows if t[0] == "v"]
    # "f 1/4/2 ..." holds texture and normal indices after the vertex index
    face_rows = [(ln, [str(len(t) - 1)] + [s.split("/")[0] for s in t[1:]])
                 for ln, t in rows if t[0] == "f"]
    return vertex_rows, face_rows, 1


def _read_off(rows, name):
    rows = [r for r in rows if not r[1][0].startswith("#")]
    ln, t = rows[0]
    if t[0] != "OFF":
        raise FormatError(f"an OFF file starts with the line OFF, found {_show(t)}", name, ln)
    if len(t) > 1:  # the counts may follow OFF on the same line
        counts, at = (ln, t[1:]), 1
    else:
        counts, at = (rows[1] if len(rows) > 1 else (ln, [])), 2
    nv, nf, _ = _counts(counts, 3, "the counts line must be three non-negative integers "
                        "(vertices faces edges)", name)
    vertex_rows = _block(rows, at, nv, "vertex rows", counts[0], name)
    face_rows = _block(rows, at + nv, nf, "face rows", counts[0], name)
    return vertex_rows, face_rows, 0


def _read_ply(rows, name):
    if rows[0][1] != ["ply"]:
        raise FormatError("a PLY file starts with the line ply", name, rows[0][0])
    elements = []  # (name, count, header line, property names)
    at = 1
    while at < len(rows) and rows[at][1] != ["end_header"]:
        ln, t = rows[at]
        if t[0] == "format" and t[1:2] != ["ascii"]:
            raise FormatError(f"only ASCII PLY can be read, this one is {_show(t[1:2])}", name, ln)
        if t[0] == "element":
            (n,) = _counts((ln, t[2:]), 1, "an element line is 'element NAME COUNT'", name)
            elements.append((t[1], n, ln, []))
        elif t[0] == "property" and elements:
            elements[-1][3].append(t[-1])
        at += 1
    if at == len(rows):
        raise FormatError("the header has no end_header line", name, rows[-1][0])
    at += 1
    vertex_rows, face_rows = [], []
    for elem, n, ln, props in elements:
        block = _block(rows, at, n, f"{elem} rows", ln, name)
        at += n
        if elem == "vertex":
            if not {"x", "y", "z"} <= set(props):
                raise FormatError("the vertex element has no x, y and z properties", name, ln)
            for r, t in block:
                if len(t) != len(props):
                    raise FormatError(f"a vertex row has {len(props)} values (line {ln}), this one "
                                      f"has {len(t)}; fix it", name, r)
            cols = [props.index(c) for c in "xyz"]
            vertex_rows = [(r, [t[c] for c in cols]) for r, t in block]
        elif elem == "face":
            face_rows = block  # the vertex index list must be the first property
    return vertex_rows, face_rows, 0


_MESH_READERS = {".obj": _read_obj, ".off": _read_off, ".ply": _read_ply}


def _read_text_bytes(p: Path, chunk: int = 1 << 20) -> bytes:
    """The bytes of ``p``, read in chunks up to the first that holds a NUL byte: a device or
    pipe that never ends (``/dev/zero``) is then refused as binary, not read forever."""
    parts = []
    with open(p, "rb") as f:
        while block := f.read(chunk):
            parts.append(block)
            if b"\0" in block:
                break
    return b"".join(parts)


def _read_rows(path, what: str) -> list[tuple[int, list[str]]]:
    """The non-blank lines of the text file ``path`` as ``(1-based line number, tokens)``."""
    name = str(path)
    p = Path(path)
    if p.is_dir():
        raise FormatError(f"this is a folder, not a file; give the path of {what}", name)
    try:
        data = _read_text_bytes(p)
    except FileNotFoundError:
        raise FormatError("no such file; check the path", name) from None
    except OSError as e:
        raise FormatError(f"cannot read the file ({e.strerror}); check its permissions",
                          name) from None
    data = data.removeprefix(codecs.BOM_UTF8)
    nul = data.find(b"\0")
    if nul >= 0:
        raise FormatError(f"this is not a text file (it holds NUL bytes); give {what} as text",
                          name, data.count(b"\n", 0, nul) + 1)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise FormatError(
            f"this is not UTF-8 text (byte 0x{data[e.start]:02x} cannot be decoded); give {what} "
            "as plain text", name, data.count(b"\n", 0, e.start) + 1) from None
    if "\r" in text and "\n" not in text:
        raise FormatError(f"its lines end in a carriage return alone (an old Mac convention); convert "
                          f"them to line feeds (or CRLF) and give {what} again", name, 1)
    # split on "\n" only: str.splitlines also breaks at \v, \f and others, which would shift the
    # line numbers away from those an editor shows
    # the cyclic garbage collector would rescan the growing list of token lists over and over
    # (a third of the time for 100k rows), and none of them can form a cycle
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        rows = [r for r in enumerate(map(str.split, text.split("\n")), 1) if r[1]]
    finally:
        if gc_was_enabled:
            gc.enable()
    if not rows:
        raise FormatError(f"the file is empty; expected {what}", name, 1)
    return rows


def _block(rows, start, n, what, count_line, name, check=None):
    """``rows[start:start+n]``, each passed to ``check(k, row)`` first, so that a row of the wrong
    kind is reported where it is rather than as a short file."""
    block = rows[start:start + n]
    for k, row in enumerate(block if check else ()):
        check(k, row)
    if len(block) < n:
        raise FormatError(
            f"the file ends after {len(block)} of the {n} {what} announced on line {count_line}; "
            "add the missing ones or fix the count", name, rows[-1][0])
    return block


def _numbers(rows, dtype, what, name) -> np.ndarray:
    """Rows ``[(line, tokens)]``, each of ``k`` tokens, as an array ``(n,k)`` of ``dtype``.

    A number is written in ASCII without ``_``: Python's own conversion also reads ``1_0`` as 10
    and other scripts' digits (``６``), which no other reader of these files would."""
    tokens = [t for _, t in rows]
    text = " ".join(" ".join(t) for t in tokens)
    if text.isascii() and "_" not in text:
        try:
            return np.array(tokens, dtype=dtype)
        except (ValueError, OverflowError):
            pass
    # slow path, only to find which token of which line is wrong
    for ln, t in rows:
        for j, s in enumerate(t, 1):
            try:
                if not s.isascii() or "_" in s:
                    raise ValueError(s)
                np.array(s, dtype=dtype)
            except (ValueError, OverflowError):
                raise FormatError(f"{s!r} (field {j}) is not {what}; fix it", name, ln) from None
    raise AssertionError("unreachable: every token converted on its own")


def _counts(row, n, expected: str, name) -> list[int]:
    """The ``n`` non-negative integers that make up ``row``; else say what was ``expected``."""
    ln, t = row
    if len(t) != n or not all(_COUNT.fullmatch(s) for s in t):
        raise FormatError(f"{expected}, found {_show(t)}; fix this line", name, ln)
    return [int(s) for s in t]


def _show(tokens) -> str:
    s = " ".join(tokens)
    return repr(s if len(s) <= 40 else s[:37] + "...")


# -- writing ---------------------------------------------------------------------------------


def write_net(path, net: CurveNetwork, digits: int | None = None) -> None:
    """Write ``net`` as a ``.net`` file, atomically.

    ``digits=None`` writes every float with 17 significant digits, so that :func:`read_net` gets
    back the same bits; an integer writes fixed ``%+.{digits}f`` like ``lilium.net`` (``digits=8``).
    """
    if digits is None:
        fmt = "%.17g"
    elif isinstance(digits, (int, np.integer)) and not isinstance(digits, bool) and digits >= 0:
        fmt = f"%+.{int(digits)}f"
    else:
        raise OptionError(f"digits must be None or a non-negative integer, got {digits!r}")
    _atomic_write(path, _net_lines(net, fmt))


def _net_lines(net, fmt):
    # the layout of lilium.net: a leading space, two between numbers
    yield f"{len(net.points)}\n"
    yield from _formatted(" " + "  ".join([fmt] * 6) + "\n", np.hstack([net.points, net.normals]))
    yield f"{len(net.curves)}\n"
    for c in net.curves:
        yield f"{int(c.boundary)}\n"
        yield " " + " ".join(map(str, c.indices.tolist())) + "\n"


def write_mesh(path, V, F=None, *, vertex_data: dict | None = None) -> None:
    """Write the triangle mesh ``V (n,3)`` float, ``F (m,3)`` int 0-based, atomically, in the
    format of the extension: ``.obj``, ``.off`` or ``.ply`` (ASCII, float64 coordinates).
    ``write_mesh(path, surface)`` writes a :class:`~curvejax.pipeline.Surface`'s mesh
    (``surface.save(path)`` adds its per-vertex data).

    ``vertex_data`` (``.ply`` only): name -> ``(n,)`` array, written as vertex properties after
    ``x y z`` (integer arrays as ``int``, or ``uchar`` if ``uint8``; others ``double``).
    Coordinates and data are written with 17 significant digits, so they read back bit-exactly.
    """
    ext = _mesh_format(path)
    if F is None:
        if not (hasattr(V, "vertices") and hasattr(V, "faces")):
            raise OptionError("write_mesh(path, V, F) needs the faces F, or a Surface as "
                              "write_mesh(path, surface)")
        V, F = V.vertices, V.faces
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F)
    F = F.reshape(0, 3) if F.size == 0 else F
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
        raise ValueError(f"write_mesh needs V (n,3) and F (m,3), got {V.shape} and {F.shape}")
    if F.size and (not np.issubdtype(F.dtype, np.integer) or F.min() < 0 or F.max() >= len(V)):
        raise ValueError(f"F must hold integer vertex indices 0..{len(V) - 1}")
    if vertex_data:
        if ext != ".ply":
            raise OptionError(f"{path}: per-vertex data can only be written to .ply; use a .ply "
                              "path, or Surface.save, which writes a side file for .obj and .off")
        columns = {k: np.asarray(v).reshape(-1) for k, v in vertex_data.items()}
        for k, v in columns.items():
            if len(v) != len(V) or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", k) or k in ("x", "y", "z"):
                raise OptionError(f"vertex_data {k!r}: need a name other than x, y, z and "
                                  f"{len(V)} values (one per vertex), got {len(v)}")
        _atomic_write(path, _ply_lines(V, F.astype(np.int64), columns))
        return
    _atomic_write(path, _MESH_WRITERS[ext](V, F.astype(np.int64)))


def _obj_lines(V, F):
    return chain(_formatted("v %.17g %.17g %.17g\n", V), _formatted("f %d %d %d\n", F + 1))


def _off_lines(V, F):
    return chain([f"OFF\n{len(V)} {len(F)} 0\n"], _formatted("%.17g %.17g %.17g\n", V),
                 _formatted("3 %d %d %d\n", F))


def _ply_lines(V, F, columns: dict | None = None):
    columns = columns or {}
    types = {k: "uchar" if v.dtype == np.uint8 else
             "int" if np.issubdtype(v.dtype, np.integer) or v.dtype == bool else "double"
             for k, v in columns.items()}
    header = (
        "ply\nformat ascii 1.0\ncomment written by curvejax\n"
        f"element vertex {len(V)}\nproperty double x\nproperty double y\nproperty double z\n"
        + "".join(f"property {t} {k}\n" for k, t in types.items())
        + f"element face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    if columns:
        fmt = " ".join(["%.17g"] * 3 + ["%.17g" if t == "double" else "%d" for t in types.values()]) + "\n"
        rows = np.column_stack([V.astype(object)] + [v.astype(object) for v in columns.values()])
        vertices = (fmt % tuple(r) for r in rows.tolist())
    else:
        vertices = _formatted("%.17g %.17g %.17g\n", V)
    return chain([header], vertices, _formatted("3 %d %d %d\n", F))


_MESH_WRITERS = {".obj": _obj_lines, ".off": _off_lines, ".ply": _ply_lines}


def _formatted(fmt, A):
    return (fmt % tuple(r) for r in A.tolist())


def _mesh_format(path) -> str:
    ext = Path(path).suffix.lower()
    if ext not in MESH_FORMATS:
        raise OptionError(
            f"{path}: unknown mesh format {ext or '(no extension)'!r}; use one of "
            + ", ".join(MESH_FORMATS))
    return ext


def _atomic_write(path, lines) -> None:
    """Write the strings ``lines`` to ``path`` through a temporary file in the same folder,
    renamed onto ``path`` only once complete; on any error the temporary file is removed."""
    _atomic(path, lambda f: f.writelines(lines), text=True)


def write_npz(path, arrays: dict) -> None:
    """``numpy.savez`` of ``arrays`` (name -> array) to ``path``, atomically (as
    :func:`write_mesh`)."""
    _atomic(path, lambda f: np.savez(f, **arrays), text=False)


def _atomic(path, write, text: bool) -> None:
    """``write(f)`` into a temporary file beside ``path`` (text or binary), renamed onto
    ``path`` once complete; on any error the temporary file is removed, and an OSError is
    raised as a FormatError naming ``path``."""
    target = Path(path)
    tmp = _beside(target)
    try:
        # os.open with 0o666 lets the umask set the mode, as for any new file (mkstemp: 0o600)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        f = os.fdopen(fd, "w", encoding="utf-8", newline="\n") if text else os.fdopen(fd, "wb")
        try:
            with f:
                write(f)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, target)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
    except OSError as e:
        raise FormatError(
            f"cannot write the file ({e.strerror}); check that its folder exists and is writable",
            str(path)) from e


def _beside(target: Path, suffix: str = "") -> Path:
    """A fresh hidden name for a temporary file in the folder of ``target`` (so that the rename
    onto it stays on one file system), ending in ``suffix``."""
    # the name's first 200 characters: with the token, within the file systems' 255 bytes
    return target.with_name(f".{target.name[:200]}.{secrets.token_hex(6)}.tmp{suffix}")


def write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (see :func:`write_mesh`), for JSON and reports."""
    _atomic_write(path, [text])
