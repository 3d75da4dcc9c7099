"""PPE: a manufactured Poisson problem with Dirichlet and Neumann parts, the PCG solver's
reporting, and its implicit derivative (docs/method.md §5.5)."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jisph import operators as ops
from jisph import ppe
from jisph.kernel import lattice_sum
from jisph.neighbours import NeighbourSearch
from jisph.scenes.builder import lattice

H_OVER_DX = 1.3


def exact(r):
    x, y = r[:, 0], r[:, 1]
    return (1 - y**2) * np.cos(np.pi * x / 2)


def exact_laplacian(r):
    x, y = r[:, 0], r[:, 1]
    c = np.cos(np.pi * x / 2)
    return -2 * c - (np.pi**2 / 4) * (1 - y**2) * c


def lattice_kappa():
    """κ that makes the hl Laplacian equal, on the regular lattice, to the divergence-of-gradient
    the pair-sum source implies: the lattice moment of the source (Σ V F x², 0.964 at
    h = 1.3dx) over that of the Laplacian (Σ V (W'' − W'/r) r²/8, 1.019 at κ = ½)."""
    import jisph.kernel as k

    i = np.arange(-4, 5)
    gx, gy = np.meshgrid(i, i)
    xx = gx.ravel() * 1.0
    rr = np.sqrt(gx**2 + gy**2).ravel() * 1.0
    keep = rr > 0
    xx, rr = xx[keep], rr[keep]
    vol = 1.0 / lattice_sum(H_OVER_DX)
    fr = np.asarray(k.f(jnp.asarray(rr), H_OVER_DX))
    w2 = np.asarray(k.d2w(jnp.asarray(rr), H_OVER_DX)) - fr
    lap_moment = vol * np.sum(w2 * rr**2) / 8.0  # 1 for an exact κ = ½ Laplacian
    src_moment = -vol * np.sum(fr * xx**2)  # 1 for an exact divergence
    return 0.5 * src_moment / lap_moment


def exact_gradient(r):
    x, y = r[:, 0], r[:, 1]
    return np.stack(
        [-(np.pi / 2) * (1 - y**2) * np.sin(np.pi * x / 2), -2 * y * np.cos(np.pi * x / 2)], 1
    )


@functools.partial(jax.jit, static_argnames=("h", "kappa", "rho0"))
def _assemble(rj, idx, m, bnd, grad, *, h, kappa, rho0):
    """The pair weights and the source of manufactured(), compiled as one function per size
    (op by op, each size cost dozens of small compiles)."""
    pr = ops.make_pairs(rj, idx, h)
    a = ops.laplacian_weights(
        pr, "hl", m=m, rho=jnp.full(rj.shape[0], rho0), rho0=rho0, kappa=kappa, h=h
    )
    bj = ops.gather(bnd, pr.j)
    a = jnp.where(bnd[:, None] & bj, 0.0, a)
    pw = jnp.where(bnd[:, None] == bj, 1.0, jnp.where(bnd[:, None], 2.0, 0.0))
    return a, pr.j, -ops.density_rate(pr, grad, m, pw) / rho0


@functools.cache
def _compiled_solve(grid, options: tuple):
    def run(system, cells, *args):
        coarse = None if grid is None else (cells, grid)
        return ppe.solve(system, *args, coarse=coarse, **dict(options))

    return jax.jit(run)


def solve(system, source, offset, x0, *, coarse=None, **options):
    """ppe.solve compiled as one function (its options and coarse grid static): what the tests
    call unless they differentiate through it."""
    cells, grid = (None, None) if coarse is None else coarse
    if grid is not None:
        grid = grid._replace(origin=tuple(float(v) for v in grid.origin))
    return _compiled_solve(grid, tuple(sorted(options.items())))(system, cells, source, offset,
                                                                  x0)


def manufactured(n: int, kappa: float):
    """Unit square: Neumann ∂p/∂n = 0 on x = 0 and y = 0 through wall particles with two dummy
    layers slaved to them (the step's lumped wall rows); Dirichlet ghosts (exact values) on
    x ≥ 1 and y ≥ 1.

    The source is built the way the step builds it: S = ∇·G with G = ∇p/ρ0 as a pair sum
    (the analogue of ∇·u*/Δt), boundary particles carrying G = 0 (a wall at rest), and the
    fluid–boundary pair terms moved to the wall rows; the dummies are extrapolated from their
    wall with the exact field (the analogue of the hydrostatic extrapolation).
    """
    dx = 1.0 / n
    r = lattice((-2 * dx, -2 * dx), (1 + 3 * dx, 1 + 3 * dx), dx)
    eps = 1e-9
    x, y = r[:, 0], r[:, 1]
    dirichlet = (x > 1 - eps) | (y > 1 - eps)
    wall = ~dirichlet & (((np.abs(x) < eps) & (y > -eps)) | ((np.abs(y) < eps) & (x > -eps)))
    dummy = ~dirichlet & ~wall & ((x < 0) | (y < 0))
    boundary = wall | dummy
    walls = np.flatnonzero(wall)
    group = np.arange(len(r))
    for i in np.flatnonzero(dummy):
        group[i] = walls[np.argmin(np.sum((r[walls] - r[i]) ** 2, axis=1))]
    h = H_OVER_DX * dx
    rj = jnp.asarray(r)
    search = NeighbourSearch(cutoff=2 * h, skin=0.0, lower=tuple(r.min(0)), upper=tuple(r.max(0)))
    rho0 = 1.0
    m = jnp.full(len(r), rho0 * dx * dx / lattice_sum(H_OVER_DX))
    grad = jnp.asarray(np.where(boundary[:, None], 0.0, exact_gradient(r)) / rho0)
    a, j, source = _assemble(rj, search.allocate(rj).idx, m, jnp.asarray(boundary), grad,
                             h=h, kappa=kappa, rho0=rho0)
    unknown = ~dirichlet & ~dummy
    system = ppe.System(
        a=a,
        j=j,
        unknown=jnp.asarray(unknown),
        group=jnp.asarray(group),
        dummy=jnp.asarray(dummy),
        lump=True,
    )
    pe = exact(r)
    offset = np.where(dummy, pe - pe[group], 0.0) + np.where(dirichlet, pe, 0.0)
    return r, system, source, jnp.asarray(offset), unknown, pe


@pytest.fixture(scope="module")
def convergence():
    kappa = lattice_kappa()
    errs = []
    for n in (10, 20, 40):
        r, system, source, offset, unknown, pe = manufactured(n, kappa)
        p, info = solve(system, source, offset, jnp.zeros(len(r)), tol=1e-12, maxiter=5000)
        assert bool(info.converged)
        err = np.abs(np.asarray(p) - pe)[unknown]
        errs.append((err.max(), err.mean()))
    return np.array(errs)


def test_manufactured_problem_converges(convergence):
    """Expected order: 1. The interior is O(dx²) with the lattice-consistent κ and the Dirichlet
    ghosts are exact, but the Neumann rows see the wall-normal gradient at the first fluid
    layer (G_b = 0 at the wall, ∂p/∂n = O(dx) one layer in), an O(dx) flux error. Measured
    (max error over unknowns): 0.059, 0.034, 0.018 at n = 10, 20, 40; mean 0.015, 0.0059, 0.0025."""
    max_err, mean_err = convergence[:, 0], convergence[:, 1]
    orders = np.log2(max_err[:-1] / max_err[1:])
    assert np.all(orders > 0.75), orders
    assert np.all(np.log2(mean_err[:-1] / mean_err[1:]) > 1.0)
    assert max_err[-1] < 0.025


def test_solver_reports_iterations_and_failure():
    r, system, source, offset, unknown, pe = manufactured(10, lattice_kappa())
    p, info = solve(system, source, offset, jnp.zeros(len(r)), tol=1e-10, maxiter=5000)
    assert bool(info.converged) and 0 < int(info.iterations) < 5000
    assert float(info.residual) <= 1e-10
    # warm start from the solution: (almost) no work
    _, info2 = solve(system, source, offset, p, tol=1e-10, maxiter=5000)
    assert int(info2.iterations) <= 2
    # starved of iterations: not converged, and said so
    _, info3 = solve(system, source, offset, jnp.zeros(len(r)), tol=1e-10, maxiter=3)
    assert not bool(info3.converged) and int(info3.iterations) == 3
    assert float(info3.residual) > 1e-10


def test_cold_start_and_plain_cg_are_options_with_the_same_answer():
    r, system, source, offset, unknown, pe = manufactured(10, lattice_kappa())
    p, info = solve(system, source, offset, jnp.zeros(len(r)), tol=1e-10, maxiter=5000)
    # from the solution, a cold start still does the whole solve
    p_cold, cold = solve(system, source, offset, p, tol=1e-10, maxiter=5000,
                             warm_start=False)
    assert int(cold.iterations) == int(info.iterations)
    p_plain, plain = solve(system, source, offset, jnp.zeros(len(r)), tol=1e-10,
                               maxiter=5000, preconditioner="none")
    assert bool(plain.converged)
    scale = float(jnp.max(jnp.abs(p)))
    np.testing.assert_allclose(np.asarray(p_cold), np.asarray(p), atol=1e-8 * scale)
    np.testing.assert_allclose(np.asarray(p_plain), np.asarray(p), atol=1e-8 * scale)
    with pytest.raises(ValueError, match="preconditioner = 'ilu'"):
        ppe.solve(system, source, offset, p, tol=1e-10, maxiter=5, preconditioner="ilu")
    from jisph.physics import Physics

    with pytest.raises(ValueError, match="cg_preconditioner = 'ilu'"):
        Physics(dx=0.01, cg_preconditioner="ilu")


def test_lump_stays_static_through_jit():
    r, system, source, offset, *_ = manufactured(6, lattice_kappa())
    leaves = jax.tree_util.tree_leaves(system)
    assert all(isinstance(x, jax.Array) for x in leaves)  # lump is not among them
    back = jax.jit(lambda s: s)(system)
    assert back.lump is True and isinstance(back.lump, bool)


def test_operator_is_symmetric_positive_definite():
    r, system, *_ = manufactured(8, lattice_kappa())
    matvec, diag = ppe.make_operator(system)
    n = len(r)
    unk = np.flatnonzero(np.asarray(system.unknown))
    eye = jnp.eye(n)
    k = np.asarray(jax.jit(jax.vmap(matvec))(eye[unk]))[:, unk]
    assert np.allclose(k, k.T, atol=1e-10 * np.abs(k).max())
    assert np.linalg.eigvalsh(0.5 * (k + k.T)).min() > 0
    assert np.allclose(np.diag(k), np.asarray(diag)[unk])


def test_implicit_derivative_matches_finite_difference():
    r, system, source, offset, unknown, pe = manufactured(8, lattice_kappa())

    def probe(scale, kappa_scale):
        sys2 = system._replace(a=system.a * kappa_scale)
        p, _ = ppe.solve(sys2, source * scale, offset, jnp.zeros(len(r)), tol=1e-13, maxiter=5000)
        return p[len(r) // 3]

    g = jax.grad(probe, argnums=(0, 1))(1.0, 1.0)
    eps = 1e-5
    fd0 = (probe(1 + eps, 1.0) - probe(1 - eps, 1.0)) / (2 * eps)
    fd1 = (probe(1.0, 1 + eps) - probe(1.0, 1 - eps)) / (2 * eps)
    assert float(g[0]) == pytest.approx(float(fd0), rel=1e-6)
    assert float(g[1]) == pytest.approx(float(fd1), rel=1e-6)


def _grid_for(r, dx, cell):
    from jisph import coarse

    lo = r.min(0)
    grid = coarse.coarse_grid(lo, r.max(0) - lo + dx, cell=cell * dx, n_ppe=len(r), dx=dx)
    return grid.cells(jnp.asarray(r)), grid


def test_the_coarse_operator_is_the_galerkin_product():
    """A_c = R K Rᵀ exactly, lumped dummies included, assembled from the pair weights."""
    from jisph import coarse

    n = 10
    r, system, *_ = manufactured(n, lattice_kappa())
    cells, grid = _grid_for(r, 1.0 / n, 3.0)
    matvec, _ = ppe.make_operator(system)
    k = np.asarray(jax.vmap(matvec)(jnp.eye(len(r)))).T
    row = np.asarray(coarse.aggregate(cells, system.unknown, grid.capacity, grid.n_cells))
    nc = grid.capacity
    rmat = np.zeros((nc, len(r)))
    live = row < nc
    rmat[row[live], np.flatnonzero(live)] = 1.0
    ref = rmat @ k @ rmat.T
    empty = rmat.sum(1) == 0
    ref[empty, empty] = 1.0
    slot = jnp.asarray(row)[system.group]
    ac = np.asarray(coarse.coarse_operator(system.a, system.j, slot, jnp.asarray(row), nc))
    assert live.sum() == int(np.asarray(system.unknown).sum())  # every unknown aggregated
    np.testing.assert_allclose(ac, ref, atol=1e-12 * np.abs(ref).max())
    assert np.linalg.eigvalsh(ac).min() > 0


@pytest.mark.parametrize("sweeps", [0, 1])
def test_two_level_gives_the_jacobi_pressure_in_fewer_iterations(sweeps):
    """Measured at n = 20 / 40 (cells of 4 dx): Jacobi 59 / 115 iterations, additive two-level
    43 / 45, V(1,1) 20 / 21 (tests/test_ppe.py's problem; docs/method.md §5.5)."""
    out = {}
    for n in (20, 40):
        r, system, source, offset, unknown, pe = manufactured(n, lattice_kappa())
        coarse_in = _grid_for(r, 1.0 / n, 4.0)
        p, info = solve(system, source, offset, jnp.zeros(len(r)), tol=1e-10, maxiter=5000)
        p2, info2 = solve(system, source, offset, jnp.zeros(len(r)), tol=1e-10, maxiter=5000,
                              preconditioner="two-level", coarse=coarse_in, sweeps=sweeps)
        assert bool(info2.converged)
        scale = float(jnp.max(jnp.abs(p)))
        np.testing.assert_allclose(np.asarray(p2), np.asarray(p), atol=1e-8 * scale)
        out[n] = int(info.iterations), int(info2.iterations)
    for jac, two in out.values():
        assert two < 0.8 * jac, out
    # the Jacobi count doubles with n; the two-level one stays flat
    assert out[40][1] <= 1.2 * out[20][1], out
    with pytest.raises(ValueError, match="needs coarse"):
        ppe.solve(system, source, offset, p, tol=1e-10, maxiter=5, preconditioner="two-level")


def test_two_level_with_too_few_coarse_slots_still_converges():
    """Cells past the capacity drop out of the coarse space: a weaker preconditioner, the same
    answer."""
    n = 20
    r, system, source, offset, unknown, pe = manufactured(n, lattice_kappa())
    cells, grid = _grid_for(r, 1.0 / n, 4.0)
    p, _ = solve(system, source, offset, jnp.zeros(len(r)), tol=1e-10, maxiter=5000)
    p2, info = solve(system, source, offset, jnp.zeros(len(r)), tol=1e-10, maxiter=5000,
                         preconditioner="two-level", coarse=(cells, grid._replace(capacity=3)))
    assert bool(info.converged)
    np.testing.assert_allclose(np.asarray(p2), np.asarray(p), atol=1e-8 * float(jnp.max(p)))


def test_two_level_implicit_derivative_is_jacobis():
    n = 8
    r, system, source, offset, unknown, pe = manufactured(n, lattice_kappa())
    coarse_in = _grid_for(r, 1.0 / n, 3.0)

    def probe(kappa_scale, pc):
        sys2 = system._replace(a=system.a * kappa_scale)
        p, _ = ppe.solve(sys2, source, offset, jnp.zeros(len(r)), tol=1e-13, maxiter=5000,
                         preconditioner=pc, coarse=coarse_in)
        return p[len(r) // 3]

    g_j = jax.grad(probe)(1.0, "jacobi")
    g_t = jax.grad(probe)(1.0, "two-level")
    assert float(g_t) == pytest.approx(float(g_j), rel=1e-8)


def test_two_level_under_vmap_is_each_members_solve():
    """Ensembles vmap the step: the batched two-level solve equals the single ones."""
    n = 10
    r, system, source, offset, unknown, pe = manufactured(n, lattice_kappa())
    coarse_in = _grid_for(r, 1.0 / n, 4.0)

    def one(scale):
        sys2 = system._replace(a=system.a * scale)
        return ppe.solve(sys2, source, offset, jnp.zeros(len(r)), tol=1e-12, maxiter=5000,
                         preconditioner="two-level", coarse=coarse_in)[0]

    scales = jnp.asarray([0.5, 1.0, 2.0])
    batch = np.asarray(jax.jit(jax.vmap(one))(scales))
    single = jax.jit(one)
    for k, s in enumerate(scales):
        np.testing.assert_allclose(batch[k], np.asarray(single(s)),
                                   atol=1e-10 * np.abs(batch).max())
