"""Floating cylinder heave (docs/method.md §9.3, paper §3.3, Fig. 3).

A horizontal circular cylinder (radius a, density ρ_b = ρ0/2, so it floats half-immersed) is
released from rest with its centre y0 above the equilibrium and heaves in a tank of still water.
The equilibrium centre sits on the water line y = depth (the free-surface particles' row, where
p = 0 in the builder's geometry convention). Recorded: ``heave`` (centre y minus equilibrium
[m]), ``heave_velocity`` [m/s], ``force_y`` (the fluid's vertical force [N/m]).

Body geometry: the points of the fluid's own lattice inside the disc r < a (the fluid keeps
those at r ≥ a), so at t = 0 the summation density is ρ0 across the fluid–body interface. (Rings
of particles at radii a − (k + ½)dx were tried first: their mismatch with the fluid lattice left
fluid densities of 0.91–0.97 ρ0 next to the body, below β, so the PPE put spurious free-surface
rows inside the water and the fluid fell through.) The layer facing the fluid is the PPE layer;
ceil(2h/dx) more layers inside are its dummies; the deeper interior is left out, as nothing
there is within reach of the fluid.
"""

from __future__ import annotations

import math
from importlib import resources

import numpy as np

from jisph.rigid import BodySpec
from jisph.scenes.builder import (
    DEFAULT_H_OVER_DX,
    DT_MAX_FACTOR,
    G,
    Scene,
    SceneBuilder,
    constant_gravity,
    lattice,
)

RADIUS = 0.0762  # m
Y0 = 0.0254  # m, release height above the equilibrium
REFERENCE = "floating_cylinder_heave_linear.csv"


def lattice_disc(
    centre, radius: float, dx: float, layers: int, *, x0: float, y0: float, top: float
) -> tuple[np.ndarray, np.ndarray]:
    """Body particles [m] on the fluid's lattice (x0 + i dx, y0 + j dx) inside the disc, down to
    ``layers`` spacings below its edge, and the outer-layer mask: points with a lattice
    neighbour (±dx on an axis) outside the disc, i.e. the ones that face the fluid."""
    pts = lattice((x0, y0), (x0 + 2 * (centre[0] - x0), top), dx)
    d = np.hypot(pts[:, 0] - centre[0], pts[:, 1] - centre[1])
    pts = pts[(d < radius) & (d >= radius - (layers + 1) * dx)]
    outer = np.zeros(len(pts), bool)
    for e in ((dx, 0.0), (-dx, 0.0), (0.0, dx), (0.0, -dx)):
        outer |= np.hypot(pts[:, 0] + e[0] - centre[0], pts[:, 1] + e[1] - centre[1]) >= radius
    return pts, outer


def disc_area(centre, radius: float, dx: float, *, x0: float, y0: float) -> float:
    """Area [m²] of the lattice cells whose centre lies inside the disc."""
    n = math.ceil(radius / dx) + 1
    ix = np.round((centre[0] - x0) / dx) + np.arange(-n, n + 1)
    iy = np.round((centre[1] - y0) / dx) + np.arange(-n, n + 1)
    gx, gy = np.meshgrid(x0 + dx * ix, y0 + dx * iy, indexing="ij")
    return float(np.sum(np.hypot(gx - centre[0], gy - centre[1]) < radius)) * dx * dx


