"""Hydrostatic tank: water at rest under constant gravity.

Exact solution u ≡ 0, p = ρ0 g (H − y) with y measured from the tank bottom (the wall line).
"""

from __future__ import annotations

import math

from jisph.scenes.builder import (
    DEFAULT_H_OVER_DX,
    DT_MAX_FACTOR,
    G,
    Scene,
    SceneBuilder,
    constant_gravity,
)
from jisph.state import Kind


def build(
    *,
    h_over_dx: float = DEFAULT_H_OVER_DX,
    dx: float | None = None,
    width: float = 1.0,
    depth: float = 0.1,
    g: float = G,
    nu: float = 1e-6,
    jitter: float = 0.0,
    seed: int = 0,
    dt_max: float | None = None,
) -> Scene:
    """Tank ``width`` × ``depth`` [m] of still water; dx defaults to depth/20.

    Probes: ``bottom`` (the wall particle at the bottom centre), ``bottom_interp`` and
    ``mid`` (kernel-interpolated at the bottom centre and at mid-depth).
    dt_max defaults to 0.05·dx/sqrt(g·depth) (0.25 ms at dx = 5 mm): with the hl Laplacian a
    larger step lets a period-2 pressure oscillation grow (measured: ±5 % at 0.5 ms, none at
    0.25 ms, at dx = 5 and 10 mm).

    h_over_dx: the smoothing length over dx the layout is made for; give the model's
    (``model.h_over_dx``): the Simulation refuses a scene made for another.
    """
    dx = depth / 20 if dx is None else dx
    if not dx > 0:
        raise ValueError(f"dx = {dx} must be > 0 (metres)")
    if not width > 0 or not depth > 0:
        raise ValueError(f"width = {width} and depth = {depth} must be > 0 (metres)")
    if depth < 4 * dx or width < 4 * dx:
        raise ValueError(f"dx = {dx} is too coarse: depth and width need at least 4 dx")
    b = SceneBuilder(dx=dx, h_over_dx=h_over_dx, name="hydrostatic")
    b.add_tank(width=width, height=depth + 4 * dx)
    b.add_fluid((dx, dx), (width - dx, depth + 1e-9 * dx), jitter=jitter, seed=seed)
    b.set_gravity(constant_gravity(g))
    b.set_viscosity(nu)
    if dt_max is None:
        dt_max = DT_MAX_FACTOR * dx / math.sqrt(g * depth)
    b.set_time_step(dt_max=dt_max)
    b.pad_domain(top=2 * dx)
    xc = 0.5 * width
    b.probe_particle("bottom", (xc, 0.0), kind=Kind.WALL)
    b.probe_point("bottom_interp", (xc, 0.0))
    b.probe_point("mid", (xc, 0.5 * depth))
    b.config.update({"width": width, "depth": depth, "g": g})
    scene = b.build()
    rho0 = scene.physics.rho0
    theory = {
        "bottom": lambda t: rho0 * g * depth + 0.0 * t,
        "bottom_interp": lambda t: rho0 * g * depth + 0.0 * t,
        "mid": lambda t: rho0 * g * 0.5 * depth + 0.0 * t,
    }
    return Scene(**{**scene.__dict__, "theory": theory})
