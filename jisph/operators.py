"""SPH pair sums on a Dense neighbour index (docs/method.md §4–5).

Every operator takes a :class:`Pairs` record, computed once per particle configuration, so
the kernel and its derivatives are evaluated once and reused by all sums at that
configuration. Sign convention: r_ij = r_i − r_j and ∇_iW_ij = F_ij r_ij with F = W'/r ≤ 0.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from jisph import kernel


class Pairs(NamedTuple):
    """Pair geometry for a Dense list: K neighbour slots per particle, padding index N."""

    j: Array  # (N, K) neighbour index (N marks an empty slot)
    valid: Array  # (N, K) real neighbour inside the support 2h
    rij: Array  # (N, K, 2) r_i − r_j [m]
    r: Array  # (N, K) |r_ij| [m]
    w: Array  # (N, K) W_ij [1/m²], 0 where not valid
    f: Array  # (N, K) F_ij = W'/r [1/m⁴], 0 where not valid
    d2w: Array  # (N, K) W''_ij [1/m⁴], 0 where not valid


def gather(x: Array, j: Array) -> Array:
    """x_j for every slot, with zeros for the padding index."""
    pad = jnp.zeros((1,) + x.shape[1:], dtype=x.dtype)
    return jnp.concatenate([x, pad], axis=0)[j]


def make_pairs(r: Array, idx: Array, h: float) -> Pairs:
    """Pair geometry and kernel values at positions r for the neighbour index idx."""
    n = r.shape[0]
    rij = r[:, None, :] - gather(r, idx)
    dist = jnp.sqrt(jnp.sum(rij * rij, axis=-1) + jnp.finfo(r.dtype).tiny)
    valid = (idx < n) & (dist < kernel.SUPPORT * h)
    zero = jnp.zeros_like(dist)
    return Pairs(
        j=idx,
        valid=valid,
        rij=rij,
        r=dist,
        w=jnp.where(valid, kernel.w(dist, h), zero),
        f=jnp.where(valid, kernel.f(dist, h), zero),
        d2w=jnp.where(valid, kernel.d2w(dist, h), zero),
    )


def support_slots(k: int, cutoff: float, reach: float) -> int:
    """Slots for the pairs inside the support, from the list's K slots over cutoff + skin:
    the area ratio (cutoff/reach)² of K, as the list itself was sized by jax-md."""
    return max(1, min(k, int(math.ceil(k * (cutoff / reach) ** 2))))


def compact_neighbours(r: Array, idx: Array, cutoff: float, k_s: int) -> tuple[Array, Array]:
    """The neighbours of each row that lie inside ``cutoff``, packed into k_s slots.

    A skinned list carries every pair within cutoff + skin, about 2.5× the pairs inside the
    support at skin 0.5h; every pair sum (the PPE matvec above all) costs in proportion to the
    slots. Returns the (N, k_s) index (padding N) and whether some row had more than k_s.
    """
    n = r.shape[0]
    rij = r[:, None, :] - gather(r, idx)
    inside = (idx < n) & (jnp.sum(rij * rij, axis=-1) < cutoff * cutoff)
    pos = jnp.where(inside, jnp.cumsum(inside, axis=1) - 1, k_s)
    rows = jnp.arange(n)[:, None]
    packed = jnp.full((n, k_s), n, idx.dtype).at[rows, pos].set(idx, mode="drop")
    return packed, jnp.any(jnp.sum(inside, axis=1) > k_s)


def grad_w(pr: Pairs) -> Array:
    """∇_iW_ij = F_ij r_ij, (N, K, 2)."""
    return pr.f[..., None] * pr.rij


def summation_density(pr: Pairs, m: Array, h: float) -> Array:
    """ρ_i = Σ_j m_j W_ij including the self term [kg/m³] (docs/method.md §4 step 0)."""
    return m * kernel.w0(h) + jnp.sum(gather(m, pr.j) * pr.w, axis=1)


def position_divergence(pr: Pairs, m: Array, rho0: float,
                        pair_weight: Array | None = None) -> Array:
    """∇·r_i = −Σ_j (m_j/ρ0) F_ij r_ij², 2 in a full 2-D support (the free-surface test,
    docs/method.md §6.1); pair_weight: an optional (N, K) factor on each pair term."""
    term = gather(m / rho0, pr.j) * pr.f * pr.r**2
    if pair_weight is not None:
        term = term * pair_weight
    return -jnp.sum(term, axis=1)


def density_rate(pr: Pairs, u: Array, m: Array, pair_weight: Array | None = None) -> Array:
    """Dρ_i/Dt = Σ_j m_j u_ij·∇_iW_ij [kg/(m³ s)] (docs/method.md §5.1); equals −ρ∇·u.

    pair_weight: optional (N, K) factor on each pair term (used to move boundary-pair terms
    from fluid rows to wall rows, see step.py).
    """
    uij = u[:, None, :] - gather(u, pr.j)
    term = gather(m, pr.j) * pr.f * jnp.sum(uij * pr.rij, axis=-1)
    if pair_weight is not None:
        term = term * pair_weight
    return jnp.sum(term, axis=1)


def normal_density_rate(pr: Pairs, u: Array, m: Array, n: Array) -> Array:
    """:func:`density_rate` with each relative velocity u_ij replaced by its component
    (u_ij·n_i) n_i along a unit direction n_i (N, 2) per row [kg/(m³ s)] (docs/method.md §6.2)."""
    un = jnp.sum((u[:, None, :] - gather(u, pr.j)) * n[:, None, :], axis=-1)
    term = gather(m, pr.j) * pr.f * un * jnp.sum(n[:, None, :] * pr.rij, axis=-1)
    return jnp.sum(term, axis=1)


def hs_source(drho_dt: Array, rho0: float, dt: Array) -> Array:
    """Higher-order source S^HS = −(Dρ/Dt)*/(ρ0 Δt) [1/s²] (docs/method.md §5.1)."""
    return -drho_dt / (rho0 * dt)


def ecs_source(e: Array, d: Array, dt: Array) -> Array:
    """Error-compensating source S^ECS = −(|e|D + |D|e)/Δt [1/s²] (docs/method.md §5.2).

    e = (ρ^n − ρ0)/ρ0 and D = (Dρ/Dt)^n/ρ0 [1/s], both at level n.
    """
    return -(jnp.abs(e) * d + jnp.abs(d) * e) / dt


def density_relaxation_source(e: Array, gamma: float, dt: Array) -> Array:
    """S = −γ e/Δt² [1/s²]: the HS source of a compression rate γ ρ0 e/Δt, so a density
    error e = (ρ^n − ρ0)/ρ0 relaxes at a rate γ/Δt even in a static state, where ECS
    (∝ D) vanishes. Not part of the paper's method (Model.density_relaxation, README)."""
    return -gamma * e / (dt * dt)


