"""Wendland C2 kernel in 2-D (docs/method.md §3).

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


def _q(r, h, xp=jnp):
    q = r / h
    return q, xp.clip(1.0 - 0.5 * q, 0.0, None)


def w(r, h, xp=jnp) -> Array:
    """Kernel value W(r, h) [1/m²], docs/method.md §3."""
    q, s = _q(r, h, xp)
    return _alpha(h) * s**4 * (2.0 * q + 1.0)


def dw(r, h, xp=jnp) -> Array:
    """First radial derivative W'(r) = ∂W/∂r [1/m³], docs/method.md §3."""
    q, s = _q(r, h, xp)
    return -(5.0 * _alpha(h) / h) * q * s**3


def d2w(r, h, xp=jnp) -> Array:
    """Second radial derivative W''(r) [1/m⁴], docs/method.md §3."""
    q, s = _q(r, h, xp)
    return (5.0 * _alpha(h) / h**2) * s**2 * (2.0 * q - 1.0)


def f(r, h, xp=jnp) -> Array:
    """F(r) = W'(r)/r [1/m⁴], finite at r = 0 (docs/method.md §2), so coincident particles are
    safe."""
    _, s = _q(r, h, xp)
    return -(5.0 * _alpha(h) / h**2) * s**3


def w0(h) -> Array:
    """W(0, h), the self contribution to the summation density."""
    return _alpha(h)


def _lattice(h_over_dx: float, dx: float = 1.0):
    """Offsets (x, r) [m] of every other node of a square lattice of spacing dx inside 2h."""
    import numpy as np

    n = int(math.ceil(SUPPORT * h_over_dx)) + 1
    i = np.arange(-n, n + 1)
    gx, gy = np.meshgrid(i * dx, i * dx)
    x, r = gx.ravel(), np.sqrt(gx**2 + gy**2).ravel()
    keep = (r > 0) & (r < SUPPORT * h_over_dx * dx)
    return x[keep], r[keep]


def lattice_sums(h_over_dx: float, dx: float = 1.0) -> dict[str, float]:
    """Sums over the neighbours of a node of a square lattice (spacing dx [m], h = h_over_dx·dx,
    self excluded), evaluated with the kernel functions above (in NumPy, float64):
    ``w`` Σ W, ``d2w_minus_f`` Σ (W'' − W'/r), ``moment`` Σ −F x², ``lap_moment`` Σ (W'' − F) r²."""
    import numpy as np

    x, r = _lattice(h_over_dx, dx)
    h = h_over_dx * dx
    wv, fv, d2v = (np.asarray(fn(r, h, xp=np)) for fn in (w, f, d2w))
    return {
        "w": float(np.sum(wv)),
        "d2w_minus_f": float(np.sum(d2v - fv)),
        "moment": float(np.sum(-fv * x**2)),
        "lap_moment": float(np.sum((d2v - fv) * r**2)),
    }


def lattice_sum(h_over_dx: float) -> float:
    """dx² Σ W over an infinite square lattice (self included): the discrete ∫W dA.

    It is 1.0105 at h = 1.3dx, so m = ρ0 dx² would give the resting lattice a summation density
    1 % above ρ0; particle masses are divided by this sum instead (see driver.Simulation).
    """
    return lattice_sums(h_over_dx)["w"] + float(w0(h_over_dx))


def consistent_kappa(h_over_dx: float) -> float:
    """κ for which the ``hl`` Laplacian equals, on the regular lattice, the divergence of a
    gradient as the PPE's pair-sum source measures it (docs/method.md §5.3 [CHOICE]): the lattice
    moment
    of the source, −Σ V F x² (0.964 at h = 1.3dx), over that of the κ = ½ Laplacian,
    Σ V (W'' − W'/r) r²/8 (1.0195). 0.4727 at h = 1.3dx; κ = ½ leaves p 5.5 % low.
    """
    sums = lattice_sums(h_over_dx)
    vol = 1.0 / lattice_sum(h_over_dx)
    lap_moment = vol * sums["lap_moment"] / 8.0
    src_moment = vol * sums["moment"]
    return float(0.5 * src_moment / lap_moment)
