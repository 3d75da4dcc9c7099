"""Run files: HDF5 layout, XDMF sidecar, load robustness, run configs, plots, CLI, crash safety."""

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest

import jisph
from jisph import io as jio
from jisph.cli import main
from jisph.cli.run import load_config, with_preconditioner
from jisph.scenes import hydrostatic
from jisph.xdmf import write_xdmf

T_END = 0.02  # 10 steps of dt_max ≈ 2 ms


def _scene():
    return hydrostatic.build(dx=0.02, width=0.2, depth=0.1)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One tiny run with snapshots; also captures the progress bar's text."""
    path = tmp_path_factory.mktemp("run") / "run.h5"
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        res = jisph.Simulation(_scene(), jisph.MODEL1).run(
            T_END, out=path, progress=True, chunk_steps=5, snapshot_every=0.005
        )
    return path, res, err.getvalue()


# ------------------------------------------------------------------------------- XDMF


def _check_xdmf(xdmf: Path, exact: bool = True) -> int:
    """Every HDF DataItem of the sidecar exists with the stated shape/type; returns #grids.

    exact=False (a killed run): the file may hold more snapshot rows than the sidecar lists.
    """
    root = ET.parse(xdmf).getroot()
    assert root.tag == "Xdmf" and root.get("Version") == "3.0"
    coll = root.find("Domain/Grid")
    assert coll.get("GridType") == "Collection" and coll.get("CollectionType") == "Temporal"
    grids = coll.findall("Grid")
    h5_times = None
    for k, g in enumerate(grids):
        topo = g.find("Topology")
        assert topo.get("TopologyType") == "Polyvertex"
        n = int(topo.get("NumberOfElements"))
        assert g.find("Geometry").get("GeometryType") == "XY"
        names = {a.get("Name") for a in g.findall("Attribute")}
        assert names == {"p", "rho", "u", "surface", "kind"}
        for item in g.iter("DataItem"):
            if item.get("Format") != "HDF":
                continue
            fname, dset = item.text.strip().split(":", 1)
            h5 = xdmf.parent / fname
            with h5py.File(h5, "r") as f:
                assert dset in f, f"{item.text} missing"
                ds = f[dset]
                dims = tuple(int(x) for x in item.get("Dimensions").split())
                if exact:
                    assert dims == ds.shape, (item.text, dims, ds.shape)
                else:
                    assert dims[1:] == ds.shape[1:] and dims[0] <= ds.shape[0]
                assert int(item.get("Precision")) == ds.dtype.itemsize
                kind = {"Float": "f", "Int": "i", "UInt": "u", "UChar": "u"}[item.get("NumberType")]
                assert ds.dtype.kind == kind
                h5_times = f["snapshots/time"][()]
        for slab in g.iter("DataItem"):
            if slab.get("ItemType") != "HyperSlab":
                continue
            sel, data = slab.findall("DataItem")
            rank = len(data.get("Dimensions").split())
            start, stride, count = np.array(sel.text.split(), int).reshape(3, rank)
            assert start[0] == k and np.all(start[1:] == 0) and np.all(stride == 1)
            assert count[0] == 1 and count[1] == n
            assert np.prod(count) == np.prod([int(x) for x in slab.get("Dimensions").split()])
        assert float(g.find("Time").get("Value")) == h5_times[k]
    if grids:
        assert len(grids) == len(h5_times) if exact else len(grids) <= len(h5_times)
    return len(grids)


def test_xdmf_sidecar_matches_h5(run):
    path, res, _ = run
    xdmf = path.with_suffix(".xdmf")
    assert xdmf.exists()
    s = jio.load(path)["snapshots"]
    assert _check_xdmf(xdmf) == len(s["time"]) >= 3
    # regenerating from the file gives the same text
    text = xdmf.read_text()
    assert write_xdmf(path, path.with_name("again.xdmf")).read_text() == text


