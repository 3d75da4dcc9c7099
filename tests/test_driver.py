"""Driver: bad input, NaN guard, neighbour overflow recovery, CLI."""

import subprocess
import sys

import h5py
import jax.numpy as jnp
import numpy as np
import pytest

import jisph
from jisph.cli import main
from jisph.scenes import SceneBuilder, hydrostatic, oscillating_gravity
from jisph.state import Kind


def small(model=jisph.MODEL1, **kw):
    return hydrostatic.build(h_over_dx=model.h_over_dx, dx=0.02, width=0.2, **kw)


@pytest.mark.parametrize(
    "call, words",
    [
        (lambda: hydrostatic.build(dx=0.0), "dx"),
        (lambda: hydrostatic.build(dx=-0.01), "dx"),
        (lambda: jisph.Model(h_over_dx=2.5), "h_over_dx"),
        (lambda: jisph.Model(h_over_dx=0.9), "[1.0, 2.0]"),
        (lambda: SceneBuilder(dx=0.01, h_over_dx=2.1), "h_over_dx"),
        (lambda: jisph.get_model("MODEL9"), "MODEL1"),
        (lambda: jisph.get_scene("nosuch"), "hydrostatic"),
        (lambda: jisph.get_model("MODEL1", alpha=0.5), "unknown model option"),
        (lambda: jisph.Model(alpha_ds=1.2), "alpha_ds"),
        (lambda: jisph.Model(ds=True, alpha_ds=0.95, courant=0.1), "courant"),
        (lambda: jisph.Model(laplacian="fancy"), "hl, hl_kernel, shao_lo"),
        (lambda: oscillating_gravity.build(case="CASE7"), "CASE1"),
    ],
)
def test_bad_input_named(call, words):
    with pytest.raises(ValueError, match=None) as exc:
        call()
    assert words in str(exc.value)


def test_bad_run_arguments():
    sim = jisph.Simulation(small(), jisph.MODEL1)
    with pytest.raises(ValueError, match="t_end"):
        sim.run(0.0, progress=False)
    with pytest.raises(ValueError, match="t_end"):
        sim.run(-1.0, progress=False)
    with pytest.raises(ValueError, match="dtype"):
        jisph.Simulation(small(), jisph.MODEL1, dtype="float16")
    with pytest.raises(ValueError, match="h_over_dx"):
        jisph.Simulation(small(), jisph.MODEL1.replace(h_over_dx=1.5))


def test_scene_builders_take_h_over_dx_and_build_scene_makes_a_scene_for_a_model():
    import inspect
    import math

    from jisph.scenes import SCENES, build_scene

    for name, build in SCENES.items():
        params = inspect.signature(build).parameters
        assert "model" not in params and "h_over_dx" in params, name
    wide = jisph.MODEL1.replace(h_over_dx=1.5)
    scene = build_scene("hydrostatic", wide, dx=0.05, width=0.3, depth=0.2)
    assert scene.h_over_dx == 1.5
    jisph.Simulation(scene, wide)
    with pytest.raises(ValueError, match="h_over_dx"):
        jisph.Simulation(hydrostatic.build(dx=0.05, width=0.3, depth=0.2), wide)
    slow = jisph.get_model("MODEL4", courant=0.05)
    patch = build_scene("square-patch", slow, l_over_dx=10)
    assert patch.physics.dt_max == pytest.approx(0.05 * 0.1 / (1.0 / math.sqrt(2.0)))
    with pytest.raises(ValueError, match="courant"):
        SCENES["square-patch"](l_over_dx=10, courant=1.5)


def test_fluid_outside_tank():
    b = SceneBuilder(dx=0.01).add_tank(width=0.2, height=0.15)
    b.add_fluid((0.01, 0.01), (0.25, 0.1))
    with pytest.raises(ValueError, match="outside the tank"):
        b.build()
    b = SceneBuilder(dx=0.01).add_tank(width=0.2, height=0.15)
    b.add_fluid((0.004, 0.01), (0.1, 0.1))
    with pytest.raises(ValueError, match="walls"):
        b.build()


