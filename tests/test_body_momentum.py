"""A body feels what the fluid feels: fluid + body momentum over a step (docs/method.md §9.3)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jisph.driver import Simulation
from jisph.model import get_model
from jisph.rigid import BodySpec
from jisph.scenes.builder import SceneBuilder
from jisph.scenes.floating_cylinder import lattice_disc

DX = 0.01
RADIUS = 0.045


def _scene(model):
    """A square of fluid in free space converging on a free cylinder (no walls, no gravity,
    inviscid): the pressure and DS forces between fluid and body are all there is."""
    b = SceneBuilder(dx=DX, h_over_dx=model.h_over_dx, name="momentum")
    half = 0.15
    b.add_fluid(
        (-half, -half),
        (half, half),
        keep=lambda r: np.hypot(r[:, 0] - 0.003, r[:, 1]) >= RADIUS,
        velocity=lambda r: -0.3 * r / np.maximum(np.hypot(r[:, :1], r[:, 1:]), 1e-9),
    )
    r_body, outer = lattice_disc(
        (0.003, 0.0), RADIUS, DX, b.layers, x0=-half, y0=-half, top=RADIUS + DX
    )
    mass = 600.0 * np.pi * RADIUS**2
    spec = BodySpec(mass=mass, inertia=0.5 * mass * RADIUS**2, centre=(0.003, 0.0),
                    dof=(True, True, True), velocity=(0.05, -0.02))
    b.add_body(r_body, outer=outer, spec=spec)
    b.set_time_step(dt=2e-3)
    b.pad_domain(0.05, 0.05, 0.05, 0.05)
    return b.build()


def _momentum(state, kind):
    p = state.particles
    fluid = np.asarray(kind) == 0
    pf = np.sum(np.asarray(p.m)[fluid, None] * np.asarray(p.u)[fluid], axis=0)
    return pf, np.asarray(state.body.velocity) * float(state_mass[0])


state_mass = [0.0]


@pytest.mark.parametrize("ds", [False, True])
def test_fluid_and_body_momentum_are_conserved_over_steps(ds):
    """With a conservative pressure gradient (the symmetric form with L = I: det_min above
    every det M) the fluid's internal forces cancel pair by pair, so the total momentum
    of fluid and body changes only if the body does not take the reaction of what the fluid
    receives from it (pressure, and DS's pushes)."""
    model = get_model("MODEL3" if ds else "MODEL1", det_min=1.5)
    scene = _scene(model)
    sim = Simulation(scene, model)
    state_mass[0] = scene.body.mass
    step = jax.jit(sim.make_step(None))
    st, nb = sim.initial_state(), sim.nbrs
    p0f, p0b = _momentum(st, scene.kind)
    scale = abs(p0f).max() + abs(p0b).max()
    moved = []
    for _ in range(6):
        st, nb, info, _ = step(st, nb, model)
        pf, pb = _momentum(st, scene.kind)
        moved.append(np.abs(pb - p0b).max())
        np.testing.assert_allclose(pf + pb, p0f + p0b, atol=1e-12 * scale, rtol=0)
    assert max(moved) > 1e-3 * scale  # the body did take momentum from the fluid
    if ds:
        assert float(info.ds_active_fraction) > 0


@pytest.mark.parametrize("reaction", ["pairs", "symmetric"])
def test_body_force_with_gc_is_the_chosen_pair_reaction(reaction):
    """With GC (not conservative between fluid particles) the body takes, recomputed here from
    the step's own pressure: with ``body_reaction="pairs"`` exactly the momentum the corrector
    removes from the fluid through the body's particles, V_j (p_j − p_i)/ρ0 L_i∇W; with
    ``"symmetric"`` (default) the conservative V_j (p_i + p_j)/ρ0 L_i∇W on the same pairs."""
    from jisph import operators as ops
    from jisph.transforms import gc_renormalisation

    model = get_model("MODEL2", body_reaction=reaction)
    scene = _scene(model)
    sim = Simulation(scene, model)
    step = jax.jit(sim.make_step(None))
    st0 = sim.initial_state()
    st1, nb, info, _ = step(st0, sim.nbrs, model)
    kind = np.asarray(scene.kind)
    body = kind == 3
    # the positions and pressure the corrector used: r* (predictor) and p^{n+1}
    p0 = st0.particles
    r_star = jnp.where(jnp.asarray(body)[:, None], p0.r + 2e-3 * p0.u, p0.r)  # body: level-n u
    r_star = jnp.where(jnp.asarray(kind == 0)[:, None], p0.r + 2e-3 * p0.u, r_star)
    h = model.h_over_dx * DX
    nb_star = sim.search.update(r_star, nb)
    pr = ops.make_pairs(r_star, nb_star.idx, h)
    p = jnp.maximum(st1.particles.p, jnp.where(jnp.asarray(body), 0.0, -jnp.inf))
    vol = p0.m / 1000.0
    lmat, _ = gc_renormalisation(ops.correction_matrix(pr, vol), model.det_min)
    only_body = jnp.where(ops.gather(jnp.asarray(body), pr.j), 1.0, 0.0)
    sign = 1.0 if reaction == "symmetric" else -1.0
    coef = ops.gather(vol, pr.j) * (ops.gather(p, pr.j) + sign * p[:, None]) / 1000.0 * only_body
    from_body = jnp.sum(coef[..., None] * ops.corrected_grad_w(pr, lmat), axis=1)
    expect = np.sum(np.asarray(p0.m)[kind == 0, None] * np.asarray(from_body)[kind == 0], axis=0)
    np.testing.assert_allclose(np.asarray(st1.body.force), expect, rtol=1e-9,
                               atol=1e-9 * np.abs(expect).max())
    assert np.abs(expect).max() > 0
