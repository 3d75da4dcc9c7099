"""CI-sized soak (experiments/soak.py): 2 000 steps of a coarse still tank in float32 and float64
and the coarse dam break up to its run-up, with nothing lost, nothing non-finite, no wall
crossing and no PCG miss."""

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
    assert row["mass_rel_change"] == 0.0 and row["cg_failures"] == 0
    # the coarse tank (5 rows of water) carries the growing still-water modes of the presets
    # (README, Known problems): measured drift 0.05 (float32) and 0.09 (float64) of ρgH
    assert abs(row["pressure_drift_of_rho_g_h"]) < 0.15


def test_dam_break_soak_to_the_run_up():
    row = soak.soak("dam-break", steps=400, dtype="float64", model_name="MODEL4", coarse=True,
                    chunk_steps=200)
    assert row["outcome"] == "ok" and row["steps"] >= 400
    assert row["finite"] and row["fluid_end"] == row["fluid_start"] and row["cg_failures"] == 0
