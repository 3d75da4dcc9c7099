"""Rotating square patch (paper §3.2, Fig. 2; docs/method.md §9.2): a free-surface patch in rigid
rotation.

A square of side L centred at the origin, free surface all round, no walls, no gravity,
inviscid (ν = 0): the scene builds none of that code. Initial velocity u = ω y, v = −ω x
(clockwise for ω > 0). The initial pressure solves ∇²p = 2ρω² with p = 0 on the sides (the
series below; p_c(0) = −0.147343 ρω²L²); the patch then stretches into four arms and the
centre pressure relaxes. Probe ``center``: the kernel-interpolated pressure at (0, 0).

Particle placement (``placement``), decided by the first-step centre pressure (MODEL4,
κ = ½, p_c/(ρω²L²) after one step; the series value is −0.147343; tests/test_square_patch.py):

===========  =========  =========  ==========  ===========================
placement    L/dx = 20  L/dx = 50  L/dx = 100  fit |p_c| ≈ a + b dx/L
===========  =========  =========  ==========  ===========================
``surface``  −0.1457    −0.1422    −0.1408     a = 0.1393, b ≈ +0.14
``cell``     −0.1317    −0.1366    −0.1380     a = 0.1393, b ≈ −0.14
===========  =========  =========  ==========  ===========================

- ``"surface"`` (default): the tank convention of builder.py, lattice points from −L/2 to
  +L/2 inclusive ((L/dx + 1)² particles), so the free-surface (Dirichlet, p = 0) particles sit
  *on* the sides x, y = ±L/2 where the exact boundary condition holds. Closer to the series at
  every resolution tried (1.1 % low at L/dx = 20, 4.4 % at 100). It carries the mass of
  (L + dx)² rather than L² (its outer particles' cells straddle the side).
- ``"cell"``: cell-centred particles ((L/dx)², outermost centres at ±(L/2 − dx/2)), the exact
  mass, but the Dirichlet layer sits half a spacing inside the true surface: the PPE solves on
  a square of side ≈ L − dx and |p_c| comes out lower (10.6 % at L/dx = 20, 6.3 % at 100).

Both converge linearly in dx to the same limit, 5.5 % below the series: that bias is the
solver's, not the placement's. In the bulk of a lattice at h = 1.3 dx the HS source sees the
uncorrected divergence, tr M = −Σ V_j F_ij r_ij² = 1.928 (not 2), while the ``hl`` Laplacian
with κ = ½ gives ∇²(x² + y²) = 4.078 (not 4): the discrete PPE returns p × 0.964/1.0195 =
0.9454 p. With κ = 0.4727 (= ½ × 0.9454) the limit is −0.1475 (surface −0.1489, cell −0.1460
at L/dx = 100).

The reference (``reference()``) is the independent boundary-integral solution in
``jisph/data/square_patch_center_pressure.csv``: p_c and the tip radius for tω ≤ 2.
"""

from __future__ import annotations

import csv
import math
from importlib import resources

import numpy as np

from jisph.scenes.builder import DEFAULT_H_OVER_DX, Scene, SceneBuilder

REFERENCE_FILE = "square_patch_center_pressure.csv"
#: p_c(0) / (ρ ω² L²), the exact series value at the centre (docs/method.md §9.2).
P_CENTER_0 = -0.147343
#: last tω covered by the reference curve
T_OMEGA_REFERENCE = 2.0
PLACEMENTS = ("surface", "cell")
INITIAL_PRESSURES = ("series", "zero")


