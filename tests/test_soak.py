"""CI-sized soak (experiments/soak.py): 2 000 steps of a coarse still tank in float32 and float64
and the coarse dam break past its run-up, with nothing lost, nothing non-finite, no wall
crossing and no PCG miss, and the droplets that detach never taken for a volume without a free
surface."""

import importlib.util
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location(
    "soak", Path(__file__).parents[1] / "experiments" / "soak.py")
soak = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(soak)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_still_tank_soak(dtype):
    row = soak.soak("hydrostatic", steps=2000, dtype=dtype, model_name="MODEL4", coarse=True,
                    chunk_steps=500)
    assert row["outcome"] == "ok" and row["steps"] >= 2000
    assert row["finite"] and row["fluid_end"] == row["fluid_start"]
    assert row["cg_failures"] == 0
    # the coarse tank (5 rows of water) carries the growing still-water modes of the presets
    # (README, Known problems): measured drift 0.05 (float32) and 0.09 (float64) of ρgH
    assert abs(row["pressure_drift_of_rho_g_h"]) < 0.15


def test_dam_break_soak_past_the_run_up_with_detached_droplets():
    """1 000 steps (t ≈ 0.42 s, T ≈ 4.9) of the coarse dam break: the surge climbs the right wall
    and droplets detach from it (measured: from t ≈ 0.35 s, up to 5 pieces). Each carries its
    own free surface, so the PPE sees no volume without one (docs/method.md §5.6) and solves
    every step."""
    row = soak.soak("dam-break", steps=1000, dtype="float64", model_name="MODEL4", coarse=True,
                    chunk_steps=100)
    assert row["outcome"] == "ok" and row["steps"] >= 1000
    assert row["finite"] and row["fluid_end"] == row["fluid_start"] and row["cg_failures"] == 0
    assert row["max_fluid_pieces"] >= 2  # a droplet did detach
    assert row["max_isolated"] == 0
