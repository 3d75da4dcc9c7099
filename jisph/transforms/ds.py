"""DS: the Dynamic Stabilizer, a minimal pairwise repulsion after the corrector (docs/method.md §8).

Reference density in Π_ij: the material density of each particle (ρ0 for fluid). With
equal-mass particles this makes the split ½ and conserves linear momentum exactly; the
summation density would not (m_i a_i + m_j a_j ∝ ρ_i − ρ_j).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from jisph.operators import gather


class DSResult(NamedTuple):
    r: Array
    u: Array
    active_fraction: Array
    #: (N, 2) momentum [kg m/s per m] each particle that DS may not move received from the
    #: movable particles it pushed (zero without ``m``): the reaction a rigid body takes
    reaction: Array


def _safe_sqrt(x: Array) -> Array:
    """sqrt with a finite derivative at 0 (the double-where trick): padding slots and
    coincident particles would otherwise give NaN cotangents under jax.grad."""
    ok = x > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, x, 1.0)), 0.0)


def _unit(v: Array) -> tuple[Array, Array]:
    n = _safe_sqrt(jnp.sum(v * v, axis=-1))
    return v / jnp.where(n > 0, n, 1.0)[..., None], n


def dynamic_stabilizer(
    r: Array,
    u: Array,
    *,
    j: Array,
    r_ref: Array,
    movable: Array,
    rho_ref: Array,
    d0: Array,
    dt: Array,
    alpha,
    cutoff: float,
    direction: str = "pre_corrector",
    m: Array | None = None,
    width: float = 0.0,
) -> DSResult:
    """Push every pair closer than d_ij = α(d_i + d_j)/2 apart to exactly d_ij along ê_ij.

    r, u: post-corrector positions [m] and velocities [m/s]; j: (N, K) neighbour index;
    r_ref: pre-corrector positions r* for ê (``pre_corrector``); movable: particles DS may
    move (fluid); rho_ref: material density [kg/m³]; d0: initial spacing [m]; dt: step [s];
    cutoff: kernel support 2h [m], the pair set the active fraction is counted over;
    m: masses [kg/m], needed for the reaction on particles DS may not move.
    width: 0 for the hard switch (a pair acts where δ > 0 and r_ij < d_ij); w > 0 for the
    gradient mode, every pair inside ``cutoff`` shifted by w_ij softplus(δ/w_ij) σ((d_ij −
    r_ij)/w_ij), w_ij = w·d_ij, which tends to the hard switch as w → 0 (docs/method.md §8).
    Applies a_i = −Σ_j Π_ij ê_ij as u += Δt a, r += Δt² a (docs/method.md §8, paper eq. 3–5).
    """
    n = r.shape[0]
    real = j < n
    rji = gather(r, j) - r[:, None, :]
    dist = _safe_sqrt(jnp.sum(rji * rji, axis=-1))
    dij = alpha * 0.5 * (d0[:, None] + gather(d0, j))

    if direction == "pre_corrector":
        e, en = _unit(gather(r_ref, j) - r_ref[:, None, :])
    elif direction == "velocity":
        uij = u[:, None, :] - gather(u, j)
        e, en = _unit(uij)
        # orient along r̃_j − r̃_i so that δ pushes the pair apart
        e = e * jnp.where(jnp.sum(e * rji, axis=-1) < 0, -1.0, 1.0)[..., None]
    else:
        raise ValueError(f"ds_direction = {direction!r} is not one of pre_corrector, velocity")
    e_fallback, _ = _unit(rji)
    scale = jnp.maximum(dij, jnp.finfo(r.dtype).tiny)
    e = jnp.where((en > 1e-6 * scale)[..., None], e, e_fallback)

    r_par = jnp.sum(rji * e, axis=-1)
    r_perp = rji - r_par[..., None] * e
    perp2 = jnp.sum(r_perp * r_perp, axis=-1)
    root = _safe_sqrt(jnp.maximum(dij * dij - perp2, 0.0))
    delta = root - r_par
    counted = real & movable[:, None] & (dist < cutoff)  # the pairs inside the support
    active = real & movable[:, None] & (dist < dij) & (delta > 0)

    rho_i = rho_ref[:, None]
    rho_j = gather(rho_ref, j)
    split = jnp.where(gather(movable, j), rho_j / (rho_i + rho_j), 1.0)
    if width > 0:
        # smooth in α and r: every pair in the support pushes, by ≈ δ well inside d_ij and by
        # an exponentially small amount outside; the sigmoid stands for the hard test
        # r_ij < d_ij (δ alone can be > 0 for a far pair that crossed ê after the corrector)
        wij = width * scale
        soft = wij * jax.nn.softplus(delta / wij) * jax.nn.sigmoid((dij - dist) / wij)
        shift = jnp.where(counted, split * soft, 0.0)
    else:
        shift = jnp.where(active, split * delta, 0.0)
    # one reduction for the push and both counts, so that no (N, K) pair array is stored
    # (stored, they made DS the largest stage of a step, docs/performance.md, *Memory*)
    rows = jnp.sum(jnp.stack([shift * e[..., 0], shift * e[..., 1],
                              active.astype(r.dtype), counted.astype(r.dtype)], axis=-1),
                   axis=1)
    disp = -rows[:, :2]  # Δt² a_i
    n_active = jnp.sum(rows[:, 2].astype(jnp.int32))
    n_pairs = jnp.sum(rows[:, 3].astype(jnp.int32))
    frac = n_active / jnp.maximum(n_pairs, 1)
    if m is None:
        reaction = jnp.zeros_like(r)
    else:
        # i moved by −shift_ij ê_ij alone: j (fixed) takes +m_i shift_ij ê_ij/Δt
        push = jnp.where(gather(movable, j), 0.0, shift)
        give = (m[:, None] * push / dt)[..., None] * e
        reaction = jnp.zeros((n + 1, 2), r.dtype).at[j.ravel()].add(give.reshape(-1, 2))[:n]
    return DSResult(r=r + disp, u=u + disp / dt, active_fraction=frac, reaction=reaction)
