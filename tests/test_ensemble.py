"""Ensembles (docs/method.md §10): vmapped members equal single runs; sharding over
devices.

Scene: oscillating-gravity CASE4 (irregular, ε = 0.1), 0.2 m × 0.05 m at dx = 1 cm (224
particles), MODEL3, fixed dt = 0.5 ms, float64. Members differ only in the layout seed.
"""

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from jisph.driver import Simulation
from jisph.ensemble import Ensemble
from jisph.model import MODEL3
from jisph.scenes import oscillating_gravity as og

KW = dict(case="CASE4", dx=0.01, width=0.2, depth=0.05, dt=5e-4, layout="jittered")
SEEDS = [0, 1, 2]
T_END = 0.015  # 30 steps
SKIN = 0.05 * 1.3 * 0.01  # a thin skin (0.05 h) so that the lists are rebuilt during the run


@pytest.fixture(scope="module")
def ensemble_run():
    ens = Ensemble.from_seeds(og.build, SEEDS, MODEL3, skin=SKIN, devices=None, **KW)
    r0 = np.stack([np.asarray(s.particles.r) for s in ens.sims])
    ens.set_extra_capacity(-6)  # undersized: the first chunk overflows and is redone
    res = ens.run(T_END, chunk_steps=10)
    return ens, res, r0


def test_members_equal_single_runs(ensemble_run):
    ens, res, r0 = ensemble_run
    assert res.reallocations >= 1
    assert not bool(np.any(np.asarray(ens.nbrs.did_buffer_overflow)))
    # the lists were rebuilt inside the run (reference positions moved off the start)
    ref = np.asarray(ens.nbrs.reference_position)
    assert np.any(np.abs(ref - (r0 - ens.search.origin)) > 0)
    b = len(SEEDS) - 1
    alone = Simulation(og.build(seed=SEEDS[b], **KW), MODEL3, skin=SKIN)
    single = alone.run(T_END, chunk_steps=10, progress=False)
    member = res.members[b]
    np.testing.assert_allclose(member.time, single.time, rtol=0, atol=1e-15)
    for name in single.probes:
        np.testing.assert_allclose(member.probes[name], single.probes[name], rtol=1e-9,
                                   atol=1e-8)
    np.testing.assert_allclose(member.state.particles.r, np.asarray(single.state.particles.r),
                               rtol=0, atol=1e-12)


def test_metrics_mean_and_spread(ensemble_run):
    _, res, _ = ensemble_run
    assert set(res.metrics) == {"rmse_wall", "rmse_interp"}
    for k, v in res.metrics.items():
        assert v.shape == (len(SEEDS),) and np.all(np.isfinite(v))
        assert res.mean[k] == pytest.approx(np.mean(v))
        assert res.std[k] == pytest.approx(np.std(v, ddof=1))
    assert len(set(np.round(res.metrics["rmse_wall"], 9))) == len(SEEDS)  # layouts differ
    assert "over 3 members" in res.summary()


def test_members_must_share_statics():
    a = og.build(seed=0, **KW)
    b = og.build(seed=1, **{**KW, "width": 0.25})
    with pytest.raises(ValueError, match="member 1"):
        Ensemble([a, b], MODEL3)


SHARDED = textwrap.dedent("""
    import os, sys
    os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=4"
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    from jisph.ensemble import Ensemble
    from jisph.model import MODEL3
    from jisph.scenes import oscillating_gravity as og
    assert len(jax.devices()) == 4, jax.devices()
    kw, seeds = eval(sys.argv[1]), eval(sys.argv[2])
    t_end, skin = float(sys.argv[3]), float(sys.argv[4])
    ens = Ensemble.from_seeds(og.build, seeds, MODEL3, skin=skin, **kw)
    assert ens.mesh is not None and ens.padded_size == 4
    res = ens.run(t_end, chunk_steps=10)
    shards = {s.device for s in ens.nbrs.idx.addressable_shards}
    assert len(shards) == 4, shards
    np.savez(sys.argv[5], t=np.stack([m.time for m in res.members]),
             r=np.stack([m.state.particles.r for m in res.members]),
             **{k: np.stack([m.probes[k] for m in res.members]) for k in res.members[0].probes})
    print("SHARDED-OK", res.extra)
""")


def test_sharded_equals_unsharded(ensemble_run, tmp_path):
    """3 members over 4 host devices (padded to 4) in a subprocess vs the 1-device run."""
    _, res, _ = ensemble_run
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=4"}
    root = Path(__file__).resolve().parents[1]
    npz = tmp_path / "sharded.npz"
    args = [repr(KW), repr(SEEDS), repr(T_END), repr(SKIN), str(npz)]
    out = subprocess.run([sys.executable, "-c", SHARDED, *args], cwd=root, env=env,
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "SHARDED-OK" in out.stdout
    got = np.load(npz)
    for b, m in enumerate(res.members):
        np.testing.assert_array_equal(got["t"][b], m.time)
        for k in m.probes:
            np.testing.assert_allclose(got[k][b], m.probes[k], rtol=1e-9, atol=1e-8)
        np.testing.assert_allclose(got["r"][b], m.state.particles.r, rtol=0, atol=1e-12)


def test_float32_ensemble_lands_on_an_end_time_no_float32_sum_reaches():
    """t_end = 0.0051 s is not a float32 sum of Δt = 0.5 ms steps: the shared end-of-run test
    (8 ulps of the run's dtype) stops every member there instead of looping one ulp short."""
    ens = Ensemble.from_seeds(og.build, [0, 1], MODEL3, dtype="float32", **KW)
    res = ens.run(0.0051, chunk_steps=4)
    for m in res.members:
        assert m.time.dtype == np.float32
        assert abs(float(m.time[-1]) - 0.0051) <= 8 * np.finfo(np.float32).eps * 0.0051
        assert len(m.time) == 11  # ten full steps and a short last one
    assert res.steps == 22
