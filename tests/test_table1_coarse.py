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
