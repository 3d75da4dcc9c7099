"""Rotating square patch (docs/method.md §9.2): scene contents, first-step centre pressure,
stability.

Coarse (L/dx = 20) so the file runs in well under a minute on 2 CPU cores.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from jisph import PRESETS, SCENES, Kind, Simulation, SimulationError
from jisph.model import MODEL4
from jisph.scenes import square_patch as sp

P0 = sp.P_CENTER_0 * 1000.0  # −147.343 Pa for ρ = 1000, ω = 1, L = 1


def _first_step_pc(scene, model) -> float:
    sim = Simulation(scene, model)
    dt = scene.physics.dt if scene.physics.dt is not None else scene.physics.dt_max
    res = sim.run(dt * (1 + 1e-9), progress=False, chunk_steps=1)
    assert res.steps == 1
    return float(res.probes["center"][0])


def test_registered_and_builds_only_what_it_has():
    scene = SCENES["square-patch"](l_over_dx=20)
    assert scene.name == "square-patch"
    assert scene.physics.gravity is None
    assert scene.physics.nu == 0.0
    assert np.all(scene.kind == Kind.FLUID)
    assert scene.count(Kind.WALL) == scene.count(Kind.DUMMY) == 0
    assert scene.n == 21 * 21  # surface placement: lattice −L/2 … L/2 inclusive
    assert [p.name for p in scene.probes] == ["center"]
    assert scene.probes[0].point == (0.0, 0.0)
    # rigid rotation u = ω y, v = −ω x
    np.testing.assert_allclose(scene.u[:, 0], scene.r[:, 1])
    np.testing.assert_allclose(scene.u[:, 1], -scene.r[:, 0])
    # DS condition C_u ≤ 1 − α_ds holds for the cap on the step
    u0 = 1.0 / math.sqrt(2.0)
    assert scene.physics.dt_max * u0 / scene.physics.dx <= 1.0 - MODEL4.alpha_ds + 1e-12
    # the neighbour box holds the ballistic tip radius at tω = 4 (2.92 L)
    assert min(-scene.lower[0], -scene.lower[1], scene.upper[0], scene.upper[1]) > 3.0


def test_initial_pressure_series_and_reference():
    x = np.asarray([0.0, 0.5, 0.2])
    y = np.asarray([0.0, 0.1, -0.5])
    p = sp.pressure_series(x, y)
    assert p[0] == pytest.approx(P0, rel=1e-4)
    np.testing.assert_allclose(p[1:], 0.0, atol=1e-9)
    # ∇²p = 2ρω²: five-point Laplacian of the series at an interior point
    e = 1e-3
    lap = (sp.pressure_series(np.asarray([e, -e, 0, 0]) + 0.1, np.asarray([0, 0, e, -e])).sum()
           - 4 * sp.pressure_series(np.asarray([0.1]), np.asarray([0.0]))[0]) / e**2
    assert lap == pytest.approx(2000.0, rel=1e-2)
    ref = sp.reference()
    assert ref["t_omega"][0] == 0.0 and ref["t_omega"][-1] == pytest.approx(2.0)
    assert ref["p_c_Pa"][0] == pytest.approx(P0, abs=1e-3)
    scene = sp.build(l_over_dx=20, initial_pressure="zero")
    assert np.all(scene.p == 0.0)
    th = scene.theory["center"]
    assert th(0.0) == pytest.approx(-147.342)
    assert th(2.0) == pytest.approx(-58.971)
    assert np.isnan(th(2.5))
    assert sp.reference_tip_radius(2.0) == pytest.approx(1.5764)
    with pytest.raises(ValueError, match="placement"):
        sp.build(l_over_dx=20, placement="edge")
    with pytest.raises(ValueError, match="integer"):
        sp.build(l_over_dx=20.5)


def test_first_step_center_pressure_and_placement():
    """p_c after one step within 8 % of the series for both placements.

    Measured (MODEL4, h = 1.4 dx, L/dx = 20): surface placement −156.4 Pa (6.2 % high; −151.4,
    2.8 %, at L/dx = 50), cell placement −141.5 Pa (4.0 % low). At h = 1.3 dx they read −145.7
    (1.1 % low) and −131.7 (10.6 % low); the surface placement stays the default.
    """
    pc_surface = _first_step_pc(sp.build(l_over_dx=20), MODEL4)
    assert pc_surface == pytest.approx(P0, rel=0.08)
    cell = sp.build(l_over_dx=20, placement="cell")
    assert cell.n == 20 * 20
    pc_cell = _first_step_pc(cell, MODEL4)
    assert pc_cell == pytest.approx(P0, rel=0.08)
    assert pc_surface < P0 < pc_cell  # the two bracket the series at this h


@pytest.mark.parametrize("name", list(PRESETS))
def test_no_nan_to_t_omega_1(name):
    """Each model to tω = 1 at L/dx = 20: a clean run (all four are, measured), or for MODEL2
    only, a clean SimulationError naming the step. The patch's extent follows the reference
    tip radius (0.9988 L) within 5 %. MODEL4 also follows the reference p_c: RMSE over tω ≤ 1
    below 13 Pa (measured 11.1 Pa, the ρ0 GC form; the summation-density form, which fails the
    tank, gave 6.0) and the mean over tω ∈ [0.75, 1] within 8 % (measured 5.3 % above the
    reference); single samples carry ±20 Pa spikes. MODEL1–3 run clean but their p_c is not
    checked: without GC + DS it collapses or oscillates in the negative-pressure field."""
    model = PRESETS[name]
    scene = sp.build(h_over_dx=model.h_over_dx, l_over_dx=20, t_omega_max=1.0)
    sim = Simulation(scene, model)
    try:
        res = sim.run(1.0, progress=False, chunk_steps=50)
    except SimulationError as exc:
        assert name == "MODEL2", f"{name} went non-finite: {exc}"
        assert "step" in str(exc)
        return
    assert np.all(np.isfinite(res.probes["center"]))
    assert res.time[-1] == pytest.approx(1.0)
    r = np.asarray(res.state.particles.r)
    assert np.all(np.isfinite(r))
    tip = float(np.max(np.linalg.norm(r, axis=1)))
    assert tip == pytest.approx(sp.reference_tip_radius(1.0), rel=0.05)
    if name == "MODEL4":
        pc = res.probes["center"]
        ref = scene.theory["center"](res.time)
        assert float(np.sqrt(np.mean((pc - ref) ** 2))) < 13.0
        late = res.time >= 0.75
        assert float(np.mean(pc[late])) == pytest.approx(float(np.mean(ref[late])), rel=0.08)
