"""Rigid body and floating cylinder (docs/method.md §9.3), coarse.

Tank 0.6 m × 0.25 m instead of 1.5 m × 0.4 m: waves radiated by the heave come back from the
side walls after ~1 s, well after the windows used here (≤ 0.42 s).
"""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import jisph
from jisph import rigid
from jisph.scenes import build_scene, floating_cylinder
from jisph.state import Kind

RHO0, G, A = 1000.0, 9.81, floating_cylinder.RADIUS
DELTA = floating_cylinder.Y0  # 25.4 mm = a/3
TANK = {"width": 0.6, "depth": 0.25}
COARSE = A / 4  # 8 particles across the diameter
FINE = A / 8


def _run(dx, y0, dof, t_end, model=jisph.MODEL1):
    scene = build_scene("floating-cylinder", model, dx=dx, y0=y0, dof=dof, **TANK)
    res = jisph.Simulation(scene, model).run(t_end, progress=False, chunk_steps=100)
    return scene, res


def _segment(d):
    """Immersed area [m²] of the disc with its centre d above the water line."""
    return A * A * math.acos(d / A) - d * math.sqrt(A * A - d * d)


@pytest.fixture(scope="session", params=["MODEL1", "MODEL4"])
def held(request):
    """The body held fixed (no free dof) at +Δ, 0 and −Δ: mean fluid force over 5–10 ms, with
    the CISPH gradient and with GC (whose difference-form pair terms alone would give the body
    −10 N/m at every depth: the default ``body_reaction="symmetric"`` carries the buoyancy)."""
    model = jisph.get_model(request.param)
    out = {}
    for y0 in (DELTA, 0.0, -DELTA):
        scene, res = _run(FINE, y0, (False, False, False), 0.01, model=model)
        sel = res.time > 0.005  # the first steps build the pressure from p = 0
        out[y0] = (scene, float(np.mean(res.probes["force_y"][sel])), res)
    return out


@pytest.fixture(scope="session")
def at_rest():
    return _run(COARSE, 0.0, (False, True, False), 0.3)


@pytest.fixture(scope="session")
def released():
    return _run(COARSE, DELTA, (False, True, False), 0.42)


def test_scene_registered_and_built():
    scene = build_scene("floating-cylinder", jisph.MODEL1, dx=COARSE, **TANK)
    assert scene.count(Kind.BODY) > 0 and scene.body is not None
    assert scene.body.dof == (False, True, False)
    assert {p.name for p in scene.probes} >= {"heave", "heave_velocity", "force_y"}
    # the body's cells: mass ρ_b × lattice-disc area, within the Gauss-circle error of πa²/2·ρ0
    assert scene.body.mass == pytest.approx(500.0 * math.pi * A * A, rel=0.05)
    # the scene's default tank is the one docs/method.md §9.3 asks for, wide enough that the
    # long wave the release sends (sqrt(g D)) is back only after the third extremum (0.93 s)
    full = floating_cylinder.build(dx=A / 4)
    assert full.config["width"] >= 3.0 - A / 4 and full.config["depth"] >= 0.4 - A / 4
    assert full.config["width"] / math.sqrt(G * full.config["depth"]) > 1.4


def test_bad_input_names_the_parameter():
    with pytest.raises(ValueError, match="y0"):
        floating_cylinder.build(dx=COARSE, y0=0.1)
    with pytest.raises(ValueError, match="width"):
        floating_cylinder.build(dx=COARSE, width=0.2)
    with pytest.raises(ValueError, match="mass"):
        rigid.BodySpec(mass=0.0, inertia=1.0, centre=(0.0, 0.0))
    with pytest.raises(ValueError, match="dof"):
        rigid.BodySpec(mass=1.0, inertia=1.0, centre=(0.0, 0.0), dof=(True, True))


def test_newton_respects_the_dof_mask():
    spec = rigid.BodySpec(mass=2.0, inertia=1.0, centre=(0.0, 0.0), dof=(False, True, False))
    body = rigid.initial_body(spec, np.array([[0.1, 0.0], [-0.1, 0.0]]), jnp.float64)
    force, torque = jnp.array([3.0, 4.0]), jnp.asarray(5.0)
    new = rigid.advance(body, spec, force, torque, jnp.array([0.0, -9.81]), jnp.asarray(0.01))
    assert float(new.velocity[0]) == 0.0 and float(new.omega) == 0.0
    assert float(new.velocity[1]) == pytest.approx(0.01 * (4.0 / 2.0 - 9.81))
    assert float(new.centre[1]) == pytest.approx(0.01 * float(new.velocity[1]))
    r, u = rigid.kinematics(new)
    np.testing.assert_allclose(u, np.broadcast_to(new.velocity, (2, 2)))
    np.testing.assert_allclose(r[:, 1], float(new.centre[1]))