def correction_matrix(pr: Pairs, volume: Array) -> Array:
    """M_i = Σ_j V_j ∇_iW_ij ⊗ (r_j − r_i), (N, 2, 2); ≈ +I in the bulk (docs/method.md §5.4)."""
    vj = gather(volume, pr.j) * pr.f  # V_j F_ij; the valid mask is inside f
    return -jnp.einsum("nk,nka,nkb->nab", vj, pr.rij, pr.rij)


def det2(m: Array) -> Array:
    return m[..., 0, 0] * m[..., 1, 1] - m[..., 0, 1] * m[..., 1, 0]


def inv2(m: Array, det: Array) -> Array:
    """Inverse of a batch of 2×2 matrices with known determinants."""
    a, b = m[..., 0, 0], m[..., 0, 1]
    c, d = m[..., 1, 0], m[..., 1, 1]
    inv = jnp.stack([jnp.stack([d, -b], -1), jnp.stack([-c, a], -1)], -2)
    return inv / det[..., None, None]


def renormalisation(
    m: Array, det_min: float, safeguard: str = "identity", blend: float = 1.0
) -> tuple[Array, Array]:
    """L_i from M_i with the near-singular safeguard (docs/method.md §5.4). Returns (L, det M).

    ``identity``: L = M⁻¹ where det M ≥ det_min, else I.
    ``blend``: L = M⁻¹ for det M ≥ (1 + blend)·det_min, I below det_min, and a linear blend
    between, so L does not jump when a particle crosses the threshold.
    """
    det = det2(m)
    eye = jnp.broadcast_to(jnp.eye(2, dtype=m.dtype), m.shape)
    ok = det >= det_min
    inv = inv2(m, jnp.where(ok, det, 1.0))
    if safeguard == "identity":
        return jnp.where(ok[:, None, None], inv, eye), det
    if safeguard == "blend":
        s = jnp.clip((det - det_min) / (blend * det_min), 0.0, 1.0)[:, None, None]
        return jnp.where(ok[:, None, None], s * inv + (1 - s) * eye, eye), det
    raise ValueError(f"gc_safeguard = {safeguard!r} is not one of identity, blend")


def corrected_grad_w(pr: Pairs, lmat: Array) -> Array:
    """∇̃_iW_ij = L_i ∇_iW_ij, (N, K, 2)."""
    return jnp.einsum("nab,nkb->nka", lmat, grad_w(pr))


