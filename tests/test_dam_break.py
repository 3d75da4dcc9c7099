"""Dam break (docs/method.md §9.4): the scene, its extent probes and the experiments' fronts."""

import math

import numpy as np
import pytest

import jisph
from jisph.scenes import SCENES
from jisph.scenes import dam_break as db
from jisph.state import Kind

A = 0.146


def test_scene_geometry_and_probes():
    scene = SCENES["dam-break"](dx=A / 16)
    assert scene.name == "dam-break"
    assert scene.count(Kind.FLUID) == 16 * 32  # a wide, 2a high
    fluid = scene.r[scene.kind == Kind.FLUID]
    assert fluid[:, 0].max() == pytest.approx(A) and fluid[:, 1].max() == pytest.approx(2 * A)
    walls = scene.r[scene.kind == Kind.WALL]
    assert walls[:, 0].min() == pytest.approx(0.0) and walls[:, 0].max() == pytest.approx(4 * A)
    assert {p.name for p in scene.probes} == {"front", "height"}
    assert scene.config["a"] == A and scene.config["width"] == pytest.approx(4 * A)
    assert db.time_scale(A) == pytest.approx(math.sqrt(A / (2 * 9.81)))


def test_headroom_sets_the_search_box_above_the_walls():
    dx = A / 16
    walls_top = db.build(dx=dx).r[:, 1].max()  # the walls' top row
    assert db.build(dx=dx).upper[1] == pytest.approx(walls_top + A + 2 * dx)
    tall = db.build(dx=dx, headroom=3 * A)
    assert tall.upper[1] == pytest.approx(walls_top + 3 * A) and tall.config["headroom"] == 3 * A


def test_closed_tank_has_a_lid_at_3a():
    dx = A / 16
    open_, closed = db.build(dx=dx), db.build(dx=dx, closed=True)
    lid = closed.r[(closed.kind == Kind.WALL) & np.isclose(closed.r[:, 1], 3 * A)]
    assert len(lid) >= int(4 * A / dx) - 1  # wall particles across the top
    assert not np.any((open_.kind == Kind.WALL) & (open_.r[:, 0] > dx)
                      & (open_.r[:, 0] < 4 * A - dx) & (open_.r[:, 1] > 2 * dx))
    assert closed.config["tank"]["closed"] and not open_.config["tank"]["closed"]
    assert closed.count(Kind.FLUID) == open_.count(Kind.FLUID)


def test_bad_input_names_the_parameter():
    with pytest.raises(ValueError, match="headroom = "):
        db.build(headroom=-0.01)
    with pytest.raises(ValueError, match="a = "):
        db.build(a=-0.1)
    with pytest.raises(ValueError, match="too coarse"):
        db.build(dx=A / 4)


def test_experimental_fronts():
    data = db.front_data()
    assert set(data) == {"martin_moyce", "koshizuka_oka"}
    for t, z in data.values():
        assert np.all(np.diff(t) > 0) and np.all(np.diff(z) >= 0)
        assert z[0] >= 1.0 and t[-1] > 2.5
    # the two experiments agree to ~5 % at T = 2 (Z ≈ 2.3)
    z_mm, z_ko = (np.interp(2.0, *data[k]) for k in ("martin_moyce", "koshizuka_oka"))
    assert z_mm == pytest.approx(z_ko, rel=0.08)


def test_extent_probes_follow_the_fluid():
    model = jisph.MODEL1
    scene = db.build(h_over_dx=model.h_over_dx, dx=A / 16)
    res = jisph.Simulation(scene, model).run(5 * db.time_scale(A) * 0.01, progress=False,
                                             chunk_steps=10)
    r = np.asarray(res.state.particles.r)
    fluid = scene.kind == Kind.FLUID
    dx = scene.physics.dx
    near_floor = fluid & (r[:, 1] < 2 * dx)
    near_wall = fluid & (r[:, 0] < 2 * dx)
    assert res.probes["front"][-1] == pytest.approx(r[near_floor, 0].max())
    assert res.probes["height"][-1] == pytest.approx(r[near_wall, 1].max())
    assert res.probes["front"][-1] >= A  # the column has started to spread


