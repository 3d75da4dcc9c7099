"""The pressure Poisson equation: free surface, wall rows and a matrix-free PCG (docs/method.md
§5.5, §6).

Unknowns are fluid and wall particles that are not on the free surface. Surface particles
are Dirichlet p = 0 and drop out of interior rows; dummies are not part of the system and get
a hydrostatic extrapolation after the solve. The operator K = −A is symmetric positive
definite after the Dirichlet elimination, so preconditioned CG applies (Jacobi, or the
two-level cycle of :mod:`jisph.coarse`). The solve is
wrapped in ``lax.custom_linear_solve``: its derivative is another (transposed) solve, never
an unrolled loop.

A connected set of unknowns with no Dirichlet row in reach (a closed box full of fluid, a
pocket trapped under a body) makes K singular: its pressure is fixed only up to a constant.
:func:`isolated_components` finds such sets inside the step by label propagation over the
stencil, and the solve gives each of them the mean-pressure constraint (docs/method.md §5.6):
the component's mean source is removed (an incompressible closed volume cannot change), a
rank-one term makes K definite on it, and its mean pressure is kept at the previous step's.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array, lax

from jisph import coarse as cs
from jisph.operators import gather
from jisph.physics import SOLVE_PRECONDITIONERS
from jisph.state import Kind


class SolveInfo(NamedTuple):
    iterations: Array
    residual: Array  # ‖b − Kx‖ / ‖b‖
    converged: Array
    isolated: Array  # connected sets of unknowns without a Dirichlet row (docs/method.md §5.6)


class Components(NamedTuple):
    """Connected sets of PPE unknowns: label (N,), the smallest unknown index of each
    particle's set (N for non-unknowns); isolated (N,): in a set with no Dirichlet row in
    reach; count: how many such sets; size (N,): each isolated particle's set size."""

    label: Array
    isolated: Array
    count: Array
    size: Array


def free_surface(rho: Array, kind: Array, beta, rho0: float) -> Array:
    """Surface flag ρ*_i < β ρ0 for PPE particles (fluid, wall, body) (docs/method.md §6.1)."""
    return (rho < beta * rho0) & in_ppe(kind)


def in_ppe(kind: Array) -> Array:
    """Particles that take part in the PPE stencil (everything but dummies)."""
    return kind != Kind.DUMMY


class System(NamedTuple):
    """The reduced PPE system.

    a: (N, K) symmetric pair weights of the Laplacian over *all* pairs; j: neighbour index;
    unknown: rows solved for (fluid and wall particles off the free surface);
    group: each dummy's wall particle (itself for every other particle); dummy: dummy flag.

    With ``lump`` the dummies are slaved to their wall particle, p_d = p_w + c_d (the
    docs/method.md §6.2
    extrapolation), and their rows are added to the wall's row: K_red = Pᵀ K P. This keeps K
    symmetric and makes the wall rows carry the whole boundary flux; without it the dummy
    columns are dropped (a truncated, Neumann-like wall row).
    """

    a: Array
    j: Array
    unknown: Array
    group: Array
    dummy: Array
    lump: bool
    mirror: Array | None = None  # (N,) extra diagonal: the surface mirror, the CISPH self term


# lump chooses the operator's form, so it is static: a System passed into jit or vmap keeps it
# a Python bool (a NamedTuple's fields would otherwise all be traced leaves)
jax.tree_util.register_pytree_node(
    System,
    lambda s: ((s.a, s.j, s.unknown, s.group, s.dummy, s.mirror), s.lump),
    lambda lump, c: System(a=c[0], j=c[1], unknown=c[2], group=c[3], dummy=c[4], lump=lump,
                           mirror=c[5]),
)


def _expand(sys: System, x: Array) -> Array:
    """P x: unknowns as they are, each dummy its wall's value, Dirichlet rows 0."""
    xu = jnp.where(sys.unknown, x, 0.0)
    return xu[sys.group] if sys.lump else xu


def restrict(sys: System, z: Array) -> Array:
    """Pᵀ z: each dummy's row added to its wall's (the lumped rows), z as it is without."""
    if not sys.lump:
        return z
    return z + jax.ops.segment_sum(jnp.where(sys.dummy, z, 0.0), sys.group, z.shape[0])


def full_laplacian(a: Array, j: Array, y: Array) -> Array:
    """(K y)_i = Σ_j a_ij (y_i − y_j) for every particle."""
    return jnp.sum(a, axis=1) * y - jnp.sum(a * gather(y, j), axis=1)


