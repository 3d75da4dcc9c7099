"""Gradients through the solver (docs/method.md §10): AD against central differences.

Scene: the oscillating-gravity tank, CASE4 (irregular layout, ε = 0.1), shrunk to 0.2 m × 0.05 m
at dx = 1 cm (224 particles), MODEL3 (DS on), fixed dt = 0.5 ms, 50 steps, float64, PCG tolerance
1e-12 (so that solver noise in the finite differences stays far below the 1e-3 tolerance).
The tank's bottom-left wall particle sits at exactly (0, 0): test_grad_finite_at_origin and
test_interpolated_probe_grad_finite guard the safe square roots that keep its cotangents finite.

Choosing the finite-difference step. The loss is piecewise smooth in α_ds: a kink wherever a
pair switches in or out of DS at some step. Over 50 steps the kinks are ~1e-5 apart in α
(a central difference with ε = 1e-5 already straddles one and is off by a few %), so
ε ∈ {1e-6, 1e-7}: the truncation error is then negligible and the round-off δL/ε ≈
1e-12·L/ε stays ≲ 1e-5 relative. A point counts as smooth when the two central differences
agree to 1e-4; the test walks a few α values (in steps of 3e-4) until it finds one, and
compares AD with the ε = 1e-7 difference there.
"""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jisph.driver import Simulation
from jisph.grad import central_difference, make_probe_loss, rollout
from jisph.model import MODEL3
from jisph.scenes import oscillating_gravity as og
from jisph.scenes.edit import translate_scene

N_STEPS = 50


def small_tank(model=MODEL3, *, cg_tol=1e-12, **kw):
    kw.setdefault("layout", "jittered")  # the raw jitter: DS acts from the first steps
    sc = og.build(h_over_dx=model.h_over_dx, case="CASE4", dx=0.01, width=0.2, depth=0.05,
                  dt=5e-4, **kw)
    return dataclasses.replace(sc, physics=dataclasses.replace(sc.physics, cg_tol=cg_tol))


@pytest.fixture(scope="module")
def loss_and_grad():
    sim = Simulation(small_tank(), MODEL3)
    loss = make_probe_loss(sim, sim.scene.theory["wall"], n_steps=N_STEPS, probe="wall",
                           checkpoint_every=1)
    vg = jax.jit(jax.value_and_grad(loss.fn, has_aux=True))

    def value(p):  # reuse the one compiled function for the finite differences too
        return vg(p)[0][0]

    return vg, value


def _params(**kw):
    p = MODEL3.with_values(**kw)
    return jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64), p)


@pytest.mark.parametrize("field", ["alpha_ds", "kappa"])
def test_ad_matches_central_difference(loss_and_grad, field):
    vg, value = loss_and_grad
    for shift in (0.0, 3e-4, 6e-4, 9e-4, 1.2e-3, 1.5e-3, 2e-3):
        p = _params(alpha_ds=0.85 + shift)
        fd6 = central_difference(value, p, field, 1e-6)
        fd7 = central_difference(value, p, field, 1e-7)
        if abs(fd6 - fd7) <= 1e-4 * abs(fd7):
            break
    else:
        pytest.fail(f"no smooth point found for {field}: FD(1e-6) {fd6}, FD(1e-7) {fd7}")
    (loss, aux), g = vg(p)
    assert not bool(aux.overflow)
    assert bool(aux.cg_converged)
    assert float(np.max(aux.ds_active_fraction)) > 0, "DS never acted: nothing was tested"
    ad = float(getattr(g, field))
    assert np.isfinite(ad) and ad != 0.0
    assert abs(ad - fd7) <= 1e-3 * abs(fd7), (field, ad, fd7, fd6)
    # beta enters only through comparisons: exactly zero derivative
    assert float(g.beta) == 0.0


def _toy_step(state, nbrs, params):
    """A cheap nonlinear stand-in with the step's signature, for the rollout modes."""
    x, t = state
    x = x + 0.1 * jnp.sin(params.alpha_ds * x) + params.kappa * 0.01 * x**2
    info = {"t": t + 1.0}
    return (x, t + 1.0), nbrs, info, x[:2]


def test_translate_scene():
    sc = small_tank()
    moved = translate_scene(sc, (0.25, -0.5))
    np.testing.assert_allclose(moved.r - sc.r, np.broadcast_to([0.25, -0.5], sc.r.shape))
    np.testing.assert_allclose(np.subtract(moved.lower, sc.lower), [0.25, -0.5])
    np.testing.assert_allclose(np.subtract(moved.upper, sc.upper), [0.25, -0.5])
    pts = {p.name: p for p in moved.probes}
    for p in sc.probes:
        if p.point is None:
            assert pts[p.name].index == p.index
        else:
            np.testing.assert_allclose(np.subtract(pts[p.name].point, p.point), [0.25, -0.5])


