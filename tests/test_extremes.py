"""Stability at the extremes: each case stays within a stated bound or stops with a clear
diagnostic (the step and time), never NaN silently.

Tank 0.2 m × 0.1 m, dx = 1 cm (dx = 2 cm for the long amplifying run), float64 unless stated,
presets as shipped (h = 1.4 dx, irregular cases on the relaxed layout). Measured outcomes, which
these tests pin:

| case | outcome |
|---|---|
| Courant 0.5, MODEL1, hydrostatic, Δt_max 2 ms (4× default), 0.3 s | bounded |
| Courant 0.5 with DS (α_ds = 0.85) | refused at construction: C_u ≤ 1 − α_ds |
| ε = 0.3, MODEL1, CASE4, 0.2 s | bounded: RMSE 35 Pa (relaxed layout, closest pair 0.9 dx) |
| ε = 0.3, MODEL3, CASE4, 0.2 s | bounded: RMSE 35 Pa, 0.09 m/s (it left the domain before the
  layout's separation pass: DS kicked the pairs it had left closer than α_ds dx) |
| α_ds = 0.5, MODEL3, CASE4, 0.2 s | bounded: RMSE 14.4 Pa |
| α_ds = 0.95 (C_u = 0.05), MODEL3, CASE4, 0.2 s | bounded but churning: RMSE 216 Pa, 2.1 m/s |
| dx = H/5 | tests/test_stability.py (every model, CASE1/CASE4, 1 s) |
| amplifying gravity to t = 1.2 s, MODEL1, CASE1, dx = 2 cm | bounded: RMSE 146 Pa |
| float32, CASE3, MODEL1 and MODEL4, 0.2 s | RMSE = float64's within 10 % |
"""

import numpy as np
import pytest

import jisph
from jisph.driver import Simulation
from jisph.scenes import hydrostatic
from jisph.scenes import oscillating_gravity as og

M1, M3, M4 = jisph.MODEL1, jisph.MODEL3, jisph.MODEL4
TANK = dict(dx=0.01, width=0.2)


def _run(model, scene, t_end, dtype="float64"):
    res = Simulation(scene, model, dtype=dtype).run(t_end, progress=False, chunk_steps=100)
    assert np.all(np.isfinite(res.info["max_speed"]))
    assert res.cg_failures == 0
    return res


def test_courant_half_stays_bounded():
    m = M1.replace(courant=0.5)
    sc = hydrostatic.build(h_over_dx=m.h_over_dx, dt_max=2e-3, **TANK)
    res = _run(m, sc, 0.3)
    assert res.rmse("bottom", sc.theory["bottom"]) < 100.0
    assert res.info["max_speed"].max() < 0.1


def test_courant_half_with_ds_is_refused():
    with pytest.raises(ValueError, match=r"courant = 0\.5 must be <= 1 - alpha_ds"):
        M3.replace(courant=0.5)
    assert M3.replace(alpha_ds=0.9, courant=0.1).courant == 0.1  # the bound itself is allowed


def test_irregularity_03_without_ds_stays_bounded():
    sc = og.build(case="CASE4", jitter=0.3, **TANK)
    res = _run(M1, sc, 0.2)
    assert res.rmse("wall", sc.theory["wall"]) < 80.0  # measured 34.8


def test_irregularity_03_with_ds_stays_bounded():
    sc = og.build(case="CASE4", jitter=0.3, **TANK)
    assert sc.config["relaxation"]["closest_pair_dx_after"] >= 0.9 - 1e-4
    res = _run(M3, sc, 0.2)
    assert res.time[-1] == pytest.approx(0.2)
    assert res.rmse("wall", sc.theory["wall"]) < 60.0  # measured 35.1
    assert res.info["max_speed"].max() < 0.2  # measured 0.094


def test_alpha_ds_half_stays_bounded():
    m = M3.replace(alpha_ds=0.5)
    sc = og.build(h_over_dx=m.h_over_dx, case="CASE4", **TANK)
    res = _run(m, sc, 0.2)
    assert res.rmse("wall", sc.theory["wall"]) < 300.0
    assert res.info["ds_active_fraction"].max() < 0.01  # pairs hardly ever come within 0.5 dx


def test_alpha_ds_095_stays_finite_but_churns():
    # DS at 0.95 dx pushes apart pairs that ordinary motion brings that close: the tank churns
    # (measured RMSE 216 Pa, max speed 2.07 m/s) but the run stays finite and inside the tank
    m = M3.replace(alpha_ds=0.95, courant=0.05)
    sc = og.build(h_over_dx=m.h_over_dx, case="CASE4", **TANK)
    res = _run(m, sc, 0.2)
    assert res.time[-1] == pytest.approx(0.2)
    assert res.rmse("wall", sc.theory["wall"]) < 400.0
    assert res.info["ds_active_fraction"].max() > 0.01


def test_amplifying_gravity_to_1_2_s_stays_bounded():
    sc = og.build(case="CASE1", dx=0.02, width=0.2)
    res = _run(M1, sc, 1.2)
    assert res.time[-1] == pytest.approx(1.2)
    assert res.rmse("wall", sc.theory["wall"]) < 180.0


@pytest.mark.parametrize("model", [M1, M4], ids=["MODEL1", "MODEL4"])
def test_float32_costs_under_10_percent(model):
    sc = og.build(h_over_dx=model.h_over_dx, case="CASE3", **TANK)
    r64 = _run(model, sc, 0.2).rmse("wall", sc.theory["wall"])
    r32 = _run(model, sc, 0.2, dtype="float32").rmse("wall", sc.theory["wall"])
    assert abs(r32 - r64) <= 0.1 * r64, (r32, r64)


def test_out_of_range_extremes_are_refused():
    with pytest.raises(ValueError, match="jitter"):
        og.build(case="CASE4", jitter=0.5, **TANK)
    with pytest.raises(ValueError, match="alpha_ds"):
        M3.replace(alpha_ds=1.0)
    with pytest.raises(ValueError, match="courant"):
        M1.replace(courant=1.5)
