"""Table 1 regression, CI-sized: CASE3 (constant amplitude, regular layout) in a 0.3 m × 0.1 m
tank at dx = 1 cm over 0.5 s, wall-particle RMSE against ρ0 g_d(t) H, float64.

Measured with the presets: MODEL4 5.1 N/m², MODEL1 3.9 N/m². The previous presets (h = 1.3 dx, GC
read with the summation density, density-only free surface) gave 30.1 and 20.2 here, and
~700 N/m² for MODEL4 at dx = 5 mm.
"""

import pytest

import jisph
from jisph.scenes import oscillating_gravity as og


@pytest.mark.parametrize(("name", "bound"), [("MODEL4", 10.0), ("MODEL1", 8.0)])
def test_case3_wall_rmse(name, bound):
    model = jisph.PRESETS[name]
    scene = og.build(h_over_dx=model.h_over_dx, case="CASE3", dx=0.01, width=0.3)
    res = jisph.Simulation(scene, model).run(0.5, progress=False, chunk_steps=100)
    assert res.time[-1] == pytest.approx(0.5)
    assert res.rmse("wall", scene.theory["wall"]) < bound


def test_a_packed_layouts_contact_line_stays_at_the_wall():
    """CASE2 seed 14 starts its right-hand contact-line particle at ∇·r = 1.506 with the dry
    wall counted (docs/method.md §6.1): solved as interior it slid down the wall and MODEL4
    reached 1.5 m/s by t = 0.11 s and threw a particle out at 0.2 s. With the dry wall left out
    of ∇·r (the presets) the fluid stays under 0.04 m/s (measured 0.03) and the run is as
    accurate as the other layouts' (wall RMSE 6.79 N/m² to 0.5 s; 5.8–7.8 over seeds 0–15)."""
    model = jisph.PRESETS["MODEL4"]
    assert model.surface_divr_dry == "exclude"
    scene = og.build(h_over_dx=model.h_over_dx, case="CASE2", dx=0.01, width=0.3, seed=14)
    res = jisph.Simulation(scene, model).run(0.15, progress=False, chunk_steps=100)
    assert res.time[-1] == pytest.approx(0.15)
    assert res.info["max_speed"].max() < 0.04