@pytest.mark.parametrize("n_steps", [7])
def test_checkpoint_modes_agree(n_steps):
    """No remat, per-step remat and blocks of k (with a remainder) give the same values and
    gradients."""
    x0 = (jnp.linspace(0.1, 1.0, 5), jnp.asarray(0.0))
    p = _params()

    def loss(p, k):
        (x, _), _, infos, pv = rollout(_toy_step, x0, None, p, n_steps, checkpoint_every=k)
        assert pv.shape == (n_steps, 2) and infos["t"].shape == (n_steps,)
        return jnp.sum(pv**2) + jnp.sum(x)

    ref_v, ref_g = jax.value_and_grad(loss)(p, 0)
    for k in (1, 3, 5):
        v, g = jax.value_and_grad(loss)(p, k)
        np.testing.assert_allclose(v, ref_v, rtol=1e-13)
        np.testing.assert_allclose(g.alpha_ds, ref_g.alpha_ds, rtol=1e-12)
        np.testing.assert_allclose(g.kappa, ref_g.kappa, rtol=1e-12)


def test_grad_finite_at_origin():
    """The tank has its bottom-left wall particle at (0, 0): DS's padding slots gather zero
    vectors there, |0 − r_i| = 0, and a plain sqrt gave NaN cotangents (fixed in 9db8dc5)."""
    from jisph.state import Kind
    from jisph.transforms import dynamic_stabilizer

    sc = small_tank()
    assert np.any(np.all(sc.r == 0.0, axis=1))
    sim = Simulation(sc, MODEL3)
    r = sim.particles.r
    n = r.shape[0]

    def f(rr):
        res = dynamic_stabilizer(
            rr, jnp.zeros_like(rr), j=sim.nbrs.idx, r_ref=rr,
            movable=jnp.asarray(sc.kind == Kind.FLUID), rho_ref=jnp.full(n, 1000.0),
            d0=jnp.full(n, 0.01), dt=5e-4, alpha=0.85, cutoff=0.026,
        )
        return jnp.sum(res.r)

    assert bool(jnp.all(jnp.isfinite(jax.grad(f)(r))))


def test_interpolated_probe_grad_finite():
    """A particle exactly at a probe point (the bottom-centre wall particle sits on the
    'interp' point of the tank scenes) must not give NaN cotangents (fixed in 9db8dc5)."""
    from jisph import operators as ops

    pts = jnp.asarray([[0.1, 0.0]])
    r = jnp.asarray([[0.1, 0.0], [0.11, 0.0]])

    def f(r):
        return ops.interpolate(pts, r, jnp.asarray([1.0, 2.0]), jnp.full(2, 1e-4), 0.013,
                               jnp.ones(2, bool))[0]

    assert bool(jnp.all(jnp.isfinite(jax.grad(f)(r))))


def test_ad_matches_a_wider_central_difference_through_the_smooth_ds():
    """With DS's gradient mode (ds_width = 0.01: the irregular tanks' RMSE within 1.5 % of the
    hard DS's with MODEL4, 12 % lower with MODEL3, docs/method.md §8) the loss is smooth at
    α_ds = 0.85 itself on the scale
    1e-5, where the hard DS's central difference straddles a kink (module docstring): AD agrees
    with the ε = 1e-5 difference, which agrees with the ε = 1e-6 one, over the same 50 steps.
    Measured: AD 7 815.42, FD 7 814.83 (ε = 1e-5) and 7 815.42 (1e-6); the hard DS at the same
    point gives AD 6 765.0 against FD 8 700.1 and 8 640.5."""
    model = dataclasses.replace(MODEL3, ds_width=0.01)
    sim = Simulation(small_tank(model), model)
    loss = make_probe_loss(sim, sim.scene.theory["wall"], n_steps=N_STEPS, probe="wall",
                           checkpoint_every=5)
    vg = jax.jit(jax.value_and_grad(loss.fn, has_aux=True))
    p = jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64),
                               model.with_values(alpha_ds=0.85))
    (_, aux), g = vg(p)
    assert bool(aux.cg_converged) and float(np.max(aux.ds_active_fraction)) > 0
    fd5 = central_difference(lambda q: vg(q)[0][0], p, "alpha_ds", 1e-5)
    fd6 = central_difference(lambda q: vg(q)[0][0], p, "alpha_ds", 1e-6)
    ad = float(g.alpha_ds)
    assert abs(fd5 - fd6) <= 1e-4 * abs(fd6), (fd5, fd6)  # no kink between the two
    assert abs(ad - fd5) <= 1e-4 * abs(fd5), (ad, fd5, fd6)