def test_a_tank_off_the_lattice_is_refused_and_the_dam_break_snaps_to_it():
    """A width that is not a whole number of dx would leave the right wall without wall
    particles (only the dummies beyond it)."""
    with pytest.raises(ValueError, match=r"tank width = 0.205 m is 20.5 dx.*nearest: 20 dx"):
        SceneBuilder(dx=0.01).add_tank(width=0.205, height=0.15)
    with pytest.raises(ValueError, match="tank height"):
        SceneBuilder(dx=0.01).add_tank(width=0.2, height=0.155, closed=True)
    SceneBuilder(dx=0.01).add_tank(width=0.2, height=0.155)  # an open top needs no row
    from jisph.scenes import dam_break

    dx = 0.2 / 33.333333  # 4a = 133.3 dx: the tank is 133 dx wide
    scene = dam_break.build(a=0.2, dx=dx)
    x1 = scene.config["tank"]["width"]
    assert x1 == pytest.approx(133 * dx)
    r, kind = np.asarray(scene.r), np.asarray(scene.kind)
    for x in (0.0, x1):  # both side walls: a wall particle every dx, y = 0 to 99 dx (< 3a)
        on = (kind == Kind.WALL) & (np.abs(r[:, 0] - x) < 1e-9 * dx)
        assert on.sum() == 100, (x, on.sum())


def test_fluid_outside_every_tank_is_refused():
    b = SceneBuilder(dx=0.01).add_tank(width=0.2, height=0.15)
    b.add_tank(width=0.2, height=0.15, x0=0.5)
    b.add_fluid((0.02, 0.02), (0.1, 0.1)).add_fluid((0.3, 0.02), (0.4, 0.1))
    with pytest.raises(ValueError, match=r"outside the tank x in \(0.0, 0.2\).*x in \(0.5, 0.7\)"):
        b.build()


def test_amplifying_gravity_refused_past_reversal():
    scene = oscillating_gravity.build(case="CASE1", dx=0.02, width=0.2)
    sim = jisph.Simulation(scene, jisph.MODEL1)
    with pytest.raises(ValueError, match="1.2216"):
        sim.run(1.25, progress=False)
    assert oscillating_gravity.T_REVERSAL == pytest.approx(1.2216, abs=1e-4)
    assert 1.2216 < oscillating_gravity.zero_crossing() < 1.23


def test_nan_guard_reports_step_and_time_and_keeps_file(tmp_path):
    def gravity(t):  # turns NaN at t > 0.01 s
        return jnp.stack([jnp.zeros_like(t), jnp.where(t > 0.01, jnp.nan, -9.81)])

    b = SceneBuilder(dx=0.02, name="nan").add_tank(width=0.2, height=0.12)
    b.add_fluid((0.02, 0.02), (0.18, 0.08)).set_gravity(gravity).set_time_step(dt=2e-3)
    b.probe_point("mid", (0.1, 0.04))
    sim = jisph.Simulation(b.build(), jisph.MODEL1)
    out = tmp_path / "run.h5"
    with pytest.raises(jisph.SimulationError, match=r"step 7, t = 0.014"):
        sim.run(0.1, out=out, progress=False, chunk_steps=4)
    run = jisph.io.load(out)
    assert run["attrs"]["status"] == "error"
    assert len(run["probes"]["time"]) == 6  # steps 1..6 kept, all finite
    assert np.all(np.isfinite(run["probes"]["mid"]))


