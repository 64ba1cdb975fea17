"""curvejax: surfacing curve networks with normal control, differentiably, in JAX.

Implements Stanko, Hahmann, Bonneau and Saguin-Sprynski, "Surfacing Curve Networks with Normal
Control", Computers & Graphics 2016. See README.md for the pipeline and its conventions.

**Importing curvejax switches JAX to float64 for the whole process** (``jax_enable_x64``), for
every JAX computation of the host program, not only curvejax's: the biharmonic systems and
formula (1)'s differences of nearly equal normals need float64 (README, "float64"). If JAX is
already imported the switch is ``jax.config.update("jax_enable_x64", True)``; if not, it is the
environment variable ``JAX_ENABLE_X64=1``, which JAX reads when it is first imported (and which
child processes inherit), so that ``import curvejax`` itself stays light. Turning x64 off
afterwards makes curvejax's functions raise :class:`~curvejax.errors.OptionError`.

The names below are imported on first use (PEP 562), so the command line's ``--help`` pays for
no JAX import. Besides the user API (``surface``, ``surface_mesh``, ``normals_to_vertices``,
their :class:`Options` and the solvers ``Direct`` and ``CG``) they include the method's middle
layer (``model.py``: ``discretize``, ``Problem``, ``build_model``, ``Model`` and the JAX stages
``propagated_normals``, ``target_curvature_vectors``, ``optimal_vertices``,
``vertices_from_normals``), for research use.
"""

import importlib
import importlib.util
import os
import sys

if "jax" in sys.modules:
    sys.modules["jax"].config.update("jax_enable_x64", True)
else:
    os.environ["JAX_ENABLE_X64"] = "1"

#: exported name -> the submodule it comes from
_EXPORTS = {
    "read_mesh": "io", "read_net": "io", "write_mesh": "io", "write_net": "io",
    "Curve": "network", "CurveNetwork": "network",
    "Surface": "pipeline", "NormalsToVertices": "pipeline",
    "normals_to_vertices": "pipeline", "surface": "pipeline", "surface_mesh": "pipeline",
    "Options": "options", "Direct": "solvers", "CG": "solvers",
    # the middle layer (model.py), for research use
    "Discretization": "model", "discretize": "model", "Problem": "model", "Model": "model",
    "build_model": "model", "propagated_normals": "model", "target_curvature_vectors": "model",
    "optimal_vertices": "model", "vertices_from_normals": "model", "evaluate": "model",
    "solve_problem": "model",
    "sensitivity": "jacobians",
    "CalibrationResult": "calibrate", "calibrate_normals": "calibrate",
    "read_network": "io", "read_rawnet": "sensors", "read_sensors": "sensors",
    "SensorsToVertices": "sensor_fit", "calibrate_sensors": "sensor_fit",
    "Polylines": "polylines", "read_polylines": "polylines", "write_polylines": "polylines",
    "InferenceResult": "normal_inference", "infer_normals": "normal_inference",
    "initial_normals": "normal_inference",
}
_SUBMODULES = ("baselines", "errors", "examples", "metrics", "viz", "sensors")

__all__ = [
    "baselines", "errors", "examples", "metrics", "Curve", "CurveNetwork", "read_net", "write_net",
    "read_mesh", "write_mesh", "discretize", "surface", "surface_mesh", "normals_to_vertices",
    "Surface", "NormalsToVertices", "sensitivity", "calibrate_normals", "CalibrationResult",
    "sensors", "read_network", "read_rawnet", "read_sensors", "SensorsToVertices", "calibrate_sensors",
    "Polylines", "read_polylines", "write_polylines", "InferenceResult", "infer_normals",
    "initial_normals", "Options", "Direct", "CG", "Discretization", "Problem", "Model", "build_model",
    "propagated_normals", "target_curvature_vectors", "optimal_vertices", "vertices_from_normals",
    "evaluate", "solve_problem",
]
__version__ = "0.1.0"


def __getattr__(name):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    elif name in _SUBMODULES or (not name.startswith("__")
                                 and importlib.util.find_spec(f"{__name__}.{name}") is not None):
        # any submodule, as after the eager imports of before (curvejax.pipeline.X)
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))


def require_x64():
    """Raise :class:`~curvejax.errors.OptionError` unless JAX computes in float64 (see the
    module docstring); called where curvejax builds its JAX arrays."""
    import jax

    if not jax.config.read("jax_enable_x64"):
        from .errors import OptionError

        raise OptionError("JAX's float64 mode is off (jax_enable_x64 was set to False after "
                          "import curvejax); curvejax needs it: call "
                          "jax.config.update('jax_enable_x64', True) before using curvejax")
