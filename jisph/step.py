"""The CISPH-HS-HL-ECS time step n → n+1 as a pure function (docs/method.md §4).

:func:`make_step` composes the stages of :mod:`jisph.stages` for a
:class:`~jisph.model.Model` (which gradient, which post-corrector transforms) and a
:class:`~jisph.physics.Physics` description of the scene (only what the scene has: walls,
gravity, viscosity). The result is a pure function of ``(state, neighbours, model)`` ready
for ``jit``/``lax.scan``/``vmap``/``grad``: the model passed to it supplies the traced
parameters (its leaves), the model it was built for the static choices.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax_md.partition import PEC

from jisph import assembly as asm
from jisph import coarse, energy, ppe, projection, rigid
from jisph import operators as ops
from jisph import stages as sg
from jisph import timecontrol as tc
from jisph.kernel import lattice_sums
from jisph.model import Model
from jisph.neighbours import NeighbourSearch
from jisph.physics import FLUID_QUANTITIES, Physics, Probe
from jisph.probes import make_probe_values
from jisph.state import Particles, SimState, StepInfo
from jisph.transforms import dynamic_stabilizer
from jisph.transforms.shifting import particle_shift

PACK_MIN_PARTICLES = 4000
#: ``cg_preconditioner="auto"`` is two-level from this many particles (docs/method.md §5.5): it
#: takes 0.84× Jacobi's wall time per step at 4 739 particles but 0.91× at 1 504, within this
#: CPU's noise, so smaller scenes keep Jacobi
TWO_LEVEL_MIN_PARTICLES = 4_000

__all__ = ["FLUID_QUANTITIES", "PACK_MIN_PARTICLES", "TWO_LEVEL_MIN_PARTICLES", "Physics",
           "Probe", "make_step", "resolve_preconditioner"]


def resolve_preconditioner(name: str, n_particles: int) -> str:
    """The preconditioner ``name`` stands for in a scene of ``n_particles`` (``"auto"``:
    two-level from TWO_LEVEL_MIN_PARTICLES on, Jacobi below)."""
    if name != "auto":
        return name
    return "two-level" if n_particles >= TWO_LEVEL_MIN_PARTICLES else "jacobi"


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
    """Build ``step(state, nbrs, model) -> (state, nbrs, info, probe_values)``.

    The step's ``model`` must be ``model`` up to its parameters' values (checked when traced).

    kind: the particle kinds, fixed for the run (they decide what code is built);
    wall_of: for each dummy, its nearest wall particle (docs/method.md §6.2); probes: what to
    record; t_end: if given, the last step is shortened to land on it and later steps do
    nothing; the step's own ``end`` argument overrides it, and may be traced (one executable
    for every end time). neighbour_update: ``(r, nbrs) -> nbrs`` used instead of
    ``search.update`` (r unshifted, [m]); jisph.ensemble passes one that decides
    rebuild-or-not once for a vmapped batch. body: the rigid body's static description,
    required when kind has BODY particles (then ``state.body`` carries its traced state, see
    :mod:`jisph.rigid`).
    pack_pairs: pack the pairs inside the support 2h into fewer slots once per step, for the
    PPE, the corrector and DS (the skinned list has ~2.5× more slots than pairs inside 2h, and
    the PCG solve is most of a step). None: pack from PACK_MIN_PARTICLES particles on; below,
    the packing's scatter costs more than it saves (measured: experiments/packing_crossover.py).
    """
    lay = sg.make_layout(kind, wall_of, body)
    if model.projection == "exact" and (lay.has_walls or lay.has_body):
        # with the wall rows its GMRES does not converge (docs/method.md §5.8)
        raise ValueError("projection = 'exact' is built for scenes without walls or bodies "
                         "(docs/method.md §5.8); this scene has "
                         + ("walls" if lay.has_walls else "a body"))
    update_nbrs = search.update if neighbour_update is None else neighbour_update
    h = model.h_over_dx * physics.dx
    rho0 = physics.rho0
    dx = physics.dx
    tol = physics.cg_tol if physics.cg_tol is not None else _default_tol(dtype)
    gravity = physics.gravity
    nu = physics.nu + model.nu_num  # the model's numerical viscosity adds to the fluid's
    lattice = lattice_sums(model.h_over_dx, dx) if model.surface_mirror else None
    probe_values = make_probe_values(
        tuple(probes), fluid=lay.fluid, in_ppe=lay.in_ppe, h=h, rho0=rho0,
        has_body=lay.has_body, dtype=dtype,
    )
    lump = lay.has_dummies and model.wall_rows == "lumped"
    reach = search.cutoff + search.skin
    if pack_pairs is None:
        pack_pairs = len(lay.kind) >= PACK_MIN_PARTICLES
    n_ppe = int(np.sum(np.asarray(lay.in_ppe)))
    preconditioner = resolve_preconditioner(physics.cg_preconditioner, len(lay.kind))
    grid = None
    if preconditioner == "two-level":
        grid = coarse.coarse_grid(search.origin, search.box, cell=physics.cg_coarse_cell * dx,
                                  n_ppe=n_ppe, dx=dx)

    def body_force(t):
        if gravity is None:
            return jnp.zeros(2, dtype=dtype)
        return jnp.asarray(gravity(t), dtype=dtype)

    def time_step(p: Particles, t):
        """(Δt, what limited it: an index in timecontrol.LIMITS)."""
        if physics.dt is not None:
            return jnp.asarray(physics.dt, dtype), jnp.asarray(3)
        return tc.time_step(p.u, lay.fluid, None if gravity is None else body_force(t),
                            courant=model.courant, dx=dx, h=h, nu=nu, dt_max=physics.dt_max)

    def landing(t, dt_nominal, end):
        if end is None:
            return jnp.asarray(True), dt_nominal
        return tc.land_on_end(t, dt_nominal, end, dtype)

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

    def solve_pressure(pr, pn, u_star, r_star, rho_s, surface, e, d_n, g, dt, params: Model,
                       body_st, grad_of):
        """PPE assembly and solve at r*; returns (p^{n+1}, solve info, continuation, mirror
        rows). grad_of(p, wc, near): the corrector's ⟨∇p/ρ⟩ (for the further passes)."""
        a = ops.laplacian_weights(
            pr, model.laplacian, m=pn.m, rho=rho_s, rho0=rho0, kappa=params.kappa_value, h=h
        )
        near = mirror = None
        if model.surface_mirror:
            near, mirror = asm.mirror_diagonal(pr, a, surface, pn.m, lay, kappa=params.kappa_value,
                                               rho0=rho0, lattice_hl=lattice["d2w_minus_f"])
        dummies = asm.dummy_offsets(r_star, g, lay, body_st, rho0=rho0)
        normals = normal_rows = approach = None
        walls_n = model.wall_source == "normal"
        hull_n = lay.has_body and model.hull_source() == "normal"
        kinematic = lay.has_walls and model.wall_continuation == "kinematic"
        # once per step: the second solve reuses them
        wall_n = asm.wall_normals(pr, lay) if kinematic or (lump and (walls_n or hull_n)) else None
        if lump and (walls_n or hull_n):
            normals = wall_n
            normal_rows = lay.boundary & jnp.where(lay.body, hull_n, walls_n)
        if kinematic:
            approach = asm.approach_increment(pr, pn.u, dt, lay, rho0=rho0, surface=surface,
                                              normals=wall_n)

        def system_for(unknown):
            pw = (asm.lumped_pair_weights(pr, unknown, lay, laplacian=model.laplacian,
                                          kappa=params.kappa_value) if lump else None)
            extra = mirror
            if model.ppe_self_term != "none":  # §5.7: the self term's divergence, on the diagonal
                own = sg.self_term_diagonal(pr, rho_s, pn.m, lay, lay.solved & unknown,
                                            mode=model.ppe_self_term, rho0=rho0,
                                            det_min=model.det_min, det_blend=model.det_blend)
                extra = own if mirror is None else mirror + own
            return pw, asm.ppe_system(pr, a, unknown, lay, lump=lump, mirror=extra)

        def source_for(u, pw, *, first: bool):
            return asm.ppe_source(pr, u, pn, e, d_n, dt, lay, rho0=rho0, pair_weight=pw,
                                  ecs=model.ecs and first,
                                  density_relaxation=model.density_relaxation if first else 0.0,
                                  g=g, wall_flux=model.wall_flux, normals=normals,
                                  normal_rows=normal_rows)

        def offset_for(wc):
            """c: the dummies' offsets, and the dry boundary's continued pⁿ (Dirichlet)."""
            if wc is None:
                return dummies
            return jnp.where(wc.dry, asm.continue_pressure(wc, pr, pn.p, r_star, lay), dummies)

        coarse_of = None if grid is None else (grid.cells(r_star), grid)

        def solve_for(unknown, x0):
            """(p, solve info, continuation, lumped pair weights, system, offset)."""
            pw, system = system_for(unknown)
            source = source_for(u_star, pw, first=True)
            wc = None
            if lay.has_walls:  # dry boundary is Dirichlet at the fluid's continued pressure (p^n)
                wc = asm.wall_continuation(pr, pn.m, system.unknown, lay, rho0=rho0,
                                           det_min=model.det_min, g=g, body_state=body_st,
                                           mode=model.wall_continuation, approach=approach)
            offset = offset_for(wc)
            p_new, info = ppe.solve(system, source, offset, x0, tol=tol,
                                    maxiter=physics.cg_maxiter, mean_of=lay.fluid,
                                    preconditioner=preconditioner,
                                    warm_start=physics.cg_warm_start, coarse=coarse_of)
            return p_new, info, wc, pw, system, offset

        unknown = asm.ppe_unknowns(pr, surface, lay, wall_contact=model.wall_contact)
        p_new, info, wc, pw, system, offset = solve_for(unknown, pn.p)
        if lay.has_walls and model.wall_contact == "compressive":
            # one pass of the active set p_wall >= 0: release the walls that pull, solve again
            pull = asm.pulling_walls(p_new, unknown, pr, surface, lay)
            again = jnp.any(pull)
            first = info
            kept = (p_new, info, wc, pw, system, offset)
            p_new, info, wc, pw, system, offset = jax.lax.cond(
                again, lambda: solve_for(unknown & ~pull, p_new), lambda: kept)
            info = info._replace(
                iterations=info.iterations + jnp.where(again, first.iterations, 0))
        if model.projection_passes > 1:
            # §5.8: the same operator, for the divergence the corrected velocity still carries
            zero = jnp.zeros_like(p_new)
            for _ in range(model.projection_passes - 1):
                u_now = jnp.where(lay.solved[:, None], u_star - dt * grad_of(p_new, wc, near),
                                  u_star)
                dp, more = ppe.solve(system, source_for(u_now, pw, first=False), zero, zero,
                                     tol=tol, maxiter=physics.cg_maxiter, mean_of=lay.fluid,
                                     preconditioner=preconditioner, warm_start=False,
                                     coarse=coarse_of)
                p_new = p_new + dp
                info = info._replace(iterations=info.iterations + more.iterations,
                                     converged=info.converged & more.converged,
                                     residual=jnp.maximum(info.residual, more.residual))
        if model.projection == "exact":  # §5.8: the source of the corrected velocity vanishes
            def left_over(x):
                """Pᵀ S(u* − Δt G p) on the unknown rows, p = P x + c: affine in x."""
                p = ppe.expand_solution(system, x, offset)
                u = jnp.where(lay.solved[:, None], u_star - dt * grad_of(p, wc, near), u_star)
                return jnp.where(system.unknown,
                                 ppe.restrict(system, source_for(u, pw, first=True)), 0.0)

            _, precond = ppe.operator_and_preconditioner(
                system, ppe.isolated_components(system), preconditioner, coarse_of)
            x, residual = projection.exact_solve(system.unknown, left_over, p_new,
                                                 precond=precond, tol=tol)
            p_new = ppe.expand_solution(system, x, offset)
            info = info._replace(residual=residual, converged=residual <= 10 * tol)
        if model.clamp_negative:
            p_new = jnp.maximum(p_new, 0.0)
        return p_new, info, wc, near

    def step(state: SimState, nbrs, params: Model, end=t_end):
        if not model.same_scheme(params):
            raise ValueError(f"the step was built for {model.describe()} ({model.name}); it got "
                             f"{params.describe()} ({params.name}), which differs in more than "
                             "its parameters' values")
        pn = state.particles
        t = state.t
        dt_nominal, dt_limit = time_step(pn, t)
        active, dt = landing(t, dt_nominal, end)
        fastest = jnp.argmax(jnp.where(lay.fluid, jnp.linalg.norm(pn.u, axis=1), -1.0))

        # 0–1: neighbours and ECS ingredients at level n (three passes: not worth packing)
        nbrs = update_nbrs(pn.r, nbrs)
        pr_n = ops.make_pairs(pn.r, nbrs.idx, h)
        rho_n, e, d_n = sg.ecs_ingredients(pr_n, pn, beta=params.beta, rho0=rho0, h=h)

        # 2: predictor (a moving wall moves with its level-n velocity; a passive body as fluid)
        g = body_force(t)
        u_star, r_star = sg.predictor(pr_n, pn, rho_n, g, dt, nu=nu, h=h, solved=lay.solved)
        body_pred = None
        if lay.has_body:
            body_pred = rigid.predict(state.body, dt)
            if not lay.passive:
                r_star, u_star = sg.place_body(r_star, u_star, body_pred, lay)

        # 3: neighbours, density and free surface at r*
        nbrs = update_nbrs(r_star, nbrs)
        pr, nbrs = support_pairs(r_star, nbrs)
        rho_s, surface = sg.density_and_surface(pr, pn.m, lay, beta=params.beta, rho0=rho0,
                                                h=h, surface_divr=model.surface_divr,
                                                surface_divr_body=model.surface_divr_body,
                                                surface_divr_dry=model.surface_divr_dry,
                                                surface_rho_deep=model.surface_rho_deep,
                                                surface_rho_deep_gate=model.surface_rho_deep_gate,
                                                p_prev=pn.p)

        def gradient(p, wc, near):
            """(the pressure with the dry boundary continued, the corrector's Correction)."""
            p_grad = p if wc is None else asm.continue_pressure(wc, pr, p, r_star, lay)
            return p_grad, sg.pressure_gradient(
                pr, p, p_grad, rho_s, pn.m, lay, model, rho0=rho0,
                m_cont=None if wc is None else wc.m_cont, near=near,
                lattice_m=None if lattice is None else lattice["moment"],
            )

        # 4: PPE for p^{n+1}
        p_new, info, wc, near = solve_pressure(
            pr, pn, u_star, r_star, rho_s, surface, e, d_n, g, dt, params, state.body,
            grad_of=lambda p, wc_, near_: gradient(p, wc_, near_)[1].grad_p)

        # 5: corrector, gradient at r*
        p_grad, corr = gradient(p_new, wc, near)
        u_new, r_new = sg.corrector(pn, u_star, corr.grad_p, dt, lay.solved)
        body_new = state.body
        if lay.has_body:
            body_new = sg.body_stage(state.body, body, corr, pr, pn.m, r_star,
                                     body_pred.centre, g, dt, lay, p_grad=p_grad,
                                     reaction=(model.body_reaction if model.gradient == "gc"
                                               else "pairs"))
            r_new, u_new = sg.place_body(r_new, u_new, body_new, lay)

        # 6: DS (docs/method.md §8)
        ds_frac = jnp.asarray(0.0, dtype)
        if model.ds:
            res = dynamic_stabilizer(
                r_new, u_new, j=pr.j, r_ref=r_star, movable=lay.fluid,
                rho_ref=jnp.full_like(rho_s, rho0), m=pn.m, d0=pn.d0, dt=dt,
                alpha=params.alpha_ds, cutoff=2.0 * h, direction=model.ds_direction,
                width=model.ds_width,
            )
            r_new, u_new, ds_frac = res.r, res.u, res.active_fraction
            if lay.has_body:  # the body takes the reaction of DS on the fluid next to it
                body_new = rigid.apply_impulse(
                    body_new, body, res.reaction, body=lay.body, r=r_new, dt=dt
                )
                r_new, u_new = sg.place_body(r_new, u_new, body_new, lay)

        if model.shifting > 0:
            r_new = particle_shift(
                r_new, u_new, pr=ops.make_pairs(r_new, nbrs.idx, h),
                volume=corr.volume, surface=surface,
                movable=lay.fluid, h=h, dt=dt, coefficient=model.shifting, max_shift=0.1 * dx,
            )

        new = Particles(
            r=r_new, u=u_new, p=p_new, rho=rho_s, m=pn.m, kind=pn.kind, d0=pn.d0, surface=surface
        )
        new = jax.tree_util.tree_map(lambda a_, b_: jnp.where(active, a_, b_), new, pn)
        t_new = jnp.where(active, t + dt, t)
        out = SimState(particles=new, t=t_new, step=state.step + active.astype(state.step.dtype))
        if lay.has_body:
            body_new = jax.tree_util.tree_map(
                lambda a_, b_: jnp.where(active, a_, b_), body_new, state.body
            )
            out = out._replace(body=body_new)
        finite = jnp.all(jnp.isfinite(new.r)) & jnp.all(jnp.isfinite(new.u))
        finite = finite & jnp.all(jnp.isfinite(new.p))
        speed = jnp.max(jnp.where(lay.fluid, jnp.linalg.norm(new.u, axis=1), 0.0))
        body_now = out.body if lay.has_body else None
        body_was = state.body if lay.has_body else None
        spec = body if lay.has_body else None
        ke = energy.kinetic_energy(new.u, pn.m, lay.fluid, body=body_now, spec=spec)
        work = energy.body_force_work(g, jnp.where(active, dt, 0.0), pn.r, new.r, pn.u, new.u,
                                      pn.m, lay.fluid, body0=body_was, body1=body_now, spec=spec)
        step_info = StepInfo(
            t=t_new,
            dt=jnp.where(active, dt, 0.0),
            cg_iters=info.iterations,
            cg_residual=info.residual,
            cg_converged=info.converged | ~active,
            n_surface=jnp.sum(surface),
            max_speed=speed,
            ds_active_fraction=ds_frac,
            min_det_m=jnp.min(jnp.where(lay.fluid, corr.det, jnp.inf)),
            finite=finite,
            dt_nominal=jnp.where(active, dt_nominal, 0.0),
            dt_limit=dt_limit,
            fastest=fastest,
            n_isolated=info.isolated,
            kinetic_energy=ke,
            body_force_work=work,
        )
        return out, nbrs, step_info, probe_values(new, out.body)

    return step
