"""Oscillating gravity in a still tank (paper §3.1, docs/method.md §9.1, Table 1).

Body force (0, −g_d(t)) with g_d = g + δ g sin(2πt/T) [exp(ψπt/T) if amplifying]. The body
force is uniform, so u ≡ 0 and p = ρ0 g_d(t) (H − y) exactly. CASE1 amplifying × regular,
CASE2 amplifying × irregular, CASE3 constant × regular, CASE4 constant × irregular.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from jisph.scenes.builder import DEFAULT_H_OVER_DX, G, Scene, SceneBuilder
from jisph.state import Kind

T_PERIOD = 0.04  # s
DELTA = 0.1
PSI = 0.024
LAYOUTS = ("relaxed", "calm-surface", "jittered")
CASES = {
    "CASE1": ("amplifying", False),
    "CASE2": ("amplifying", True),
    "CASE3": ("constant", False),
    "CASE4": ("constant", True),
}


def g_d(t, amplifying: bool, g: float = G):
    """Virtual gravity magnitude g_d(t) [m/s²], paper eq. 6–7 (works on NumPy and JAX)."""
    xp = jnp if isinstance(t, jax.Array) else np
    s = DELTA * g * xp.sin(2 * math.pi * t / T_PERIOD)
    if amplifying:
        s = s * xp.exp(PSI * math.pi * t / T_PERIOD)
    return g + s


def zero_crossing() -> float:
    """First t at which the amplifying g_d actually reaches 0: 1.2289 s (the next trough after
    the envelope δ exp(ψπt/T) passes 1)."""
    ts = np.linspace(0, 2, 2_000_001)
    return float(ts[np.argmax(g_d(ts, True) <= 0)])


#: t at which the oscillation's envelope reaches g, ln(1/δ) T/(ψπ) = 1.2216 s: from here on
#: g_d can reverse (it first does at zero_crossing() = 1.2289 s), so runs must end before.
T_REVERSAL = math.log(1 / DELTA) * T_PERIOD / (PSI * math.pi)


def build(
    *,
    h_over_dx: float = DEFAULT_H_OVER_DX,
    case: str = "CASE3",
    dx: float = 0.005,
    width: float = 1.0,
    depth: float = 0.1,
    jitter: float = 0.1,
    seed: int = 0,
    layout: str = "relaxed",
    nu: float = 1e-6,
    dt: float | None = None,
) -> Scene:
    """The oscillating-gravity tank for ``case`` (CASE1–4); jitter ε applies to irregular cases.

    layout: how the irregular cases are made: ``"relaxed"`` (default: the lattice jittered by
    ±ε dx, then packed to uniform density, jisph.scenes.packing), ``"calm-surface"`` (relaxed,
    with the top ceil(2h/dx) rows, one kernel support under the flat surface at rest, left on
    the lattice; docs/method.md §9.1) or ``"jittered"`` (the jitter alone, with its ~0.3 ε
    density errors).

    dt: fixed step [s], default T/160 = 0.25 ms (see hydrostatic.build on the step size).
    Probes: ``wall`` (the bottom-centre wall
    particle, theory at y = 0) and ``interp`` (kernel-interpolated at the bottom centre).

    h_over_dx: the smoothing length over dx the layout is made for; give the model's
    (``model.h_over_dx``): the Simulation refuses a scene made for another.
    """
    key = str(case).upper()
    if key not in CASES:
        raise ValueError(f"case = {case!r} is not one of {', '.join(CASES)}")
    mode, irregular = CASES[key]
    amplifying = mode == "amplifying"
    if not dx > 0:
        raise ValueError(f"dx = {dx} must be > 0 (metres)")
    if depth < 4 * dx:
        raise ValueError(f"dx = {dx} is too coarse: depth needs at least 4 dx")
    b = SceneBuilder(dx=dx, h_over_dx=h_over_dx, name="oscillating-gravity")
    b.add_tank(width=width, height=depth + 4 * dx)
    if layout not in LAYOUTS:
        raise ValueError(f"layout = {layout!r} is not one of {', '.join(LAYOUTS)}")
    b.add_fluid(
        (dx, dx),
        (width - dx, depth + 1e-9 * dx),
        jitter=jitter if irregular else 0.0,
        seed=seed,
        relax=irregular and layout != "jittered" and jitter > 0,
        calm_rows=(math.ceil(2.0 * h_over_dx - 1e-9) if irregular and layout == "calm-surface"
                   else 0),
    )

    def gravity(t):
        return jnp.stack([jnp.zeros_like(t), -g_d(t, amplifying)])

    gravity.description = f"oscillating ({mode}), T = {T_PERIOD} s, delta = {DELTA}, psi = {PSI}"
    b.set_gravity(gravity)
    b.set_viscosity(nu)
    b.set_time_step(dt=dt if dt is not None else T_PERIOD / 160)
    b.pad_domain(top=4 * dx)
    xc = 0.5 * width
    b.probe_particle("wall", (xc, 0.0), kind=Kind.WALL)
    b.probe_point("interp", (xc, 0.0))
    b.config.update(
        {"case": key, "mode": mode, "irregular": irregular, "width": width, "depth": depth,
         "layout": layout if irregular else "regular"}
    )
    scene = b.build()
    rho0 = scene.physics.rho0

    def theory(t):
        return rho0 * g_d(np.asarray(t), amplifying) * depth

    why = (
        "in the amplifying case the oscillation of g_d reaches g at t = 1.2216 s and gravity "
        "reverses (g_d < 0 from 1.229 s): the water would leave the tank bottom, the theory "
        "p = ρ0 g_d (H − y) loses meaning"
    )
    t_limit = (T_REVERSAL, why) if amplifying else None
    return Scene(
        **{**scene.__dict__, "theory": {"wall": theory, "interp": theory}, "t_limit": t_limit}
    )
