"""Time control: the adaptive step and landing on t_end (docs/method.md §4).

The step (:mod:`jisph.step`) and the host loops (:mod:`jisph.driver`, :mod:`jisph.ensemble`)
share these, so a run stops where its step stops advancing.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jax import Array


def end_slack(t_end: float, dtype) -> float:
    """How close to t_end [s] a run counts as finished: 8 ulps of t_end in ``dtype`` (a few
    ulps below t_end, t + Δt == t in float32, so a run must not aim closer)."""
    return 8 * float(jnp.finfo(dtype).eps) * t_end


def finished(t, t_end: float, dtype):
    """True where the time t [s] counts as t_end (host side; the step does nothing there).
    The remaining time is computed in ``dtype``, as the step computes it."""
    dt_ = np.dtype(jnp.dtype(dtype))
    return (dt_.type(t_end) - np.asarray(t, dt_)) <= end_slack(t_end, dtype)


def land_on_end(t, dt_nominal, t_end: float, dtype):
    """(active, Δt): the step shortened so that a whole number of equal steps lands on t_end,
    and inactive (it leaves the state as it is) once :func:`finished` holds."""
    remaining = t_end - t
    nsub = jnp.maximum(jnp.ceil(remaining / dt_nominal - 1e-6), 1.0)
    active = remaining > jnp.maximum(1e-9 * dt_nominal, end_slack(t_end, dtype))
    return active, jnp.where(active, remaining / nsub, dt_nominal)


def time_step(u: Array, fluid: Array, g: Array | None, *, courant: float, dx: float,
              h: float, nu: float, dt_max: float):
    """Δt = min(C_u dx/max|u|, 0.125h²/ν, 0.25 sqrt(h/|g|), Δt_max) (docs/method.md §4)."""
    umax = jnp.max(jnp.where(fluid, jnp.linalg.norm(u, axis=1), 0.0))
    tiny = jnp.asarray(1e-30, u.dtype)
    dt = jnp.minimum(courant * dx / jnp.maximum(umax, tiny), dt_max)
    if nu > 0:
        dt = jnp.minimum(dt, 0.125 * h * h / nu)
    if g is not None:
        amax = jnp.linalg.norm(g)
        dt = jnp.minimum(dt, 0.25 * jnp.sqrt(h / jnp.maximum(amax, tiny)))
    return dt