def cisph_pair_coefficients(pr: Pairs, p: Array, rho: Array, m: Array) -> Array:
    """c_ij = m_j (p_i/ρ_i² + p_j/ρ_j²), so that ⟨∇p/ρ⟩_i = Σ_j c_ij L_i∇_iW_ij (N, K)."""
    q = p / rho**2
    return gather(m, pr.j) * (q[:, None] + gather(q, pr.j))


def cisph_gradient(pr: Pairs, p: Array, rho: Array, m: Array, lmat: Array) -> Array:
    """⟨∇p/ρ⟩_i = Σ_j m_j (p_i/ρ_i² + p_j/ρ_j²) L_i∇_iW_ij [m/s²] (docs/method.md §5.4)."""
    coef = cisph_pair_coefficients(pr, p, rho, m)
    return jnp.sum(coef[..., None] * corrected_grad_w(pr, lmat), axis=1)


def difference_gradient(pr: Pairs, phi: Array, volume: Array, lmat: Array) -> Array:
    """Σ_j V_j (φ_j − φ_i) L_i∇_iW_ij: exact for linear φ wherever L_i = M_i⁻¹."""
    dphi = gather(phi, pr.j) - phi[:, None]
    coef = gather(volume, pr.j) * dphi
    return jnp.sum(coef[..., None] * corrected_grad_w(pr, lmat), axis=1)


def laplacian_weights(
    pr: Pairs, variant: str, *, m: Array, rho: Array, rho0: float, kappa, h: float
) -> Array:
    """Pair weights a_ij with ⟨∇·(∇φ/ρ)⟩_i = Σ_j a_ij (φ_j − φ_i) (docs/method.md §5.3).

    ``hl``: (κ/ρ0) V_j (W'' − W'/r); ``hl_kernel``: (1/ρ0) V_j (W'' + W'/r);
    ``shao_lo``: −8 m_j/(ρ_i+ρ_j)² F r²/(r² + η²), η² = 0.01h². V_j = m_j/ρ0, so all are
    symmetric for equal masses.
    """
    mj = gather(m, pr.j)
    if variant == "hl":
        return kappa * (mj / rho0) * (pr.d2w - pr.f) / rho0
    if variant == "hl_kernel":
        return (mj / rho0) * (pr.d2w + pr.f) / rho0
    if variant == "shao_lo":
        rhoj = gather(rho, pr.j)
        rhoij = jnp.where(pr.valid, rho[:, None] + rhoj, 1.0)
        eta2 = 0.01 * h * h
        r2 = pr.r**2
        return -8.0 * mj / rhoij**2 * pr.f * r2 / (r2 + eta2)
    raise ValueError(f"laplacian = {variant!r} is not one of hl, hl_kernel, shao_lo")


def apply_weights(a: Array, j: Array, phi: Array) -> Array:
    """Σ_j a_ij (φ_j − φ_i)."""
    return jnp.sum(a * (gather(phi, j) - phi[:, None]), axis=1)


def viscous_acceleration(pr: Pairs, u: Array, rho: Array, m: Array, nu: float, h: float) -> Array:
    """Morris viscosity ⟨ν∇²u⟩_i = Σ_j m_j 4ν/(ρ_i+ρ_j) (r_ij·∇W)/(r²+η²) u_ij [m/s²]
    (docs/method.md §4)."""
    rhoj = gather(rho, pr.j)
    rhoij = jnp.where(pr.valid, rho[:, None] + rhoj, 1.0)
    r2 = pr.r**2
    coef = gather(m, pr.j) * 4.0 * nu / rhoij * pr.f * r2 / (r2 + 0.01 * h * h)
    uij = u[:, None, :] - gather(u, pr.j)
    return jnp.sum(coef[..., None] * uij, axis=1)


def interpolate(points: Array, r: Array, phi: Array, volume: Array, h: float, mask: Array) -> Array:
    """Shepard-normalised kernel interpolation Σ V_j φ_j W / Σ V_j W at arbitrary points.

    Brute force over all particles (P × N work): meant for a handful of probes.
    """
    d = points[:, None, :] - r[None, :, :]
    d2 = jnp.sum(d * d, axis=-1)
    # double where: a particle exactly at a probe point must not give NaN cotangents
    dist = jnp.where(d2 > 0, jnp.sqrt(jnp.where(d2 > 0, d2, 1.0)), 0.0)
    wv = kernel.w(dist, h) * jnp.where(mask, volume, 0.0)[None, :]
    den = jnp.sum(wv, axis=1)
    return jnp.sum(wv * phi[None, :], axis=1) / jnp.where(den > 0, den, 1.0)
