"""Fluid that no free surface reaches (docs/method.md §5.6): the PPE keeps such a volume's mean
pressure, the step counts the volumes, and fluid that detaches with a surface is not one."""

import jax.numpy as jnp
import numpy as np
import pytest

import jisph
from jisph import ppe
from jisph.scenes import SceneBuilder
from jisph.state import Kind

DX, RHO0, G, H = 0.02, 1000.0, 9.81, 0.09


def _chain_system(lump=False):
    """Six particles on a line, pairs of neighbours: 0–1–2 reach the Dirichlet particle 3,
    4–5 reach nothing."""
    j = jnp.asarray([[1, 6], [0, 2], [1, 3], [2, 6], [5, 6], [4, 6]])
    a = jnp.where(j < 6, 1.0, 0.0)
    unknown = jnp.asarray([True, True, True, False, True, True])
    return ppe.System(a=a, j=j, unknown=unknown, group=jnp.arange(6),
                      dummy=jnp.zeros(6, bool), lump=lump)


def test_components_without_a_dirichlet_row_are_found():
    comp = ppe.isolated_components(_chain_system())
    assert int(comp.count) == 1
    assert np.array_equal(np.asarray(comp.isolated), [False, False, False, False, True, True])
    assert np.array_equal(np.asarray(comp.label), [0, 0, 0, 6, 4, 4])
    # the isolated pair's singular system is solved with its mean kept at x0's
    sys = _chain_system()
    source = jnp.asarray([0.0, 0.0, 0.0, 0.0, 1.0, 0.5])  # not in K's range on {4, 5}
    x0 = jnp.asarray([0.0, 0.0, 0.0, 0.0, 3.0, 5.0])
    p, info = ppe.solve(sys, source, jnp.zeros(6), x0, tol=1e-12, maxiter=50)
    assert bool(info.converged) and int(info.isolated) == 1
    p = np.asarray(p)
    assert p[4] + p[5] == pytest.approx(8.0, abs=1e-12)  # the mean 4 is kept
    assert p[5] - p[4] == pytest.approx(0.25, abs=1e-12)  # (p5 − p4) = the mean-free source
    assert np.allclose(p[:4], 0.0)


@pytest.fixture(scope="module")
def box_and_tank():
    """A closed box full of water beside an open tank, both hydrostatic at rest."""
    b = SceneBuilder(dx=DX).add_tank(width=0.2, height=0.1, closed=True)
    b.add_tank(width=0.2, height=0.14, x0=0.4)
    b.add_fluid((0.02, 0.02), (0.18, 0.08)).add_fluid((0.42, 0.02), (0.58, 0.08))
    b.set_gravity(G).set_time_step(dt_max=0.002)
    b.set_initial_pressure(lambda r: RHO0 * G * (H - r[:, 1]))
    scene = b.build()
    res = jisph.Simulation(scene, jisph.MODEL1).run(0.04, progress=False, chunk_steps=10)
    return scene, res


def test_a_closed_box_beside_an_open_tank_keeps_its_mean_pressure(box_and_tank):
    scene, res = box_and_tank
    assert np.all(res.info["n_isolated"] == 1)  # the box, every step; the tank is not one
    assert np.all(res.info["cg_converged"])
    fluid = scene.kind == Kind.FLUID
    r, p = np.asarray(res.state.particles.r), np.asarray(res.state.particles.p)
    box = fluid & (r[:, 0] < 0.3)
    p0 = RHO0 * G * (H - scene.r[box, 1])
    assert p[box].mean() == pytest.approx(p0.mean(), rel=1e-9)
    slope = np.polyfit(r[box, 1], p[box], 1)[0]
    assert slope == pytest.approx(-RHO0 * G, rel=0.01)  # hydrostatic inside the box
    assert res.info["max_speed"].max() < 0.02
    assert len(scene.config["tanks"]) == 2


def test_a_detached_blob_with_a_surface_is_not_isolated():
    b = SceneBuilder(dx=DX).add_tank(width=0.4, height=0.3)
    b.add_fluid((0.02, 0.02), (0.38, 0.08)).add_fluid((0.16, 0.18), (0.24, 0.24)).set_gravity(G)
    scene = b.build()
    res = jisph.Simulation(scene, jisph.MODEL1).run(0.03, progress=False, chunk_steps=10)
    assert np.all(res.info["n_isolated"] == 0)
    r, p = np.asarray(res.state.particles.r), np.asarray(res.state.particles.p)
    blob = (scene.kind == Kind.FLUID) & (scene.r[:, 1] > 0.15)
    assert np.abs(p[blob]).max() < 0.05 * RHO0 * G * 0.06  # falling freely: ≈ 0 pressure
    assert r[blob, 1].mean() < scene.r[blob, 1].mean()  # and falling
