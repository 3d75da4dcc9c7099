"""Calibration against the square patch's reference centre pressure (docs/method.md
§10).

Scene: rotating square patch, L/dx = 12, MODEL4, fixed Δt = 2 ms, float64, 8 steps. Target: the
reference curve p_c(t) shipped with jisph (scene.theory["center"]) at the kernel-interpolated
centre probe.

- κ (the HL factor) sets the pressure level (p ∝ 1/κ), so the reference identifies it: from
  κ = 0.35 Adam reaches the loss minimum near κ ≈ 0.51 (measured: RMSE 24.9 → 7.4 Pa in 12
  iterations; the gradient changes sign between κ = 0.48 and 0.51).
- α_ds against the same target needs a layout where DS acts (jitter ε = 0.3): the gradient is
  finite and non-zero and the best iterate is no worse than the start. (The fit itself is poor
  here: DS's start-up kicks on so irregular a layout dominate the error, RMSE ≈ 390 Pa.)
"""

import numpy as np
import pytest

from jisph.calibrate import calibrate
from jisph.driver import Simulation
from jisph.model import MODEL4
from jisph.scenes import square_patch

N_STEPS = 8


def test_kappa_calibrated_against_reference_centre_pressure():
    sc = square_patch.build(l_over_dx=12, dt=2e-3, t_omega_max=1.0)
    sim = Simulation(sc, MODEL4, dtype="float64")
    res = calibrate(sim, sc.theory["center"], n_steps=N_STEPS, probe="center", fit=("kappa",),
                    init={"kappa": 0.35}, learning_rate=0.15, max_iters=12)
    before, after = res.rmse()
    assert after < 0.5 * before, (before, after)
    assert 0.45 < res.value("kappa") < 0.6
    g = np.asarray(res.history["grad_kappa"])
    assert g[0] < 0  # too small a κ over-predicts |p|: the loss falls as κ grows


def test_alpha_ds_gradient_against_reference_centre_pressure():
    sc = square_patch.build(l_over_dx=12, jitter=0.3, seed=1, dt=2e-3,
                            t_omega_max=1.0)
    sim = Simulation(sc, MODEL4, dtype="float64")
    res = calibrate(sim, sc.theory["center"], n_steps=N_STEPS, probe="center",
                    init={"alpha_ds": 0.6}, learning_rate=0.1, max_iters=3)
    g = np.asarray(res.history["grad_alpha_ds"])
    assert np.all(np.isfinite(g))
    assert abs(g[0]) > 0, "DS idle: the loss does not depend on alpha_ds in this layout"
    assert res.loss <= res.initial_loss
    assert 0.0 < res.value("alpha_ds") < 1.0
    assert res.history["alpha_ds"][0] == pytest.approx(0.6)


def test_cli_fits_kappa_against_the_patch_reference(tmp_path, capsys):
    import json

    from jisph.cli import main

    rc = main(["calibrate", "square-patch", "--model", "MODEL4", "--fit", "kappa",
               "--kappa0", "0.35", "--dx", str(1.0 / 12), "--dt", "2e-3", "--steps", "8",
               "--iters", "4", "--out", str(tmp_path)])
    assert rc == 0
    out = json.loads((tmp_path / "result.json").read_text())
    assert out["fit"] == "kappa" and out["start"] == 0.35
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["command"].startswith("jisph calibrate square-patch") and manifest["commit"]
    assert out["fitted"] > 0.37 and out["rmse_fitted"] < out["rmse_start"]  # towards κ ≈ 0.51
    printed = capsys.readouterr().out
    assert "kappa 0.35 ->" in printed and "dL/dkappa" in printed
    assert main(["calibrate", "square-patch", "--fit", "kappa", "--twin", "0.85",
                 "--out", str(tmp_path)]) == 2
    assert "--twin ALPHA makes a twin at another alpha_ds" in capsys.readouterr().err
    assert main(["calibrate", "square-patch", "--model", "MODEL1", "--out", str(tmp_path)]) == 2
    assert "has no DS" in capsys.readouterr().err
