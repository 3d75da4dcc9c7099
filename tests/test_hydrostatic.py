"""Hydrostatic tank, coarse (0.3 m × 0.1 m, dx = 1 cm, 0.15 s). The full-size 2 s runs are in
README.md and docs/validation.md."""

import numpy as np
import pytest

import jisph
from jisph.scenes import hydrostatic
from jisph.state import Kind

RHO_G_H = 1000.0 * 9.81 * 0.1
T_END = 0.15


@pytest.fixture(scope="module", params=["float64", "float32"])
def run(request):
    model = jisph.MODEL1
    scene = hydrostatic.build(h_over_dx=model.h_over_dx, dx=0.01, width=0.3)
    sim = jisph.Simulation(scene, model, dtype=request.param)
    return scene, sim.run(T_END, progress=False, chunk_steps=100)


def test_pressure_matches_hydrostatics(run):
    scene, res = run
    settle = res.time > 0.02  # the first steps build the pressure from p = 0
    for name in ("bottom", "bottom_interp", "mid"):
        err = res.probes[name][settle] - scene.theory[name](res.time[settle])
        assert np.max(np.abs(err)) < 0.02 * RHO_G_H, name


def test_first_step_already_close():
    # from rest with p = 0, one PPE solve gives the bottom pressure to a few per cent
    model = jisph.MODEL1
    scene = hydrostatic.build(h_over_dx=model.h_over_dx, dx=0.01, width=0.3)
    res = jisph.Simulation(scene, model).run(2e-3, progress=False, chunk_steps=4)
    assert abs(res.probes["bottom"][-1] - RHO_G_H) < 0.01 * RHO_G_H


def test_fluid_stays_in_tank_and_at_rest(run):
    """Bound 2 % of sqrt(gH): the surface particles at the wall–surface corners settle ≈ 0.1 dx
    away from the walls at up to 0.0144 m/s (1.45 %, float64; 0.0122 m/s with
    wall_contact = "solved"), the rest of the fluid stays below 0.7 % (docs/method.md §6.2)."""
    scene, res = run
    r = np.asarray(res.state.particles.r)
    fluid = scene.kind == Kind.FLUID
    assert np.all((r[fluid, 0] > 0) & (r[fluid, 0] < 0.3) & (r[fluid, 1] > 0))
    assert res.info["max_speed"].max() < 0.02 * np.sqrt(9.81 * 0.1)


def test_solver_diagnostics_recorded(run):
    scene, res = run
    assert res.cg_failures == 0
    assert np.all(res.info["cg_converged"] > 0)
    assert np.all(res.info["cg_iters"] > 0)
    assert np.all(res.info["n_surface"] > 0)
    assert res.steps == len(res.time)
    assert res.time[-1] == pytest.approx(T_END, rel=1e-6)


def test_float32_close_to_float64():
    model = jisph.MODEL1
    out = {}
    for dtype in ("float64", "float32"):
        scene = hydrostatic.build(h_over_dx=model.h_over_dx, dx=0.02, width=0.2)
        res = jisph.Simulation(scene, model, dtype=dtype).run(0.1, progress=False, chunk_steps=50)
        out[dtype] = res.probes["bottom"][-20:].mean()
    assert out["float32"] == pytest.approx(out["float64"], rel=1e-3)
