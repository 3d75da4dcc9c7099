"""GC: the renormalised (Oger) pressure gradient, SPEC §7 (paper eq. 1–2)."""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from jisph.operators import Pairs, corrected_grad_w, det2, gather, inv2


def gc_renormalisation(
    m: Array, det_min: float, safeguard: str = "identity"
) -> tuple[Array, Array]:
    """L_i for GC with the near-singular safeguard (SPEC §5.4, §7). Returns (L, det M).

    ``identity``: L = M⁻¹ where det M ≥ det_min, else I.
    ``blend``: L = M⁻¹ for det M ≥ 2·det_min, I below det_min, and a linear blend between, so
    L does not jump when a particle crosses the threshold.
    """
    det = det2(m)
    eye = jnp.broadcast_to(jnp.eye(2, dtype=m.dtype), m.shape)
    ok = det >= det_min
    inv = inv2(m, jnp.where(ok, det, 1.0))
    if safeguard == "identity":
        return jnp.where(ok[:, None, None], inv, eye), det
    if safeguard == "blend":
        s = jnp.clip((det - det_min) / det_min, 0.0, 1.0)[:, None, None]
        return jnp.where(ok[:, None, None], s * inv + (1 - s) * eye, eye), det
    raise ValueError(f"gc_safeguard = {safeguard!r} is not one of identity, blend")


def gc_gradient(pr: Pairs, p: Array, rho: Array, m: Array, lmat: Array) -> Array:
    """⟨∇p/ρ⟩_i = Σ_j m_j (p_j/ρ_j² − p_i/ρ_i²) L_i∇_iW_ij [m/s²] (SPEC §7, paper eq. 1)."""
    q = p / rho**2
    coef = gather(m, pr.j) * (gather(q, pr.j) - q[:, None])
    return jnp.sum(coef[..., None] * corrected_grad_w(pr, lmat), axis=1)