class _P:
    """Stand-in for Particles (RunWriter only reads attributes)."""

    def __init__(self, n, k=0.0):
        self.r = np.full((n, 2), k)
        self.u = np.zeros((n, 2))
        self.p = np.full(n, k)
        self.rho = np.ones(n)
        self.surface = np.arange(n) % 2 == 0
        self.kind = np.zeros(n, np.int32)
        self.m = np.ones(n)
        self.d0 = np.ones(n)


def test_xdmf_refreshed_after_every_snapshot(tmp_path):
    path = tmp_path / "w.h5"
    w = jio.RunWriter(path, attrs={"scene": "x"}, probe_names=["a"], info_fields=["dt"],
                      particles=_P(7))
    assert _check_xdmf(path.with_suffix(".xdmf")) == 0
    for k in range(3):
        w.snapshot(0.1 * k, k, _P(7, k))
        assert _check_xdmf(path.with_suffix(".xdmf")) == k + 1
    w.close()
    out = jio.load(path)
    assert out["snapshots"]["surface"].dtype == bool
    assert np.array_equal(out["snapshots"]["surface"][1], _P(7).surface)
    assert out["attrs"]["status"] == "complete"


def test_writer_resume_keeps_probe_order_and_cuts_tail(tmp_path):
    path = tmp_path / "r.h5"
    w = jio.RunWriter(path, attrs={}, probe_names=["z", "a"], info_fields=["dt"],
                      particles=_P(4))
    for k in range(3):
        w.append_steps([0.1 * (k + 1)], np.array([[10.0 + k, 20.0 + k]]), {"dt": [0.1]})
    w.snapshot(0.3, 3, _P(4, 1.0))
    run_id = w.run_id
    w.close("error")
    w = jio.RunWriter.resume(path, run_id=run_id, n_steps=2, n_snapshots=0)
    w.append_steps([0.3], np.array([[12.5, 22.5]]), {"dt": [0.1]})
    w.close()
    out = jio.load(path)
    assert np.array_equal(out["probes"]["z"], [10.0, 11.0, 12.5])
    assert np.array_equal(out["probes"]["a"], [20.0, 21.0, 22.5])
    assert np.array_equal(out["probes"]["time"], [0.1, 0.2, 0.3])
    assert len(out["snapshots"]["time"]) == 0 and out["attrs"]["status"] == "complete"
    assert _check_xdmf(path.with_suffix(".xdmf")) == 0
    with pytest.raises(ValueError, match="belongs to another run"):
        jio.RunWriter.resume(path, run_id="x", n_steps=0, n_snapshots=0)


# ------------------------------------------------------------------------------- load


def test_load_round_trip(run):
    path, res, _ = run
    out = jio.load(path)
    assert out["attrs"]["status"] == "complete"
    assert out["config"]["scene"] == "hydrostatic" and out["config"]["t_end"] == T_END
    assert np.array_equal(out["probes"]["time"], res.time)
    for name, v in res.probes.items():
        assert np.array_equal(out["probes"][name], v)
    assert np.array_equal(out["diagnostics"]["cg_iters"], res.info["cg_iters"])
    s = out["snapshots"]
    n = res.state.particles.r.shape[0]
    assert s["r"].shape == (len(s["time"]), n, 2) and s["step"][-1] == res.steps
    assert np.array_equal(s["p"][-1], np.asarray(res.state.particles.p))
    assert np.array_equal(out["particles"]["kind"], np.asarray(res.state.particles.kind))


def test_progress_bar_shows_time_rate_and_cg(run):
    bar = run[2]
    assert f"{T_END:.4f}/{T_END:.4f} s" in bar
    assert "steps/s" in bar and "CG" in bar


