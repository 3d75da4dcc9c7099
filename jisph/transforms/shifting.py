"""Fickian particle shifting (Lind et al. 2012), a light regulariser of particle order.

Not part of the paper's method: an optional transform (Model.shifting) used to study the
free-surface and wall instabilities of MODEL1/MODEL2.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from jisph.operators import Pairs, gather, grad_w


def particle_shift(
    r: Array,
    u: Array,
    *,
    pr: Pairs,
    volume: Array,
    surface: Array,
    movable: Array,
    h: float,
    dt: Array,
    coefficient: float,
    max_shift: float,
) -> Array:
    """r + δr with δr = −A h |u_i| Δt ∇C_i, ∇C_i = Σ_j V_j ∇_iW_ij (Lind et al. 2012 eq. 10).

    Surface particles do not shift: Lind et al. keep only the tangential part there, and with the
    normal taken from ∇C itself that part is zero. |δr| is capped at ``max_shift`` [m];
    particles that are not ``movable`` stay put.
    """
    grad_c = jnp.sum(gather(volume, pr.j)[..., None] * grad_w(pr), axis=1)
    speed = jnp.sqrt(jnp.sum(u * u, axis=1))
    dr = -(coefficient * h * dt) * speed[:, None] * grad_c
    dr = jnp.where(surface[:, None], 0.0, dr)
    mag2 = jnp.sum(dr * dr, axis=1)
    mag = jnp.sqrt(jnp.where(mag2 > 0, mag2, 1.0))
    scale = jnp.where(mag2 > max_shift**2, max_shift / mag, 1.0)
    return jnp.where(movable[:, None], r + scale[:, None] * dr, r)
