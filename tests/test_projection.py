"""The projection's variants (docs/method.md §5.8): Model.projection_passes (further PPE solves for
the divergence the corrected velocity still carries) and Model.projection = "exact" (the PPE's
operator the divergence of the corrector's gradient). Rotating square patch at L/dx = 20 (no
walls, no gravity, so u* = uⁿ and r* = rⁿ + Δt uⁿ are known from the state), MODEL4, float64,
one step from the start.
"""

import functools

import numpy as np
import pytest

import jisph
from jisph import operators as ops
from jisph.scenes import square_patch as sp


@functools.cache
def _first_step(passes: int, projection: str = "approximate", ecs: bool = True):
    model = jisph.get_model("MODEL4", projection_passes=passes, projection=projection, ecs=ecs)
    scene = sp.build(h_over_dx=model.h_over_dx, l_over_dx=20)
    sim = jisph.Simulation(scene, model, dtype="float64")
    st = sim.initial_state()
    out, _, info, probes = sim.make_step()(st, sim.nbrs, sim.model)
    r_star = st.particles.r + info.dt * st.particles.u
    pr = ops.make_pairs(r_star, sim.search.allocate(r_star).idx,
                        model.h_over_dx * scene.physics.dx)
    rate = np.asarray(ops.density_rate(pr, out.particles.u, st.particles.m))
    inside = ~np.asarray(out.particles.surface) & (np.asarray(scene.kind) == 0)
    return {"residual": float(np.sqrt(np.mean(rate[inside] ** 2))),
            "iters": int(info.cg_iters), "p_c": float(probes[0]),
            "converged": bool(info.cg_converged), "solve_residual": float(info.cg_residual)}


def test_a_second_pass_removes_most_of_the_divergence_left_by_the_first():
    one, two = _first_step(1), _first_step(2)
    # measured: 4.09 → 0.79 kg/(m³ s) RMS (the predictor's is 13.7); p_c −156.4 → −147.3 Pa
    assert two["residual"] < 0.3 * one["residual"]
    assert two["converged"] and two["iters"] > one["iters"]  # both solves are counted
    ref = float(sp.reference_center_pressure(np.zeros(1))[0])
    assert abs(two["p_c"] - ref) < 0.5 * abs(one["p_c"] - ref)


def test_projection_passes_is_checked():
    for bad in (0, 5, 1.5, True):
        with pytest.raises(ValueError, match="projection_passes"):
            jisph.get_model("MODEL4", projection_passes=bad)
    assert jisph.model.parse_overrides(["projection_passes=2"]) == {"projection_passes": 2}


def test_the_exact_projection_leaves_no_divergence():
    """Without ECS the target is D(uⁿ⁺¹) = 0 at r*: the exact projection meets it to the solver's
    tolerance, where the HL Laplacian's leaves 30 % of the predictor's divergence."""
    approx, exact = _first_step(1, ecs=False), _first_step(1, "exact", ecs=False)
    # measured: 4.09 (approximate) against 13.7 kg/(m³ s) before the step
    assert exact["converged"] and exact["solve_residual"] < 1e-8
    assert exact["residual"] < 1e-6 * approx["residual"]


def test_the_exact_projection_refuses_walls():
    from jisph.scenes import hydrostatic

    model = jisph.get_model("MODEL1", projection="exact")
    scene = hydrostatic.build(h_over_dx=model.h_over_dx, dx=0.05, width=0.3, depth=0.2)
    with pytest.raises(ValueError, match="without walls"):
        jisph.Simulation(scene, model).make_step()
    with pytest.raises(ValueError, match="projection_passes"):
        jisph.get_model("MODEL4", projection="exact", projection_passes=2)


def test_the_exact_projection_has_no_period_two_mode_on_a_jittered_patch():
    """CISPH's over-correction (docs/method.md §5.7) is A ≠ DG: with the exact operator the
    velocity map's smallest eigenvalue on a layout jittered by ±0.3 dx is above −1."""
    from jisph.spectrum import step_spectrum

    def smallest(projection):
        model = jisph.get_model("MODEL1", projection=projection)
        sim = jisph.Simulation(sp.build(h_over_dx=model.h_over_dx, l_over_dx=12, jitter=0.3,
                                        seed=0), model)
        return step_spectrum(sim, k=2).extreme("SR")[0].real

    assert smallest("approximate") < -1.2  # measured −1.44: a period-2 mode
    assert smallest("exact") > -0.5  # measured −0.30