def test_load_rejects_bad_files(tmp_path, run):
    with pytest.raises(FileNotFoundError, match="no such run file"):
        jio.load(tmp_path / "nope.h5")
    with pytest.raises(ValueError, match="is a directory"):
        jio.load(tmp_path)
    txt = tmp_path / "notes.h5"
    txt.write_text("hello")
    with pytest.raises(ValueError, match=r"notes\.h5 is not a readable HDF5 file"):
        jio.load(txt)
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["data"] = np.arange(3)
    with pytest.raises(ValueError, match=r"foreign\.h5 is not a jisph run file.*'format'.*"
                                         r"expected 'jisph-run/1'"):
        jio.load(foreign)
    partial = tmp_path / "partial.h5"
    with h5py.File(partial, "w") as f:
        f.attrs["format"] = jio.FORMAT
        for g in ("probes", "diagnostics", "particles"):
            f.create_group(g)
    with pytest.raises(ValueError, match=r"partial\.h5 lacks the group /snapshots"):
        jio.load(partial)
    cut = tmp_path / "cut.h5"
    data = run[0].read_bytes()
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"cut\.h5"):
        jio.load(cut)


# ------------------------------------------------------------------------------- configs


def test_load_config(tmp_path):
    good = tmp_path / "good.json"
    good.write_text(json.dumps({"scene": "hydrostatic", "model": "MODEL3", "dx": 0.01,
                                "t_end": 1}))
    assert load_config(good)["dx"] == 0.01
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"scene": "hydrostatic", "dt": 0.1, "tend": 1}))
    with pytest.raises(ValueError) as e:
        load_config(bad)
    msg = str(e.value)
    assert "bad.json" in msg and "'dt'" in msg and "'tend'" in msg
    assert "allowed keys: scene, model, dx, t_end" in msg
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"dx": "fine"}))
    with pytest.raises(ValueError, match=r"wrong\.json: key 'dx' = 'fine' should be a number"):
        load_config(wrong)
    wrong.write_text(json.dumps({"quiet": 1}))
    with pytest.raises(ValueError, match="key 'quiet' = 1 should be a bool"):
        load_config(wrong)
    broken = tmp_path / "broken.json"
    broken.write_text("{scene: 1")
    with pytest.raises(ValueError, match=r"broken\.json is not valid JSON"):
        load_config(broken)
    broken.write_text("[1, 2]")
    with pytest.raises(ValueError, match="expected a JSON object"):
        load_config(broken)
    with pytest.raises(FileNotFoundError, match="missing.json"):
        load_config(tmp_path / "missing.json")


