"""GC (docs/method.md §7) and DS (docs/method.md §8) as pure transforms."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import cloud

import jisph
from jisph import operators as ops
from jisph.scenes import hydrostatic
from jisph.state import Kind
from jisph.transforms import dynamic_stabilizer, gc_gradient, gc_renormalisation

RHO0 = 1000.0


@pytest.mark.parametrize("jitter", [0.0, 0.15])
def test_gc_exact_for_linear_pressure_in_bulk(jitter):
    r, pr, m, inner, h = cloud(n=30, jitter=jitter)
    vol = m / RHO0
    lmat, _ = gc_renormalisation(ops.correction_matrix(pr, vol), det_min=0.3)
    p = 4000.0 + 250.0 * r[:, 0] - 9810.0 * r[:, 1]
    g = np.asarray(gc_gradient(pr, p, lmat, volume=vol, rho_i=RHO0))[inner] * RHO0
    assert np.max(np.abs(g - np.array([250.0, -9810.0]))) < 1e-9 * 9810


def test_gc_safeguard_engages_at_surface_only():
    r, pr, m, inner, h = cloud(n=30, jitter=0.1)
    rho = ops.summation_density(pr, m, h)
    mmat = ops.correction_matrix(pr, m / rho)
    for mode in ("identity", "blend"):
        lmat, det = gc_renormalisation(mmat, det_min=0.3, safeguard=mode)
        det = np.asarray(det)
        span = float(r.max())
        depth = np.min(np.stack([r[:, 0], r[:, 1], span - r[:, 0], span - r[:, 1]]), axis=0)
        deep = np.asarray(depth) > 2 * h
        engaged = det < 0.3
        assert engaged.any() and not engaged[deep].any()
        assert np.all(np.asarray(depth)[engaged] < 1.5 * h)  # the outer layers only
        eye = np.eye(2)
        assert np.allclose(np.asarray(lmat)[engaged], eye)
        if mode == "identity":
            assert np.allclose(np.asarray(lmat)[deep], np.linalg.inv(np.asarray(mmat)[deep]))


def _pair_setup(r, d0=0.01):
    n = len(r)
    j = np.array([[k for k in range(n) if k != i] for i in range(n)])
    return jnp.asarray(j), jnp.full(n, d0)


def test_ds_two_approaching_particles_end_d_apart():
    alpha, d0, dt = 0.85, 0.01, 1e-3
    r_star = jnp.asarray([[0.0, 0.0], [0.009, 0.001]])
    r_new = jnp.asarray([[0.001, 0.0005], [0.0075, 0.0008]])  # closer than α d0 = 0.0085
    u = jnp.asarray([[1.0, 0.5], [-1.5, -0.2]])
    j, d = _pair_setup(r_new, d0)
    out = dynamic_stabilizer(
        r_new,
        u,
        j=j,
        r_ref=r_star,
        movable=jnp.ones(2, bool),
        rho_ref=jnp.full(2, RHO0),
        d0=d,
        dt=dt,
        alpha=alpha,
        cutoff=0.026,
    )
    dist = float(jnp.linalg.norm(out.r[1] - out.r[0]))
    assert dist == pytest.approx(alpha * d0, rel=1e-12)
    # the correction is along the pre-corrector line of centres, split equally
    e = np.asarray(r_star[1] - r_star[0]) / np.linalg.norm(np.asarray(r_star[1] - r_star[0]))
    shift0 = np.asarray(out.r[0] - r_new[0])
    assert np.allclose(shift0 / np.linalg.norm(shift0), -e)
    assert np.allclose(np.asarray(out.r[0] + out.r[1]), np.asarray(r_new[0] + r_new[1]))
    assert np.allclose(np.asarray(out.u - u), np.asarray(out.r - r_new) / dt)
    assert float(out.active_fraction) == 1.0


@pytest.mark.parametrize("direction", ["pre_corrector", "velocity"])
def test_ds_conserves_momentum_of_random_cloud(direction):
    rng = np.random.default_rng(7)
    n = 60
    r = rng.uniform(0, 0.06, (n, 2))
    r_star = r + rng.normal(0, 1e-4, (n, 2))
    u = rng.normal(0, 0.1, (n, 2))
    j, d = _pair_setup(r, 0.01)
    out = dynamic_stabilizer(
        jnp.asarray(r),
        jnp.asarray(u),
        j=j,
        r_ref=jnp.asarray(r_star),
        movable=jnp.ones(n, bool),
        rho_ref=jnp.full(n, RHO0),
        d0=d,
        dt=1e-3,
        alpha=0.85,
        cutoff=0.026,
        direction=direction,
    )
    assert float(out.active_fraction) > 0
    p0 = u.sum(axis=0)
    p1 = np.asarray(out.u).sum(axis=0)
    assert np.allclose(p1, p0, rtol=0, atol=1e-12 * np.abs(np.asarray(out.u)).sum())
    assert np.allclose(np.asarray(out.r).sum(0), r.sum(0), rtol=0, atol=1e-14 * n)


def test_ds_idle_when_all_pairs_far_enough():
    r, pr, m, inner, h = cloud(n=12, dx=0.01)
    u = jnp.ones_like(r)
    out = dynamic_stabilizer(
        r,
        u,
        j=pr.j,
        r_ref=r,
        movable=jnp.ones(len(r), bool),
        rho_ref=jnp.full(len(r), RHO0),
        d0=jnp.full(len(r), 0.01),
        dt=1e-3,
        alpha=0.85,
        cutoff=2 * h,
    )
    assert np.array_equal(np.asarray(out.r), np.asarray(r))
    assert np.array_equal(np.asarray(out.u), np.asarray(u))
    assert float(out.active_fraction) == 0.0


def test_ds_never_moves_walls_and_dummies():
    rng = np.random.default_rng(3)
    n = 40
    r = rng.uniform(0, 0.04, (n, 2))
    movable = np.arange(n) % 3 == 0  # fluid; the rest walls/dummies
    j, d = _pair_setup(r, 0.01)
    out = dynamic_stabilizer(
        jnp.asarray(r),
        jnp.zeros((n, 2)),
        j=j,
        r_ref=jnp.asarray(r),
        movable=jnp.asarray(movable),
        rho_ref=jnp.full(n, RHO0),
        d0=d,
        dt=1e-3,
        alpha=0.85,
        cutoff=0.026,
    )
    moved = np.any(np.asarray(out.r) != r, axis=1)
    assert moved.any() and not moved[~movable].any()


def test_ds_active_fraction_recorded_per_step():
    model = jisph.MODEL3
    scene = hydrostatic.build(h_over_dx=model.h_over_dx, dx=0.02, width=0.2, jitter=0.3, seed=1)
    res = jisph.Simulation(scene, model).run(0.01, progress=False, chunk_steps=5)
    frac = res.info["ds_active_fraction"]
    assert len(frac) == res.steps and frac[0] > 0 and np.all((frac >= 0) & (frac <= 1))
    r = np.asarray(res.state.particles.r)
    bnd = scene.kind != Kind.FLUID
    assert np.array_equal(r[bnd], scene.r[bnd])


def _cloud_ds(width, alpha=0.85, seed=7, n=60):
    rng = np.random.default_rng(seed)
    r = rng.uniform(0, 0.06, (n, 2))
    r_star = r + rng.normal(0, 1e-4, (n, 2))
    u = rng.normal(0, 0.1, (n, 2))
    j, d = _pair_setup(r, 0.01)
    return r, u, dynamic_stabilizer(
        jnp.asarray(r), jnp.asarray(u), j=j, r_ref=jnp.asarray(r_star),
        movable=jnp.ones(n, bool), rho_ref=jnp.full(n, RHO0), d0=d, dt=1e-3, alpha=alpha,
        cutoff=0.026, width=width,
    )


def test_smooth_ds_tends_to_the_hard_switch():
    """The gradient mode's displacement error against the hard DS falls with the width w
    (measured on this cloud: 2.4e-4, 6.7e-6, 2.7e-7 m at w = 1e-1, 1e-2, 1e-3; the hard DS
    moves a particle by up to 4.7e-3 m)."""
    r, u, hard = _cloud_ds(0.0)
    errs = []
    for w in (1e-1, 1e-2, 1e-3):
        _, _, soft = _cloud_ds(w)
        errs.append(float(jnp.max(jnp.abs(soft.r - hard.r))))
        # still a pairwise, momentum-conserving push
        assert np.allclose(np.asarray(soft.u).sum(0), u.sum(0), rtol=0,
                           atol=1e-12 * np.abs(np.asarray(soft.u)).sum())
    assert float(jnp.max(jnp.abs(hard.r - r))) > 1e-4  # DS does act on this cloud
    assert errs[0] > 5 * errs[1] > 25 * errs[2], errs
    assert errs[2] < 1e-5


def test_smooth_ds_is_differentiable_in_alpha():
    """The hard switch's derivative in α jumps where a pair enters; the smooth one's is the
    central difference (ε = 1e-4, wider than the kink spacing of the hard one)."""

    def total(alpha, width):
        return jnp.sum(_cloud_ds(width, alpha=alpha)[2].r[:, 0] ** 2)

    for alpha in (0.8, 0.85, 0.9):
        g = float(jax.grad(total)(alpha, 0.05))
        eps = 1e-4
        fd = float((total(alpha + eps, 0.05) - total(alpha - eps, 0.05)) / (2 * eps))
        assert g == pytest.approx(fd, rel=1e-5, abs=1e-12)
    with pytest.raises(ValueError, match="ds_width"):
        jisph.Model(ds=True, ds_width=0.5)
