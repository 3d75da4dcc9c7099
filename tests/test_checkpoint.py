"""Checkpoint/restart: a stopped run (interrupted; its file left as by SIGKILL) continues bit
for bit on CPU in float64, its run file included; bad checkpoints fail clearly."""

import json
import shutil
import signal
import subprocess
import sys

import h5py
import numpy as np
import pytest

import jisph
from jisph import checkpoint as jc
from jisph import io as jio
from jisph.scenes import hydrostatic

T_END = 0.02  # 10 steps of dt_max ≈ 2 ms: two chunks of 5
KW = dict(progress=False, chunk_steps=5, snapshot_every=0.005)


def _scene():
    return hydrostatic.build(dx=0.02, width=0.2, depth=0.1)


# Leaves a run file as a SIGKILL-ed run does: open in SWMR mode ("open for writing" mark set)
# with rows after the checkpoint, some of them uncommitted (data without /probes/time).
_KILLER = """
import os, signal, sys
import h5py, numpy as np
f = h5py.File(sys.argv[1], "r+", libver="latest")
f.swmr_mode = True
for ds in list(f["probes"].values()) + list(f["diagnostics"].values()):
    n = ds.shape[0]
    ds.resize(n + 3, axis=0)
    ds[n:] = -1.0
f["probes/bottom"].resize(f["probes/bottom"].shape[0] + 2, axis=0)
f.flush()
os.kill(os.getpid(), signal.SIGKILL)
"""


def _kill_while_writing(path):
    proc = subprocess.run([sys.executable, "-c", _KILLER, str(path)], capture_output=True)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()
    with pytest.raises(OSError):
        h5py.File(path, "r")  # plain HDF5 refuses it, as after a real kill


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """The reference: one uninterrupted run (and its Simulation, reused for interruptions)."""
    sim = jisph.Simulation(_scene(), jisph.MODEL1)
    out = tmp_path_factory.mktemp("straight") / "run.h5"
    return sim, sim.run(T_END, out=out, **KW), out


@pytest.fixture(scope="module")
def fresh():
    """A second Simulation object, built like the first, for the restarts."""
    return jisph.Simulation(_scene(), jisph.MODEL1)


def _assert_same(ref, ref_file, res, res_file):
    pa, pb = ref.state.particles, res.state.particles
    for k in pa._fields:
        assert np.array_equal(getattr(pa, k), getattr(pb, k)), k
        assert getattr(pa, k).dtype == getattr(pb, k).dtype
    assert np.array_equal(ref.state.t, res.state.t) and np.array_equal(ref.state.step,
                                                                      res.state.step)
    n = len(res.time)
    assert 0 < n < len(ref.time)
    assert np.array_equal(res.time, ref.time[-n:])
    for k in ref.probes:
        assert np.array_equal(res.probes[k], ref.probes[k][-n:]), k
    for k in ref.info:
        assert np.array_equal(res.info[k], ref.info[k][-n:]), k
    a, b = jio.load(ref_file), jio.load(res_file)
    assert b["attrs"]["status"] == "complete"
    for group in ("probes", "diagnostics", "snapshots", "particles"):
        assert a[group].keys() == b[group].keys()
        for k in a[group]:
            assert np.array_equal(a[group][k], b[group][k]), (group, k)
    assert ref_file.with_suffix(".xdmf").read_text() == res_file.with_suffix(".xdmf").read_text()


def test_interrupted_run_restarts_bit_for_bit(straight, fresh, tmp_path, monkeypatch):
    sim, ref, ref_file = straight
    out, ck, ck_end = tmp_path / "run.h5", tmp_path / "ck.h5", tmp_path / "ck_end.h5"
    real_chunk_fn = sim.chunk_fn
    calls = []

    def chunk_fn(*args):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt  # Ctrl-C during the second chunk
        return real_chunk_fn(*args)

    monkeypatch.setattr(sim, "chunk_fn", chunk_fn)
    with pytest.raises(KeyboardInterrupt):
        sim.run(T_END, out=out, checkpoint=ck, **KW)  # checkpoint_every=None: at the stop
    monkeypatch.undo()
    saved = jc.read_checkpoint(ck)
    assert int(saved["step"]) == 5 and saved["attrs"]["status"] == "error"
    assert saved["attrs"]["n_steps"] == 5 and saved["attrs"]["t_end"] == T_END
    assert jio.load(out)["attrs"]["status"] == "error"

    # a new Simulation object continues the run file in place, bit for bit
    res = fresh.restart(ck, checkpoint=ck_end, progress=False)
    _assert_same(ref, ref_file, res, out)
    done = jc.read_checkpoint(ck_end)
    assert np.array_equal(done["step"], ref.state.step)
    assert done["attrs"]["status"] == "complete"
    assert done["attrs"]["n_steps"] == len(ref.time)
    with pytest.raises(ValueError, match="already at t = 0.02 s >= t_end = 0.02 s"):
        fresh.restart(ck_end)

    # the same checkpoint again, the run file now left as by a SIGKILL mid-write: it is
    # recovered, cut back to the checkpoint and continued, again bit for bit
    _kill_while_writing(out)
    res = fresh.restart(ck, progress=False)
    _assert_same(ref, ref_file, res, out)


