"""Rigid bodies made of particles, coupled to the fluid (docs/method.md §9.3).

Coupling [CHOICE, docs/method.md §9.3], ``BodySpec.coupling``: **"force"** (default) or
**"passive"**.

"passive" (the passively moving solid of Koshizuka et al. 1998): every body particle is solved
with the fluid, as fluid, through the predictor, the PPE and the corrector; the body then takes
the total of the corrector's pressure forces on its particles, F = −Σ_b m_b ⟨∇p/ρ⟩_b, and
Newton's law with its own mass, and its particles are put back on the rigid motion. The PPE sees
the body as fluid of density ρ0, so for ρ_b ≠ ρ0 the pressure around it is that of a body that
moves like water for one step; the comparison of the two couplings is in docs/validation.md
(*Rigid body*).

"force": A body is a moving wall: its outer
particle layer takes part in the PPE like a wall particle, its inner layers are dummies that
carry the docs/method.md §6.2 extrapolation p_d = p_w + ρ0 (b − a_w)·(r_d − r_w), so the fluid sees
a full
kernel support. After the PPE, the pressure force of the fluid on the body,

    F = −Σ_{b ∈ body} Σ_{j ∈ fluid} m_b m_j (p_b/ρ0² + p_j/ρ_j²) ∇_b W_bj ,

(in practice the reaction to the fluid–body pair terms, see :func:`reaction_force`: with the
CISPH gradient those the corrector used, so action equals reaction pair by pair; with GC the
conservative ones by default, ``Model.body_reaction``; DS adds the reaction of its pushes,
:func:`apply_impulse`) and its
torque about the centre drive Newton's law for the constrained degrees of freedom (x, y,
rotation), selected by a mask. Viscous forces are left out (ν = 1e-6 m²/s: Re ≫ 1).

Partitioned coupling of a light body (here the added mass is about the body mass) is prone to
the added-mass instability; ``added_mass`` > 0 turns the update into
(M + m*) a^{n+1} = F + M b + m* a^n, a first-order filter on the acceleration whose time
constant m* Δt/M is a few steps (nothing on the 0.6 s heave period) and which is exact whenever
the acceleration is steady.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import Array

DOFS = ("x", "y", "rotation")
COUPLINGS = ("force", "passive")


@dataclass(frozen=True, kw_only=True)
class BodySpec:
    """Static description of one rigid body (per unit depth, SI).

    mass [kg/m] and inertia [kg m²/m] about ``centre`` (the initial centre of mass [m]);
    dof: which of (x, y, rotation) are free (all False: a fixed body whose force is measured);
    added_mass [kg/m] and added_inertia [kg m²/m]: the stabilising filter weights (module
    docstring), ≥ 0; velocity [m/s] and omega [rad/s]: the initial motion; coupling:
    ``"force"`` (a moving wall, default) or ``"passive"`` (solved as fluid, then rigidified).
    """

    mass: float
    inertia: float
    centre: tuple[float, float]
    dof: tuple[bool, bool, bool] = (False, True, False)
    added_mass: float = 0.0
    added_inertia: float = 0.0
    velocity: tuple[float, float] = (0.0, 0.0)
    omega: float = 0.0
    coupling: str = "force"

    def __post_init__(self):
        if self.coupling not in COUPLINGS:
            raise ValueError(
                f"coupling = {self.coupling!r} is not one of {', '.join(COUPLINGS)}"
            )
        if not self.mass > 0:
            raise ValueError(f"mass = {self.mass} must be > 0 (kg/m)")
        if not self.inertia > 0:
            raise ValueError(f"inertia = {self.inertia} must be > 0 (kg m²/m)")
        if len(self.dof) != 3 or not all(isinstance(d, bool | np.bool_) for d in self.dof):
            raise ValueError(f"dof = {self.dof} must be three booleans for {DOFS}")
        if self.added_mass < 0 or self.added_inertia < 0:
            raise ValueError(
                f"added_mass = {self.added_mass} and added_inertia = {self.added_inertia} "
                "must be >= 0"
            )
        if len(self.centre) != 2 or len(self.velocity) != 2:
            raise ValueError("centre and velocity must be 2-vectors")


class RigidBody(NamedTuple):
    """Traced body state (a pytree carried in SimState.body).

    centre [m] (2,); theta [rad]; velocity [m/s] (2,); omega [rad/s]; accel: last
    (a_x, a_y, α) [m/s², rad/s²]; force [N/m] (2,) and torque [N m/m]: the fluid's last
    action on the body; offset: body-frame particle positions relative to the centre [m] (Nb, 2).
    """

    centre: Array
    theta: Array
    velocity: Array
    omega: Array
    accel: Array
    force: Array
    torque: Array
    offset: Array


def initial_body(spec: BodySpec, r_body: np.ndarray, dtype) -> RigidBody:
    """Body state at rest (or at ``spec``'s initial motion) with particles at ``r_body`` [m]."""
    c = jnp.asarray(spec.centre, dtype)
    return RigidBody(
        centre=c,
        theta=jnp.asarray(0.0, dtype),
        velocity=jnp.asarray(spec.velocity, dtype),
        omega=jnp.asarray(spec.omega, dtype),
        accel=jnp.zeros(3, dtype),
        force=jnp.zeros(2, dtype),
        torque=jnp.asarray(0.0, dtype),
        offset=jnp.asarray(r_body, dtype) - c,
    )


def _rotate(v: Array, theta: Array) -> Array:
    c, s = jnp.cos(theta), jnp.sin(theta)
    return jnp.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]], axis=1)