def test_added_mass_filter_is_exact_for_steady_acceleration():
    spec = rigid.BodySpec(mass=2.0, inertia=1.0, centre=(0.0, 0.0), added_mass=3.0)
    body = rigid.initial_body(spec, np.zeros((1, 2)), jnp.float64)
    body = body._replace(accel=jnp.array([0.0, 1.5, 0.0]))
    new = rigid.advance(body, spec, jnp.array([0.0, 3.0]), jnp.asarray(0.0), jnp.zeros(2), 0.01)
    assert float(new.accel[1]) == pytest.approx(3.0 / 2.0)


def test_buoyancy_restoring_force(held):
    """Held at ±Δ, the fluid's force differs from the weight by ≈ ρ0 g 2a Δ.

    Measured at dx = a/8 (2.1k particles), MODEL1 (MODEL4 within 0.7 %): odd part
    (F(−Δ) − F(+Δ))/2 = 38.1 N/m against
    ρ0 g 2aΔ = 37.5 N/m (+1.5 %; the exact hydrostatic odd part of a circle is 36.8). Tolerance
    6 %: at Δ = a/3 the lattice disc's staircase waterline shifts the displaced area by up to a
    cell per column, i.e. ~dx/(2a) = 6 %. At dx = a/4 the same number is 20 % short (a disc of
    49 cells is too coarse to have a circle's waterline).
    """
    f_up, f_0, f_down = held[DELTA][1], held[0.0][1], held[-DELTA][1]
    scene = held[0.0][0]
    weight = scene.body.mass * G
    linear = RHO0 * G * 2 * A * DELTA
    assert f_0 == pytest.approx(weight, rel=0.02)  # equilibrium: the half-immersed body floats
    assert 0.5 * (f_down - f_up) == pytest.approx(linear, rel=0.06)
    # each side restores, and the force follows the immersed area (±10 %, the staircase)
    assert weight - f_up == pytest.approx(RHO0 * G * (_segment(0) - _segment(DELTA)), rel=0.10)
    assert f_down - weight == pytest.approx(RHO0 * G * (_segment(-DELTA) - _segment(0)), rel=0.15)
    for _, _, res in held.values():  # a held body does not move
        assert np.all(np.abs(res.probes["heave_velocity"]) == 0.0)


def test_equilibrium_stays_put(at_rest):
    """A half-immersed cylinder (ρ_b = 500) released at rest at the equilibrium.

    Window 0.3 s at dx = a/4 (measured max |y| = 1.07 mm, reached at ≈ 0.25 s and receding; the
    body takes the reaction of the fluid's own pressure force). Beyond ~0.35 s the still-water
    lattice instability (rows shearing, ~10/s growth) drives the fluid to ~0.1 m/s and the
    body by ~2 mm at 0.55 s, so a longer window measures that, not the coupling. A body with
    mass ρ_b πa² instead of its cells' area would sink ~2 mm here and fail.
    """
    scene, res = at_rest
    assert res.time[-1] == pytest.approx(0.3)
    assert np.max(np.abs(res.probes["heave"])) < 1.5e-3


def test_equilibrium_within_1mm_over_2s_in_quiet_water():
    """The docs/method.md §9.3 criterion itself: drift < 1 mm over 2 s, at dx = a/4.

    With the paper's scheme the fluid's own still-water instability moves the body 6.9 mm by
    2 s (docs/validation.md), which says nothing about the coupling. With the fluid kept quiet
    (numerical viscosity nu_num = 0.015 m²/s at this dx, dx^1.5 scaling from 2–3e-3 at 5 mm, and
    density relaxation 0.01; tests/test_still_water.py) the body stays put: measured max
    |y| = 0.46 mm.
    The same viscosity over-damps the heave decay (docs/validation.md), so it is not used for the
    decay.
    """
    quiet = jisph.MODEL1.replace(nu_num=0.015, density_relaxation=0.01)
    scene, res = _run(COARSE, 0.0, (False, True, False), 2.0, model=quiet)
    assert res.time[-1] == pytest.approx(2.0)
    assert np.max(np.abs(res.probes["heave"])) < 1.0e-3


def test_passive_force_sums_the_corrector_forces():
    grad_p = jnp.array([[1.0, 2.0], [0.5, -1.0], [9.0, 9.0]])  # ⟨∇p/ρ⟩ [m/s²]
    m = jnp.array([2.0, 4.0, 1.0])
    body = jnp.array([True, True, False])
    r = jnp.array([[1.0, 0.0], [0.0, 1.0], [5.0, 5.0]])
    f, tq = rigid.passive_force(grad_p, m, body=body, r=r, centre=jnp.zeros(2))
    np.testing.assert_allclose(f, [-4.0, 0.0])  # −(2·(1, 2) + 4·(0.5, −1))
    # r × F: (1, 0) × (−2, −4) = −4 and (0, 1) × (−2, 4) = 2
    assert float(tq) == pytest.approx(-2.0)
    with pytest.raises(ValueError, match="coupling"):
        rigid.BodySpec(mass=1.0, inertia=1.0, centre=(0.0, 0.0), coupling="glued")


