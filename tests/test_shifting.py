"""Fickian particle shifting (jisph.transforms.shifting; Model.shifting, off by default)."""

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import cloud

from jisph import get_model
from jisph.transforms.shifting import particle_shift


def _shift(r, pr, m, h, surface, movable, coefficient=2.0, max_shift=1e-3, speed=0.5):
    u = jnp.zeros_like(r).at[:, 0].set(speed)
    return particle_shift(r, u, pr=pr, volume=m / 1000.0, surface=surface, movable=movable,
                          h=h, dt=1e-3, coefficient=coefficient, max_shift=max_shift)


def test_regular_interior_does_not_move_and_jittered_one_spreads():
    r, pr, m, interior, h = cloud(n=16)
    n = r.shape[0]
    none = jnp.zeros(n, bool)
    out = _shift(r, pr, m, h, none, jnp.ones(n, bool))
    assert np.abs(np.asarray(out - r))[interior].max() < 1e-12  # ∇C = 0 on the lattice
    rj, prj, mj, inner, hj = cloud(n=16, jitter=0.2, seed=3)
    out = np.asarray(_shift(rj, prj, mj, hj, none, jnp.ones(n, bool)))
    # the shift runs down the concentration gradient: the closest pairs open up
    d_before = np.linalg.norm(np.asarray(rj)[:, None] - np.asarray(rj)[None], axis=-1)
    d_after = np.linalg.norm(out[:, None] - out[None], axis=-1)
    np.fill_diagonal(d_before, np.inf)
    np.fill_diagonal(d_after, np.inf)
    assert d_after[inner].min() > d_before[inner].min()


def test_surface_and_fixed_particles_stay_and_shift_is_capped():
    r, pr, m, interior, h = cloud(n=12)
    rn = np.asarray(r)
    n = r.shape[0]
    top = jnp.asarray(rn[:, 1] > rn[:, 1].max() - 1e-9)
    movable = jnp.asarray(rn[:, 0] < rn[:, 0].max() - 1e-9)  # the right column is fixed
    out = np.asarray(_shift(r, pr, m, h, top, movable, coefficient=50.0, max_shift=2e-4))
    d = out - rn
    top_np = np.asarray(top)
    assert np.abs(d[top_np]).max() == 0.0
    assert np.abs(d[~np.asarray(movable)]).max() == 0.0
    assert np.linalg.norm(d, axis=1).max() <= 2e-4 * (1 + 1e-9)
    assert np.linalg.norm(d[~top_np & np.asarray(movable)], axis=1).max() > 1e-5  # edges do move
    assert n == len(out)


def test_model_option_validated():
    assert get_model("MODEL1").shifting == 0.0
    with pytest.raises(ValueError, match="shifting"):
        get_model("MODEL1", shifting=-1.0)