def isolated_components(sys: System) -> Components:
    """The connected sets of unknowns of ``sys`` that no Dirichlet row reaches (docs/method.md
    §5.6), by min-label propagation with pointer jumping over the stencil's pairs."""
    n = sys.unknown.shape[0]
    idx = jnp.arange(n)
    owner = sys.group if sys.lump else idx  # a lumped dummy's row belongs to its wall's row
    unknown_x = _expand(sys, sys.unknown.astype(jnp.int32)) > 0
    row_ok = sys.unknown[owner]
    near = (sys.a != 0) & row_ok[:, None] & (sys.j < n)
    edge = near & gather(unknown_x, sys.j)
    target = gather(owner, sys.j)
    anchored = jnp.any(near & ~gather(unknown_x, sys.j), axis=1)
    if sys.mirror is not None:
        anchored = anchored | (sys.mirror > 0)
    anchored = jnp.zeros(n, bool).at[owner].max(anchored)
    lab0 = jnp.where(sys.unknown, idx, n)

    def sweep(lab):
        # neighbour lists are symmetric, so gathering covers both directions of a pair; only
        # a lumped dummy's pairs are seen from the dummy's row and must reach its wall's row
        cand = jnp.min(jnp.where(edge, gather(lab, target), n), axis=1)
        new = lab.at[owner].min(cand) if sys.lump else jnp.minimum(lab, cand)
        return jnp.where(sys.unknown, new[jnp.minimum(new, n - 1)], n)

    def cond(s):
        return s[1]

    def body(s):
        lab, _ = s
        new = sweep(lab)
        return new, jnp.any(new != lab)

    label, _ = lax.while_loop(cond, body, (lab0, jnp.asarray(True)))
    safe = jnp.minimum(label, n - 1)
    has_anchor = jnp.zeros(n, bool).at[safe].max(anchored & sys.unknown)
    isolated = sys.unknown & ~has_anchor[safe]
    size = jax.ops.segment_sum(isolated.astype(jnp.int32), safe, n)[safe]
    count = jnp.sum(isolated & (label == idx))
    return Components(label=label, isolated=isolated, count=count,
                      size=jnp.where(isolated, size, 0))


def _component_mean(comp: Components, x: Array, among: Array | None = None) -> Array:
    """Each isolated particle's set mean of x (0 elsewhere); with ``among`` (N,) bool, the
    mean over the set's members that are ``among`` (over all members where none is)."""
    n = x.shape[0]
    safe = jnp.minimum(comp.label, n - 1)
    if among is None:
        total = jax.ops.segment_sum(jnp.where(comp.isolated, x, 0.0), safe, n)[safe]
        return jnp.where(comp.isolated, total / jnp.maximum(comp.size, 1), 0.0)
    sel = comp.isolated & among
    count = jax.ops.segment_sum(sel.astype(x.dtype), safe, n)[safe]
    total = jax.ops.segment_sum(jnp.where(sel, x, 0.0), safe, n)[safe]
    mean_sel = total / jnp.maximum(count, 1)
    return jnp.where(count > 0, mean_sel, _component_mean(comp, x))


def make_operator(sys: System, comp: Components | None = None):
    """K_red x (SPD), and its diagonal for Jacobi. Non-unknown rows are the identity. With
    ``comp``, each isolated set gets the rank-one term s_c 1 1ᵀ/n_c (s_c its mean diagonal),
    which makes K definite there without changing its solution of zero set mean."""
    weight = None

    def matvec(x: Array) -> Array:
        z = restrict(sys, full_laplacian(sys.a, sys.j, _expand(sys, x)))
        if sys.mirror is not None:
            z = z + sys.mirror * x
        if weight is not None:
            z = z + lax.cond(comp.count > 0, lambda: weight * _component_mean(comp, x),
                             lambda: jnp.zeros_like(z))
        return jnp.where(sys.unknown, z, x)

    if sys.lump:
        cross = jnp.where(gather(sys.group, sys.j) != sys.group[:, None], sys.a, 0.0)
    else:
        cross = sys.a
    diag = restrict(sys, jnp.sum(cross, axis=1))
    if sys.mirror is not None:
        diag = diag + sys.mirror
    if comp is not None:
        weight = lax.stop_gradient(jnp.where(comp.isolated, _component_mean(comp, diag), 0.0))
        diag = diag + weight / jnp.maximum(comp.size, 1)
    return matvec, jnp.where(sys.unknown, diag, 1.0)


def reduce_rhs(sys: System, source: Array, offset: Array) -> Array:
    """Right-hand side of K_red x = Pᵀ(−S − K c) for Σ_j a_ij (p_j − p_i) = S_i, p = Px + c."""
    b = -source - full_laplacian(sys.a, sys.j, offset)
    return jnp.where(sys.unknown, restrict(sys, b), 0.0)


