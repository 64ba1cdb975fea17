"""The exceptions curvejax raises for bad input or numerical failure.

Every message says what is wrong, where (file and line, or curve and point), and what to do.
The CLI prints such an exception as one line ``error: ...`` and exits with status 2; any other
exception is a bug of ours (status 1).

    CurvejaxError
    ├── FormatError     a file that cannot be read as the format it claims
    ├── NetworkError    a readable network that cannot be surfaced
    ├── OptionError     an option value that is not allowed (a spacing too fine or too coarse)
    │   └── SpacingError    a spacing too fine for the size guards
    └── SolveError      a numerical failure (no convergence, no constraints)

Each carries the bare ``message`` and, where known, the ``path`` and 1-based ``line`` of the
file it is about; ``str(e)`` is ``"PATH, line LINE: MESSAGE"``.
"""

from __future__ import annotations


class CurvejaxError(ValueError):
    """Base class of every error curvejax raises on purpose."""

    def __init__(self, message: str, path: str | None = None, line: int | None = None):
        where = ""
        if path is not None:
            where = f"{path}" + (f", line {line}" if line is not None else "") + ": "
        super().__init__(where + message)
        self.message = message
        self.path = path
        self.line = line


class FormatError(CurvejaxError):
    """A file that cannot be read: missing, not text, malformed or truncated."""


class NetworkError(CurvejaxError):
    """A well-formed network that cannot be surfaced (bad values or structure).

    ``curve`` (an index into the network's curves) and ``point`` (an input point index) say what
    the error is about, so that :meth:`~curvejax.network.CurveNetwork.locate` can add the file
    and the line of that curve or point.
    """

    def __init__(self, message: str, path: str | None = None, line: int | None = None, *,
                 curve: int | None = None, point: int | None = None):
        super().__init__(message, path, line)
        self.curve = None if curve is None else int(curve)
        self.point = None if point is None else int(point)


class OptionError(CurvejaxError):
    """An option (method, solver, spacing, ...) with a value that is not allowed."""


class SpacingError(OptionError):
    """A spacing too fine for one of the size guards; ``least`` is the finest spacing that guard
    allows, so that the caller can suggest one that passes all of them."""

    def __init__(self, message: str, least: float):
        super().__init__(message)
        self.least = float(least)


class SolveError(CurvejaxError):
    """A numerical failure: an iterative solve that did not converge, a system without constraints."""
