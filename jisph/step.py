"""The CISPH-HS-HL-ECS time step n → n+1 as a pure function (SPEC §4).

:func:`make_step` assembles the step from a :class:`~jisph.model.Model` (which gradient,
which post-corrector transforms) and a :class:`Physics` description of the scene (only what
the scene has: walls, gravity, viscosity). The result is a pure function of
``(state, neighbours, params)`` ready for ``jit``/``lax.scan``/``vmap``/``grad``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from jax_md.partition import PEC

from jisph import operators as ops
from jisph import ppe, rigid
from jisph.kernel import d2w as kernel_d2w
from jisph.kernel import f as kernel_f
from jisph.model import Model, ModelParams
from jisph.neighbours import NeighbourSearch
from jisph.state import Kind, Particles, SimState, StepInfo
from jisph.transforms import dynamic_stabilizer, gc_renormalisation
from jisph.transforms.gc import gc_pair_coefficients, gc_summation_coefficients
from jisph.transforms.shifting import particle_shift


@dataclass(frozen=True, kw_only=True)
class Physics:
    """Static physical setup of a scene (SI units).

    dx: initial spacing [m]; rho0: reference density [kg/m³]; nu: kinematic viscosity
    [m²/s] (0 switches viscosity off); gravity: t [s] → body-force vector (2,) [m/s²], or
    None for none; dt: fixed step [s] or None for the adaptive one; dt_max: cap on the
    adaptive step [s]; cg_tol: PCG relative residual (None: 1e-8 in float64, 1e-6 in float32);
    cg_maxiter: PCG iteration cap.
    """

    dx: float
    rho0: float = 1000.0
    nu: float = 0.0
    gravity: Callable[[Array], Array] | None = None
    dt: float | None = None
    dt_max: float = math.inf
    cg_tol: float | None = None
    cg_maxiter: int = 5000

    def __post_init__(self):
        if not self.dx > 0:
            raise ValueError(f"dx = {self.dx} must be > 0 (metres)")
        if not self.rho0 > 0:
            raise ValueError(f"rho0 = {self.rho0} must be > 0 (kg/m³)")
        if self.nu < 0:
            raise ValueError(f"nu = {self.nu} must be >= 0 (m²/s)")
        if self.dt is not None and not self.dt > 0:
            raise ValueError(f"dt = {self.dt} must be > 0 (seconds) or None")
        if not self.dt_max > 0:
            raise ValueError(f"dt_max = {self.dt_max} must be > 0 (seconds)")
        if self.cg_maxiter < 1:
            raise ValueError(f"cg_maxiter = {self.cg_maxiter} must be >= 1")


class Probe(NamedTuple):
    """A pressure probe: at a particle (``index``) or kernel-interpolated at ``point`` [m];
    with ``quantity`` one of :data:`jisph.rigid.BODY_QUANTITIES`, a rigid-body quantity
    minus ``offset`` (e.g. the heave from equilibrium); with ``quantity`` one of
    :data:`FLUID_QUANTITIES`, the largest x or y [m] of the fluid particles inside ``region``
    (x_min, y_min, x_max, y_max) [m] (e.g. a dam-break front), minus ``offset``."""

    name: str
    index: int | None = None
    point: tuple[float, float] | None = None
    quantity: str = "pressure"
    offset: float = 0.0
    region: tuple[float, float, float, float] | None = None


#: fluid-extent probe quantities: the largest x / y of the fluid particles in a region [m]
FLUID_QUANTITIES = ("max_x", "max_y")


PACK_MIN_PARTICLES = 4000


def _default_tol(dtype) -> float:
    return 1e-8 if jnp.dtype(dtype) == jnp.float64 else 1e-6


def make_step(
    *,
    model: Model,
    physics: Physics,
    search: NeighbourSearch,
    kind: np.ndarray,
    wall_of: np.ndarray | None = None,
    probes: tuple[Probe, ...] = (),
    t_end: float | None = None,
    dtype=jnp.float64,
    neighbour_update: Callable | None = None,
    body: rigid.BodySpec | None = None,
    pack_pairs: bool | None = None,
) -> Callable:
    """Build ``step(state, nbrs, params) -> (state, nbrs, info, probe_values)``.

    kind: the particle kinds, fixed for the run (they decide what code is built);
    wall_of: for each dummy, its nearest wall particle (SPEC §6.2); probes: what to record;
    t_end: if given, the last step is shortened to land on it and later steps do nothing.
    neighbour_update: ``(r, nbrs) -> nbrs`` used instead of ``search.update`` (r unshifted,
    [m]); jisph.ensemble passes one that decides rebuild-or-not once for a vmapped batch.
    body: the rigid body's static description, required when kind has BODY particles (then
    ``state.body`` carries its traced state, see :mod:`jisph.rigid`).
    pack_pairs: pack the pairs inside the support 2h into fewer slots once per step, for the
    PPE, the corrector and DS (the skinned list has ~2.5× more slots than pairs inside 2h, and
    the PCG solve is most of a step). None: pack from PACK_MIN_PARTICLES particles on; below,
    the packing's scatter costs more than it saves (measured: experiments/packing_crossover.py).
    """
    kind = np.asarray(kind)
    update_nbrs = search.update if neighbour_update is None else neighbour_update
    h = model.h_over_dx * physics.dx
    rho0 = physics.rho0
    dx = physics.dx
    has_walls = bool(np.any((kind == Kind.WALL) | (kind == Kind.DUMMY)))
    has_dummies = bool(np.any(kind == Kind.DUMMY))
    # --- rigid body (SPEC §9.3): a moving wall; its outer layer (own wall_of) is in the PPE,
    # its inner layers are dummies slaved to it. Built only when the scene has BODY particles.
    body_np = kind == Kind.BODY
    has_body = bool(np.any(body_np))
    if has_body:
        if body is None:
            raise ValueError("body (a jisph.rigid.BodySpec) is required: kind has BODY particles")
        if wall_of is None:
            raise ValueError("wall_of is required when the scene has BODY particles")
        passive = body.coupling == "passive"
        body_idx = jnp.asarray(np.flatnonzero(body_np))
        if passive:  # every body particle is solved as fluid: no body dummies, not a wall
            body_dummy_np = np.zeros(len(kind), bool)
        else:
            body_dummy_np = body_np & (np.asarray(wall_of) != np.arange(len(kind)))
            has_walls = True
            has_dummies = has_dummies or bool(np.any(body_dummy_np))
    else:
        passive = False
        body_dummy_np = np.zeros(len(kind), bool)
    # --- end rigid body
    if has_dummies and wall_of is None:
        raise ValueError("wall_of is required when the scene has dummy particles")
    wall_of_np = np.arange(len(kind)) if wall_of is None else np.array(wall_of)
    if passive:  # no body particle is slaved to another
        wall_of_np[body_np] = np.flatnonzero(body_np)
    wall_of_j = jnp.asarray(wall_of_np)
    tol = physics.cg_tol if physics.cg_tol is not None else _default_tol(dtype)
    gravity = physics.gravity
    nu = physics.nu + model.nu_num  # the model's numerical viscosity adds to the fluid's
    if model.surface_mirror:
        # full-support lattice sums at h/dx: Σ (W'' − W'/r) and the moment Σ −F x² (per dx²·V)
        n_l = int(math.ceil(2 * model.h_over_dx)) + 1
        gi = np.arange(-n_l, n_l + 1)
        gx, gy = np.meshgrid(gi * dx, gi * dx)
        rr = np.sqrt(gx**2 + gy**2)
        ok = (rr > 0) & (rr < 2 * h)
        rs = np.where(ok, rr, h)
        lat_hl = float(np.sum(np.where(ok, np.asarray(kernel_d2w(rs, h) - kernel_f(rs, h)), 0.0)))
        lat_m = float(np.sum(np.where(ok, -np.asarray(kernel_f(rs, h)) * gx**2, 0.0)))
    fluid_np = kind == Kind.FLUID
    kind_j = jnp.asarray(kind, dtype=jnp.int32)
    fluid = jnp.asarray(fluid_np)
    ppe_j = ppe.in_ppe(kind_j) & ~jnp.asarray(body_dummy_np)
    dummy = (kind_j == Kind.DUMMY) | jnp.asarray(body_dummy_np)
    boundary = (kind_j == Kind.WALL) | dummy | (jnp.asarray(body_np) & (not passive))
    body_j = jnp.asarray(body_np)
    # what the predictor, the PPE rows and the corrector treat as fluid (a passive body too)
    solved = fluid | (body_j & passive)
    fluid_probes = [p for p in probes if p.quantity in FLUID_QUANTITIES]
    for p in fluid_probes:
        if p.region is None or len(p.region) != 4:
            raise ValueError(f"probe {p.name!r}: quantity {p.quantity!r} needs a region "
                             "(x_min, y_min, x_max, y_max)")
    body_probes = [
        p for p in probes if p.quantity != "pressure" and p.quantity not in FLUID_QUANTITIES
    ]
    if body_probes and not has_body:
        raise ValueError(f"probe {body_probes[0].name!r} records a body quantity: no body")
    for p in body_probes:
        if p.quantity not in rigid.BODY_QUANTITIES:
            raise ValueError(
                f"probe {p.name!r}: quantity = {p.quantity!r} is not one of pressure, "
                + ", ".join(FLUID_QUANTITIES + rigid.BODY_QUANTITIES)
            )
    pressure_probes = [(i, p) for i, p in enumerate(probes) if p.quantity == "pressure"]
    probe_idx = [p.index for _, p in pressure_probes if p.point is None]
    probe_pts = [p.point for _, p in pressure_probes if p.point is not None]
    order = (
        [i for i, p in pressure_probes if p.point is None]
        + [i for i, p in pressure_probes if p.point is not None]
        + [i for i, p in enumerate(probes) if p.quantity in FLUID_QUANTITIES]
        + [i for i, p in enumerate(probes) if p in body_probes]
    )
    inverse_order = np.argsort(order)

    if model.gradient == "gc":

        def renormalise(m):
            return gc_renormalisation(m, model.det_min, model.gc_safeguard)
    else:

        def renormalise(m):
            return ops.renormalisation(m, model.det_min)

    def body_force(t):
        if gravity is None:
            return jnp.zeros(2, dtype=dtype)
        return jnp.asarray(gravity(t), dtype=dtype)

    def time_step(p: Particles, t):
        """Δt = min(C_u dx/max|u|, 0.125h²/ν, 0.25 sqrt(h/max|a|), Δt_max), SPEC §4."""
        if physics.dt is not None:
            return jnp.asarray(physics.dt, dtype)
        umax = jnp.max(jnp.where(fluid, jnp.linalg.norm(p.u, axis=1), 0.0))
        tiny = jnp.asarray(1e-30, dtype)
        dt = jnp.minimum(model.courant * dx / jnp.maximum(umax, tiny), physics.dt_max)
        if nu > 0:
            dt = jnp.minimum(dt, 0.125 * h * h / nu)
        if gravity is not None:
            amax = jnp.linalg.norm(body_force(t))
            dt = jnp.minimum(dt, 0.25 * jnp.sqrt(h / jnp.maximum(amax, tiny)))
        return dt

    def probe_values(p: Particles, body_state: rigid.RigidBody | None = None):
        vals = []
        if probe_idx:
            vals.append(p.p[jnp.asarray(probe_idx)])
        if probe_pts:
            vol = p.m / jnp.where(fluid, p.rho, rho0)
            vals.append(
                ops.interpolate(jnp.asarray(probe_pts, dtype), p.r, p.p, vol, h, ppe_j | ~fluid)
            )
        for q in fluid_probes:
            x0, y0, x1, y1 = q.region
            inside = fluid & (p.r[:, 0] >= x0) & (p.r[:, 0] <= x1)
            inside = inside & (p.r[:, 1] >= y0) & (p.r[:, 1] <= y1)
            col = 0 if q.quantity == "max_x" else 1
            lowest = x0 if col == 0 else y0
            ext = jnp.max(jnp.where(inside, p.r[:, col], lowest))
            vals.append(jnp.reshape(ext - q.offset, (1,)))
        if body_probes:
            vals.append(
                jnp.stack([rigid.quantity(body_state, q.quantity) - q.offset for q in body_probes])
            )
        if not vals:
            return jnp.zeros((0,), dtype)
        return jnp.concatenate(vals)[jnp.asarray(inverse_order)]

    t_end_slack = 8 * float(jnp.finfo(dtype).eps) * (t_end if t_end is not None else 0.0)
    reach = search.cutoff + search.skin
    if pack_pairs is None:
        pack_pairs = len(kind) >= PACK_MIN_PARTICLES

    def support_pairs(r, nbrs):
        """Pairs inside 2h, packed (the slots set every pair sum's cost). A row with
        more than the packed slots flags the list as overflowed, so the driver reallocates it
        larger, which also enlarges the packing, and redoes the chunk."""
        if not pack_pairs:
            return ops.make_pairs(r, nbrs.idx, h), nbrs
        k_s = ops.support_slots(nbrs.idx.shape[1], 2.0 * h, reach)
        idx, over = ops.compact_neighbours(r, nbrs.idx, 2.0 * h, k_s)
        nbrs = nbrs.set(error=nbrs.error.update(PEC.NEIGHBOR_LIST_OVERFLOW, over))
        return ops.make_pairs(r, idx, h), nbrs

    def step(state: SimState, nbrs, params: ModelParams):
        pn = state.particles
        t = state.t
        dt_nominal = time_step(pn, t)
        if t_end is not None:
            remaining = t_end - t
            nsub = jnp.maximum(jnp.ceil(remaining / dt_nominal - 1e-6), 1.0)
            # below a few ulps of t_end, t + dt == t in float32: treat the run as finished
            active = remaining > jnp.maximum(1e-9 * dt_nominal, t_end_slack)
            dt = jnp.where(active, remaining / nsub, dt_nominal)
        else:
            active = jnp.asarray(True)
            dt = dt_nominal

        # 0–1: neighbours and ECS ingredients at level n
        nbrs = update_nbrs(pn.r, nbrs)
        # level-n sums are three passes: packing them would cost more than it saves
        pr_n = ops.make_pairs(pn.r, nbrs.idx, h)
        rho_n = ops.summation_density(pr_n, pn.m, h)
        e = (rho_n - rho0) / rho0
        e = jnp.where(rho_n < params.beta * rho0, 0.0, e)  # deficient at the surface
        d_n = ops.density_rate(pr_n, pn.u, pn.m) / rho0

        # 2: predictor (walls keep their prescribed, here fixed, motion)
        g = body_force(t)
        acc = jnp.broadcast_to(g, pn.u.shape)
        if nu > 0:
            acc = acc + ops.viscous_acceleration(pr_n, pn.u, rho_n, pn.m, nu, h)
        u_star = jnp.where(solved[:, None], pn.u + dt * acc, pn.u)
        r_star = jnp.where(solved[:, None], pn.r + dt * u_star, pn.r)
        if has_body:  # a moving wall moves with its level-n velocity; a passive body as fluid
            body_pred = rigid.predict(state.body, dt)
            if not passive:
                rb, ub = rigid.kinematics(body_pred)
                r_star = r_star.at[body_idx].set(rb)
                u_star = u_star.at[body_idx].set(ub)

        # 3: neighbours, density and free surface at r*
        nbrs = update_nbrs(r_star, nbrs)
        pr, nbrs = support_pairs(r_star, nbrs)
        rho_s = ops.summation_density(pr, pn.m, h)
        surface = ppe.free_surface(rho_s, kind_j, params.beta, rho0)
        if model.surface_divr is not None:
            # second criterion (docs/method.md §6.1): a full support has ∇·r = 2, ≈ 1.85 one
            # row under a flat surface; it keeps jittered or slowly thinning interior particles
            # off the surface. Walls keep the density test alone: their dummies fill ∇·r.
            divr = -jnp.sum(ops.gather(pn.m / rho0, pr.j) * pr.f * pr.r**2, axis=1)
            surface = surface & ((divr < model.surface_divr) | ~solved)
        if has_body:  # the body's inner layers are dummies, never surface particles
            surface = surface & ppe_j
        unknown = ppe_j & ~surface
        if has_walls and model.wall_contact == "continued":
            # a wall particle at the contact line (a free-surface particle in its support) is
            # not solved for: it takes the pressure continued from the fluid, like a dry wall.
            # Solved, it can be asked to hold a receding film with tension (docs/method.md §6.2)
            at_surface = jnp.any(ops.gather(surface & solved, pr.j) & pr.valid, axis=1)
            unknown = unknown & ~(boundary & at_surface)

        # 4: PPE for p^{n+1}
        lump = has_dummies and model.wall_rows == "lumped"
        if lump:
            # A fluid–boundary pair term is a flux through the wall: with the dummies slaved to
            # their wall (full stencils in fluid rows) it belongs in the wall's row. The pair
            # term is symmetric, so the boundary row takes it twice and the fluid row not at all.
            bj = ops.gather(boundary, pr.j)
            # The wall row balances its Laplacian flux −G·B (B ∝ κ for hl) against the pair
            # terms; the weight 4κ (2 at κ = ½) makes the hydrostatic solution exact for any κ.
            w_b = 4.0 * params.kappa if model.laplacian == "hl" else 2.0
            pw = jnp.where(boundary[:, None] == bj, 1.0, jnp.where(boundary[:, None], w_b, 0.0))
            # A wall group that is not solved for (on the free surface: a wall at the water
            # line) carries no flux: its pair terms stay in the fluid rows, or nothing would
            # stop the fluid there from flowing into the wall.
            held = ops.gather(unknown[wall_of_j], pr.j)
            pw = jnp.where(~boundary[:, None] & bj & ~held, 1.0, pw)
        else:
            pw = None
        source = ops.hs_source(ops.density_rate(pr, u_star, pn.m, pw), rho0, dt)
        if model.ecs:
            # dummies have a truncated density by construction: no ECS there
            source = source + jnp.where(dummy, 0.0, ops.ecs_source(e, d_n, dt))
        if model.density_relaxation > 0:
            source = source + jnp.where(
                fluid, ops.density_relaxation_source(e, model.density_relaxation, dt), 0.0
            )
        a = ops.laplacian_weights(
            pr, model.laplacian, m=pn.m, rho=rho_s, rho0=rho0, kappa=params.kappa, h=h
        )
        if lump:
            # Boundary groups couple only through the fluid: a wall row is then a pure Neumann
            # row, and groups that share no fluid neighbour (the corner block and the side
            # walls, say) exchange no spurious flux. A group that touches no fluid is Dirichlet.
            a = jnp.where(boundary[:, None] & bj, 0.0, a)
            contact = jnp.sum(jnp.where(ops.gather(fluid, pr.j), a, 0.0), axis=1)
            contact = contact + jax.ops.segment_sum(
                jnp.where(dummy, contact, 0.0), wall_of_j, contact.shape[0]
            )
            unknown = unknown & (solved | (contact > 0))
        else:
            a = jnp.where(ops.gather(ppe_j, pr.j), a, 0.0)
        mirror = None
        if model.surface_mirror:
            # rows whose support reaches past the free surface: mirror particles beyond it carry
            # p = −p_i (the linear continuation through p = 0), adding 2·a_missing to the diagonal
            near = solved & ~surface & jnp.any(ops.gather(surface, pr.j) & pr.valid, axis=1)
            a_full = params.kappa * (pn.m / rho0) * lat_hl / rho0
            a_miss = jnp.maximum(a_full - jnp.sum(jnp.where(pr.valid, a, 0.0), axis=1), 0.0)
            mirror = jnp.where(near, 2.0 * a_miss, 0.0)
        system = ppe.System(a=a, j=pr.j, unknown=unknown, group=wall_of_j, dummy=dummy, lump=lump,
                            mirror=mirror)
        offset = (
            ppe.dummy_offset(r_star, dummy, wall_of_j, g, rho0)
            if has_dummies
            else jnp.zeros_like(pn.p)
        )
        if has_body and not passive:  # a body dummy follows its wall particle's acceleration
            a_pts = jnp.zeros_like(pn.r).at[body_idx].set(rigid.point_acceleration(state.body))
            b_rel = g - a_pts[wall_of_j]
            off_b = rho0 * jnp.sum((r_star - r_star[wall_of_j]) * b_rel, axis=1)
            offset = jnp.where(jnp.asarray(body_dummy_np), off_b, offset)
        if has_walls:
            # dry boundary is Dirichlet at the fluid's continued pressure (lagged to p^n)
            dry = boundary & ~unknown[wall_of_j]
            # the fluid's pressure gradient at r*: p^n for the PPE's Dirichlet values (lagged),
            # p^{n+1} for the corrector; V = m/ρ0 and L from every neighbour
            vol0 = pn.m / rho0
            m_cont = ops.correction_matrix(pr, vol0)
            l_cont, _ = gc_renormalisation(m_cont, model.det_min)

            def fluid_gradient(p_):
                return ops.difference_gradient(pr, p_, vol0, l_cont)

            p_cont = ppe.dry_wall_pressure(
                pn.p, r_star, pr.w, pr.j, fluid, dry, fluid_gradient(pn.p)
            )
            offset = jnp.where(dry, p_cont, offset)
        p_new, info = ppe.solve(system, source, offset, pn.p, tol=tol, maxiter=physics.cg_maxiter)
        if model.clamp_negative:
            p_new = jnp.maximum(p_new, 0.0)

        # 5: corrector, gradient at r* (walls/dummies carry ρ0: their summation density is
        # truncated at the outer layer and would inflate p_j/ρ_j²)
        gc = model.gradient == "gc"
        rho_g = jnp.where(solved, rho_s, rho0)
        const_rho = model.surface_mirror or (gc and model.gc_density == "rho0")
        if const_rho:
            rho_g = jnp.full_like(rho_s, rho0)
        vol = pn.m / rho_g
        # with V = m/ρ0 the walls' continuation has already summed this M
        mmat = m_cont if (const_rho and has_walls) else ops.correction_matrix(pr, vol)
        lmat, det = renormalise(mmat)
        if model.surface_mirror:  # the mirror completes the support: the full-lattice L
            c_full = (pn.m / rho0) * lat_m
            l_full = jnp.eye(2, dtype=lmat.dtype)[None] / c_full[:, None, None]
            lmat = jnp.where(near[:, None, None], l_full, lmat)
        p_grad = p_new
        if has_walls:
            p_grad = ppe.dry_wall_pressure(
                p_new, r_star, pr.w, pr.j, fluid, dry, fluid_gradient(p_new)
            )
        # ⟨∇p/ρ⟩_i = Σ_j c_ij L_i∇_iW_ij: the pair terms are kept so that a body takes exactly
        # the momentum the fluid receives from its particles
        if gc and model.gc_density != "summation":
            coef = gc_pair_coefficients(pr, p_grad, volume=vol, rho_i=rho_g)
        elif gc:
            coef = gc_summation_coefficients(pr, p_grad, rho_g, pn.m)
        else:
            coef = ops.cisph_pair_coefficients(pr, p_grad, rho_g, pn.m)
        gw = ops.corrected_grad_w(pr, lmat)
        grad_p = jnp.sum(coef[..., None] * gw, axis=1)
        u_new = jnp.where(solved[:, None], u_star - dt * grad_p, u_star)
        r_new = jnp.where(solved[:, None], pn.r + dt * u_new, pn.r)
        if has_body:  # --- rigid body: Newton's law with the fluid's pressure force (SPEC §9.3)
            if passive:
                force, torque = rigid.passive_force(
                    grad_p, pn.m, body=body_j, r=r_star, centre=body_pred.centre
                )
            else:
                force, torque = rigid.reaction_force(
                    coef, gw, pn.m, j=pr.j, body=body_j, fluid=fluid, r=r_star,
                    centre=body_pred.centre,
                )
            body_new = rigid.advance(state.body, body, force, torque, g, dt)
            rb, ub = rigid.kinematics(body_new)
            r_new = r_new.at[body_idx].set(rb)
            u_new = u_new.at[body_idx].set(ub)
        else:
            body_new = state.body

        # 6: DS
        ds_frac = jnp.asarray(0.0, dtype)
        if model.ds:
            res = dynamic_stabilizer(
                r_new,
                u_new,
                j=pr.j,
                r_ref=r_star,
                movable=fluid,
                rho_ref=jnp.full_like(rho_s, rho0),
                m=pn.m,
                d0=pn.d0,
                dt=dt,
                alpha=params.alpha_ds,
                cutoff=2.0 * h,
                direction=model.ds_direction,
            )
            r_new, u_new, ds_frac = res.r, res.u, res.active_fraction
            if has_body:  # the body takes the reaction of DS on the fluid next to it
                body_new = rigid.apply_impulse(
                    body_new, body, res.reaction, body=body_j, r=r_new, dt=dt
                )
                rb, ub = rigid.kinematics(body_new)
                r_new = r_new.at[body_idx].set(rb)
                u_new = u_new.at[body_idx].set(ub)

        if model.shifting > 0:
            r_new = particle_shift(
                r_new,
                u_new,
                pr=ops.make_pairs(r_new, nbrs.idx, h),
                volume=vol,
                surface=surface,
                movable=fluid,
                h=h,
                dt=dt,
                coefficient=model.shifting,
                max_shift=0.1 * dx,
            )

        new = Particles(
            r=r_new, u=u_new, p=p_new, rho=rho_s, m=pn.m, kind=pn.kind, d0=pn.d0, surface=surface
        )
        new = jax.tree_util.tree_map(lambda a_, b_: jnp.where(active, a_, b_), new, pn)
        t_new = jnp.where(active, t + dt, t)
        out = SimState(particles=new, t=t_new, step=state.step + active.astype(state.step.dtype))
        if has_body:
            body_new = jax.tree_util.tree_map(
                lambda a_, b_: jnp.where(active, a_, b_), body_new, state.body
            )
            out = out._replace(body=body_new)
        finite = jnp.all(jnp.isfinite(new.r)) & jnp.all(jnp.isfinite(new.u))
        finite = finite & jnp.all(jnp.isfinite(new.p))
        speed = jnp.max(jnp.where(fluid, jnp.linalg.norm(new.u, axis=1), 0.0))
        step_info = StepInfo(
            t=t_new,
            dt=jnp.where(active, dt, 0.0),
            cg_iters=info.iterations,
            cg_residual=info.residual,
            cg_converged=info.converged | ~active,
            n_surface=jnp.sum(surface),
            max_speed=speed,
            ds_active_fraction=ds_frac,
            min_det_m=jnp.min(jnp.where(fluid, det, jnp.inf)),
            finite=finite,
        )
        return out, nbrs, step_info, probe_values(new, out.body)

    step.probe_values = probe_values
    step.time_step = time_step
    return step
