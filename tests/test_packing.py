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


def test_calm_surface_puts_one_support_under_the_surface_back_on_the_lattice(layouts):
    """layout="calm-surface": the relaxed layout with its top ceil(2h/dx) rows on the lattice
    (a flat surface at rest, docs/method.md §9.1); the rows below are the relaxed layout's."""
    relaxed, _ = layouts
    calm = og.build(case="CASE4", layout="calm-surface", **TANK)
    lattice = og.build(case="CASE3", **TANK)
    dx = relaxed.physics.dx
    fluid = calm.kind == Kind.FLUID
    top = lattice.r[fluid, 1].max()
    rows = int(np.ceil(2 * calm.h_over_dx))
    assert rows == 3 and calm.config["fluid"][0]["calm_rows"] == rows
    on_top = fluid & (lattice.r[:, 1] > top - (rows - 0.5) * dx)
    assert on_top.sum() == rows * np.sum(fluid & (np.abs(lattice.r[:, 1] - top) < 1e-9))
    np.testing.assert_allclose(calm.r[on_top], lattice.r[on_top], atol=1e-6 * dx)
    assert np.abs(relaxed.r[on_top, 1] - lattice.r[on_top, 1]).max() > 0.05 * dx
    # the bulk below one more support is the relaxed layout's, to the separation pass
    deep = fluid & (lattice.r[:, 1] < top - 2 * rows * dx)
    np.testing.assert_allclose(calm.r[deep], relaxed.r[deep], atol=1e-12)
    r = calm.r[fluid]
    d = np.linalg.norm(r[:, None] - r[None], axis=-1) + np.eye(len(r))
    assert d.min() >= 0.9 * dx * (1 - 1e-6)
    with pytest.raises(ValueError, match="calm_rows"):
        jisph.SceneBuilder(dx=dx).add_fluid((0, 0), (0.1, 0.1), calm_rows=-1)