@pytest.fixture(scope="module")
def collapse():
    """MODEL1 at dx = a/25 (1 250 fluid particles) to T = 3: with the continuation that
    ignores a surface particle's approach (``wall_continuation="one_sided"``) a particle under
    the surge front goes through the floor at T = 2.40 here (docs/method.md §6.2)."""
    model = jisph.MODEL1
    scene = db.build(h_over_dx=model.h_over_dx, dx=A / 25)
    res = jisph.Simulation(scene, model).run(3.0 * db.time_scale(A), progress=False,
                                             chunk_steps=100)
    return scene, res


def test_the_walls_hold_the_collapse(collapse):
    """No particle goes through a wall (the run would stop with WallCrossingError). Before the
    contact-line walls and the fluid-gradient continuation on dry walls, a surface particle
    sliding down the left wall goes through it at t ≈ 0.11 s, and with the one-sided
    continuation one under the front goes through the floor here (docs/method.md §6.2). The surge
    reaches the right wall at T ≈ 2.9; a particle of its run-up jet may pass over the wall top
    by T = 3 (measured: none of 1 250 outside the tank)."""
    scene, res = collapse
    assert res.time[-1] == pytest.approx(3.0 * db.time_scale(A))
    r = np.asarray(res.state.particles.r)[scene.kind == Kind.FLUID]
    inside = (r[:, 0] > 0) & (r[:, 0] < 4 * A) & (r[:, 1] > 0)
    assert np.sum(~inside) <= 2
    assert np.all(r[~inside, 1] > 3 * A)  # over the wall top, not through a wall
    assert res.cg_failures == 0


def test_the_collapse_stays_under_the_energy_watchs_default(collapse):
    """The collapse makes energy that gravity did not give it (7.2e-3 of M g H (2a) by
    t ≈ 0.16 s at a/20, docs/method.md §4.1) and loses it against the right wall; measured
    here 4.6e-3: under the default tolerance 1e-2."""
    _, res = collapse
    assert res.extra["energy"] is None
    assert 0.0 <= res.extra["energy_created"] < 1e-2


def test_surge_front_against_the_experiments(collapse):
    """Front Z(T) against Koshizuka & Oka over T ≤ 3: mean relative error 7.3 % (max 17 %),
    against Martin & Moyce 10.7 %: the free-slip front runs ahead of both experiments."""
    _, res = collapse
    t, z = res.time / db.time_scale(A), res.probes["front"] / A
    t_ko, z_ko = db.front_data()["koshizuka_oka"]
    sel = t_ko <= t[-1]
    err = np.abs(np.interp(t_ko[sel], t, z) - z_ko[sel]) / z_ko[sel]
    assert err.mean() < 0.10
    assert 3.0 < z[-1] < 4.5  # the front has run most of the tank, not splashed out of it


def _left_wall_zigzag(model, lod=20, t_end=0.05):
    """Largest 2dx zigzag (a quarter of the second difference) of the left-wall pressures
    above mid-column height [Pa] after t_end [s], and the closest fluid particle to the wall
    [dx]."""
    scene = db.build(h_over_dx=model.h_over_dx, dx=A / lod)
    res = jisph.Simulation(scene, model).run(t_end, progress=False, chunk_steps=50)
    p = np.asarray(res.state.particles.p)
    r = np.asarray(res.state.particles.r)
    wall = np.flatnonzero((scene.kind == Kind.WALL) & (np.abs(scene.r[:, 0]) < 1e-9)
                          & (scene.r[:, 1] > 1.3 * A))
    z = p[wall[np.argsort(scene.r[wall, 1])]]
    fluid = scene.kind == Kind.FLUID
    return np.max(np.abs(z[2:] - 2 * z[1:-1] + z[:-2])) / 4, r[fluid, 0].min() / (A / lod)


@pytest.mark.slow
def test_the_wall_row_carries_only_the_body_force_flux():
    """With the whole fluid–wall flux in the wall rows, the wall pressures under the falling
    column's surface zigzag (≈ 370 Pa at 50 ms, hydrostatic scale ρg·2a = 2 860 Pa) and the
    fluid drifts towards the wall; with the body-force part only they stay smooth (≈ 30 Pa,
    6 Pa with the gradient continuation of the dry walls)."""
    smooth, gap = _left_wall_zigzag(jisph.MODEL1)
    assert smooth < 80.0 and gap > 0.97
    zigzag, _ = _left_wall_zigzag(jisph.get_model("MODEL1", wall_flux="all"))
    assert zigzag > 200.0
