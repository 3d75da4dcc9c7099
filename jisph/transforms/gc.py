"""GC: the renormalised (Oger) pressure gradient (paper eq. 1–2), docs/method.md §7.

Which density goes into eq. 1 decides whether the operator is exact. The default,
``"rho0"``, is the constant-density difference form of the MPS gradient correction the paper
follows:

    ⟨∇p/ρ⟩_i = (1/ρ0) Σ_j V_j (p_j − p_i) L_i∇_iW_ij,   V_j = m_j/ρ0 (also inside L_i).

It is exact for every linear pressure field wherever L_i = M_i⁻¹, whatever the particle
layout, so an exact hydrostatic field balances gravity to round-off on a jittered layout.
With the summation density in eq. 1 (``"summation"``) the sum approximates
∇p/ρ − 2p∇ρ/ρ² instead: a force along ∇ρ proportional to p. Under positive pressure (a tank)
it pulls particles towards denser places, a compressive instability; under negative pressure
(the rotating patch) the same term pushes the band under the free surface outwards and keeps it
dense, which hides a weakness of the density-only surface test there. Oger's own form
(``"oger"``, (1/ρ_i) Σ V_j (p_j − p_i) L_i∇W with V_j = m_j/ρ_j) is exact for linear p only
where ρ_i = ρ0, and off by ρ0/ρ_i − 1 elsewhere. Both are kept for comparison.

``"tension"`` keeps the ∇ρ term only where its sign stabilises: each particle k enters eq. 1
with ρ̂_k = ρ_k where p_k < 0 and ρ0 elsewhere (also inside L_i). Under tension the term pushes
particles towards thinner places, against the clumping of the tensile instability; under
compression it would pull them together, so there the form is the exact ρ0 one (a field with
p ≥ 0 everywhere gets exactly the ``"rho0"`` gradient).
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import Array

from jisph.operators import Pairs, corrected_grad_w, gather, renormalisation


def gc_renormalisation(
    m: Array, det_min: float, safeguard: str = "identity", blend: float = 1.0
) -> tuple[Array, Array]:
    """L_i for GC: :func:`jisph.operators.renormalisation` with the model's safeguard
    (docs/method.md §7). Returns (L, det M)."""
    return renormalisation(m, det_min, safeguard, blend)


def gc_pair_coefficients(
    pr: Pairs, p: Array, *, volume: Array, rho_i: Array | float
) -> Array:
    """c_ij = V_j (p_j − p_i)/ρ_i, so that ⟨∇p/ρ⟩_i = Σ_j c_ij L_i∇_iW_ij (N, K)."""
    rho_i = jnp.broadcast_to(jnp.asarray(rho_i, p.dtype), p.shape)
    return gather(volume, pr.j) * (gather(p, pr.j) - p[:, None]) / rho_i[:, None]


def gc_gradient(
    pr: Pairs, p: Array, lmat: Array, *, volume: Array, rho_i: Array | float
) -> Array:
    """GC pressure gradient ⟨∇p/ρ⟩_i = (1/ρ_i) Σ_j V_j (p_j − p_i) L_i∇_iW_ij [m/s²]
    (docs/method.md §7, paper eq. 1). volume: V_j [m²], the same as inside L_i; rho_i: the
    density dividing the sum (ρ0 for the default form) [kg/m³]."""
    coef = gc_pair_coefficients(pr, p, volume=volume, rho_i=rho_i)
    return jnp.sum(coef[..., None] * corrected_grad_w(pr, lmat), axis=1)


def gc_summation_coefficients(pr: Pairs, p: Array, rho: Array, m: Array) -> Array:
    """c_ij = m_j (p_j/ρ_j² − p_i/ρ_i²): eq. 1 read with the density ``rho`` (the summation
    density for ``gc_density="summation"``, ρ̂ for ``"tension"``; not exact for linear p where
    it varies, see module doc)."""
    q = p / rho**2
    return gather(m, pr.j) * (gather(q, pr.j) - q[:, None])


def gc_gradient_summation(pr: Pairs, p: Array, rho: Array, m: Array, lmat: Array) -> Array:
    """Σ_j m_j (p_j/ρ_j² − p_i/ρ_i²) L_i∇_iW_ij [m/s²], see :func:`gc_summation_coefficients`."""
    coef = gc_summation_coefficients(pr, p, rho, m)
    return jnp.sum(coef[..., None] * corrected_grad_w(pr, lmat), axis=1)


def tension_density(p: Array, rho: Array, rho0: float) -> Array:
    """ρ̂ = ρ where p < 0, ρ0 elsewhere: the density of ``gc_density="tension"`` (module doc)."""
    return jnp.where(p < 0, rho, jnp.asarray(rho0, rho.dtype))