def pressure_series(
    x: np.ndarray,
    y: np.ndarray,
    *,
    side: float = 1.0,
    omega: float = 1.0,
    rho: float = 1000.0,
    n_terms: int = 64,
) -> np.ndarray:
    """Initial pressure [Pa] of the rotating square (docs/method.md §9.2) at x, y [m] (centred
    square).

    p = ρ Σ_{m,n odd} −32 ω² L² / (m n π⁴ (m² + n²)) sin(mπx*/L) sin(nπy*/L), x* = x + L/2,
    y* = y + L/2. n_terms odd indices per axis (64: m ≤ 127; the centre value is converged to
    ~2e-6 relative). Points outside the square get 0.
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    k = np.arange(1, 2 * n_terms, 2, dtype=float)
    coef = -32.0 / (k[:, None] * k[None, :] * math.pi**4 * (k[:, None] ** 2 + k[None, :] ** 2))
    xs = (x.ravel() + 0.5 * side) / side
    ys = (y.ravel() + 0.5 * side) / side
    sx = np.sin(math.pi * xs[:, None] * k[None, :])
    sy = np.sin(math.pi * ys[:, None] * k[None, :])
    p = rho * omega**2 * side**2 * np.sum((sx @ coef) * sy, axis=1)
    inside = (np.abs(x.ravel()) <= 0.5 * side) & (np.abs(y.ravel()) <= 0.5 * side)
    return np.where(inside, p, 0.0).reshape(x.shape)


def reference() -> dict[str, np.ndarray]:
    """The reference curve (jisph/data/square_patch_center_pressure.csv), non-dimensional.

    Keys: ``t_omega``, ``p_c_nondim`` (p_c/(ρω²L²)), ``err_est``, ``p_c_Pa`` (for ρ = 1000,
    ω = 1, L = 1), ``area_over_L2``, ``tip_radius_over_L``; rows tω = 0 … 2 in steps of 0.05.
    """
    text = resources.files("jisph").joinpath("data", REFERENCE_FILE).read_text()
    rows = [ln for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    reader = csv.DictReader(rows)
    cols: dict[str, list[float]] = {name: [] for name in reader.fieldnames or []}
    for row in reader:
        for name, value in row.items():
            cols[name].append(float(value))
    return {name: np.asarray(v) for name, v in cols.items()}


def reference_center_pressure(
    t, *, side: float = 1.0, omega: float = 1.0, rho: float = 1000.0
) -> np.ndarray:
    """Reference p_c [Pa] at times t [s] (linear interpolation), NaN beyond tω = 2."""
    ref = reference()
    tw = np.asarray(t, float) * omega
    p = np.interp(tw, ref["t_omega"], ref["p_c_nondim"], right=np.nan)
    return rho * omega**2 * side**2 * p


def reference_tip_radius(t, *, side: float = 1.0, omega: float = 1.0) -> np.ndarray:
    """Reference tip radius [m] (the farthest point of the patch) at t [s], NaN beyond tω = 2."""
    ref = reference()
    tw = np.asarray(t, float) * omega
    return side * np.interp(tw, ref["t_omega"], ref["tip_radius_over_L"], right=np.nan)


def ballistic_tip_radius(t_omega: float, side: float = 1.0) -> float:
    """Tip radius [m] of a corner that flies off in a straight line: (L/√2)·sqrt(1 + (tω)²).

    An upper bound for the real tip (the negative pressure pulls it in): 1.581 L against the
    reference 1.576 L at tω = 2; 2.92 L at tω = 4.
    """
    return side / math.sqrt(2.0) * math.sqrt(1.0 + t_omega**2)


def build(
    *,
    h_over_dx: float = DEFAULT_H_OVER_DX,
    l_over_dx: float = 50,
    dx: float | None = None,
    side: float = 1.0,
    omega: float = 1.0,
    rho0: float = 1000.0,
    placement: str = "surface",
    initial_pressure: str = "series",
    jitter: float = 0.0,
    seed: int = 0,
    t_omega_max: float = 4.0,
    dt: float | None = None,
    dt_max: float | None = None,
    courant: float = 0.1,
) -> Scene:
    """The rotating square patch.

    l_over_dx: resolution L/dx (ignored when dx [m] is given); side: L [m]; omega: ω [rad/s]
    (clockwise rotation for ω > 0); rho0 [kg/m³]. placement: ``"surface"`` or ``"cell"`` (see
    the module docstring). initial_pressure: ``"series"`` (docs/method.md §9.2) or ``"zero"``; it
    only
    warm-starts the first PPE solve and sets the t = 0 state, the first step's pressure comes
    from the PPE either way. jitter ε: irregular layout (±ε dx per axis, seeded).

    t_omega_max: the longest run (in tω) the neighbour box must hold: the domain is padded
    to a square of half-width 1.1 × the ballistic tip radius at t_omega_max plus 4 dx
    (3.3 L at the default 4). dt: fixed step [s]; dt_max: cap on the adaptive step [s],
    default ``courant`` dx / (ω L/√2): give the model's C_u (≤ 1 − α_ds when DS is on,
    docs/method.md §4),
    i.e.
    the adaptive step at t = 0; the adaptive step follows max|u| after that.

    h_over_dx: the smoothing length over dx the layout is made for; give the model's
    (``model.h_over_dx``): the Simulation refuses a scene made for another.
    """
    if placement not in PLACEMENTS:
        raise ValueError(f"placement = {placement!r} is not one of {', '.join(PLACEMENTS)}")
    if initial_pressure not in INITIAL_PRESSURES:
        raise ValueError(
            f"initial_pressure = {initial_pressure!r} is not one of {', '.join(INITIAL_PRESSURES)}"
        )
    if not side > 0:
        raise ValueError(f"side = {side} must be > 0 (metres)")
    if not omega > 0:
        raise ValueError(f"omega = {omega} must be > 0 (rad/s)")
    if not 0 < courant <= 1:
        raise ValueError(f"courant = {courant} is outside the allowed range (0, 1]")
    if not t_omega_max > 0:
        raise ValueError(f"t_omega_max = {t_omega_max} must be > 0")
    if dx is None:
        if not l_over_dx > 0:
            raise ValueError(f"l_over_dx = {l_over_dx} must be > 0")
        dx = side / l_over_dx
    if not dx > 0:
        raise ValueError(f"dx = {dx} must be > 0 (metres)")
    n_side = side / dx
    if n_side < 8:
        raise ValueError(f"dx = {dx} is too coarse: the side needs at least 8 dx (L/dx = {n_side})")
    if abs(n_side - round(n_side)) > 1e-6:
        raise ValueError(f"L/dx = {n_side:.6g} must be an integer so the lattice fits the square")

    b = SceneBuilder(dx=dx, h_over_dx=h_over_dx, rho0=rho0, name="square-patch")
    half = 0.5 * side
    inner = half if placement == "surface" else half - 0.5 * dx
    tol = 1e-9 * dx

    def velocity(r: np.ndarray) -> np.ndarray:
        return np.stack([omega * r[:, 1], -omega * r[:, 0]], axis=1)

    b.add_fluid((-inner, -inner), (inner + tol, inner + tol), jitter=jitter, seed=seed,
                velocity=velocity)
    if initial_pressure == "series":
        b.set_initial_pressure(
            lambda r: pressure_series(r[:, 0], r[:, 1], side=side, omega=omega, rho=rho0)
        )
    # no gravity, no viscosity, no walls: Physics.gravity stays None and nu = 0
    b.set_viscosity(0.0)
    u0 = omega * side / math.sqrt(2.0)
    if dt is not None:
        b.set_time_step(dt=dt)
    else:
        b.set_time_step(dt_max=dt_max if dt_max is not None else courant * dx / u0)
    reach = 1.1 * ballistic_tip_radius(t_omega_max, side) + 4 * dx
    pad = max(reach - inner, 2 * dx)
    b.pad_domain(pad, pad, pad, pad)
    b.probe_point("center", (0.0, 0.0))
    b.config.update({
        "side": side, "omega": omega, "l_over_dx": side / dx, "placement": placement,
        "initial_pressure": initial_pressure, "t_omega_max": t_omega_max,
    })
    scene = b.build()

    def theory(t):
        return reference_center_pressure(t, side=side, omega=omega, rho=rho0)

    return Scene(**{**scene.__dict__, "theory": {"center": theory}})
