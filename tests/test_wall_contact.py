"""What a wall does to fluid running into it or leaving it, one step, no gravity
(docs/method.md §6.2, the contact line).

A 0.2 m tank at dx = 1 cm holds a film one particle thick on the left half of the floor and a
jet, a column one particle wide and five high, standing on the right half, both moving at
v = ±0.2 m/s, or sliding along the floor at u = 0.2 m/s. The floor under the film passes its
own density test (wet), the floor under the jet fails it (dry). Every fluid particle is on the
free surface (p = 0), so only the wall can stop them.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jisph.driver import Simulation
from jisph.model import get_model
from jisph.scenes.builder import SceneBuilder

DX = 0.01
V = 0.2


def _one_step(mode: str, v: float, *, source: str = "relative", axis: int = 1,
              continuation: str = "one_sided"):
    """One step of the film and the jet; the continuation defaults to the one without the
    approach term, whose defect the first tests show."""
    model = get_model("MODEL1", wall_contact=mode, wall_source=source,
                      wall_continuation=continuation)
    b = SceneBuilder(dx=DX, h_over_dx=model.h_over_dx, name="film-and-jet")
    b.add_tank(width=0.2, height=0.08)
    b.add_fluid((DX, DX), (0.09, DX + 1e-9))  # the film
    b.add_fluid((0.16, DX), (0.16 + 1e-9, 5 * DX + 1e-9))  # the jet, 7 dx away
    b.set_gravity(0.0)
    b.pad_domain(top=2 * DX)
    scene = b.build()
    sim = Simulation(scene, model, dtype="float64")
    st = sim.initial_state()
    fluid = np.asarray(scene.kind) == 0
    u = np.asarray(st.particles.u).copy()
    u[fluid, axis] = v
    st = st._replace(particles=st.particles._replace(u=jnp.asarray(u)))
    out = sim.make_step()(st, sim.nbrs, sim.model)[0]
    r = np.asarray(st.particles.r)
    u_out = np.asarray(out.particles.u)
    if axis == 0:  # sliding: the film's front, the last particles before x = 0.09
        front = fluid & (r[:, 0] > 0.07) & (r[:, 0] < 0.1)
        return u_out[front]
    uy = u_out[:, 1]
    film = fluid & (r[:, 0] < 0.1) & (r[:, 0] > 0.03) & (r[:, 0] < 0.07)  # away from its ends
    jet = fluid & (r[:, 0] > 0.1)
    jet_foot = jet & (r[:, 1] < 1.5 * DX)
    return uy[film], uy[jet_foot], uy[film | jet]


@pytest.fixture(scope="module")
def steps():
    jax.config.update("jax_enable_x64", True)
    out = {(mode, v): _one_step(mode, v) for mode in ("continued", "compressive")
           for v in (-V, V)}
    out[("normal", -V)] = _one_step("compressive", -V, source="normal")
    for source in ("relative", "normal"):
        out[(source, "slide")] = _one_step("compressive", V, source=source, axis=0)
    for v in (-V, V):
        out[("kinematic", v)] = _one_step("continued", v, continuation="kinematic")
    out[("kinematic", "slide")] = _one_step("continued", V, axis=0, continuation="kinematic")
    return out


def test_a_continued_wall_lets_surface_fluid_run_into_it(steps):
    """The defect of the continued contact line: p = 0 on both sides, nothing pushes back."""
    film, jet, _ = steps[("continued", -V)]
    np.testing.assert_allclose(film, -V, rtol=1e-9)
    np.testing.assert_allclose(jet, -V, rtol=1e-9)


def test_a_compressive_wall_pushes_back_a_film_and_a_jet(steps):
    film, jet, _ = steps[("compressive", -V)]
    assert np.all(film > -0.35 * V)  # measured -0.318 V: the wet floor solved for
    assert np.all(jet > -0.7 * V)  # measured -0.63 V: the dry floor under the jet solved for


def test_a_compressive_wall_holds_nothing_that_leaves_it(steps):
    """Away from the side wall: the film's end, sliding up along it, approaches the wall
    particles above it, and they push it back (by 0.08 V in this step)."""
    *_, leaving = steps[("compressive", V)]
    np.testing.assert_allclose(leaving, V, rtol=1e-9)


def test_a_wall_that_sees_only_the_normal_approach_still_pushes_back(steps):
    film, jet, _ = steps[("normal", -V)]
    # the same to 3e-6: a falling film approaches the floor along its normal
    np.testing.assert_allclose(film, steps[("compressive", -V)][0], rtol=1e-5)
    assert np.all(jet > -0.7 * V)  # measured -0.63 V, as with the relative velocity


def test_the_relative_velocity_drags_a_front_sliding_along_a_wall(steps):
    """The floor particles ahead of the front see it approach: they push it back and up."""
    front = steps[("relative", "slide")]
    assert front[:, 0].min() < 0.96 * V  # measured 0.947 V
    assert front[:, 1].max() > 0.1 * V  # measured 0.116 V, lifted off the floor


def test_the_normal_approach_lets_a_front_slide_along_a_wall(steps):
    front = steps[("normal", "slide")]
    np.testing.assert_allclose(front[:, 0], V, rtol=1e-9)
    np.testing.assert_allclose(front[:, 1], 0.0, atol=1e-9 * V)


def test_a_kinematic_continuation_pushes_back_a_film_and_a_jet(steps):
    """The continued wall takes the fluid's approach along its normal into its pressure
    (the projection's wall condition, docs/method.md §6.2): no second solve."""
    film, jet, _ = steps[("kinematic", -V)]
    assert np.all(np.abs(film) < 1e-3 * V)  # measured ≤ 8e-6 V: the approach is taken out
    assert np.all(jet > -0.5 * V)  # measured -0.465 V (compressive walls: -0.63 V)


def test_a_kinematic_continuation_holds_nothing_that_leaves_and_lets_a_front_slide(steps):
    *_, leaving = steps[("kinematic", V)]
    np.testing.assert_allclose(leaving, V, rtol=1e-9)
    front = steps[("kinematic", "slide")]
    np.testing.assert_allclose(front[:, 0], V, rtol=1e-9)
    np.testing.assert_allclose(front[:, 1], 0.0, atol=1e-9 * V)


def test_wall_contact_choices_are_named():
    with pytest.raises(ValueError, match="wall_contact"):
        get_model("MODEL1", wall_contact="sticky")
    with pytest.raises(ValueError, match="wall_continuation = 'mirror' is not one of kinematic"):
        get_model("MODEL1", wall_continuation="mirror")


def test_wall_source_choices_are_named():
    with pytest.raises(ValueError, match="wall_source"):
        get_model("MODEL1", wall_source="tangential")
    with pytest.raises(ValueError, match="wall_flux"):
        get_model("MODEL1", wall_source="normal", wall_flux="all")
