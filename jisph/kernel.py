"""Wendland C2 kernel in 2-D (SPEC §3).

All functions take the distance ``r`` [m] and the smoothing length ``h`` [m];
the support radius is ``2h``. Values vanish identically outside the support.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
from jax import Array

SUPPORT = 2.0  # support radius in units of h


def _alpha(h) -> Array:
    return 7.0 / (4.0 * math.pi * h * h)


def _q(r, h):
    q = r / h
    return q, jnp.clip(1.0 - 0.5 * q, 0.0, None)


def w(r, h) -> Array:
    """Kernel value W(r, h) [1/m²], SPEC §3."""
    q, s = _q(r, h)
    return _alpha(h) * s**4 * (2.0 * q + 1.0)


def dw(r, h) -> Array:
    """First radial derivative W'(r) = ∂W/∂r [1/m³], SPEC §3."""
    q, s = _q(r, h)
    return -(5.0 * _alpha(h) / h) * q * s**3


def d2w(r, h) -> Array:
    """Second radial derivative W''(r) [1/m⁴], SPEC §3."""
    q, s = _q(r, h)
    return (5.0 * _alpha(h) / h**2) * s**2 * (2.0 * q - 1.0)


def f(r, h) -> Array:
    """F(r) = W'(r)/r [1/m⁴], finite at r = 0 (SPEC §2), so coincident particles are safe."""
    _, s = _q(r, h)
    return -(5.0 * _alpha(h) / h**2) * s**3


def w0(h) -> Array:
    """W(0, h), the self contribution to the summation density."""
    return _alpha(h)


def lattice_sum(h_over_dx: float) -> float:
    """dx² Σ W over an infinite square lattice (self included): the discrete ∫W dA.

    It is 1.0105 at h = 1.3dx, so m = ρ0 dx² would give the resting lattice a summation density
    1 % above ρ0; particle masses are divided by this sum instead (see driver.Simulation).
    """
    import numpy as np

    n = int(math.ceil(SUPPORT * h_over_dx)) + 1
    i = np.arange(-n, n + 1)
    gx, gy = np.meshgrid(i, i)
    q = np.sqrt(gx**2 + gy**2) / h_over_dx
    s = np.clip(1.0 - 0.5 * q, 0.0, None)
    return float(np.sum(7.0 / (4.0 * math.pi * h_over_dx**2) * s**4 * (2 * q + 1)))


def consistent_kappa(h_over_dx: float) -> float:
    """κ for which the ``hl`` Laplacian equals, on the regular lattice, the divergence of a
    gradient as the PPE's pair-sum source measures it (SPEC §5.3 [CHOICE]): the lattice moment
    of the source, −Σ V F x² (0.964 at h = 1.3dx), over that of the κ = ½ Laplacian,
    Σ V (W'' − W'/r) r²/8 (1.0195). 0.4727 at h = 1.3dx; κ = ½ leaves p 5.5 % low.
    """
    import numpy as np

    n = int(math.ceil(SUPPORT * h_over_dx)) + 1
    i = np.arange(-n, n + 1)
    gx, gy = np.meshgrid(i, i)
    x = gx.ravel().astype(float)
    r = np.sqrt(gx**2 + gy**2).ravel().astype(float)
    keep = r > 0
    x, r = x[keep], r[keep]
    h = h_over_dx
    q = r / h
    s = np.clip(1.0 - 0.5 * q, 0.0, None)
    alpha = 7.0 / (4.0 * math.pi * h * h)
    fr = -(5.0 * alpha / h**2) * s**3
    d2 = (5.0 * alpha / h**2) * s**2 * (2.0 * q - 1.0)
    vol = 1.0 / lattice_sum(h_over_dx)
    lap_moment = vol * np.sum((d2 - fr) * r**2) / 8.0
    src_moment = -vol * np.sum(fr * x**2)
    return float(0.5 * src_moment / lap_moment)
