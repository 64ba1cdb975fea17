"""The user options of :func:`curvejax.surface` and their one check.

:class:`Options` holds what ``surface``, ``surface_mesh``, ``normals_to_vertices`` and the
command line take besides the network and the spacing; building one checks the values and their
combinations, so that every entry point refuses the same things with the same message, before
any work. :func:`check_choice` is the one check of a named choice (here, and for the
optimisers and objectives of ``calibrate.py`` and ``normal_inference.py``).

This module imports neither JAX nor numpy: the command line's parser reads its defaults off
:class:`Options` (``cli.SURFACE_DEFAULTS``) and stays light.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

from .errors import OptionError

if TYPE_CHECKING:
    from .solvers import CG, Direct

#: Section 4.2's baselines, solved on the same mesh and constraints as ours (``baselines.py``).
BASELINES = ("biharmonic", "triharmonic", "method4")
#: Peers that make their own mesh from the network's oriented samples (``baselines.poisson``).
PEERS = ("poisson",)
#: Baselines solved on the host (SciPy) after the curvature, outside the JAX map of the normals.
HOST_BASELINES = ("method4",)
#: What ``method`` may be: energy (2) (``"ours"``), a baseline or a peer.
METHODS = ("ours",) + BASELINES + PEERS
#: Where energy (2)'s cotangent weights come from: ``V*``, or the per-patch planar
#: triangulations (the paper's).
LAPLACIANS = ("initial", "planar")
#: Energy (2)'s target from formula (1): ``h n*`` with the scalar ``h = hvec . n*`` (signed) or
#: ``|hvec|`` (the paper's), or formula (1)'s vector ``hvec`` itself, its tangential part kept
#: (``vector``, what the refinement rounds take: ``refine.ROUND_CURVATURE``).
CURVATURES = ("signed", "norm", "vector")
#: The weighting of energy (2) (``energy.py``).
ENERGIES = ("area", "uniform")
#: The refinement rounds allowed by default (``surface(refine=None)``, ``refine.py``); the
#: stopping rule (``refine.taken``) ends them sooner where they stop helping.
ROUNDS = 5


def check_choice(name: str, value, allowed) -> None:
    """Raise :class:`OptionError` unless ``value`` is one of ``allowed``, naming the option
    ``name`` and the choices."""
    if value not in allowed:
        raise OptionError(f"unknown {name} {value!r}; choose one of {', '.join(map(repr, allowed))}")


@dataclass(frozen=True)
class Options:
    """The options of :func:`curvejax.surface` (its docstring says what each does), checked
    when built; ``Options()`` holds the defaults.

    ``method`` one of :data:`METHODS`; ``solver`` a ``solvers.Direct`` or ``solvers.CG``, or
    one of ``solvers.SOLVER_NAMES`` (``solvers.solver_of`` checks it, where the solver is
    made); ``soft_weight`` None (hard constraints) or a positive weight (ours only);
    ``laplacian``, ``curvature``, ``energy`` one of :data:`LAPLACIANS`, :data:`CURVATURES`,
    :data:`ENERGIES`; ``refine`` a number of refinement rounds, or None for
    :data:`ROUNDS` where they apply (:meth:`rounds`). A peer (:data:`PEERS`) takes none of
    the others.
    """

    method: str = "ours"
    solver: str | Direct | CG = "auto"
    soft_weight: float | None = None
    laplacian: str = "initial"
    curvature: str = "signed"
    energy: str = "area"
    refine: int | None = None

    def __post_init__(self):
        check_choice("method", self.method, METHODS)
        check_choice("laplacian", self.laplacian, LAPLACIANS)
        check_choice("curvature", self.curvature, CURVATURES)
        check_choice("energy", self.energy, ENERGIES)
        if self.method in PEERS:
            other = {f.name: getattr(self, f.name) for f in fields(self)
                     if f.name != "method" and getattr(self, f.name) != f.default}
            if other:
                raise OptionError(f"method {self.method!r} takes none of the options "
                                  f"{', '.join(f'{k}={v!r}' for k, v in other.items())}; leave them at "
                                  "their defaults")
            return
        if self.soft_weight is not None:
            if self.method != "ours":
                raise OptionError("soft constraints (soft_weight) apply to method 'ours' only, not "
                                  f"{self.method!r}")
            if not _positive(self.soft_weight):
                raise OptionError("soft_weight must be a positive number (leave it out for hard "
                                  f"constraints); got {self.soft_weight}")
        rounds = self.refine
        if rounds is not None:
            if not (isinstance(rounds, numbers.Integral) and not isinstance(rounds, bool) and rounds >= 0):
                raise OptionError(f"refine must be a number of rounds, an integer >= 0; got {rounds!r}")
            if rounds and not self._rounds_apply():
                raise OptionError("refinement applies to method 'ours' with laplacian 'initial' only")

    @property
    def has_map(self) -> bool:
        """Whether the method has a differentiable JAX map (``normals_to_vertices``): not those
        solved outside JAX (SciPy, pymeshlab)."""
        return self.method not in HOST_BASELINES + PEERS

    def _rounds_apply(self) -> bool:
        return self.method == "ours" and self.laplacian == "initial"

    def without_map(self) -> str | None:
        """Why these options have no differentiable map (``normals_to_vertices``), or None:
        a method solved outside JAX, or refinement rounds asked for (``refine`` > 0) with soft
        constraints or the uniform energy. The callers add what to do instead."""
        if not self.has_map:
            return (f"method {self.method!r} is solved outside JAX (SciPy or pymeshlab) and has "
                    "no differentiable map")
        if self.refine and not self._plain():
            return ("the differentiable refinement takes hard constraints and the area energy "
                    "(the defaults)")
        return None

    def _plain(self) -> bool:
        return self.soft_weight is None and self.energy == "area"

    def rounds(self, differentiable: bool = False) -> int:
        """The number of refinement rounds allowed: ``refine``, or for ``refine=None``
        :data:`ROUNDS` where they apply (method ``"ours"`` with laplacian ``"initial"``, and
        for the ``differentiable`` map hard constraints and the area energy), else 0.

        ``differentiable``: for ``normals_to_vertices``, which refuses the options that
        :meth:`without_map` names.
        """
        if differentiable and (reason := self.without_map()):
            raise OptionError(f"{reason}; use surface() for these options")
        if self.refine is not None:
            return int(self.refine)
        if not self._rounds_apply() or (differentiable and not self._plain()):
            return 0
        return ROUNDS

    def as_dict(self) -> dict:
        """The options by name, in the order of ``surface``'s keywords (the solver as given,
        not converted: ``dataclasses.asdict`` would turn a ``solvers.CG`` into a dict)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _positive(x) -> bool:
    """Whether ``x`` is a finite number > 0 (a Python, numpy or JAX scalar)."""
    try:
        x = float(x)
    except (TypeError, ValueError):
        return False
    return math.isfinite(x) and x > 0
