"""Shared fixtures. float64 is switched on for the whole session (validation precision);
float32 tests ask for it explicitly through the dtype argument.

Compiled steps are shared through JAX's persistent compilation cache: many tests build the same
scene with the same model, and a step compiled once (per shape and dtype) is loaded from the
cache by every later Simulation instead of being compiled again. Every compile is kept, the
small op-by-op ones too (building a simulation compiles dozens of them, and so does importing
jax-md): the workers, notebook kernels and CLI subprocesses that meet the same shapes load them.
The cache lives in ``.jax_cache/`` at the repository root (ignored by git), shared by the
pytest-xdist workers.
"""

import os
from pathlib import Path

# the cache's loader logs a harmless CPU tuning-feature mismatch on every load
os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
_CACHE = Path(os.environ.get("JISPH_TEST_JAX_CACHE", Path(__file__).parents[1] / ".jax_cache"))
jax.config.update("jax_compilation_cache_dir", str(_CACHE))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
# the same cache for the processes the tests start (notebook kernels, CLI subprocesses)
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(_CACHE))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")

import numpy as np  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture(scope="session")
def rng():
    return np.random.default_rng(1234)
