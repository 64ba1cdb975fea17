"""The exceptions curvejax raises for bad input or numerical failure.

Every message says what is wrong, where (file and line, or curve and point), and what to do.
The CLI prints such an exception as one line ``error: ...`` and exits with status 2; any other
exception is a bug of ours (status 1).

    CurvejaxError
    ├── FormatError     a file that cannot be read as the format it claims
    ├── NetworkError    a readable network that cannot be surfaced
    ├── OptionError     an option value that is not allowed
    └── SolveError      a numerical failure (no convergence, no constraints)
"""

from __future__ import annotations


class CurvejaxError(ValueError):
    """Base class of every error curvejax raises on purpose."""


class FormatError(CurvejaxError):
    """A file that cannot be read: missing, not text, malformed or truncated."""

    def __init__(self, message: str, path: str | None = None, line: int | None = None):
        where = ""
        if path is not None:
            where = f"{path}" + (f", line {line}" if line is not None else "") + ": "
        super().__init__(where + message)
        self.path = path
        self.line = line


class NetworkError(CurvejaxError):
    """A well-formed network that cannot be surfaced (bad values or structure)."""


class OptionError(CurvejaxError):
    """An option (method, solver, spacing, ...) with a value that is not allowed."""


class SolveError(CurvejaxError):
    """A numerical failure: an iterative solve that did not converge, a system without constraints."""
