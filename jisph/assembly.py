"""The PPE's assembly at r*, each part a pure function (docs/method.md §5, §6.2).

Which rows are solved for (:func:`ppe_unknowns`, :func:`pulling_walls`), the source
(:func:`ppe_source`, with the lumped wall rows' weights of :func:`lumped_pair_weights` and the
normals of :func:`wall_normals`), the reduced system (:func:`ppe_system`, with the mirror rows of
:func:`mirror_diagonal`), the dummies' offsets (:func:`dummy_offsets`) and the pressure continued
onto the dry walls (:func:`wall_continuation`, :func:`continue_pressure`).
:func:`jisph.step.make_step` composes them between the density stage and the corrector of
:mod:`jisph.stages`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from jisph import operators as ops
from jisph import ppe, rigid
from jisph.operators import Pairs
from jisph.stages import Layout
from jisph.state import Particles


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
    """Unit normal of each boundary particle pointing out of the wall into the fluid, a dummy
    taking its wall particle's:
    minus the kernel gradient summed over its boundary neighbours; (N, 2), zero elsewhere
    (docs/method.md §6.2)."""
    bj = ops.gather(lay.boundary, pr.j) & pr.valid
    s = -jnp.sum(jnp.where(bj[..., None], pr.f[..., None] * pr.rij, 0.0), axis=1)[lay.wall_of]
    norm = jnp.sqrt(jnp.maximum(jnp.sum(s * s, axis=1, keepdims=True), jnp.finfo(s.dtype).tiny))
    return jnp.where(lay.boundary[:, None], s / norm, 0.0)


def ppe_source(pr: Pairs, u_star: Array, p: Particles, e: Array, d_n: Array, dt, lay: Layout,
               *, rho0: float, pair_weight: Array | None, ecs: bool,
               density_relaxation: float, g: Array | None = None,
               wall_flux: str = "all", normals: Array | None = None,
               normal_rows: Array | None = None) -> Array:
    """S = S_HS (+ S_ECS off the dummies) (+ the density relaxation) (docs/method.md §5.1–5.2).

    pair_weight: the lumped wall rows' weights (:func:`lumped_pair_weights`), applied to the
    whole of u* (``wall_flux="all"``) or only to the part Δt·g the body force adds to the solved
    particles (``"body_force"``, docs/method.md §6.2), the rest entering with weight 1; of that
    rest a boundary row sees only the component along its wall normal where ``normals``
    (:func:`wall_normals`) is given (``Model.wall_source="normal"``), on the rows of
    ``normal_rows`` ((N,) bool; None: every boundary row).
    """
    if pair_weight is not None and wall_flux == "body_force":
        u_g = jnp.where(lay.solved[:, None], dt * g, 0.0)
        rate = ops.density_rate(pr, u_star - u_g, p.m)
        if normals is not None:
            rate_n = ops.normal_density_rate(pr, u_star - u_g, p.m, normals)
            rows = lay.boundary if normal_rows is None else normal_rows
            rate = jnp.where(rows, rate_n, rate)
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
    the one-sided continuation, None for the gradient one; rho0 [kg/m³]; approach: (N, K) the
    kinematic continuation's increment per pair [Pa] (None: not used).
    """

    dry: Array
    m_cont: Array
    l_cont: Array
    vol0: Array
    b_rel: Array | None
    rho0: float
    approach: Array | None = None


def approach_increment(pr: Pairs, u: Array, dt, lay: Layout, *, rho0: float,
                       surface: Array, normals: Array | None = None) -> Array:
    """(ρ0/Δt) max(0, (u_b − u_f)·n_b) max(0, (r_f − r_b)·n_b) for each wall row b (a rigid
    body's hull excluded) and free-surface fluid neighbour f, 0 elsewhere [Pa], (N, K): the
    projection's wall condition ∂p/∂n = (ρ0/Δt)(u − u_b)·n on the side where the fluid closes
    on the wall, beyond the body force's part (docs/method.md §6.2). Only surface particles:
    an interior one has a PPE row of its own, whose source sees its approach; a surface
    particle (p = 0) has only the wall. Not on a hull: a floating body's waterline takes
    these pushes as a one-sided force that lifts it (the cylinder's crest +12.2 mm against
    +7.9 without them, reference +7.7). normals: :func:`wall_normals`, where the step has them."""
    n = wall_normals(pr, lay) if normals is None else normals
    u_j = ops.gather(u, pr.j)
    v_n = jnp.sum((u[:, None, :] - u_j) * n[:, None, :], axis=-1)
    d_n = -jnp.sum(pr.rij * n[:, None, :], axis=-1)
    rows = lay.boundary & ~lay.body
    fluid_j = ops.gather(lay.fluid, pr.j) & ops.gather(surface, pr.j) & pr.valid & rows[:, None]
    return jnp.where(fluid_j, (rho0 / dt) * jnp.maximum(v_n, 0.0) * jnp.maximum(d_n, 0.0), 0.0)


def wall_continuation(pr: Pairs, m: Array, unknown: Array, lay: Layout, *, rho0: float,
                      det_min: float, g: Array | None = None, body_state=None,
                      mode: str = "gradient",
                      approach: Array | None = None) -> WallContinuation:
    """What :func:`continue_pressure` needs; mode ``"one_sided"`` (with g, the body force
    [m/s²]) also continues hydrostatically and keeps the larger value; ``"kinematic"`` (with
    ``approach``, the surface fluid's :func:`approach_increment` [Pa], which depends on no
    PPE row and so is made once per step) adds it to the hydrostatic branch (docs/method.md
    §6.2)."""
    if mode not in ("gradient", "one_sided", "kinematic"):
        raise ValueError(f"mode = {mode!r} is not one of gradient, one_sided, kinematic")
    dry = lay.boundary & ~unknown[lay.wall_of]
    vol0 = m / rho0
    m_cont = ops.correction_matrix(pr, vol0)
    l_cont, _ = ops.renormalisation(m_cont, det_min)
    b_rel = None
    if (mode == "kinematic") != (approach is not None):
        raise ValueError("wall_continuation: approach is given with mode 'kinematic' and only "
                         f"then (mode = {mode!r})")
    if mode in ("one_sided", "kinematic"):
        b_rel = jnp.broadcast_to(g, m.shape + (2,))
        if lay.has_body and not lay.passive:
            a_pts = jnp.zeros_like(b_rel).at[lay.body_idx].set(
                rigid.point_acceleration(body_state))
            b_rel = b_rel - a_pts
    return WallContinuation(dry=dry, m_cont=m_cont, l_cont=l_cont, vol0=vol0, b_rel=b_rel,
                            rho0=rho0, approach=approach)


def continue_pressure(wc: WallContinuation, pr: Pairs, p: Array, r: Array, lay: Layout) -> Array:
    """p with the dry boundary particles set to the fluid's pressure continued along the
    fluid's own gradient, or the larger of that and the hydrostatic continuation
    (ppe.dry_wall_pressure)."""
    grad = ops.difference_gradient(pr, p, wc.vol0, wc.l_cont)
    return ppe.dry_wall_pressure(p, r, pr.w, pr.j, lay.fluid, wc.dry, grad, wc.b_rel, wc.rho0,
                                 approach=wc.approach)


__all__ = [
    "WallContinuation", "approach_increment", "continue_pressure", "dummy_offsets",
    "lumped_pair_weights", "mirror_diagonal", "ppe_source", "ppe_system", "ppe_unknowns",
    "pulling_walls", "wall_continuation", "wall_normals",
]