def test_cli_run_config_quiet(tmp_path, capsys):
    cfg = tmp_path / "cfg.json"
    out = tmp_path / "cli_out"
    cfg.write_text(json.dumps({"scene": "hydrostatic", "dx": 0.02, "width": 0.2, "depth": 0.1,
                               "t_end": 0.004, "out": str(out)}))
    assert main(["run", "--config", str(cfg), "--quiet"]) == 0
    cap = capsys.readouterr()
    assert "steps/s" not in cap.err and "%|" not in cap.err  # no progress bar
    run = jio.load(out / "run.h5")
    assert run["config"]["scene_config"]["width"] == 0.2 and run["config"]["t_end"] == 0.004
    assert (out / "probes.png").exists() and (out / "run.xdmf").exists()
    cfg.write_text(json.dumps({"scene": "hydrostatic", "dxx": 0.02}))
    assert main(["run", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "unknown configuration key(s) 'dxx'" in err and "allowed keys" in err


def test_cli_run_preconditioner(capsys):
    from jisph.scenes import hydrostatic

    scene = hydrostatic.build(dx=0.02, width=0.2, depth=0.1)
    assert with_preconditioner(scene, None) is scene
    two = with_preconditioner(scene, "two-level")
    assert two.physics.cg_preconditioner == "two-level" and two.r is scene.r
    with pytest.raises(ValueError, match="cg_preconditioner"):
        with_preconditioner(scene, "multigrid")
    with pytest.raises(SystemExit):
        main(["run", "hydrostatic", "--preconditioner", "multigrid"])
    assert "--preconditioner" in capsys.readouterr().err


# ------------------------------------------------------------------------------- outputs


def test_unwritable_output(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    sim = jisph.Simulation(_scene(), jisph.MODEL1)
    with pytest.raises(OSError, match=r"cannot write the run file .*file/run\.h5"):
        sim.run(T_END, out=blocker / "run.h5", progress=False)
    if os.geteuid() != 0:  # root ignores permissions
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o500)
        try:
            with pytest.raises(OSError, match=r"cannot write the run file .*ro/run\.h5"):
                jio.RunWriter(ro / "run.h5", attrs={}, probe_names=[], info_fields=[],
                              particles=_P(3))
        finally:
            ro.chmod(0o700)


def test_plot_probes_frames_gif(run, tmp_path, capsys):
    path = run[0]
    frames_dir = tmp_path / "frames"
    assert main(["plot", str(path), "--out", str(tmp_path / "p.png"), "--frames", "2",
                 "--frames-dir", str(frames_dir), "--gif"]) == 0
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"
    pngs = sorted(frames_dir.glob("frame_*.png"))
    n_snap = len(jio.load(path)["snapshots"]["time"])
    assert [p.name for p in pngs] == ["frame_00000.png", f"frame_{n_snap - 1:05d}.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in pngs)
    assert path.with_suffix(".gif").read_bytes()[:4] == b"GIF8"
    from jisph.plotting import select_frames

    assert select_frames(10, 3) == [0, 4, 9] and select_frames(3, None) == [0, 1, 2]
    assert select_frames(3, 0) == [] and select_frames(5, 1) == [4]


# ------------------------------------------------------------------------------- crash safety

_CHILD = """
import jax
jax.config.update("jax_enable_x64", True)
import jisph
from jisph.scenes import hydrostatic
sc = hydrostatic.build(dx=0.02, width=0.2, depth=0.1)
jisph.Simulation(sc, jisph.MODEL1).run(
    1.0, out={out!r}, progress=False, chunk_steps=2, snapshot_every=0.004)
"""


@pytest.fixture(scope="module", autouse=True)
def child(tmp_path_factory):
    """A run in a subprocess, started with the module so that its start-up (import, compile)
    overlaps the other tests; test_killed_run_stays_readable kills it."""
    out = tmp_path_factory.mktemp("killed") / "run.h5"
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    proc = subprocess.Popen([sys.executable, "-c", textwrap.dedent(_CHILD.format(out=str(out)))],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    yield proc, out
    if proc.poll() is None:
        proc.kill()
    proc.wait()


def test_killed_run_stays_readable(child):
    proc, out = child
    deadline = time.monotonic() + 50
    rows = 0
    while time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
        try:
            got = jio.load(out)
        except (OSError, ValueError):
            continue
        rows = len(got["probes"]["time"])
        if rows >= 6 and len(got["snapshots"]["time"]) >= 2:
            break
    assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
    assert rows >= 6, "the child wrote no probe rows in time"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    run = jio.load(out)
    assert run["attrs"]["status"] == "running"  # never closed
    t = run["probes"]["time"]
    assert len(t) >= 6 and np.all(np.diff(t) > 0)
    for key in ("probes", "diagnostics"):
        assert all(len(v) == len(t) for v in run[key].values())
    s = run["snapshots"]
    assert len(s["time"]) >= 2 and np.all(np.isfinite(s["r"]))
    assert np.all(np.diff(s["step"]) > 0)
    # after recover() plain HDF5 tools (ParaView) can open it, with the same content
    jio.recover(out)
    with h5py.File(out, "r") as f:
        assert f["probes/time"].shape[0] >= len(t)
    assert 0 < _check_xdmf(out.with_suffix(".xdmf"), exact=False) <= len(s["time"])
    again = jio.load(out)
    assert np.array_equal(again["probes"]["time"], t)
    assert np.array_equal(again["snapshots"]["r"], s["r"])