def expand_solution(sys: System, x: Array, offset: Array) -> Array:
    """Full pressure p = P x + c (dummies get their wall's value plus the offset c)."""
    return _expand(sys, x) + offset


def pcg(matvec, b: Array, x0: Array, precond, *, tol: float, maxiter: int):
    """Preconditioned conjugate gradients (``precond``: r ↦ M⁻¹r, symmetric positive
    definite); stops at ‖r‖ ≤ tol‖b‖ or maxiter."""
    bnorm = jnp.sqrt(jnp.vdot(b, b))
    tiny = jnp.finfo(b.dtype).tiny
    thresh = tol * jnp.maximum(bnorm, tiny)
    r = b - matvec(x0)
    z = precond(r)
    state = (x0, r, z, jnp.vdot(r, z), jnp.asarray(0, jnp.int32))

    def cond(s):
        _, r, _, _, k = s
        return (jnp.sqrt(jnp.vdot(r, r)) > thresh) & (k < maxiter)

    def body_cg(s):
        x, r, p_dir, rz, k = s
        ap = matvec(p_dir)
        pap = jnp.vdot(p_dir, ap)
        alpha = rz / jnp.where(pap != 0, pap, tiny)
        x = x + alpha * p_dir
        r = r - alpha * ap
        z = precond(r)
        rz_new = jnp.vdot(r, z)
        p_dir = z + (rz_new / jnp.where(rz != 0, rz, tiny)) * p_dir
        return x, r, p_dir, rz_new, k + 1

    x, r, _, _, k = lax.while_loop(cond, body_cg, state)
    res = jnp.sqrt(jnp.vdot(r, r)) / jnp.maximum(bnorm, tiny)
    return x, SolveInfo(iterations=k, residual=res, converged=res <= tol,
                        isolated=jnp.asarray(0, jnp.int32))


def two_level(sys: System, comp: Components, matvec, dinv: Array, cells: Array,
              grid: cs.CoarseGrid, *, sweeps: int = 0):
    """The two-level preconditioner of ``sys`` (docs/method.md §5.5): aggregates are the
    unknowns of each cell of ``grid`` (``cells`` (N,), each particle's cell), the isolated
    sets of ``comp`` left to the smoother."""
    include = sys.unknown & ~comp.isolated
    row = cs.aggregate(cells, include, grid.capacity, grid.n_cells)
    slot = row[sys.group] if sys.lump else row  # a lumped dummy sits in its wall row's slot
    ac = cs.coarse_operator(sys.a, sys.j, slot, row, grid.capacity, sys.mirror)
    agg = cs.Aggregation(row=row, factor=cs.factor(lax.stop_gradient(ac)),
                         capacity=grid.capacity)
    return cs.v_cycle(matvec, dinv, agg, sweeps=sweeps)


def operator_and_preconditioner(sys: System, comp: Components, preconditioner: str,
                                coarse: tuple[Array, cs.CoarseGrid] | None = None,
                                sweeps: int = 0):
    """(K_red x, r ↦ M⁻¹ r) for :func:`solve` (its ``preconditioner``, ``coarse``, ``sweeps``)."""
    matvec, diag = make_operator(sys, comp)
    diag_c = lax.stop_gradient(diag if preconditioner != "none" else jnp.ones_like(diag))
    dinv = jnp.where(diag_c != 0, 1.0 / diag_c, 1.0)
    if preconditioner == "two-level":
        if coarse is None:
            raise ValueError('preconditioner = "two-level" needs coarse = (cells, grid)')
        if sweeps < 0:
            raise ValueError(f"sweeps = {sweeps} must be >= 0")
        # the preconditioner is a constant of the solve: its derivative is the operator's alone
        return matvec, two_level(sys, comp, lambda x: lax.stop_gradient(matvec(x)), dinv,
                                 coarse[0], coarse[1], sweeps=sweeps)

    def precond(r):
        return dinv * r

    return matvec, precond


