"""Shared fixtures. float64 is switched on for the whole session (validation precision);
float32 tests ask for it explicitly through the dtype argument."""

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture(scope="session")
def rng():
    return np.random.default_rng(1234)