def test_checkpoint_every_chunk(straight, tmp_path, monkeypatch):
    sim, ref, _ = straight
    steps = []
    real = jc.save_checkpoint

    def spy(path, sim_, state, *args, **kw):
        steps.append(int(state.step))
        return real(path, sim_, state, *args, **kw)

    monkeypatch.setattr(jc, "save_checkpoint", spy)
    sim.run(T_END, checkpoint=tmp_path / "ck.h5", checkpoint_every=0, **KW)
    print(steps)
    n = int(ref.state.step)
    assert steps == [*range(0, n + 1, 5), n]  # start, every chunk, and once more at the end
    assert jc.read_checkpoint(tmp_path / "ck.h5")["attrs"]["status"] == "complete"


def test_bad_checkpoints_fail_clearly(fresh, straight, tmp_path):
    sim = fresh
    with pytest.raises(FileNotFoundError, match="no such checkpoint"):
        jc.read_checkpoint(tmp_path / "none.h5")
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"\x00" * 100)
    with pytest.raises(jc.CheckpointError, match=r"junk\.h5 is not a readable HDF5 file"):
        sim.run(T_END, restart_from=junk, progress=False, chunk_steps=5)
    with pytest.raises(jc.CheckpointError, match=r"not a jisph checkpoint.*that is a run file"):
        sim.run(T_END, restart_from=straight[2], progress=False, chunk_steps=5)

    w = jio.RunWriter(tmp_path / "run.h5", attrs={}, probe_names=[], info_fields=[],
                      particles=sim.particles)
    ck = jc.save_checkpoint(tmp_path / "ck.h5", sim, sim.initial_state(), sim.nbrs,
                            model=sim.model, t_end=T_END, chunk_steps=5, writer=w)
    w.close()
    resume = jc.load_checkpoint(ck, sim)
    assert resume.run_file == str((tmp_path / "run.h5").resolve()) and resume.n_steps == 0
    assert resume.nbrs.idx.shape == sim.nbrs.idx.shape
    with pytest.warns(UserWarning, match="chunk_steps = 7 differs"):
        jc.load_checkpoint(ck, sim, chunk_steps=7)

    other = tmp_path / "other_cfg.h5"
    shutil.copy(ck, other)
    with h5py.File(other, "r+") as f:
        cfg = json.loads(f.attrs["config"])
        cfg["scene_config"]["width"] = 0.24
        cfg["model"]["kappa"] = 0.4
        f.attrs["config"] = json.dumps(cfg)
    with pytest.raises(jc.CheckpointError, match=r"another configuration.*model\.kappa: "
                                                 r"checkpoint 0\.4, simulation None.*width"):
        sim.run(T_END, restart_from=other, progress=False, chunk_steps=5)

    damaged = tmp_path / "damaged.h5"
    shutil.copy(ck, damaged)
    with h5py.File(damaged, "r+") as f:
        del f["neighbours/idx"]
    with pytest.raises(jc.CheckpointError, match=r"damaged\.h5 lacks /neighbours/idx"):
        jc.load_checkpoint(damaged, sim)

    w2 = jio.RunWriter(tmp_path / "other.h5", attrs={}, probe_names=[], info_fields=[],
                       particles=sim.particles)
    w2.close()
    shutil.copy(tmp_path / "other.h5", tmp_path / "run.h5")
    with pytest.raises(ValueError, match=r"run\.h5 belongs to another run"):
        sim.run(T_END, restart_from=ck, progress=False, chunk_steps=5)
    (tmp_path / "run.h5").unlink()
    with pytest.raises(FileNotFoundError, match=r"run file .*run\.h5 of the checkpointed run"):
        sim.run(T_END, restart_from=ck, progress=False, chunk_steps=5)

    with pytest.raises(ValueError, match="checkpoint_every = -1 must be >= 0"):
        sim.run(T_END, checkpoint=tmp_path / "c.h5", checkpoint_every=-1, progress=False)
    with pytest.raises(OSError, match="cannot write the checkpoint .*: it is a directory"):
        sim.run(T_END, checkpoint=tmp_path, progress=False)


def test_a_floating_body_restarts_bit_for_bit(tmp_path, monkeypatch):
    from jisph.scenes import floating_cylinder

    scene = floating_cylinder.build(dx=floating_cylinder.RADIUS / 4,
                                    width=0.6, depth=0.25)
    kw = dict(progress=False, chunk_steps=5)
    t_end = 0.02
    sim = jisph.Simulation(scene, jisph.MODEL1)
    ref = sim.run(t_end, **kw)
    assert int(ref.state.step) > 5  # the interruption below falls inside the run

    ck = tmp_path / "ck.h5"
    real_chunk_fn = sim.chunk_fn
    calls = []

    def chunk_fn(*args):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real_chunk_fn(*args)

    monkeypatch.setattr(sim, "chunk_fn", chunk_fn)
    with pytest.raises(KeyboardInterrupt):
        sim.run(t_end, checkpoint=ck, **kw)
    monkeypatch.undo()
    saved = jc.read_checkpoint(ck)
    assert int(saved["step"]) == 5 and saved["body"] is not None
    assert not np.array_equal(saved["body"]["velocity"], np.zeros(2))  # the body has moved

    res = jisph.Simulation(scene, jisph.MODEL1).restart(ck, progress=False)
    for k in ref.state.particles._fields:
        assert np.array_equal(getattr(ref.state.particles, k), getattr(res.state.particles, k)), k
    for k in ref.state.body._fields:
        assert np.array_equal(getattr(ref.state.body, k), getattr(res.state.body, k)), k
    assert np.array_equal(ref.state.t, res.state.t)

    # a damaged body group is named
    with h5py.File(ck, "r+") as f:
        del f["state/body/omega"]
    with pytest.raises(jc.CheckpointError, match=r"lacks /state/body/omega"):
        jc.read_checkpoint(ck)
