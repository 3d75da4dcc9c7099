"""The stages of one CISPH-HS-HL-ECS time step, each a pure function (docs/method.md §4).

:func:`jisph.step.make_step` composes them in the order of docs/method.md §4: ECS ingredients
at level n, predictor, density and free surface at r*, PPE assembly and solve, corrector (CISPH
or GC), DS, body. Each takes arrays and the static :class:`Layout` of the scene's particle
kinds, so each can be run and tested alone.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from jisph import operators as ops
from jisph import ppe, rigid
from jisph.model import Model
from jisph.operators import Pairs
from jisph.state import Kind, Particles
from jisph.transforms.gc import gc_pair_coefficients, gc_summation_coefficients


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
                        surface_divr_dry: str = "exclude"):
    """(ρ*, surface): the summation density at r* and the free-surface flag, ρ* < βρ0 and ∇·r
    below surface_divr (surface_divr_body beside a body) for solved particles, ∇·r without
    the dry boundary particles where surface_divr_dry is ``"exclude"`` (docs/method.md §6.1)."""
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
        surface = surface & ((divr < limit) | ~lay.solved)
    if lay.has_body:  # the body's inner layers are dummies, never surface particles
        surface = surface & lay.in_ppe
    return rho_s, surface


# --- PPE ---------------------------------------------------------------------------------------


def ppe_unknowns(pr: Pairs, surface: Array, lay: Layout, *, wall_contact: str) -> Array:
    """Rows solved for: PPE particles off the surface; with ``wall_contact="continued"`` not the
    boundary particles at the contact line (a free-surface fluid particle in their support),
    which take the pressure continued from the fluid, like a dry wall; with ``"compressive"``
    also every dry boundary particle with fluid in its support, the candidates that
    :func:`pulling_walls` may release (docs/method.md §6.2)."""
    unknown = lay.in_ppe & ~surface
    if lay.has_walls and wall_contact == "continued":
        at_surface = jnp.any(ops.gather(surface & lay.solved, pr.j) & pr.valid, axis=1)
        unknown = unknown & ~(lay.boundary & at_surface)
    elif lay.has_walls and wall_contact == "compressive":
        wet = jnp.any(ops.gather(lay.fluid, pr.j) & pr.valid, axis=1)
        unknown = unknown | (lay.boundary & lay.in_ppe & wet)
    return unknown


def pulling_walls(p: Array, unknown: Array, pr: Pairs, surface: Array, lay: Layout) -> Array:
    """The boundary particles of a ``"compressive"`` solve that came out under tension (p < 0)
    and are not a wet wall under the fluid (a contact-line or dry one): a wall pushes, it does
    not hold a film or a jet (docs/method.md §6.2)."""
    held = ppe_unknowns(pr, surface, lay, wall_contact="continued")
    return lay.boundary & unknown & ~held & (p < 0.0)


def lumped_pair_weights(pr: Pairs, unknown: Array, lay: Layout, *, laplacian: str, kappa):
    """Weights of the source's pair terms with lumped wall rows (docs/method.md §6.2).

    A fluid–boundary pair term is a flux through the wall: with the dummies slaved to their
    wall (full stencils in fluid rows) it belongs in the wall's row. The pair term is symmetric,
    so the boundary row takes it twice and the fluid row not at all. The wall row balances its
    Laplacian flux −G·B (B ∝ κ for hl) against the pair terms; the weight 4κ (2 at κ = ½) makes
    the hydrostatic solution exact for any κ. A wall group that is not solved for (a wall at
    the water line) carries no flux: its pair terms stay in the fluid rows, or nothing would
    stop the fluid there from flowing into the wall.
    """
    bj = ops.gather(lay.boundary, pr.j)
    w_b = 4.0 * kappa if laplacian == "hl" else 2.0
    pw = jnp.where(lay.boundary[:, None] == bj, 1.0, jnp.where(lay.boundary[:, None], w_b, 0.0))
    held = ops.gather(unknown[lay.wall_of], pr.j)
    return jnp.where(~lay.boundary[:, None] & bj & ~held, 1.0, pw)


def wall_normals(pr: Pairs, lay: Layout) -> Array:
    """Outward unit normal of each boundary particle, a dummy taking its wall particle's:
    minus the kernel gradient summed over its boundary neighbours; (N, 2), zero elsewhere
    (docs/method.md §6.2)."""
    bj = ops.gather(lay.boundary, pr.j) & pr.valid
    s = -jnp.sum(jnp.where(bj[..., None], pr.f[..., None] * pr.rij, 0.0), axis=1)[lay.wall_of]
    norm = jnp.sqrt(jnp.maximum(jnp.sum(s * s, axis=1, keepdims=True), jnp.finfo(s.dtype).tiny))
    return jnp.where(lay.boundary[:, None], s / norm, 0.0)


def ppe_source(pr: Pairs, u_star: Array, p: Particles, e: Array, d_n: Array, dt, lay: Layout,
               *, rho0: float, pair_weight: Array | None, ecs: bool,
               density_relaxation: float, g: Array | None = None,
               wall_flux: str = "all", normals: Array | None = None) -> Array:
    """S = S_HS (+ S_ECS off the dummies) (+ the density relaxation) (docs/method.md §5.1–5.2).

    pair_weight: the lumped wall rows' weights (:func:`lumped_pair_weights`), applied to the
    whole of u* (``wall_flux="all"``) or only to the part Δt·g the body force adds to the solved
    particles (``"body_force"``, docs/method.md §6.2), the rest entering with weight 1; of that
    rest a boundary row sees only the component along its wall normal where ``normals``
    (:func:`wall_normals`) is given (``Model.wall_source="normal"``).
    """
    if pair_weight is not None and wall_flux == "body_force":
        u_g = jnp.where(lay.solved[:, None], dt * g, 0.0)
        rate = ops.density_rate(pr, u_star - u_g, p.m)
        if normals is not None:
            rate_n = ops.normal_density_rate(pr, u_star - u_g, p.m, normals)
            rate = jnp.where(lay.boundary, rate_n, rate)
        rate = rate + ops.density_rate(pr, u_g, p.m, pair_weight)
    else:
        rate = ops.density_rate(pr, u_star, p.m, pair_weight)
    source = ops.hs_source(rate, rho0, dt)
    if ecs:  # dummies have a truncated density by construction: no ECS there
        source = source + jnp.where(lay.dummy, 0.0, ops.ecs_source(e, d_n, dt))
    if density_relaxation > 0:
        source = source + jnp.where(
            lay.fluid, ops.density_relaxation_source(e, density_relaxation, dt), 0.0
        )
    return source


def ppe_system(pr: Pairs, a: Array, unknown: Array, lay: Layout, *, lump: bool,
               mirror: Array | None = None) -> ppe.System:
    """The reduced PPE system from the Laplacian pair weights ``a``.

    With lumped rows, boundary groups couple only through the fluid: a wall row is then a pure
    Neumann row, and groups that share no fluid neighbour (the corner block and the side walls,
    say) exchange no spurious flux. A group that touches no fluid is Dirichlet.
    """
    if lump:
        bj = ops.gather(lay.boundary, pr.j)
        a = jnp.where(lay.boundary[:, None] & bj, 0.0, a)
        contact = jnp.sum(jnp.where(ops.gather(lay.fluid, pr.j), a, 0.0), axis=1)
        contact = contact + jax.ops.segment_sum(
            jnp.where(lay.dummy, contact, 0.0), lay.wall_of, contact.shape[0]
        )
        unknown = unknown & (lay.solved | (contact > 0))
    else:
        a = jnp.where(ops.gather(lay.in_ppe, pr.j), a, 0.0)
    return ppe.System(a=a, j=pr.j, unknown=unknown, group=lay.wall_of, dummy=lay.dummy,
                      lump=lump, mirror=mirror)


def mirror_diagonal(pr: Pairs, a: Array, surface: Array, m: Array, lay: Layout, *, kappa,
                    rho0: float, lattice_hl: float):
    """(near, 2·a_missing): rows whose support reaches past the free surface and the diagonal
    the mirror particles beyond it add (they carry p = −p_i, the linear continuation through
    p = 0); lattice_hl: Σ (W'' − W'/r) over the full lattice [1/m⁴]."""
    near = lay.solved & ~surface & jnp.any(ops.gather(surface, pr.j) & pr.valid, axis=1)
    a_full = kappa * (m / rho0) * lattice_hl / rho0
    a_miss = jnp.maximum(a_full - jnp.sum(jnp.where(pr.valid, a, 0.0), axis=1), 0.0)
    return near, jnp.where(near, 2.0 * a_miss, 0.0)


def dummy_offsets(r_star: Array, g: Array, lay: Layout, body_state, *, rho0: float) -> Array:
    """c_d = ρ0 (b − a_w)·(r_d − r_w) for wall and body dummies, 0 elsewhere (docs/method.md
    §6.2); a body dummy follows its wall particle's acceleration."""
    if not lay.has_dummies:
        return jnp.zeros(r_star.shape[:1], r_star.dtype)
    offset = ppe.dummy_offset(r_star, lay.dummy, lay.wall_of, g, rho0)
    if lay.has_body and not lay.passive:
        a_pts = jnp.zeros_like(r_star).at[lay.body_idx].set(rigid.point_acceleration(body_state))
        b_rel = g - a_pts[lay.wall_of]
        off_b = rho0 * jnp.sum((r_star - r_star[lay.wall_of]) * b_rel, axis=1)
        offset = jnp.where(lay.body_dummy, off_b, offset)
    return offset


class WallContinuation(NamedTuple):
    """What continues the fluid's pressure onto dry boundary particles (docs/method.md §6.2).

    dry: boundary particles whose group is not solved for; m_cont: M_i with V = m/ρ0 over every
    neighbour; l_cont: its renormalisation; vol0: m/ρ0 [m²]; b_rel: b − a_b [m/s²] (N, 2) for
    the one-sided continuation, None for the gradient one; rho0 [kg/m³].
    """

    dry: Array
    m_cont: Array
    l_cont: Array
    vol0: Array
    b_rel: Array | None
    rho0: float


def wall_continuation(pr: Pairs, m: Array, unknown: Array, lay: Layout, *, rho0: float,
                      det_min: float, g: Array | None = None, body_state=None,
                      mode: str = "gradient") -> WallContinuation:
    """What :func:`continue_pressure` needs; mode ``"one_sided"`` (with g, the body force
    [m/s²]) also continues hydrostatically and keeps the larger value (docs/method.md §6.2)."""
    dry = lay.boundary & ~unknown[lay.wall_of]
    vol0 = m / rho0
    m_cont = ops.correction_matrix(pr, vol0)
    l_cont, _ = ops.renormalisation(m_cont, det_min)
    b_rel = None
    if mode == "one_sided":
        b_rel = jnp.broadcast_to(g, m.shape + (2,))
        if lay.has_body and not lay.passive:
            a_pts = jnp.zeros_like(b_rel).at[lay.body_idx].set(
                rigid.point_acceleration(body_state))
            b_rel = b_rel - a_pts
    return WallContinuation(dry=dry, m_cont=m_cont, l_cont=l_cont, vol0=vol0, b_rel=b_rel,
                            rho0=rho0)


def continue_pressure(wc: WallContinuation, pr: Pairs, p: Array, r: Array, lay: Layout) -> Array:
    """p with the dry boundary particles set to the fluid's pressure continued along the
    fluid's own gradient, or the larger of that and the hydrostatic continuation
    (ppe.dry_wall_pressure)."""
    grad = ops.difference_gradient(pr, p, wc.vol0, wc.l_cont)
    return ppe.dry_wall_pressure(p, r, pr.w, pr.j, lay.fluid, wc.dry, grad, wc.b_rel, wc.rho0)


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
    vol = m / rho_g
    mmat = m_cont if (const_rho and m_cont is not None) else ops.correction_matrix(pr, vol)
    lmat, det = ops.renormalisation(mmat, model.det_min, model.gc_safeguard if gc else "identity",
                                    model.det_blend)
    if model.surface_mirror:  # the mirror completes the support: the full-lattice L
        c_full = (m / rho0) * lattice_m
        l_full = jnp.eye(2, dtype=lmat.dtype)[None] / c_full[:, None, None]
        lmat = jnp.where(near[:, None, None], l_full, lmat)
    if gc and model.gc_density != "summation":
        coef = gc_pair_coefficients(pr, p_grad, volume=vol, rho_i=rho_g)
    elif gc:
        coef = gc_summation_coefficients(pr, p_grad, rho_g, m)
    else:
        coef = ops.cisph_pair_coefficients(pr, p_grad, rho_g, m)
    gw = ops.corrected_grad_w(pr, lmat)
    return Correction(grad_p=jnp.sum(coef[..., None] * gw, axis=1), coef=coef, gw=gw, det=det,
                      volume=vol)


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
    "Correction", "Layout", "WallContinuation", "body_stage", "continue_pressure", "corrector",
    "density_and_surface", "dummy_offsets", "ecs_ingredients", "lumped_pair_weights",
    "make_layout", "mirror_diagonal", "place_body", "ppe_source", "ppe_system", "ppe_unknowns",
    "predictor", "pressure_gradient", "pulling_walls", "wall_continuation", "wall_normals",
]
