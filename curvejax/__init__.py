"""curvejax: surfacing curve networks with normal control, differentiably, in JAX.

Implements Stanko, Hahmann, Bonneau and Saguin-Sprynski, "Surfacing Curve Networks with Normal
Control", Computers & Graphics 2016. See README.md for the pipeline and its conventions.
"""

import jax

# Biharmonic systems are far too ill-conditioned for float32: float64 before any array exists.
jax.config.update("jax_enable_x64", True)

from . import errors  # noqa: E402
from .network import Curve, CurveNetwork  # noqa: E402

__all__ = ["errors", "Curve", "CurveNetwork"]
__version__ = "0.1.0"