def solve(sys: System, source: Array, offset: Array, x0: Array, *, tol: float, maxiter: int,
          mean_of: Array | None = None, preconditioner: str = "jacobi",
          warm_start: bool = True, coarse: tuple[Array, cs.CoarseGrid] | None = None,
          sweeps: int = 0):
    """Pressure for the PPE Σ_j a_ij (p_j − p_i) = S_i, warm-started from x0 (or from 0 with
    ``warm_start=False``); ``preconditioner``: ``"jacobi"``, ``"two-level"`` (needs
    ``coarse`` = (each particle's cell (N,), the grid); additive with ``sweeps=0``, else a
    V-cycle with ``sweeps`` Jacobi sweeps either side of the coarse correction) or ``"none"``.

    offset: the dummies' c_d (zero elsewhere). Differentiated implicitly: the derivative of
    the solve is a second PCG solve with the (symmetric) operator. A set of unknowns that no
    Dirichlet row reaches keeps the mean pressure it had in x0 (docs/method.md §5.6), over its
    members that are ``mean_of`` (N,) bool (e.g. the fluid; None: all of them).
    """
    if preconditioner not in SOLVE_PRECONDITIONERS:
        raise ValueError(f"preconditioner = {preconditioner!r} is not one of "
                         f"{', '.join(SOLVE_PRECONDITIONERS)}")
    comp = isolated_components(sys)
    matvec, precond = operator_and_preconditioner(sys, comp, preconditioner, coarse, sweeps)
    rhs = reduce_rhs(sys, source, offset)
    rhs = rhs - _component_mean(comp, rhs)  # the consistent part of an isolated set's source
    x0 = lax.stop_gradient(jnp.where(sys.unknown, x0, 0.0))
    previous_mean = _component_mean(comp, x0, mean_of)
    x_start = x0 if warm_start else jnp.zeros_like(x0)

    def fwd_solve(mv, b):
        return pcg(mv, b, x_start, precond, tol=tol, maxiter=maxiter)

    def adj_solve(mv, b):
        return pcg(mv, b, jnp.zeros_like(b), precond, tol=tol, maxiter=maxiter)

    x, info = lax.custom_linear_solve(
        matvec, rhs, fwd_solve, adj_solve, symmetric=True, has_aux=True
    )
    x = x - _component_mean(comp, x, mean_of) + previous_mean
    info = info._replace(isolated=comp.count.astype(jnp.int32))
    return expand_solution(sys, x, offset), jax.tree_util.tree_map(lax.stop_gradient, info)


def dummy_offset(r: Array, dummy: Array, group: Array, accel: Array, rho0: float) -> Array:
    """c_d = ρ0 (b − a_w)·(r_d − r_w) for dummies, 0 elsewhere (docs/method.md §6.2); accel = b −
    a_w."""
    return jnp.where(dummy, rho0 * ((r - r[group]) @ accel), 0.0)


def dry_wall_pressure(
    p: Array, r: Array, w: Array, j: Array, fluid: Array, dry: Array, grad_p: Array,
    b_rel: Array | None = None, rho0: float = 1000.0, approach: Array | None = None,
) -> Array:
    """Pressure of dry boundary particles (walls above the water, or at the contact line, and
    their dummies) continued from the fluid along the fluid's own pressure gradient:
    p_b = Σ_f (p_f + ∇p_f·(r_b − r_f)) W_bf / Σ_f W_bf, unchanged where no fluid is in reach.

    grad_p: (N, 2) pressure gradient [Pa/m] at the fluid particles (from the momentum balance
    ∇p = ρ0(b − a): the hydrostatic continuation of Adami et al. 2012 when the fluid is at
    rest, no change in free fall). As p = 0 samples, dry walls skew the corrected gradient of
    the surface particles beside them (1.8 m/s² of spurious acceleration at the wall–surface
    corner of a hydrostatic tank at dx = 1 cm); continued with the hydrostatic b instead of
    the fluid's own gradient, the negative pressure above the water line pulled a column's
    top, falling along the wall, into the wall (dam break, docs/method.md §6.2).

    b_rel: (N, 2) body force minus the boundary particle's own acceleration, b − a_b [m/s²]:
    given, each fluid neighbour's continuation is the larger of the gradient one and the
    hydrostatic p_f + ρ0 (b − a_b)·(r_b − r_f), so that a wall under a film one particle thick
    (all at p = 0, no gradient) still carries its weight. approach: (N, K) [Pa] added to the
    hydrostatic branch per pair (the kinematic continuation, assembly.approach_increment).
    """
    wf = jnp.where(gather(fluid, j), w, 0.0)
    dr = r[:, None, :] - gather(r, j)
    ext = gather(p, j) + jnp.sum(dr * gather(grad_p, j), axis=-1)
    if b_rel is not None:
        hydro = gather(p, j) + rho0 * jnp.sum(dr * b_rel[:, None, :], axis=-1)
        ext = jnp.maximum(ext, hydro if approach is None else hydro + approach)
    den = jnp.sum(wf, axis=1)
    pb = jnp.sum(wf * ext, axis=1) / jnp.where(den > 0, den, 1.0)
    return jnp.where(dry & (den > 0), pb, p)
