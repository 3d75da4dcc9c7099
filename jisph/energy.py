"""The energy budget of a step: what the fluid (and a rigid body) holds as kinetic energy, and
what the body force did to it (docs/method.md §4.1).

With fixed walls, an incompressible fluid gains kinetic energy only from the body force: the
pressure does no work on a divergence-free field and viscosity only takes energy away. So
ΔE_k − W_b, the energy the body force did not give, can only fall in the exact flow; where it
rises, the scheme has made energy (a churn, a growing mode). Per unit depth, J/m.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

__all__ = ["body_force_work", "kinetic_energy"]


def kinetic_energy(u: Array, m: Array, fluid: Array, *, body=None, spec=None) -> Array:
    """½ Σ m |u|² over the fluid particles, plus the rigid body's ½ M |V|² + ½ I ω² [J/m]
    (``body``: its :class:`~jisph.rigid.RigidBody` state, ``spec`` its BodySpec)."""
    e = 0.5 * jnp.sum(jnp.where(fluid, m * jnp.sum(u * u, axis=-1), 0.0))
    if body is not None:
        e = e + 0.5 * spec.mass * jnp.sum(body.velocity**2) + 0.5 * spec.inertia * body.omega**2
    return e


def body_force_work(g: Array, dt, r0: Array, r1: Array, u0: Array, u1: Array, m: Array,
                    fluid: Array, *, body0=None, body1=None, spec=None) -> Array:
    """The work of the body force g [m/s²] over one step [J/m]: Σ m g·(Δr − ½ Δt Δu).

    The ½ Δt Δu term makes it the work along the step's mean velocity, so a particle that only
    feels g (r¹ = r⁰ + Δt u¹, u¹ = u⁰ + Δt g) gains exactly this as kinetic energy; any other
    displacement (DS, shifting) is charged to the body force like a velocity."""
    d = (r1 - r0) - 0.5 * dt * (u1 - u0)
    w = jnp.sum(jnp.where(fluid, m * (d @ g), 0.0))
    if body0 is not None:
        dc = (body1.centre - body0.centre) - 0.5 * dt * (body1.velocity - body0.velocity)
        w = w + spec.mass * jnp.dot(dc, g)
    return w
