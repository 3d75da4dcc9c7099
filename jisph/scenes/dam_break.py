"""Dam break: a water column a wide and 2a high collapsing in a dry tank 4a × 3a.

The column stands against the left wall (Koshizuka & Oka 1996, a = 0.146 m; Martin & Moyce
1952 for the same aspect ratio). The surge front Z = x_front/a is recorded against the
dimensionless time T = t·sqrt(2g/a), x_front being the largest x of the fluid particles within
2 dx of the floor (probe ``front``, in metres from the left wall); ``height`` is the column's
residual height on the left wall (the largest y of the fluid within 2 dx of it).
:func:`front_data` gives the experiments' Z(T).
"""

from __future__ import annotations

import csv
import math
from importlib import resources

import numpy as np

from jisph.scenes.builder import (
    DEFAULT_H_OVER_DX,
    DT_MAX_FACTOR,
    G,
    Scene,
    SceneBuilder,
    constant_gravity,
)


def build(
    *,
    h_over_dx: float = DEFAULT_H_OVER_DX,
    a: float = 0.146,
    dx: float | None = None,
    g: float = G,
    nu: float = 1e-6,
    dt_max: float | None = None,
    headroom: float | None = None,
    closed: bool = False,
) -> Scene:
    """The dam break with column width ``a`` [m] (height 2a, tank 4a × 3a, its width, and with
    the lid its height, rounded to a whole number of dx); dx defaults to a/40 (3 200 fluid
    particles). dt_max caps the adaptive step, default
    0.05·dx/sqrt(2 g a) (the hydrostatic tank's cap for the column's depth 2a). headroom [m]:
    how far above the tank's walls (3a) the neighbour search reaches, default a + 2 dx; past
    T ≈ 3 the surge climbs the right wall and its spray can rise further, which stops a run as
    a particle leaving the search box (at a/10, MODEL4, t = 0.50 s), so long runs want more.
    closed: a lid on the tank at 3a. Past T ≈ 7 the run-ups throw spray at up to 7 m/s over the
    walls and out of any search box (a/20, MODEL1 and MODEL4), so runs that long want the lid.

    h_over_dx: the smoothing length over dx the layout is made for; give the model's
    (``model.h_over_dx``): the Simulation refuses a scene made for another.
    """
    if not a > 0:
        raise ValueError(f"a = {a} must be > 0 (metres)")
    dx = a / 40 if dx is None else dx
    if not dx > 0:
        raise ValueError(f"dx = {dx} must be > 0 (metres)")
    headroom = a + 2 * dx if headroom is None else headroom
    if not 0 <= headroom <= 10 * a:
        raise ValueError(f"headroom = {headroom} must be in [0, 10 a = {10 * a}] (metres)")
    if a < 8 * dx:
        raise ValueError(f"dx = {dx} is too coarse: the column width a = {a} needs >= 8 dx")
    # the tank's walls must lie on the particle lattice (SceneBuilder.add_tank)
    width = round(4 * a / dx) * dx
    height = round(3 * a / dx) * dx if closed else 3 * a
    b = SceneBuilder(dx=dx, h_over_dx=h_over_dx, name="dam-break")
    b.add_tank(width=width, height=height, closed=closed)
    b.add_fluid((dx, dx), (a + 1e-9 * dx, 2 * a + 1e-9 * dx))
    b.set_gravity(constant_gravity(g))
    b.set_viscosity(nu)
    if dt_max is None:
        dt_max = DT_MAX_FACTOR * dx / math.sqrt(2 * g * a)
    b.set_time_step(dt_max=dt_max)
    b.pad_domain(top=headroom)  # above the walls' top row
    b.probe_extent("front", "max_x", (0.0, 0.0, width, 2 * dx))
    b.probe_extent("height", "max_y", (0.0, 0.0, 2 * dx, height))
    b.config.update({"a": a, "width": width, "height": height, "g": g, "headroom": headroom})
    return b.build()


def time_scale(a: float = 0.146, g: float = G) -> float:
    """sqrt(a/(2g)) [s]: t = T·time_scale."""
    return math.sqrt(a / (2 * g))


def front_data() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Experimental surge fronts {source: (T, Z)} (see jisph/data/dam_break_front.csv)."""
    text = resources.files("jisph").joinpath("data/dam_break_front.csv").read_text()
    rows = [r for r in csv.reader(line for line in text.splitlines() if not line.startswith("#"))]
    out: dict[str, list] = {}
    for src, t, z in rows[1:]:
        out.setdefault(src, []).append((float(t), float(z)))
    return {k: (np.array([p[0] for p in v]), np.array([p[1] for p in v])) for k, v in out.items()}