def test_overflow_is_recovered_and_matches_ample_capacity():
    scene = hydrostatic.build(dx=0.02, width=0.2, jitter=0.2, seed=3)
    ample = jisph.Simulation(scene, jisph.MODEL1, capacity_multiplier=1.5)
    tight = jisph.Simulation(scene, jisph.MODEL1, capacity_multiplier=0.7)
    assert bool(tight.nbrs.did_buffer_overflow)  # deliberately too small
    r1 = ample.run(0.02, progress=False, chunk_steps=5)
    r2 = tight.run(0.02, progress=False, chunk_steps=5)
    assert r2.reallocations >= 1 and r1.reallocations == 0
    np.testing.assert_allclose(
        np.asarray(r2.state.particles.r), np.asarray(r1.state.particles.r), rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(r2.probes["bottom"], r1.probes["bottom"], rtol=1e-9)


def test_particle_leaving_domain_is_reported():
    b = SceneBuilder(dx=0.02, name="jet").add_tank(width=0.2, height=0.1)
    b.add_fluid((0.02, 0.02), (0.18, 0.06), velocity=lambda r: np.tile([0.0, 30.0], (len(r), 1)))
    b.set_gravity(9.81).set_time_step(dt=2e-3)
    sim = jisph.Simulation(b.build(), jisph.MODEL1)
    with pytest.raises(jisph.neighbours.DomainError, match="outside the neighbour-search box"):
        sim.run(0.2, progress=False, chunk_steps=5)


def test_cli_help_lists_scenes_and_models():
    out = subprocess.run(
        [sys.executable, "-m", "jisph.cli", "--help"], capture_output=True, text=True, check=True
    ).stdout
    for word in ("hydrostatic", "oscillating-gravity", "MODEL1", "MODEL4", "run"):
        assert word in out


def test_cli_run_writes_outputs(tmp_path, capsys):
    rc = main(
        [
            "run",
            "hydrostatic",
            "--dx",
            "0.02",
            "--width",
            "0.2",
            "--t-end",
            "0.01",
            "--out",
            str(tmp_path),
            "--quiet",
        ]
    )
    assert rc == 0
    assert (tmp_path / "run.h5").exists() and (tmp_path / "probes.png").exists()
    text = capsys.readouterr().out
    assert "steps/s" in text and "CG iterations" in text
    assert "energy made by the scheme: at most" in text
    with h5py.File(tmp_path / "run.h5") as f:
        assert f.attrs["jisph_version"] == jisph.__version__
        assert "config" in f.attrs and f.attrs["status"] == "complete"


def test_cli_set_overrides_the_model_and_is_recorded(tmp_path, capsys):
    rc = main(["run", "hydrostatic", "--dx", "0.02", "--width", "0.2", "--t-end", "0.004",
               "--set", "nu_num=2e-3", "--set", "density_relaxation=0.01", "--out",
               str(tmp_path), "--quiet"])
    assert rc == 0
    assert "nu_num 0.002, density_relaxation 0.01" in capsys.readouterr().out
    config = jisph.io.load(tmp_path / "run.h5")["config"]
    assert config["model"]["nu_num"] == 2e-3 and config["model"]["density_relaxation"] == 0.01


@pytest.mark.parametrize(
    "args, words",
    [
        (["run", "nosuch"], "nosuch"),
        (["run", "hydrostatic", "--model", "MODEL9"], "MODEL9"),
        (["run", "hydrostatic", "--dx", "-1"], "dx"),
        (["run", "hydrostatic", "--dx", "0.02", "--t-end", "0"], "t_end"),
        (["run", "hydrostatic", "--set", "viscosity=1"], "FIELD=VALUE"),
        (["run", "hydrostatic", "--set", "nu_num=-1"], "nu_num"),
        (["run", "hydrostatic", "--set", "ds=maybe"], "true or false"),
    ],
)
def test_cli_errors(args, words, capsys, tmp_path):
    rc = main([*args, "--out", str(tmp_path), "--quiet"])
    assert rc == 2
    assert words in capsys.readouterr().err


def test_support_packing_keeps_exactly_the_pairs_inside_the_support():
    from jisph import operators as ops

    rng = np.random.default_rng(0)
    r = jnp.asarray(rng.uniform(0, 0.1, size=(60, 2)))
    n = r.shape[0]
    idx = jnp.asarray(np.where(np.eye(n, dtype=bool), n, np.arange(n)[None, :]))  # all pairs
    cutoff = 0.03
    packed, over = ops.compact_neighbours(r, idx, cutoff, 40)
    d = np.linalg.norm(np.asarray(r)[:, None] - np.asarray(r)[None], axis=-1)
    for i in range(n):
        want = set(np.flatnonzero((d[i] < cutoff) & (np.arange(n) != i)))
        got = [int(j) for j in np.asarray(packed[i]) if j < n]
        assert len(got) == len(want) and set(got) == want
    assert not bool(over)
    k_max = int(np.max(np.sum((d < cutoff) & ~np.eye(n, dtype=bool), axis=1)))
    _, over = ops.compact_neighbours(r, idx, cutoff, k_max - 1)
    assert bool(over)  # one slot short: reported, never silently dropped


def test_support_packing_overflow_is_recovered(monkeypatch):
    """Too few packed slots flags the list as overflowed; the driver enlarges it and redoes
    the chunk, and the run matches an unpacked one to round-off."""
    from jisph import operators as ops

    scene = hydrostatic.build(dx=0.02, width=0.2, jitter=0.2, seed=3)
    ample = jisph.Simulation(scene, jisph.MODEL1, pack_pairs=False).run(
        0.02, progress=False, chunk_steps=5
    )
    slots = ops.support_slots
    monkeypatch.setattr(ops, "support_slots", lambda k, c, r: max(1, slots(k, c, r) - 12))
    tight = jisph.Simulation(scene, jisph.MODEL1, pack_pairs=True)
    res = tight.run(0.02, progress=False, chunk_steps=5)
    assert res.reallocations >= 1 and ample.reallocations == 0
    np.testing.assert_allclose(
        np.asarray(res.state.particles.r), np.asarray(ample.state.particles.r), rtol=0, atol=1e-12
    )


def test_wall_crossing_detection_unit():
    from jisph.driver import wall_crossing

    tank = {"x0": 0.0, "y0": 0.0, "width": 1.0, "height": 0.5, "closed": False}
    kind = np.array([0, 0, 1])  # two fluid, one wall
    inside = np.array([[0.5, 0.2], [0.9, 0.45], [-0.1, -0.1]])  # the wall particle may be out
    assert wall_crossing(inside, kind, tank) is None
    assert wall_crossing(inside, kind, None) is None
    for pos, side in [((-0.01, 0.2), "left"), ((1.02, 0.3), "right"), ((0.5, -0.003), "bottom")]:
        r = inside.copy()
        r[1] = pos
        msg = wall_crossing(r, kind, tank)
        assert msg is not None and f"the {side} wall" in msg and "particle 1" in msg
    r = inside.copy()
    r[1] = (-0.2, 0.6)  # over the top of an open tank's wall: not (yet) a crossing
    assert wall_crossing(r, kind, tank) is None
    assert "left" in wall_crossing(r, kind, {**tank, "closed": True})
    r[1] = (0.5, 0.6)
    assert "lid" in wall_crossing(r, kind, {**tank, "closed": True})
    assert "(0.5, 0.6)" in wall_crossing(r, kind, {**tank, "closed": True})
    # several tanks: a particle is past a wall when it is inside none of them
    other = {**tank, "x0": 2.0}
    r[1] = (2.5, 0.2)
    assert wall_crossing(r, kind, [tank, other]) is None
    assert "right wall" in wall_crossing(r, kind, tank)
    r[1] = (1.5, 0.2)
    assert "particle 1 at (1.5, 0.2)" in wall_crossing(r, kind, [tank, other])


def test_wall_crossing_stops_the_run_with_step_and_time():
    sim = jisph.Simulation(small(), jisph.MODEL1)
    st = sim.initial_state()
    fl = np.flatnonzero(np.asarray(st.particles.kind) == 0)
    r = np.asarray(st.particles.r).copy()
    i = int(fl[0])
    r[i] = (-0.01, 0.05)  # between the wall line x = 0 and the first dummy layer
    st = st._replace(particles=st.particles._replace(r=jnp.asarray(r)))
    with pytest.raises(jisph.WallCrossingError, match=r"left wall at step 2, t = "):
        sim.run(0.01, state=st, progress=False, chunk_steps=2)


class _Watch(jisph.observers.Observer):
    """Records what the loop tells an observer."""

    def __init__(self):
        self.events, self.steps_seen = [], 0

    def start(self, state, nbrs, counters):
        self.events.append("start")

    def steps(self, t, probes, info):
        self.steps_seen += len(t)
        assert probes.shape[0] == len(t) == len(info["dt"])

    def chunk(self, state, nbrs, info, counters):
        self.events.append("chunk")
        assert counters.steps == self.steps_seen

    def complete(self, state, nbrs, counters):
        self.events.append("complete")

    def close(self, status, counters):
        self.events.append(status)


def test_observers_see_the_run_and_can_stop_it():
    sim = jisph.Simulation(small(), jisph.MODEL1)
    watch = _Watch()
    res = sim.run(0.02, chunk_steps=4, progress=False, observers=[watch])
    assert watch.events[0] == "start" and watch.events[-2:] == ["complete", "complete"]
    assert watch.events.count("chunk") >= 2 and watch.steps_seen == res.steps == len(res.time)
    stopper = _Watch()
    with pytest.raises(RuntimeError, match="step budget 4 exhausted"):
        sim.run(0.02, chunk_steps=4, progress=False,
                observers=[jisph.observers.StepBudget(4), stopper])
    assert stopper.events[-1] == "error"


def test_a_time_step_below_the_floor_stops_the_run_and_says_why(tmp_path):
    scene = small()
    sim = jisph.Simulation(scene, jisph.MODEL1)
    # at rest the step is the scene's cap; the default floor is 1e-3 of it
    assert sim.dt_floor() == pytest.approx(1e-3 * scene.physics.dt_max)
    with pytest.raises(jisph.SimulationError) as exc:
        sim.run(0.02, progress=False, out=tmp_path / "run.h5",
                dt_min=2 * scene.physics.dt_max)
    msg = str(exc.value)
    for words in ("below dt_min", "at step 1,", "limited by the dt_max", "fastest fluid particle"):
        assert words in msg, msg
    run = jisph.io.load(tmp_path / "run.h5")
    assert len(run["probes"]["time"]) == 0 and len(run["snapshots"]["time"]) >= 1
    with pytest.raises(ValueError, match="dt_min"):
        sim.run(0.02, progress=False, dt_min=-1.0)


def test_compile_time_is_reported_apart_from_the_run():
    sim = jisph.Simulation(small(), jisph.MODEL1)
    first = sim.run(0.012, chunk_steps=3, progress=False)
    again = sim.run(0.012, chunk_steps=3, progress=False)  # the same chunk, compiled already
    assert first.compile_seconds > 0 and again.compile_seconds == 0.0
    assert again.wall_seconds > 0 and again.steps == first.steps
    assert np.array_equal(first.state.particles.r, again.state.particles.r)
    assert again.steps_per_second == pytest.approx(again.steps / again.wall_seconds)
    # t_end is traced: a run to another end uses the same executable, and lands on its end
    other = sim.run(0.0173, chunk_steps=3, progress=False)
    assert other.compile_seconds == 0.0 and len(sim._chunks) == 1
    assert float(other.state.t) == pytest.approx(0.0173, rel=1e-12)
    assert np.all(np.diff(np.asarray(other.time)) > 0)


def test_a_custom_scene_gets_the_built_in_time_step_cap():
    """A tank built by hand without a time step is capped like the built-in one, so it runs
    the same steps (a larger step lets a period-2 pressure oscillation grow)."""
    ref = hydrostatic.build(dx=0.02, width=0.2, depth=0.1)
    b = SceneBuilder(dx=0.02, name="hydrostatic").add_tank(width=0.2, height=0.1 + 4 * 0.02)
    b.add_fluid((0.02, 0.02), (0.18, 0.1 + 1e-9)).set_gravity(9.81).set_viscosity(1e-6)
    b.pad_domain(top=0.04).probe_particle("bottom", (0.1, 0.0), kind=jisph.Kind.WALL)
    own = b.build()
    assert own.physics.dt_max == pytest.approx(ref.physics.dt_max, rel=1e-12)
    assert own.config["dt_max_derived"] == own.physics.dt_max
    a = jisph.Simulation(ref, jisph.MODEL1).run(0.01, progress=False, chunk_steps=5)
    b_ = jisph.Simulation(own, jisph.MODEL1).run(0.01, progress=False, chunk_steps=5)
    assert np.array_equal(a.time, b_.time)
    assert np.allclose(a.probes["bottom"], b_.probes["bottom"], rtol=1e-12, atol=1e-9)
    # a fixed step or an explicit cap is kept; no gravity: no cap
    assert SceneBuilder(dx=0.02).add_tank(width=0.2, height=0.2).add_fluid(
        (0.02, 0.02), (0.18, 0.1)).set_gravity(9.81).set_time_step(dt_max=1.0).build(
    ).physics.dt_max == 1.0
    assert SceneBuilder(dx=0.02).add_fluid((0, 0), (0.1, 0.1)).build().physics.dt_max == np.inf
