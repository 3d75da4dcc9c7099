"""What a scene tells the step about its physics and what to record (SI units).

The scene layer builds these; the numerical core reads them. Nothing here depends on the step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

from jax import Array

#: the preconditioners jisph.ppe.solve takes
SOLVE_PRECONDITIONERS = ("jacobi", "two-level", "none")
#: Physics.cg_preconditioner: one of those, or "auto" (resolved by the step from the size)
PRECONDITIONERS = ("auto", *SOLVE_PRECONDITIONERS)


@dataclass(frozen=True, kw_only=True)
class Physics:
    """Static physical setup of a scene (SI units).

    dx: initial spacing [m]; rho0: reference density [kg/m³]; nu: kinematic viscosity
    [m²/s] (0 switches viscosity off); gravity: t [s] → body-force vector (2,) [m/s²], or
    None for none; dt: fixed step [s] or None for the adaptive one; dt_max: cap on the
    adaptive step [s]; cg_tol: PCG relative residual (None: 1e-8 in float64, 1e-6 in float32);
    cg_maxiter: PCG iteration cap; cg_preconditioner: ``"auto"`` (default: two-level from
    jisph.step.TWO_LEVEL_MIN_PARTICLES = 4 000 particles, Jacobi below), ``"jacobi"``,
    ``"two-level"`` (Jacobi plus a coarse correction on a background grid, docs/method.md
    §5.5) or ``"none"`` (plain CG, for comparison); cg_coarse_cell: the two-level grid's cell
    side in units of dx (≥ 2); cg_warm_start: start PCG from the previous step's pressure
    (default) or from 0 (docs/method.md §5.5).
    """

    dx: float
    rho0: float = 1000.0
    nu: float = 0.0
    gravity: Callable[[Array], Array] | None = None
    dt: float | None = None
    dt_max: float = math.inf
    cg_tol: float | None = None
    cg_maxiter: int = 5000
    cg_preconditioner: str = "auto"
    cg_coarse_cell: float = 8.0
    cg_warm_start: bool = True

    def __post_init__(self):
        if not self.dx > 0:
            raise ValueError(f"dx = {self.dx} must be > 0 (metres)")
        if not self.rho0 > 0:
            raise ValueError(f"rho0 = {self.rho0} must be > 0 (kg/m³)")
        if self.nu < 0:
            raise ValueError(f"nu = {self.nu} must be >= 0 (m²/s)")
        if self.dt is not None and not self.dt > 0:
            raise ValueError(f"dt = {self.dt} must be > 0 (seconds) or None")
        if not self.dt_max > 0:
            raise ValueError(f"dt_max = {self.dt_max} must be > 0 (seconds)")
        if self.cg_maxiter < 1:
            raise ValueError(f"cg_maxiter = {self.cg_maxiter} must be >= 1")
        if not 2.0 <= self.cg_coarse_cell <= 64.0:
            raise ValueError(f"cg_coarse_cell = {self.cg_coarse_cell} must be in [2, 64] "
                             "(cell side in units of dx)")
        if self.cg_preconditioner not in PRECONDITIONERS:
            raise ValueError(f"cg_preconditioner = {self.cg_preconditioner!r} is not one of "
                             f"{', '.join(PRECONDITIONERS)}")


class Probe(NamedTuple):
    """A pressure probe: at a particle (``index``) or kernel-interpolated at ``point`` [m];
    with ``quantity`` one of :data:`jisph.rigid.BODY_QUANTITIES`, a rigid-body quantity
    minus ``offset`` (e.g. the heave from equilibrium); with ``quantity`` one of
    :data:`FLUID_QUANTITIES`, the largest x or y [m] of the fluid particles inside ``region``
    (x_min, y_min, x_max, y_max) [m] (e.g. a dam-break front), minus ``offset``."""

    name: str
    index: int | None = None
    point: tuple[float, float] | None = None
    quantity: str = "pressure"
    offset: float = 0.0
    region: tuple[float, float, float, float] | None = None


#: fluid-extent probe quantities: the largest x / y of the fluid particles in a region [m]
FLUID_QUANTITIES = ("max_x", "max_y")
