"""Particle state as a pytree, and the particle kinds (docs/method.md §2)."""

from __future__ import annotations

from enum import IntEnum
from typing import Any, NamedTuple

from jax import Array


class Kind(IntEnum):
    """Particle kinds. Walls are PPE unknowns; dummies only fill the kernel support."""

    FLUID = 0
    WALL = 1
    DUMMY = 2
    BODY = 3


class Particles(NamedTuple):
    """All particles of a scene. Units SI; ``N`` particles, 2-D.

    r: positions [m], (N, 2); u: velocities [m/s], (N, 2); p: pressure [Pa], (N,);
    rho: summation density [kg/m³], (N,); m: mass [kg/m] (per unit depth), (N,);
    kind: :class:`Kind` codes, (N,) int32; d0: initial spacing [m], (N,);
    surface: free-surface flag from the last PPE, (N,) bool.
    """

    r: Array
    u: Array
    p: Array
    rho: Array
    m: Array
    kind: Array
    d0: Array
    surface: Array


class SimState(NamedTuple):
    """What the time loop carries: particles, simulated time [s] and step count, and the rigid
    body (a :class:`jisph.rigid.RigidBody`) in scenes that have one, else None."""

    particles: Particles
    t: Array
    step: Array
    body: Any = None


class StepInfo(NamedTuple):
    """Per-step diagnostics recorded by the driver (all scalars)."""

    t: Array  # time after the step [s]
    dt: Array  # step size [s]
    cg_iters: Array  # PCG iterations
    cg_residual: Array  # final relative residual ‖b − Kp‖/‖b‖
    cg_converged: Array  # bool
    n_surface: Array  # number of Dirichlet (free-surface) particles
    max_speed: Array  # max fluid speed [m/s]
    ds_active_fraction: Array  # fraction of neighbour pairs DS acted on (0 without DS)
    min_det_m: Array  # min det M_i over fluid particles
    finite: Array  # bool: every state array finite
    dt_nominal: Array  # the adaptive step before landing on t_end [s]
    dt_limit: Array  # what limited it: an index in jisph.timecontrol.LIMITS
    fastest: Array  # the fluid particle with the largest speed at the step's start
    n_isolated: Array  # connected sets of PPE unknowns with no Dirichlet row (mean-constrained)
    kinetic_energy: Array  # fluid and body kinetic energy after the step [J/m] (jisph.energy)
    body_force_work: Array  # work of the body force over the step [J/m] (jisph.energy)
