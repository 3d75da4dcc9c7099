"""The energy budget (docs/method.md §4.1): the accounting is exact for a body-force-only update,
and the watch fires on energy the body force did not give, measured from its lowest point."""

import warnings

import jax.numpy as jnp
import numpy as np
import pytest

from jisph import energy, rigid
from jisph.observers import EnergyWarning, EnergyWatch


def test_free_fall_gains_exactly_the_work_of_gravity():
    # the step's own update for a particle that feels only g: u¹ = u⁰ + Δt g, r¹ = r⁰ + Δt u¹
    rng = np.random.default_rng(0)
    r0, u0 = rng.normal(size=(50, 2)), rng.normal(size=(50, 2))
    m = rng.uniform(0.5, 1.5, 50)
    fluid = np.arange(50) < 40  # the rest are walls: neither energy nor work
    g, dt = jnp.array([0.3, -9.81]), 1e-3
    u1 = np.where(fluid[:, None], u0 + dt * np.asarray(g), u0)
    r1 = np.where(fluid[:, None], r0 + dt * u1, r0 + 0.1)
    gain = energy.kinetic_energy(u1, m, fluid) - energy.kinetic_energy(u0, m, fluid)
    work = energy.body_force_work(g, dt, r0, r1, u0, u1, m, fluid)
    assert float(work) == pytest.approx(float(gain), rel=1e-12)
    # without the mean-velocity term the work is off by ½ Δt² Σ m g²: first order, not exact
    plain = float(jnp.sum(jnp.where(fluid, m * ((r1 - r0) @ g), 0.0)))
    assert abs(plain - float(gain)) > 1e-3 * abs(float(gain))


def test_a_falling_body_is_counted_with_the_fluid():
    spec = rigid.BodySpec(mass=2.0, inertia=0.1, centre=(0.0, 0.0))
    b0 = rigid.initial_body(spec, np.zeros((3, 2)), jnp.float64)
    b0 = b0._replace(velocity=jnp.array([0.2, -0.5]), omega=jnp.asarray(0.3))
    g, dt = jnp.array([0.0, -9.81]), 2e-3
    b1 = b0._replace(velocity=b0.velocity + dt * g)
    b1 = b1._replace(centre=b0.centre + dt * b1.velocity)
    no = np.zeros(0, bool)
    z = np.zeros((0, 2))
    gain = (energy.kinetic_energy(z, np.zeros(0), no, body=b1, spec=spec)
            - energy.kinetic_energy(z, np.zeros(0), no, body=b0, spec=spec))
    work = energy.body_force_work(g, dt, z, z, z, z, np.zeros(0), no, body0=b0, body1=b1,
                                  spec=spec)
    assert float(work) == pytest.approx(float(gain), rel=1e-12)
    e0 = float(energy.kinetic_energy(z, np.zeros(0), no, body=b0, spec=spec))
    assert e0 == pytest.approx(0.5 * 2.0 * (0.04 + 0.25) + 0.5 * 0.1 * 0.09, rel=1e-12)


def _feed(watch, ke, work, chunk=7):
    t = 1e-3 * np.arange(1, len(ke) + 1)
    for a in range(0, len(ke), chunk):
        s = slice(a, a + chunk)
        watch.steps(t[s], np.zeros((len(t[s]), 0)),
                    {"kinetic_energy": np.asarray(ke[s]), "body_force_work": np.asarray(work[s])})


def test_watch_is_silent_while_the_body_force_pays_for_the_energy():
    w = EnergyWatch(0.0, 10.0, fraction=1e-3)
    ke = np.linspace(0.01, 5.0, 100)
    _feed(w, ke, np.diff(np.concatenate([[0.0], ke])))  # every joule paid by gravity
    assert w.found is None and w.created < 1e-12


def test_watch_fires_on_a_rise_from_the_lowest_point():
    # 0.5 J/m lost (dissipation), then 0.03 J/m made from nothing: 3e-3 of the scale 10 J/m
    ke = np.concatenate([np.linspace(1.0, 0.5, 50), np.linspace(0.5, 0.53, 50)])
    w = EnergyWatch(1.0, 10.0, fraction=2e-3)
    with pytest.warns(EnergyWarning, match="making energy"):
        _feed(w, ke, np.zeros(100))
    assert w.created == pytest.approx(3e-3, rel=1e-9)
    assert "t = 0.05 s" in w.found  # measured from the lowest point, not from the start
    quiet = EnergyWatch(1.0, 10.0, fraction=4e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _feed(quiet, ke, np.zeros(100))
    assert quiet.found is None and quiet.created == pytest.approx(3e-3, rel=1e-9)


def test_watch_validates_its_settings():
    with pytest.raises(ValueError, match="fraction"):
        EnergyWatch(0.0, 1.0, fraction=0.0)
    with pytest.raises(ValueError, match="scale"):
        EnergyWatch(0.0, -1.0)
    off = EnergyWatch(0.0, 0.0)  # nothing to measure against: off
    _feed(off, np.ones(10), np.zeros(10))
    assert off.found is None and off.created == 0.0


def test_run_refuses_an_energy_tolerance_out_of_range():
    import jisph
    from jisph.scenes import hydrostatic

    sim = jisph.Simulation(hydrostatic.build(dx=0.02, width=0.2), jisph.MODEL1)
    for bad in (0.0, 1.0, -1e-3):
        with pytest.raises(ValueError, match=r"energy_tolerance .* must be in \(0, 1\)"):
            sim.run(0.01, progress=False, energy_tolerance=bad)