def _cross_z(omega: Array, v: Array) -> Array:
    """ω ẑ × v for v (n, 2)."""
    return omega * jnp.stack([-v[:, 1], v[:, 0]], axis=1)


def kinematics(body: RigidBody) -> tuple[Array, Array]:
    """Positions [m] and velocities [m/s] of the body particles, rigidly from the body state."""
    rel = _rotate(body.offset, body.theta)
    return body.centre + rel, body.velocity + _cross_z(body.omega, rel)


def point_acceleration(body: RigidBody) -> Array:
    """Acceleration [m/s²] of each body particle: a + α × rel − ω² rel (last step's a, α)."""
    rel = _rotate(body.offset, body.theta)
    return body.accel[:2] + _cross_z(body.accel[2], rel) - body.omega**2 * rel


def predict(body: RigidBody, dt: Array) -> RigidBody:
    """The body moved with its level-n velocity over dt (the predictor's r*, docs/method.md §4 step
    2)."""
    return body._replace(
        centre=body.centre + dt * body.velocity, theta=body.theta + dt * body.omega
    )


def reaction_force(
    coef: Array,
    gw: Array,
    m: Array,
    *,
    j: Array,
    body: Array,
    fluid: Array,
    r: Array,
    centre: Array,
) -> tuple[Array, Array]:
    """Force [N/m] (2,) and torque [N m/m] of the fluid's pressure on the body (docs/method.md
    §9.3).

    The corrector gives fluid particle i the acceleration −Σ_j c_ij L_i∇_iW_ij, whichever
    gradient the model uses (coef: the (N, K) pair coefficients c_ij; gw: L_i∇_iW_ij, (N, K, 2)).
    The body takes the reaction of the terms whose j is one of its particles,
    F = Σ_{i ∈ fluid} Σ_{j ∈ body} m_i c_ij L_i∇_iW_ij, applied at r_j: exactly the momentum
    the corrector removes from the fluid through the body, pair by pair. L_i (the fluid's
    correction matrix) matters: with L = I the lattice sum Σ V_j ∇W ⊗ r_ji is ≈ 0.93 I at
    h = 1.3 dx and the buoyancy of a hydrostatic field comes out 7 % short.
    j: (N, K) neighbour index; body, fluid: (N,) masks; r: the positions the PPE was solved at.
    """
    from jisph.operators import gather

    w = jnp.where(fluid[:, None] & gather(body, j), m[:, None] * coef, 0.0)
    f_ib = w[..., None] * gw  # (N, K, 2), acting on the body particle j
    arm = gather(r, j) - centre
    torque = jnp.sum(arm[..., 0] * f_ib[..., 1] - arm[..., 1] * f_ib[..., 0])
    return jnp.sum(f_ib, axis=(0, 1)), torque


