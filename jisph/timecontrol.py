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


#: What limited a step (StepInfo.dt_limit): the velocity (C_u dx / max|u|), the viscosity
#: (0.125 h²/ν), the body force (0.25 sqrt(h/|g|)), the scene's cap Δt_max or its fixed Δt.
LIMITS = ("velocity", "viscosity", "body force", "dt_max")

#: Default Δt floor of a run, as a fraction of the step at rest (see :func:`rest_time_step`).
DT_MIN_FRACTION = 1e-3


def time_step(u: Array, fluid: Array, g: Array | None, *, courant: float, dx: float,
              h: float, nu: float, dt_max: float):
    """(Δt, limit) with Δt = min(C_u dx/max|u|, 0.125h²/ν, 0.25 sqrt(h/|g|), Δt_max)
    (docs/method.md §4) and limit the index in :data:`LIMITS` of the smallest."""
    umax = jnp.max(jnp.where(fluid, jnp.linalg.norm(u, axis=1), 0.0))
    tiny = jnp.asarray(1e-30, u.dtype)
    inf = jnp.asarray(jnp.inf, u.dtype)
    candidates = jnp.stack([
        courant * dx / jnp.maximum(umax, tiny),
        0.125 * h * h / nu if nu > 0 else inf,
        inf if g is None else 0.25 * jnp.sqrt(h / jnp.maximum(jnp.linalg.norm(g), tiny)),
        jnp.asarray(dt_max, u.dtype),
    ])
    return jnp.min(candidates), jnp.argmin(candidates)


def rest_time_step(*, h: float, nu: float, g_max: float | None, dt_max: float) -> float:
    """The adaptive step of fluid at rest [s]: the smallest of the viscous, force and Δt_max
    limits (inf where none applies)."""
    dt = float(dt_max)
    if nu > 0:
        dt = min(dt, 0.125 * h * h / nu)
    if g_max:
        dt = min(dt, 0.25 * float(np.sqrt(h / g_max)))
    return dt


def dt_floor(physics, *, h: float, nu: float, t: float = 0.0) -> float:
    """The default Δt floor of a run [s]: :data:`DT_MIN_FRACTION` of the step at rest
    (:func:`rest_time_step`, with the body force at time t); 0 for a fixed step or where no
    limit applies at rest. physics: the scene's :class:`~jisph.physics.Physics`; h [m]; ν [m²/s]
    (the fluid's plus the model's numerical viscosity)."""
    if physics.dt is not None:
        return 0.0
    g = None if physics.gravity is None else float(np.linalg.norm(np.asarray(physics.gravity(t))))
    rest = rest_time_step(h=h, nu=nu, g_max=g, dt_max=physics.dt_max)
    return DT_MIN_FRACTION * rest if np.isfinite(rest) else 0.0
