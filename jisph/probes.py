"""Recorded quantities: pressure probes, fluid extents and rigid-body quantities.

:func:`make_probe_values` checks a scene's probes once and returns the pure function the
time loop applies to every new state, ``values(particles, body) -> (n_probes,)``, in the
order the probes were given.
"""

from __future__ import annotations

from collections.abc import Callable

import jax.numpy as jnp
import numpy as np

from jisph import operators as ops
from jisph import rigid
from jisph.physics import FLUID_QUANTITIES, Probe
from jisph.state import Particles


def make_probe_values(
    probes: tuple[Probe, ...],
    *,
    fluid: jnp.ndarray,
    in_ppe: jnp.ndarray,
    h: float,
    rho0: float,
    has_body: bool,
    dtype,
) -> Callable:
    """``values(p, body_state=None)``: each probe's value for the particles ``p``.

    fluid: the fluid mask; in_ppe: particles whose pressure a point probe may interpolate
    (with the walls); h: smoothing length [m]; rho0 [kg/m³]: the walls' density in the
    interpolation volumes. Raises ValueError for a probe that cannot be evaluated.
    """
    fluid_probes = [p for p in probes if p.quantity in FLUID_QUANTITIES]
    for p in fluid_probes:
        if p.region is None or len(p.region) != 4:
            raise ValueError(f"probe {p.name!r}: quantity {p.quantity!r} needs a region "
                             "(x_min, y_min, x_max, y_max)")
    body_probes = [
        p for p in probes if p.quantity != "pressure" and p.quantity not in FLUID_QUANTITIES
    ]
    if body_probes and not has_body:
        raise ValueError(f"probe {body_probes[0].name!r} records a body quantity: no body")
    for p in body_probes:
        if p.quantity not in rigid.BODY_QUANTITIES:
            raise ValueError(
                f"probe {p.name!r}: quantity = {p.quantity!r} is not one of pressure, "
                + ", ".join(FLUID_QUANTITIES + rigid.BODY_QUANTITIES)
            )
    pressure_probes = [(i, p) for i, p in enumerate(probes) if p.quantity == "pressure"]
    probe_idx = [p.index for _, p in pressure_probes if p.point is None]
    probe_pts = [p.point for _, p in pressure_probes if p.point is not None]
    order = (
        [i for i, p in pressure_probes if p.point is None]
        + [i for i, p in pressure_probes if p.point is not None]
        + [i for i, p in enumerate(probes) if p.quantity in FLUID_QUANTITIES]
        + [i for i, p in enumerate(probes) if p in body_probes]
    )
    inverse_order = np.argsort(order)

    def values(p: Particles, body_state: rigid.RigidBody | None = None):
        vals = []
        if probe_idx:
            vals.append(p.p[jnp.asarray(probe_idx)])
        if probe_pts:
            vol = p.m / jnp.where(fluid, p.rho, rho0)
            vals.append(
                ops.interpolate(jnp.asarray(probe_pts, dtype), p.r, p.p, vol, h, in_ppe | ~fluid)
            )
        for q in fluid_probes:
            x0, y0, x1, y1 = q.region
            inside = fluid & (p.r[:, 0] >= x0) & (p.r[:, 0] <= x1)
            inside = inside & (p.r[:, 1] >= y0) & (p.r[:, 1] <= y1)
            col = 0 if q.quantity == "max_x" else 1
            lowest = x0 if col == 0 else y0
            ext = jnp.max(jnp.where(inside, p.r[:, col], lowest))
            vals.append(jnp.reshape(ext - q.offset, (1,)))
        if body_probes:
            vals.append(
                jnp.stack([rigid.quantity(body_state, q.quantity) - q.offset for q in body_probes])
            )
        if not vals:
            return jnp.zeros((0,), dtype)
        return jnp.concatenate(vals)[jnp.asarray(inverse_order)]

    return values
