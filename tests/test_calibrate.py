"""Calibration of α_ds with optax (docs/method.md §10): a twin experiment and the CLI.

Twin: the oscillating-gravity tank, CASE4, 0.2 m × 0.05 m at dx = 1 cm (224 particles),
MODEL3, fixed dt = 0.5 ms, float64; target = the same runs at α_ds = 0.85; start 0.6;
recovered within ±0.01.

Why this set-up (each choice measured on loss scans in α_ds in steps of 0.0125):
- layout jitter ε = 0.3, not the paper's 0.1: DS acts only on pairs closer than α_ds·dx. With
  ε = 0.1 no pair is ever closer than ~0.83 dx: the loss is exactly flat (zero gradient) from
  0.6 up to there and no gradient method can leave the start. With ε = 0.25 only a handful of
  pairs act near 0.6 and their effect has a random sign: the loss has small bumps there and
  Adam walked the wrong way (to 0.56) in some layouts. ε = 0.3 gives enough pairs below 0.6 dx.
- the loss is the pressure *field* (every fluid and wall particle, 134 probes), averaged over
  an ensemble of 3 layouts (seeds 0–2; Ensemble.probe_loss): one particle's pressure responds
  to the pair-by-pair switching of DS, the field averaged over layouts follows the trend.
  (The single bottom probe: best 0.839 over the same 40 iterations.)
- a horizon of 5 steps: over longer horizons the response to α decorrelates (chaos).
"""

import jax.numpy as jnp
import numpy as np
import pytest
from notebook_runner import execute

from jisph.calibrate import (
    calibrate,
    from_unconstrained,
    to_unconstrained,
    twin_target,
)
from jisph.driver import Simulation
from jisph.ensemble import Ensemble
from jisph.model import MODEL3
from jisph.scenes import oscillating_gravity as og
from jisph.scenes.edit import with_particle_probes
from jisph.state import Kind

TWIN = dict(case="CASE4", dx=0.01, width=0.2, depth=0.05, dt=5e-4, jitter=0.3,
            layout="jittered")
N_STEPS = 5


def field_probes(scene):
    scene, names = with_particle_probes(scene, np.flatnonzero(scene.kind != Kind.DUMMY))
    return scene, names


def test_twin_experiment_recovers_alpha():
    names = field_probes(og.build(**TWIN))[1]
    ens = Ensemble.from_seeds(og.build, [0, 1, 2], MODEL3,
                              transform=lambda s: field_probes(s)[0], **TWIN)
    target = twin_target(ens, 0.85, n_steps=N_STEPS, probe=names)
    assert target.shape == (3, N_STEPS, len(names))
    res = calibrate(ens, target, n_steps=N_STEPS, probe=names, init={"alpha_ds": 0.6},
                    learning_rate=0.15, final_learning_rate=0.02, max_iters=40)
    path = np.round(res.history["alpha_ds"], 4)
    assert res.history["alpha_ds"][0] == pytest.approx(0.6)
    assert abs(res.value("alpha_ds") - 0.85) <= 0.01, path
    assert res.loss < 1e-2 * res.initial_loss, path
    before, after = res.rmse()
    assert after < before
    assert np.all(np.isfinite(res.history["grad_alpha_ds"]))


def twin_sim():
    return Simulation(og.build(**TWIN), MODEL3)


def test_unconstrained_round_trip():
    for name, v in (("alpha_ds", 0.85), ("kappa", 1.3), ("beta", 0.97)):
        z = to_unconstrained(name, v)
        assert float(from_unconstrained(name, jnp.asarray(z))) == pytest.approx(v, rel=1e-12)
    with pytest.raises(ValueError):
        to_unconstrained("alpha_ds", 1.0)


def test_calibrate_rejects_bad_input():
    from jisph.scenes import hydrostatic

    sim = twin_sim()
    with pytest.raises(ValueError, match="fit"):
        calibrate(sim, np.zeros(3), n_steps=3, fit=("h_over_dx",))
    with pytest.raises(ValueError, match="shape"):
        calibrate(sim, np.zeros(4), n_steps=3)
    with pytest.raises(ValueError, match="probe"):
        calibrate(sim, np.zeros(3), n_steps=3, probe="nope")
    adaptive = Simulation(hydrostatic.build(width=0.1, depth=0.05, dx=0.01), MODEL3)
    with pytest.raises(ValueError, match="fixed time step"):
        calibrate(adaptive, np.zeros(3), n_steps=3, probe=adaptive.scene.probes[0].name)


def test_cli_calibrate(tmp_path, capsys):
    from jisph.cli import main

    rc = main(["calibrate", "oscillating-gravity", "--case", "CASE4", "--dx", "0.01",
               "--width", "0.2", "--depth", "0.05", "--jitter", "0.3", "--layout", "jittered",
               "--dt", "5e-4",
               "--steps", "3", "--iters", "2", "--twin", "0.85", "--out", str(tmp_path)])
    assert rc == 0
    for f in ("loss.csv", "result.json", "calibration.png"):
        assert (tmp_path / f).stat().st_size > 0
    rows = np.loadtxt(tmp_path / "loss.csv", delimiter=",", skiprows=1)
    assert rows.shape == (2, 4)
    assert "alpha_ds 0.6 ->" in capsys.readouterr().out


def test_calibrate_notebook_runs():
    """notebooks/02_calibrate_alpha.ipynb is this file's twin experiment: run after it, its
    kernel loads the compiled ensemble loss and gradient instead of compiling them again."""
    execute("02_calibrate_alpha")
