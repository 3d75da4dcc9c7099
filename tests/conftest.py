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


# Serial seconds per test file (2-core AMD EPYC, empty cache), for the order only: the workers
# take files longest first, so that no long file starts last and leaves one core idle. A file
# not listed counts as 5 s. Used with pytest-xdist's --no-loadscope-reorder (pyproject.toml).
_FILE_SECONDS = {
    "test_rigid_body.py": 170, "test_driver.py": 134, "test_ppe.py": 121, "test_grad.py": 90,
    "test_period_two.py": 93, "test_extremes.py": 92, "test_calibrate.py": 88,
    "test_stability.py": 88, "test_ensemble.py": 66, "test_golden.py": 64,
    "test_dam_break.py": 61, "test_projection.py": 61, "test_still_water.py": 58,
    "test_table1_layouts.py": 51, "test_calibrate_square_patch.py": 47,
    "test_square_patch.py": 43, "test_hydrostatic.py": 41, "test_wall_contact.py": 40,
    "test_table1_coarse.py": 36, "test_soak.py": 35, "test_reproduce.py": 33,
    "test_body_momentum.py": 32, "test_bench.py": 30, "test_transforms.py": 26,
    "test_stages.py": 24, "test_isolated.py": 24, "test_preconditioner.py": 24,
    "test_checkpoint.py": 22, "test_imports.py": 19, "test_notebooks.py": 16,
    "test_shifting.py": 15, "test_gc.py": 14, "test_packing.py": 12,
}


def pytest_collection_modifyitems(session, config, items):
    """Longest files first (a stable sort: each file keeps its own order)."""
    items.sort(key=lambda item: -_FILE_SECONDS.get(item.path.name, 5))
