"""curvejax: surfacing curve networks with normal control, differentiably, in JAX.

Implements Stanko, Hahmann, Bonneau and Saguin-Sprynski, "Surfacing Curve Networks with Normal
Control", Computers & Graphics 2016. See README.md for the pipeline and its conventions.
"""

import jax

# Biharmonic systems are far too ill-conditioned for float32: float64 before any array exists.
jax.config.update("jax_enable_x64", True)

from . import baselines, errors, examples, metrics  # noqa: E402
from .io import read_mesh, read_net, write_mesh, write_net  # noqa: E402
from .network import Curve, CurveNetwork  # noqa: E402
from .pipeline import Surface, discretize, normals_to_vertices, surface, surface_mesh  # noqa: E402
from .sensitivity import sensitivity  # noqa: E402
from .calibrate import CalibrationResult, calibrate_normals  # noqa: E402

__all__ = [
    "baselines", "errors", "examples", "metrics", "Curve", "CurveNetwork", "read_net", "write_net",
    "read_mesh", "write_mesh", "discretize", "surface", "surface_mesh", "normals_to_vertices",
    "Surface", "sensitivity", "calibrate_normals", "CalibrationResult",
]
__version__ = "0.1.0"