def apply_impulse(
    state: RigidBody, spec: BodySpec, impulse: Array, *, body: Array, r: Array, dt: Array
) -> RigidBody:
    """Give the body the momentum ``impulse`` [kg m/s per m] (N, 2) received by its particles
    (the reaction of DS on the fluid, see transforms.ds), as DS moves the fluid: Δv = J/M,
    Δx = Δt Δv, and likewise for the rotation about the current centre. The added-mass filter
    does not apply, so fluid and body momentum together are conserved exactly."""
    j_b = jnp.where(body[:, None], impulse, 0.0)
    arm = r - state.centre
    ang = jnp.sum(arm[:, 0] * j_b[:, 1] - arm[:, 1] * j_b[:, 0])
    dof = jnp.asarray(spec.dof, impulse.dtype)
    dv = jnp.sum(j_b, axis=0) / spec.mass * dof[:2]
    dw = ang / spec.inertia * dof[2]
    return state._replace(
        velocity=state.velocity + dv,
        omega=state.omega + dw,
        centre=state.centre + dt * dv,
        theta=state.theta + dt * dw,
    )


def passive_force(
    grad_p: Array, m: Array, *, body: Array, r: Array, centre: Array
) -> tuple[Array, Array]:
    """Force [N/m] (2,) and torque [N m/m] on a passively moving body: the corrector's pressure
    forces −m_b ⟨∇p/ρ⟩_b summed over its particles (which were solved as fluid)."""
    f_b = jnp.where(body[:, None], -m[:, None] * grad_p, 0.0)
    arm = r - centre
    torque = jnp.sum(arm[:, 0] * f_b[:, 1] - arm[:, 1] * f_b[:, 0])
    return jnp.sum(f_b, axis=0), torque


def advance(
    body: RigidBody, spec: BodySpec, force: Array, torque: Array, gravity: Array, dt: Array
) -> RigidBody:
    """Newton's law for the free degrees of freedom, symplectic Euler like the fluid
    (u^{n+1} then r^{n+1} = r^n + Δt u^{n+1}); gravity: the body-force vector b [m/s²] (2,).
    The centre and angle advance from level n (the predictor's move is not kept)."""
    dof = jnp.asarray(spec.dof, force.dtype)
    m_eff = spec.mass + spec.added_mass
    a_lin = (force + spec.mass * gravity + spec.added_mass * body.accel[:2]) / m_eff
    i_eff = spec.inertia + spec.added_inertia
    alpha = (torque + spec.added_inertia * body.accel[2]) / i_eff
    acc = jnp.concatenate([a_lin, alpha[None]]) * dof
    vel = body.velocity + dt * acc[:2]
    omega = body.omega + dt * acc[2]
    return body._replace(
        centre=body.centre + dt * vel,
        theta=body.theta + dt * omega,
        velocity=vel,
        omega=omega,
        accel=acc,
        force=force,
        torque=torque,
    )


BODY_QUANTITIES = ("body_x", "body_y", "body_theta", "body_vy", "body_fx", "body_fy")


def quantity(body: RigidBody, name: str) -> Array:
    """A recorded body quantity: centre x/y [m], angle [rad], heave velocity [m/s], or the
    fluid force x/y [N/m]."""
    table = {
        "body_x": lambda: body.centre[0],
        "body_y": lambda: body.centre[1],
        "body_theta": lambda: body.theta,
        "body_vy": lambda: body.velocity[1],
        "body_fx": lambda: body.force[0],
        "body_fy": lambda: body.force[1],
    }
    if name not in table:
        raise ValueError(f"quantity = {name!r} is not one of {', '.join(BODY_QUANTITIES)}")
    return table[name]()
