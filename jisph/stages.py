"""The stages of one CISPH-HS-HL-ECS time step, each a pure function (docs/method.md §4).

:func:`jisph.step.make_step` composes them in the order of docs/method.md §4: ECS ingredients
at level n, predictor, density and free surface at r*, PPE assembly (:mod:`jisph.assembly`)
and solve, corrector (CISPH or GC), DS, body. Each takes arrays and the static :class:`Layout`
of the scene's particle kinds, so each can be run and tested alone.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import Array

from jisph import operators as ops
from jisph import ppe, rigid
from jisph.model import Model
from jisph.operators import Pairs
from jisph.state import Kind, Particles
from jisph.transforms.gc import (
    gc_pair_coefficients,
    gc_summation_coefficients,
    tension_density,
)


class Layout(NamedTuple):
    """Which particle is what, fixed for a run (the static part of a scene for the step).

    Boolean fields decide which code is built; the masks are (N,) arrays. ``solved``: what the
    predictor, the PPE rows and the corrector treat as fluid (a passive body too); ``boundary``:
    walls, dummies and a moving (force-coupled) body; ``dummy``: wall and body dummies;
    ``in_ppe``: particles in the PPE stencil; ``wall_of``: each dummy's wall particle (itself
    elsewhere); ``body_idx``: the body's particle indices.
    """

    fluid: Array
    solved: Array
    boundary: Array
    dummy: Array
    body: Array
    body_dummy: Array
    in_ppe: Array
    kind: Array
    wall_of: Array
    body_idx: Array | None
    has_walls: bool
    has_dummies: bool
    has_body: bool
    passive: bool


def make_layout(kind: np.ndarray, wall_of: np.ndarray | None, body: rigid.BodySpec | None):
    """The :class:`Layout` of a scene; raises ValueError where the scene lacks what its
    kinds need (wall_of for dummies or a body, a BodySpec for BODY particles)."""
    kind = np.asarray(kind)
    has_walls = bool(np.any((kind == Kind.WALL) | (kind == Kind.DUMMY)))
    has_dummies = bool(np.any(kind == Kind.DUMMY))
    body_np = kind == Kind.BODY
    has_body = bool(np.any(body_np))
    passive = False
    body_dummy_np = np.zeros(len(kind), bool)
    if has_body:
        if body is None:
            raise ValueError("body (a jisph.rigid.BodySpec) is required: kind has BODY particles")
        if wall_of is None:
            raise ValueError("wall_of is required when the scene has BODY particles")
        passive = body.coupling == "passive"
        if not passive:  # a moving wall: its outer layer is in the PPE, its inner layers dummies
            body_dummy_np = body_np & (np.asarray(wall_of) != np.arange(len(kind)))
            has_walls = True
            has_dummies = has_dummies or bool(np.any(body_dummy_np))
    if has_dummies and wall_of is None:
        raise ValueError("wall_of is required when the scene has dummy particles")
    wall_of_np = np.arange(len(kind)) if wall_of is None else np.array(wall_of)
    if passive:  # no body particle is slaved to another
        wall_of_np[body_np] = np.flatnonzero(body_np)
    kind_j = jnp.asarray(kind, dtype=jnp.int32)
    fluid = jnp.asarray(kind == Kind.FLUID)
    body_j = jnp.asarray(body_np)
    dummy = (kind_j == Kind.DUMMY) | jnp.asarray(body_dummy_np)
    return Layout(
        fluid=fluid,
        solved=fluid | (body_j & passive),
        boundary=(kind_j == Kind.WALL) | dummy | (body_j & (not passive)),
        dummy=dummy,
        body=body_j,
        body_dummy=jnp.asarray(body_dummy_np),
        in_ppe=ppe.in_ppe(kind_j) & ~jnp.asarray(body_dummy_np),
        kind=kind_j,
        wall_of=jnp.asarray(wall_of_np),
        body_idx=jnp.asarray(np.flatnonzero(body_np)) if has_body else None,
        has_walls=has_walls,
        has_dummies=has_dummies,
        has_body=has_body,
        passive=passive,
    )


# --- level n ---------------------------------------------------------------------------------


def ecs_ingredients(pr_n: Pairs, p: Particles, *, beta, rho0: float, h: float):
    """(ρ^n, e^n, D^n): the level-n density, its relative error (0 where ρ < βρ0, deficient at
    the surface) and (1/ρ0) Dρ/Dt for the error-compensating source (docs/method.md §5.2)."""
    rho_n = ops.summation_density(pr_n, p.m, h)
    e = (rho_n - rho0) / rho0
    e = jnp.where(rho_n < beta * rho0, 0.0, e)
    return rho_n, e, ops.density_rate(pr_n, p.u, p.m) / rho0


# --- predictor -------------------------------------------------------------------------------


def predictor(pr_n: Pairs, p: Particles, rho_n: Array, g: Array, dt, *, nu: float, h: float,
              solved: Array):
    """u* = uⁿ + Δt (g + ν∇²u), r* = rⁿ + Δt u* for solved particles; walls keep their motion
    (docs/method.md §4 step 2). Returns (u*, r*)."""
    acc = jnp.broadcast_to(g, p.u.shape)
    if nu > 0:
        acc = acc + ops.viscous_acceleration(pr_n, p.u, rho_n, p.m, nu, h)
    u_star = jnp.where(solved[:, None], p.u + dt * acc, p.u)
    r_star = jnp.where(solved[:, None], p.r + dt * u_star, p.r)
    return u_star, r_star


# --- density and free surface at r* ----------------------------------------------------------


def density_and_surface(pr: Pairs, m: Array, lay: Layout, *, beta, rho0: float, h: float,
                        surface_divr: float | None, surface_divr_body: float | None = None,
                        surface_divr_dry: str = "exclude",
                        surface_rho_deep: float | None = None,
                        surface_rho_deep_gate: str = "always", p_prev: Array | None = None):
    """(ρ*, surface): the summation density at r* and the free-surface flag, ρ* < βρ0 and ∇·r
    below surface_divr (surface_divr_body beside a body) for solved particles, ∇·r without
    the dry boundary particles where surface_divr_dry is ``"exclude"``, or ρ* below
    surface_rho_deep·ρ0 whatever ∇·r: everywhere (gate ``"always"``), where p_prev < 0
    (``"tension"``), or where no neighbour is on the surface by the other tests
    (``"interior"``) (docs/method.md §6.1)."""
    rho_s = ops.summation_density(pr, m, h)
    surface = ppe.free_surface(rho_s, lay.kind, beta, rho0)
    if surface_divr is not None:
        # a full support has ∇·r = 2, ≈ 1.85 one row under a flat surface; it keeps jittered or
        # slowly thinning interior particles off the surface. Walls keep the density test
        # alone: their dummies fill ∇·r.
        weight = None
        if lay.has_walls and surface_divr_dry == "exclude":
            # a boundary particle whose wall particle fails the density test borders air: the
            # PPE takes it as a Dirichlet value, so it is no fluid to a contact-line particle
            dry = lay.boundary & ops.gather(surface, lay.wall_of)
            weight = jnp.where(ops.gather(dry, pr.j), 0.0, 1.0)
        divr = ops.position_divergence(pr, m, rho0, pair_weight=weight)
        limit = surface_divr
        if lay.has_body and surface_divr_body is not None:  # a hull fills more of the support
            limit = jnp.where(jnp.any(ops.gather(lay.body, pr.j) & pr.valid, axis=1),
                              surface_divr_body, surface_divr)
        inside = (divr >= limit) & lay.solved
        if surface_rho_deep is not None:
            thin = inside & (rho_s < surface_rho_deep * rho0)
            if surface_rho_deep_gate == "tension":
                thin = thin & (p_prev < 0.0)
            elif surface_rho_deep_gate == "interior":
                # a surface that swells thins the row under it first (0.99 ρ0 at rest on the
                # lattice): that row is no tear
                edge = jnp.any(ops.gather(surface & ~inside, pr.j) & pr.valid, axis=1)
                thin = thin & ~edge
            inside = inside & ~thin
        surface = surface & ~inside
    if lay.has_body:  # the body's inner layers are dummies, never surface particles
        surface = surface & lay.in_ppe
    return rho_s, surface


# --- corrector ---------------------------------------------------------------------------------


class Correction(NamedTuple):
    """The corrector's pressure term ⟨∇p/ρ⟩_i = Σ_j coef_ij gw_ij, det M_i, and the volumes
    V = m/ρ [m²] it used."""

    grad_p: Array
    coef: Array
    gw: Array
    det: Array
    volume: Array


def pressure_gradient(pr: Pairs, p: Array, p_grad: Array, rho_s: Array, m: Array, lay: Layout,
                      model: Model, *, rho0: float, m_cont: Array | None = None,
                      near: Array | None = None, lattice_m: float | None = None) -> Correction:
    """⟨∇p/ρ⟩ at r* with the model's gradient, CISPH (docs/method.md §5.4) or GC (§7).

    Walls and dummies carry ρ0 (their summation density is truncated at the outer layer and
    would inflate p_j/ρ_j²). p_grad: the pressure with the dry boundary continued. The pair
    terms are kept so that a body takes exactly the momentum the fluid receives from its
    particles. m_cont: the walls' continuation M (V = m/ρ0), reused when the model's volumes are
    m/ρ0 too. near, lattice_m: the surface-mirror rows and the full-lattice moment Σ −F x².
    """
    gc = model.gradient == "gc"
    rho_g = jnp.where(lay.solved, rho_s, rho0)
    const_rho = model.surface_mirror or (gc and model.gc_density == "rho0")
    if const_rho:
        rho_g = jnp.full_like(rho_s, rho0)
    elif gc and model.gc_density == "tension":
        rho_g = tension_density(p_grad, rho_g, rho0)
    vol = m / rho_g
    mmat = m_cont if (const_rho and m_cont is not None) else ops.correction_matrix(pr, vol)
    lmat, det = ops.renormalisation(mmat, model.det_min, model.gc_safeguard if gc else "identity",
                                    model.det_blend)
    if model.surface_mirror:  # the mirror completes the support: the full-lattice L
        c_full = (m / rho0) * lattice_m
        l_full = jnp.eye(2, dtype=lmat.dtype)[None] / c_full[:, None, None]
        lmat = jnp.where(near[:, None, None], l_full, lmat)
    if gc and model.gc_density not in ("summation", "tension"):
        coef = gc_pair_coefficients(pr, p_grad, volume=vol, rho_i=rho_g)
    elif gc:
        coef = gc_summation_coefficients(pr, p_grad, rho_g, m)
    else:
        coef = ops.cisph_pair_coefficients(pr, p_grad, rho_g, m)
    gw = ops.corrected_grad_w(pr, lmat)
    return Correction(grad_p=jnp.sum(coef[..., None] * gw, axis=1), coef=coef, gw=gw, det=det,
                      volume=vol)


def self_term_diagonal(pr: Pairs, rho_s: Array, m: Array, lay: Layout, rows: Array, *,
                       mode: str, rho0: float, det_min: float, det_blend: float) -> Array:
    """c_i (L_i s_i)·s_i/(ρ0 ρ_i²) on ``rows``, s_i = Σ_j m_j ∇_iW_ij, c = 4 (``"lumped"``)
    or 2 (``"diagonal"``): what the CISPH self term 2p_i L_i s_i/ρ_i² adds to the PPE's
    diagonal (docs/method.md §5.7) [m/kg, as the HL pair weights]. ρ and L as the corrector's
    (:func:`pressure_gradient`). M_i is a sum of r⊗r, so L_i is positive definite or I and the
    term ≥ 0: the operator stays symmetric and definite."""
    if mode not in ("lumped", "diagonal"):
        raise ValueError(f"mode = {mode!r} is not one of lumped, diagonal")
    rho_g = jnp.where(lay.solved, rho_s, rho0)
    lmat, _ = ops.renormalisation(ops.correction_matrix(pr, m / rho_g), det_min, "identity",
                                  det_blend)
    s = jnp.sum(ops.gather(m, pr.j)[..., None] * ops.grad_w(pr), axis=1)
    ls = jnp.einsum("nab,nb->na", lmat, s)
    # a pressure at i moves i alone through the self term; the HS divergence of that motion
    # is (L s)·s/ρ² at i and as much again summed over its neighbours' rows
    c = 4.0 if mode == "lumped" else 2.0
    return jnp.where(rows, c * jnp.sum(ls * s, axis=1) / (rho0 * rho_g**2), 0.0)


def corrector(p: Particles, u_star: Array, grad_p: Array, dt, solved: Array):
    """uⁿ⁺¹ = u* − Δt ⟨∇p/ρ⟩, rⁿ⁺¹ = rⁿ + Δt uⁿ⁺¹ for solved particles (docs/method.md §4)."""
    u_new = jnp.where(solved[:, None], u_star - dt * grad_p, u_star)
    r_new = jnp.where(solved[:, None], p.r + dt * u_new, p.r)
    return u_new, r_new


# --- body --------------------------------------------------------------------------------------


def body_stage(body_state, spec: rigid.BodySpec, corr: Correction, pr: Pairs, m: Array,
               r_star: Array, centre: Array, g: Array, dt, lay: Layout, *,
               p_grad: Array | None = None, reaction: str = "pairs"):
    """Newton's law for the body with the fluid's pressure force on it (docs/method.md §9.3):
    the reaction of the fluid–body pair terms (``reaction``: ``"pairs"``, those the corrector
    used; ``"symmetric"``, the conservative CISPH terms on the corrector's pressure p_grad and
    densities), or for a passive body the sum of its own."""
    if lay.passive:
        force, torque = rigid.passive_force(corr.grad_p, m, body=lay.body, r=r_star, centre=centre)
    else:
        coef = corr.coef
        if reaction == "symmetric":
            coef = ops.cisph_pair_coefficients(pr, p_grad, m / corr.volume, m)
        force, torque = rigid.reaction_force(
            coef, corr.gw, m, j=pr.j, body=lay.body, fluid=lay.fluid, r=r_star, centre=centre,
        )
    return rigid.advance(body_state, spec, force, torque, g, dt)


def place_body(r: Array, u: Array, body_state, lay: Layout):
    """r and u with the body's particles put on its rigid motion."""
    rb, ub = rigid.kinematics(body_state)
    return r.at[lay.body_idx].set(rb), u.at[lay.body_idx].set(ub)


__all__ = [
    "Correction", "Layout", "body_stage", "corrector", "density_and_surface", "ecs_ingredients",
    "make_layout", "place_body", "predictor", "pressure_gradient",
]