def build(
    *,
    h_over_dx: float = DEFAULT_H_OVER_DX,
    dx: float | None = None,
    width: float = 3.0,
    depth: float = 0.4,
    radius: float = RADIUS,
    body_density: float = 500.0,
    y0: float = Y0,
    g: float = G,
    nu: float = 1e-6,
    dof: tuple[bool, bool, bool] = (False, True, False),
    added_mass: float | None = None,
    dt_max: float | None = None,
    coupling: str = "force",
) -> Scene:
    """Tank ``width`` × ``depth`` [m] with the cylinder centred, released y0 [m] above the
    equilibrium (0 for a body at rest at equilibrium); width and depth are rounded to whole
    multiples of dx (the config records the values used). The default 3 m keeps the side
    walls' reflections out of the heave until ~1.4 s: the release sends a disturbance at the
    long-wave speed sqrt(g·depth) (2 m/s at 0.4 m), back at the body after
    width/sqrt(g·depth) (docs/method.md §9.3; in a 1.5 m tank from ~0.7 s, the second
    extremum). dx defaults to radius/10 (20 particles across the diameter). dof: free (x, y,
    rotation); all False holds the body fixed (its force is still recorded). added_mass
    [kg/m]: the coupling's stabilising filter weight (jisph.rigid), default ρ0πa²/2, the
    half-immersed cylinder's high-frequency heave added mass.
    dt_max defaults to 0.05·dx/sqrt(g·depth), as in the hydrostatic tank.
    coupling: ``"force"`` (a moving wall, default) or ``"passive"`` (the body solved as fluid,
    then rigidified; its disc is filled and the added-mass filter defaults to 0), jisph.rigid.

    h_over_dx: the smoothing length over dx the layout is made for; give the model's
    (``model.h_over_dx``): the Simulation refuses a scene made for another.
    """
    dx = radius / 10 if dx is None else dx
    if not dx > 0:
        raise ValueError(f"dx = {dx} must be > 0 (metres)")
    if not radius > 0:
        raise ValueError(f"radius = {radius} must be > 0 (metres)")
    if radius < 2 * dx:
        raise ValueError(f"dx = {dx} is too coarse: the radius {radius} needs at least 2 dx")
    if not 0 < body_density:
        raise ValueError(f"body_density = {body_density} must be > 0 (kg/m³)")
    if not abs(y0) < radius:
        raise ValueError(f"y0 = {y0} must lie in (−radius, radius) = (−{radius}, {radius}) m")
    if width < 2 * radius + 8 * dx:
        raise ValueError(f"width = {width} must be >= 2·radius + 8·dx = {2 * radius + 8 * dx} m")
    if depth < radius + abs(y0) + 4 * dx:
        raise ValueError(
            f"depth = {depth} must be >= radius + |y0| + 4·dx = {radius + abs(y0) + 4 * dx} m"
        )
    # whole lattice spacings, so the fluid reaches one dx from every wall and the water line is
    # a lattice row (otherwise a gap column at a wall is flagged as free surface and falls)
    width, depth = round(width / dx) * dx, round(depth / dx) * dx
    b = SceneBuilder(dx=dx, h_over_dx=h_over_dx, name="floating-cylinder")
    rho0 = b.rho0
    xc, y_eq = 0.5 * width, depth
    centre = (xc, y_eq + y0)
    b.add_tank(width=width, height=depth + radius + abs(y0) + 4 * dx)
    # the fluid lattice is anchored at the walls; the cylinder carves its disc out of it
    b.add_fluid(
        (dx, dx),
        (width - dx, depth + 1e-9 * dx),
        keep=lambda r: np.hypot(r[:, 0] - centre[0], r[:, 1] - centre[1]) >= radius,
    )
    # The body is the union of its lattice cells: its mass is ρ_b times their area (Gauss's
    # circle count, 3 % below πa² at a = 4 dx, 1.5 % at 10 dx), the volume the fluid's pressure
    # acts on; with πa² instead the half-immersed body would sink by that fraction of its weight.
    # (counted at the equilibrium position, so the mass does not depend on y0)
    area = disc_area((xc, y_eq), radius, dx, x0=dx, y0=dx)
    mass = body_density * area
    spec = BodySpec(
        mass=mass,
        inertia=0.5 * mass * radius**2,
        centre=centre,
        dof=tuple(bool(d) for d in dof),
        added_mass=(0.0 if coupling == "passive" else 0.5 * rho0 * math.pi * radius**2)
        if added_mass is None else added_mass,
        coupling=coupling,
    )
    # a passive body is solved as fluid: filled, or its hollow would be a free surface inside
    layers = math.ceil(radius / dx) + 1 if coupling == "passive" else b.layers
    r_body, outer = lattice_disc(
        centre, radius, dx, layers, x0=dx, y0=dx, top=centre[1] + radius + dx
    )
    b.add_body(r_body, outer=outer, spec=spec)
    b.set_gravity(constant_gravity(g))
    b.set_viscosity(nu)
    if dt_max is None:
        dt_max = DT_MAX_FACTOR * dx / math.sqrt(g * depth)
    b.set_time_step(dt_max=dt_max)
    b.pad_domain(top=2 * dx)
    b.probe_body("heave", "body_y", offset=y_eq)
    b.probe_body("heave_velocity", "body_vy")
    b.probe_body("force_y", "body_fy")
    b.config.update(
        {
            "width": width,
            "depth": depth,
            "radius": radius,
            "body_density": body_density,
            "y0": y0,
            "y_eq": y_eq,
            "body_area": area,
            "body_mass": mass,
            "g": g,
            "reference": REFERENCE,
        }
    )
    return b.build()


def reference() -> dict[str, np.ndarray]:
    """The linear-theory heave (jisph/data/floating_cylinder_heave_linear.csv, a copy of the
    shared reference): keys ``t_s`` [s], ``y_m`` [m], ``y_over_y0``."""
    text = resources.files("jisph").joinpath("data", REFERENCE).read_text()
    rows = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    data = np.loadtxt(rows[1:], delimiter=",")
    return {name: data[:, k] for k, name in enumerate(rows[0].split(","))}


def extrema(t: np.ndarray, y: np.ndarray, count: int = 3) -> list[tuple[float, float]]:
    """The first ``count`` alternating extrema (t [s], y) after t = 0, trough first: each is
    the extreme value between two successive zero crossings (noise-proof on SPH records)."""
    out: list[tuple[float, float]] = []
    sign = -1.0  # released above equilibrium: the first extremum is a trough
    k = int(np.argmax(y < 0)) if np.any(y < 0) else len(y)
    while len(out) < count and k < len(y):
        rest = np.flatnonzero(sign * y[k:] < 0)  # the next crossing back
        end = k + int(rest[0]) if len(rest) else len(y)
        if end == len(y):
            break  # the extremum is not closed within the record
        seg = slice(k, end)
        i = k + int(np.argmax(sign * y[seg]) if sign > 0 else np.argmin(y[seg]))
        out.append((float(t[i]), float(y[i])))
        sign, k = -sign, end
    return out


def heave_errors(t: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """Relative errors against :func:`reference`: the period (twice the mean spacing of the
    first three extrema) and each extremum's value; NaN where the record has no such extremum."""
    ref = reference()
    re = extrema(ref["t_s"], ref["y_m"])
    got = extrema(t, y)
    out = {"period_err_rel": math.nan}
    if len(got) >= 3:
        period = got[2][0] - got[0][0]
        out["period_err_rel"] = period / (re[2][0] - re[0][0]) - 1.0
    for n in range(3):
        key = f"extremum{n + 1}_err_rel"
        out[key] = got[n][1] / re[n][1] - 1.0 if len(got) > n else math.nan
    return out
