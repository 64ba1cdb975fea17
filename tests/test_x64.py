"""float64: ``import curvejax`` switches JAX to float64 for the whole process, whether JAX was
imported before it or not, without importing JAX itself; turning it off afterwards is an
OptionError naming the one line to add."""

import subprocess
import sys

import jax
import pytest

import curvejax
from curvejax import examples
from curvejax.errors import OptionError


def _python(code: str) -> list[str]:
    env = {k: v for k, v in __import__("os").environ.items() if k != "JAX_ENABLE_X64"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout.split()


def test_import_after_jax_switches_the_process_to_float64():
    assert _python("import jax.numpy as jnp; print(jnp.zeros(1).dtype); import curvejax; "
                   "print(jnp.zeros(1).dtype)") == ["float32", "float64"]


def test_import_before_jax_switches_it_without_importing_it():
    assert _python("import sys, curvejax; print('jax' in sys.modules); import jax.numpy as jnp; "
                   "print(jnp.zeros(1).dtype, jnp.arange(3.0).dtype)") == ["False", "float64", "float64"]


def test_x64_turned_off_afterwards_is_an_option_error():
    assert jax.config.read("jax_enable_x64")
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(OptionError, match=r"jax.config.update\('jax_enable_x64', True\)"):
            curvejax.surface(examples.sphere(), spacing=0.2)
        with pytest.raises(OptionError, match="jax_enable_x64"):
            curvejax.normals_to_vertices(examples.sphere(), spacing=0.2)
    finally:
        jax.config.update("jax_enable_x64", True)
    assert curvejax.surface(examples.sphere(), spacing=0.2).vertices.dtype == "float64"


def test_every_exported_name_and_submodule_resolves():
    """The names load on first use (so ``--help`` needs no JAX): each must still be there."""
    r = _python("import curvejax, inspect; "
                "print(all(getattr(curvejax, n) is not None for n in curvejax.__all__)); "
                "print(curvejax.pipeline.Surface is curvejax.Surface, "
                "inspect.ismodule(curvejax.solvers.direct), set(curvejax.__all__) <= set(dir(curvejax)))")
    assert r == ["True", "True", "True", "True"]
    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        curvejax.nonexistent
