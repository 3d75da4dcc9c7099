"""The two-level PPE preconditioner in the step (docs/method.md §5.5): the same pressure as
Jacobi PCG to the solver tolerance, in fewer iterations, and "auto" choosing by size."""

import dataclasses

import numpy as np
import pytest

import jisph
from jisph.physics import Physics
from jisph.scenes import hydrostatic
from jisph.step import TWO_LEVEL_MIN_PARTICLES, resolve_preconditioner

STEPS = 12


@pytest.fixture(scope="module")
def runs():
    """Still water 0.4 m × 0.1 m at dx = 5 mm (1 979 particles), MODEL1, 12 steps from rest,
    once with each preconditioner."""
    model = jisph.MODEL1
    scene = hydrostatic.build(h_over_dx=model.h_over_dx, dx=0.005, width=0.4, depth=0.1)
    out = {}
    for pc in ("jacobi", "two-level"):
        phys = dataclasses.replace(scene.physics, cg_preconditioner=pc, cg_coarse_cell=4.0)
        sim = jisph.Simulation(dataclasses.replace(scene, physics=phys), model)
        dt = scene.physics.dt_max
        out[pc] = sim.run(STEPS * dt, progress=False, chunk_steps=STEPS)
        assert sim.config()["physics"]["cg_preconditioner_used"] == pc
    return scene, out


def test_two_level_gives_jacobis_pressure(runs):
    scene, out = runs
    jac, two = out["jacobi"], out["two-level"]
    assert jac.steps == two.steps == STEPS
    assert np.all(two.info["cg_converged"]) and np.all(jac.info["cg_converged"])
    scale = scene.physics.rho0 * 9.81 * 0.1
    # both solves stop at the relative residual 1e-8; measured: the pressures agree to 4.8e-10 ρ0gH
    dp = np.max(np.abs(np.asarray(two.state.particles.p) - np.asarray(jac.state.particles.p)))
    assert dp < 1e-6 * scale, dp / scale
    dr = np.max(np.abs(np.asarray(two.state.particles.r) - np.asarray(jac.state.particles.r)))
    assert dr < 1e-9


def test_two_level_needs_fewer_iterations_on_a_small_tank(runs):
    """Measured: 67.1 against 22.9 iterations per step (Jacobi / two-level, cells of 4 dx)."""
    _, out = runs
    jac = np.mean(out["jacobi"].info["cg_iters"])
    two = np.mean(out["two-level"].info["cg_iters"])
    assert two < 0.5 * jac, (jac, two)


def test_auto_chooses_by_size_and_bad_settings_are_refused():
    assert resolve_preconditioner("auto", TWO_LEVEL_MIN_PARTICLES - 1) == "jacobi"
    assert resolve_preconditioner("auto", TWO_LEVEL_MIN_PARTICLES) == "two-level"
    assert resolve_preconditioner("jacobi", 10**6) == "jacobi"
    assert Physics(dx=0.01).cg_preconditioner == "auto"
    with pytest.raises(ValueError, match="cg_coarse_cell = 1.0 must be in"):
        Physics(dx=0.01, cg_coarse_cell=1.0)


def test_the_coarse_matrix_stays_small_at_a_million_particles():
    from jisph.coarse import MAX_CAPACITY, coarse_grid

    dx = (0.4 * 0.1 / 1e6) ** 0.5
    small = coarse_grid((0.0, 0.0), (0.4, 0.1), cell=8 * dx, n_ppe=10_000, dx=dx)
    assert small.cell == pytest.approx(8 * dx)
    assert small.capacity == 235 + 16  # 1.5 × 10 000 / 8² cells, plus 16
    big = coarse_grid((0.0, 0.0), (0.4, 0.1), cell=8 * dx, n_ppe=10**6, dx=dx)
    assert big.capacity <= MAX_CAPACITY and big.cell > 8 * dx
