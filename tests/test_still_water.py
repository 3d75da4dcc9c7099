"""Quiet still water over 2 s (docs/validation.md, *Quiet still water*), coarse.

The paper's scheme (MODEL1 as is) is linearly unstable in still water: its speeds pass the bound of
1 % of sqrt(gH) within ~0.3 s (experiments/stability_modes.py). Two additions, both off in the
presets, keep it quiet: a numerical viscosity ``nu_num`` that damps the growing lattice modes, and
a density relaxation ``density_relaxation`` that stops the slow density drift (ECS ∝ Dρ/Dt
vanishes at rest, so nothing else pulls ρ back to ρ0, and the rows under the surface thin
until they flicker onto the free surface).

Tank 0.3 m × 0.1 m at dx = H/10 = 1 cm (479 particles), 2 s (3 962 steps). nu_num = 5e-3 m²/s
here (2e-3 suffices at the README's dx = 5 mm: the value needed grows as dx^1.5). Measured with
these settings at h = 1.3 dx (float64): max speed 0.27 % of sqrt(gH), probes within 0.7 % of
ρ0 g (H − y) after the first millisecond; the bounds below hold at the shipped h = 1.4 dx.
The first PPE solve from rest reads 4–7 % low; two steps later the
pressure has settled, so the pressure bound is checked from t = 1 ms on.
"""

import math

import numpy as np
import pytest

import jisph
from jisph.observers import EnergyWarning
from jisph.scenes import hydrostatic
from jisph.state import Kind

RHO_G_H = 1000.0 * 9.81 * 0.1
SQRT_GH = math.sqrt(9.81 * 0.1)
QUIET = {"nu_num": 5e-3, "density_relaxation": 0.01}


def _run(model, dtype, t_end, **kw):
    scene = hydrostatic.build(h_over_dx=model.h_over_dx, dx=0.01, width=0.3)
    return scene, jisph.Simulation(scene, model, dtype=dtype).run(
        t_end, progress=False, chunk_steps=200, **kw
    )


@pytest.fixture(scope="module", params=[(QUIET, "float64", 2.0), (QUIET, "float32", 1.0)],
                ids=["quiet-float64-2s", "quiet-float32-1s"])
def quiet(request):
    """MODEL1 with the quiet additions. (The mirror-consistent surface, which kept this tank
    quiet with the earlier dry walls, now grows to 18 % of sqrt(gH) by 2 s: README, Known
    problems.)"""
    extra, dtype, t_end = request.param
    return _run(jisph.MODEL1.replace(**extra), dtype, t_end)


def test_quiet_still_water_stays_at_rest(quiet):
    scene, res = quiet
    assert res.info["max_speed"].max() < 0.01 * SQRT_GH
    r = np.asarray(res.state.particles.r)
    fluid = scene.kind == Kind.FLUID
    assert np.all((r[fluid, 0] > 0) & (r[fluid, 0] < 0.3) & (r[fluid, 1] > 0))


def test_quiet_still_water_pressure_within_two_percent(quiet):
    scene, res = quiet
    settled = res.time > 1e-3
    for name in ("bottom", "bottom_interp", "mid"):
        err = res.probes[name][settled] - scene.theory[name](res.time[settled])
        assert np.max(np.abs(err)) < 0.02 * RHO_G_H, name


def test_quiet_still_water_has_a_steady_free_surface(quiet):
    # no particle flickers on and off the free surface (the drift's symptom without relaxation)
    _, res = quiet
    ns = res.info["n_surface"][res.time > 1e-3]
    assert ns.min() == ns.max()


@pytest.fixture(scope="module")
def paper_scheme():
    """MODEL1 as is over 0.5 s, its energy watch at 2e-4 of M g H (docs/method.md §4.1)."""
    with pytest.warns(EnergyWarning):
        return _run(jisph.MODEL1, "float64", 0.5, energy_tolerance=2e-4)


@pytest.mark.xfail(strict=True, reason="the paper's scheme is unstable in still water "
                   "(docs/validation.md, Stability analysis): speeds pass 1 % of sqrt(gH) "
                   "within ~0.3 s")
def test_paper_scheme_meets_the_speed_bound_over_half_a_second(paper_scheme):
    _, res = paper_scheme
    assert res.info["max_speed"].max() < 0.01 * SQRT_GH


def test_the_energy_watch_flags_the_paper_schemes_churn_and_not_the_quiet_tank(paper_scheme,
                                                                              quiet):
    # measured: the paper's scheme makes 4.9e-4 of M g H by 0.5 s (most of it lifting the
    # fluid, the rest as motion at up to 8 % of sqrt(gH)); the quiet tank's excess only falls
    _, res = paper_scheme
    assert 2e-4 < res.extra["energy_created"] < 2e-3
    assert "making energy" in res.extra["energy"]
    _, calm = quiet
    assert calm.extra["energy"] is None and calm.extra["energy_created"] < 1e-6


def test_density_relaxation_source_sign_and_size():
    import jax.numpy as jnp

    from jisph import operators as ops

    e = jnp.array([0.01, -0.02, 0.0])
    dt = 1e-3
    s = ops.density_relaxation_source(e, 0.05, dt)
    # the HS source of the compression rate γ ρ0 e/Δt: compressed (e > 0) acts as compression
    np.testing.assert_allclose(s, ops.hs_source(0.05 * 1000.0 * e / dt, 1000.0, dt), rtol=1e-12)
    assert s[0] < 0 < s[1] and s[2] == 0.0


def test_surface_mirror_makes_the_resting_lattice_an_equilibrium():
    # a few steps from rest: the mirror-consistent surface settles on ρ0 g H (980.5 against 981
    # at dx = 1 cm) where the cut supports leave the paper's scheme at 984.5 (+0.35 %)
    model = jisph.MODEL1.replace(surface_mirror=True)
    scene, res = _run(model, "float64", 6e-3)
    assert abs(res.probes["bottom"][-1] - RHO_G_H) < 0.002 * RHO_G_H
    _, base = _run(jisph.MODEL1, "float64", 6e-3)
    assert base.probes["bottom"][-1] - RHO_G_H > 0.003 * RHO_G_H
    with pytest.raises(ValueError, match="surface_mirror"):
        jisph.Model(surface_mirror=True, laplacian="shao_lo")


def test_quiet_options_validated_and_described():
    with pytest.raises(ValueError, match="nu_num"):
        jisph.Model(nu_num=-1e-3)
    with pytest.raises(ValueError, match="density_relaxation"):
        jisph.Model(density_relaxation=2.0)
    m = jisph.MODEL1.replace(**QUIET)
    assert "nu_num 0.005" in m.describe() and "density_relaxation 0.01" in m.describe()
    assert jisph.MODEL1.describe() == "CISPH-HS-HL-ECS"
