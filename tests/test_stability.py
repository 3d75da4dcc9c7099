"""Every model runs CASE1 and CASE4 of the oscillating-gravity tank to the end.

Coarse: 0.2 m × 0.1 m tank at dx = 2 cm (144 particles), t = 0 … 1.0 s (4 000 steps of T/160),
float64. Passes: the run reaches t_end with a finite state, every PCG solve converged, and the
bottom-wall RMSE stays below a bound. The bounds are the measured values (stop 9: MODEL1 57 /
459 Pa, MODEL3 49 / 239 Pa, MODEL4 134 / 620 Pa for CASE1 / CASE4) with headroom: they guard
against a blow-up, not a claim of accuracy — at this resolution the row-shear instability of the
square lattice (experiments/stability_modes.py) and DS's start-up kicks on the irregular layout
dominate. ρ0 g H = 981 Pa.

MODEL2 (GC without DS) is expected to fail, as in the paper ("not measurable"): it goes
non-finite or leaves the tank before 1 s. Marked xfail(strict) so that a fix shows up.
"""

import math

import pytest

from jisph.reproduce.table1 import run_case

BOUND = {  # Pa, bottom-wall RMSE over 0–1 s at dx = 2 cm
    ("MODEL1", "CASE1"): 120.0,
    ("MODEL3", "CASE1"): 120.0,
    ("MODEL4", "CASE1"): 300.0,
    ("MODEL1", "CASE4"): 800.0,
    ("MODEL3", "CASE4"): 500.0,
    ("MODEL4", "CASE4"): 900.0,
}


def _params():
    for case in ("CASE1", "CASE4"):
        for model in ("MODEL1", "MODEL2", "MODEL3", "MODEL4"):
            marks = ()
            if model == "MODEL2":
                marks = pytest.mark.xfail(strict=True, reason="GC without DS goes unstable "
                                          "(paper: not measurable); see docs/validation.md, MODEL2")
            yield pytest.param(model, case, marks=marks, id=f"{model}-{case}")


@pytest.mark.parametrize("model,case", list(_params()))
def test_model_runs_case_to_the_end(model, case):
    row = run_case(model, case, dx=0.02, t_end=1.0, width=0.2)
    assert row["status"] == "ok", f"{model} {case}: {row.get('error')}"
    assert math.isfinite(row["rmse_wall"]) and math.isfinite(row["rmse_probe"])
    assert row["rmse_wall"] < BOUND[(model, case)], row["rmse_wall"]
    assert row["steps"] >= 4000
    assert row["cg_failures"] == 0