def test_coupling_choice_force_over_passive(at_rest):
    """docs/method.md §9.3 leaves the coupling open: picked by this test. Both hold the weight
    statically
    (held at equilibrium, dx = a/8, 10 ms: force 86.75 / passive 88.32 N/m against 87.22; for
    ±Δ both restore 38.0–38.1 N/m against 37.97). Released at rest (dx = a/4, 0.3 s) the
    passive body, solved as fluid of density ρ0 although it is 500, kicks the fluid (0.13 m/s)
    and moves 3.2 mm; the force-coupled body stays within 1.1 mm (at_rest)."""
    passive = _run_passive(COARSE, 0.0, (False, True, False), 0.3)[1]
    y_passive = np.max(np.abs(passive.probes["heave"]))
    y_force = np.max(np.abs(at_rest[1].probes["heave"]))
    assert y_force < 1.5e-3 < y_passive
    w = floating_cylinder.build(dx=FINE, coupling="passive", **TANK)
    assert w.body.coupling == "passive" and w.body.added_mass == 0.0
    n_force = build_scene("floating-cylinder", jisph.MODEL1, dx=FINE, **TANK).count(Kind.BODY)
    assert w.count(Kind.BODY) > n_force  # the passive disc is filled (a/8: 196 against 148)


def _run_passive(dx, y0, dof, t_end):
    scene = floating_cylinder.build(dx=dx, y0=y0, dof=dof,
                                    coupling="passive", **TANK)
    return scene, jisph.Simulation(scene, jisph.MODEL1).run(t_end, progress=False,
                                                             chunk_steps=100)


def test_first_trough_time(released):
    """Released Δ above equilibrium: first trough at the reference 0.328 s within 10 %.

    Measured at dx = a/4, MODEL1: trough at ≈ 0.32 s, depth ≈ −10 mm (reference −16.3 mm:
    MODEL1 damps too much, as the paper says, and 8 particles across is very coarse).
    """
    scene, res = released
    y, t = res.probes["heave"], res.time
    assert y[0] == pytest.approx(DELTA, abs=1e-4)
    k = int(np.argmin(y))
    assert 0.05 < t[k] < t[-1] - 0.02  # a real minimum inside the window
    assert t[k] == pytest.approx(0.328, rel=0.10)
    assert -DELTA < y[k] < -0.2 * DELTA  # it went through equilibrium and overshot
    assert res.cg_failures == 0


def test_first_trough_with_gc():
    """MODEL4 (GC + DS) released Δ above equilibrium: the body takes the conservative pair
    terms (``body_reaction="symmetric"``), so it feels its buoyancy and swings back. Measured at
    dx = a/4 in this 0.6 m tank: trough −4.7 mm at 0.309 s. With the exact reaction of GC's
    difference-form terms (``"pairs"``) it fell almost freely and the run stopped at 0.41 s with
    a fluid particle thrown out of the search box."""
    _, res = _run(COARSE, DELTA, (False, True, False), 0.42, model=jisph.MODEL4)
    y, t = res.probes["heave"], res.time
    k = int(np.argmin(y))
    assert 0.05 < t[k] < t[-1] - 0.02
    assert t[k] == pytest.approx(0.328, rel=0.10)
    assert -DELTA < y[k] < -0.1 * DELTA
    assert y[-1] > 0.0 and res.cg_failures == 0  # on its way back up


def test_coupling_is_stable_with_and_without_the_added_mass_filter(released):
    """Partitioned coupling of a body as light as its added mass (ρ_b πa² ≈ ρ0πa²/2). When the
    body took a force integrated apart from the fluid's own, the filter was what kept it stable
    (filter off: |F − Mg| reached 3.7 Mg by 0.4 s). With the body taking the exact reaction of
    the pair forces the fluid feels, both stay within ±Mg of the weight (measured at dx = a/4 over
    0.4 s: 50.7 N/m with the filter, 54.2 N/m without, Mg = 85.4 N/m). The filter stays the
    default."""
    scene, res = released
    weight = scene.body.mass * G
    assert np.max(np.abs(res.probes["force_y"] - weight)) < weight
    scene0 = build_scene("floating-cylinder", jisph.MODEL1, dx=COARSE, added_mass=0.0, **TANK)
    res0 = jisph.Simulation(scene0, jisph.MODEL1).run(0.4, progress=False, chunk_steps=100)
    assert np.max(np.abs(res0.probes["force_y"] - weight)) < weight
