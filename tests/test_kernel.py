import math

import jax.numpy as jnp
import numpy as np
import pytest

from jisph import kernel


@pytest.mark.parametrize("h", [0.013, 1.0])
def test_normalised(h):
    # ∫W dA = 2π ∫ W r dr, by the trapezoid rule on a fine grid
    r = np.linspace(0, 2 * h, 200001)
    val = 2 * math.pi * np.trapezoid(np.asarray(kernel.w(jnp.asarray(r), h)) * r, r)
    assert abs(val - 1.0) < 1e-9


@pytest.mark.parametrize("q", [0.05, 0.3, 0.8, 1.0, 1.5, 1.95])
def test_derivatives_match_finite_differences(q):
    h = 0.02
    r = q * h
    eps = 1e-6 * h
    w = lambda x: float(kernel.w(jnp.asarray(x), h))  # noqa: E731
    dw_fd = (w(r + eps) - w(r - eps)) / (2 * eps)
    assert float(kernel.dw(jnp.asarray(r), h)) == pytest.approx(dw_fd, rel=1e-7)
    dw = lambda x: float(kernel.dw(jnp.asarray(x), h))  # noqa: E731
    d2_fd = (dw(r + eps) - dw(r - eps)) / (2 * eps)
    assert float(kernel.d2w(jnp.asarray(r), h)) == pytest.approx(
        d2_fd, rel=1e-6, abs=1e-6 * abs(d2_fd) + 1e-3
    )
    assert float(kernel.f(jnp.asarray(r), h)) == pytest.approx(
        float(kernel.dw(jnp.asarray(r), h)) / r, rel=1e-12
    )


def test_compact_support_and_values():
    h = 0.5
    r = jnp.asarray([2 * h, 2.5 * h, 10 * h])
    assert np.all(np.asarray(kernel.w(r, h)) == 0)
    assert np.all(np.asarray(kernel.dw(r, h)) == 0)
    assert np.all(np.asarray(kernel.d2w(r, h)) == 0)
    assert float(kernel.w0(h)) == pytest.approx(7 / (4 * math.pi * h * h))
    # F finite at r = 0
    assert np.isfinite(float(kernel.f(jnp.asarray(0.0), h)))


def test_lattice_sum():
    # the discrete ∫W on a unit lattice, used to normalise particle masses
    assert kernel.lattice_sum(1.3) == pytest.approx(1.0105, abs=2e-4)
    assert kernel.lattice_sum(2.0) == pytest.approx(1.0, abs=2e-3)
