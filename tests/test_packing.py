"""Relaxed irregular layouts (jisph.scenes.packing, docs/method.md §9.1): the jittered lattice
packed to uniform density, so that the irregular cases start from rest instead of from the
jitter's ~0.3 ε density errors."""

import numpy as np
import pytest

import jisph
from jisph import operators as ops
from jisph.scenes import oscillating_gravity as og
from jisph.state import Kind

TANK = dict(dx=0.01, width=0.2)


@pytest.fixture(scope="module")
def layouts():
    relaxed = og.build(case="CASE4", **TANK)
    jittered = og.build(case="CASE4", layout="jittered", **TANK)
    return relaxed, jittered


def _density(scene):
    """ρ/ρ0 by summation, with the driver's masses (a full lattice support sums to ρ0)."""
    import jax.numpy as jnp

    from jisph.kernel import lattice_sum
    from jisph.neighbours import NeighbourSearch

    dx, hod = scene.physics.dx, scene.h_over_dx
    h = hod * dx
    search = NeighbourSearch(cutoff=2 * h, skin=0.0, lower=scene.lower, upper=scene.upper)
    r = jnp.asarray(scene.r)
    pr = ops.make_pairs(r, search.allocate(r).idx, h)
    m = jnp.full((scene.n,), dx * dx / lattice_sum(hod))
    return np.asarray(ops.summation_density(pr, m, h))


def test_packing_makes_the_density_uniform(layouts):
    relaxed, jittered = layouts
    rep = relaxed.config["relaxation"]
    assert relaxed.config["layout"] == "relaxed" and jittered.config["layout"] == "jittered"
    assert "relaxation" not in jittered.config
    # the same jittered start, packed: the spread of C falls ≥ 3× (measured 4.4× here, 2.4 %
    # → 0.55 %; 3 % → 0.25 % in the 0.3 m tank at dx = 5 mm)
    assert rep["concentration_std_after"] < 0.33 * rep["concentration_std_before"]
    # it stays an irregular layout: still ≈ ε/2 rms away from the lattice, nowhere overlapping
    assert 0.02 < rep["rms_offset_from_lattice_dx_after"] < 0.1
    fluid = relaxed.kind == Kind.FLUID
    r = relaxed.r[fluid]
    d = np.linalg.norm(r[:, None] - r[None], axis=-1) + np.eye(len(r))
    # no pair within DS's radius (alpha_ds = 0.85): the separation pass leaves 0.9 dx
    assert d.min() >= 0.9 * relaxed.physics.dx * (1 - 1e-9)
    rb = relaxed.r[~fluid]
    assert np.linalg.norm(r[:, None] - rb[None], axis=-1).min() >= 0.9 * relaxed.physics.dx * (
        1 - 1e-9)
    assert rep["closest_pair_dx_packed"] < 0.9 <= rep["closest_pair_dx_after"] + 1e-9
    # moving the closest pairs apart costs little of the packing's uniformity
    assert rep["concentration_std_separated"] < 0.5 * rep["concentration_std_before"]
    # walls and dummies are not moved
    np.testing.assert_array_equal(relaxed.r[~fluid], jittered.r[~fluid])


def test_packed_interior_density_is_within_one_percent(layouts):
    relaxed, jittered = layouts
    fluid = relaxed.kind == Kind.FLUID
    y = relaxed.r[:, 1]
    deep = fluid & (y < 0.1 - 3 * relaxed.physics.dx)  # supports full of fluid or wall
    rho_r, rho_j = _density(relaxed), _density(jittered)
    assert np.std(rho_r[deep]) < 0.01
    assert np.std(rho_j[deep]) > 2 * np.std(rho_r[deep])


def test_layout_choice_is_validated():
    with pytest.raises(ValueError, match="layout"):
        og.build(case="CASE4", layout="random", **TANK)
    regular = og.build(case="CASE3", **TANK)
    assert regular.config["layout"] == "regular" and "relaxation" not in regular.config


def test_ds_does_not_act_on_the_relaxed_start(layouts):
    """A pair closer than alpha_ds dx at t = 0 is a DS event (it is pushed apart at δ/Δt):
    the relaxed layout has none, so MODEL4's first step starts from rest."""
    relaxed, _ = layouts
    model = jisph.MODEL4
    scene = og.build(h_over_dx=model.h_over_dx, case="CASE4", **TANK)
    sim = jisph.Simulation(scene, model)
    step = sim.make_step()
    _, _, info, _ = step(sim.initial_state(), sim.nbrs, model)
    assert float(info.ds_active_fraction) == 0.0
    # the exact solution is u = 0; one step from rest moves the fluid by the pressure error
    assert float(info.max_speed) < 0.02
