"""Each stage of the step alone, on a small still-water tank (eager, nothing compiled)."""

import jax.numpy as jnp
import numpy as np
import pytest

from jisph import assembly as asm
from jisph import operators as ops
from jisph import stages as sg
from jisph import timecontrol as tc
from jisph.driver import Simulation
from jisph.model import get_model
from jisph.scenes import hydrostatic
from jisph.state import Kind

G = 9.81
DEPTH = 0.1


@pytest.fixture(scope="module")
def tank():
    model = get_model("MODEL1")
    scene = hydrostatic.build(h_over_dx=model.h_over_dx, width=0.2, depth=DEPTH, dx=0.01)
    sim = Simulation(scene, model)
    p0 = sim.particles
    pr = ops.make_pairs(p0.r, sim.nbrs.idx, sim.h)
    lay = sg.make_layout(scene.kind, scene.wall_of, scene.body)
    return dict(model=model, scene=scene, sim=sim, p0=p0, pr=pr, lay=lay)


def test_layout_masks_follow_the_kinds(tank):
    kind, lay = tank["scene"].kind, tank["lay"]
    assert np.array_equal(np.asarray(lay.fluid), kind == Kind.FLUID)
    assert np.array_equal(np.asarray(lay.dummy), kind == Kind.DUMMY)
    assert np.array_equal(np.asarray(lay.boundary), kind != Kind.FLUID)
    assert lay.has_walls and lay.has_dummies and not lay.has_body
    with pytest.raises(ValueError, match="wall_of"):
        sg.make_layout(kind, None, None)


def test_predictor_adds_gravity_and_keeps_walls(tank):
    p0, lay = tank["p0"], tank["lay"]
    g = jnp.array([0.0, -G])
    dt = 1e-3
    u, r = sg.predictor(tank["pr"], p0, p0.rho, g, dt, nu=0.0, h=tank["sim"].h, solved=lay.solved)
    fl = np.asarray(lay.fluid)
    np.testing.assert_allclose(np.asarray(u)[fl], np.tile([0.0, -G * dt], (fl.sum(), 1)),
                               atol=1e-15)
    np.testing.assert_allclose(np.asarray(r)[fl], np.asarray(p0.r)[fl] + dt * np.asarray(u)[fl],
                               atol=1e-15)
    np.testing.assert_array_equal(np.asarray(r)[~fl], np.asarray(p0.r)[~fl])
    np.testing.assert_array_equal(np.asarray(u)[~fl], 0.0)


def test_surface_is_the_top_row_of_the_resting_lattice(tank):
    p0, lay, model = tank["p0"], tank["lay"], tank["model"]
    _, surface = sg.density_and_surface(tank["pr"], p0.m, lay, beta=model.beta, rho0=1000.0,
                                        h=tank["sim"].h, surface_divr=model.surface_divr)
    surface = np.asarray(surface)
    r = np.asarray(p0.r)
    fl = np.asarray(lay.fluid)
    top = fl & (r[:, 1] > r[fl, 1].max() - 1e-9)
    assert np.array_equal(surface & fl, top)


def test_surface_rho_deep_flags_a_dilated_bulk_whatever_its_divr(tank):
    """Every mass 6 % light: ρ* = 0.94 ρ0 fails the density test everywhere, but ∇·r = 1.85
    keeps the bulk inside the fluid, unless ρ* < surface_rho_deep·ρ0 (docs/method.md §6.1)."""
    p0, lay, model = tank["p0"], tank["lay"], tank["model"]
    r, fl = np.asarray(p0.r), np.asarray(lay.fluid)
    # away from the walls too: light, they fail their density test and leave ∇·r as dry walls
    bulk = fl & (r[:, 1] < r[fl, 1].max() - 3.5 * 0.01) & (r[:, 1] > r[fl, 1].min() + 3.5 * 0.01)
    bulk &= (r[:, 0] > r[fl, 0].min() + 3.5 * 0.01) & (r[:, 0] < r[fl, 0].max() - 3.5 * 0.01)
    assert bulk.sum() > 10
    m = p0.m * 0.94

    def flags(deep):
        rho, flag = sg.density_and_surface(tank["pr"], m, lay, beta=model.beta, rho0=1000.0,
                                           h=tank["sim"].h, surface_divr=model.surface_divr,
                                           surface_rho_deep=deep)
        return np.asarray(rho), np.asarray(flag)

    rho, flag = flags(None)
    np.testing.assert_allclose(rho[bulk], 940.0, rtol=2e-3)
    divr = np.asarray(ops.position_divergence(tank["pr"], m, 1000.0))
    assert divr[bulk] == pytest.approx(1.85, abs=0.01)  # 0.94 × 1.968 on the lattice
    assert not flag[bulk].any()
    assert flags(0.95)[1][bulk].all()
    assert not flags(0.93)[1][bulk].any()
    top = fl & (r[:, 1] > r[fl, 1].max() - 1e-9)  # the surface row is flagged either way
    assert flag[top].all() and flags(0.93)[1][top].all()
    with pytest.raises(ValueError, match="surface_rho_deep"):
        model.replace(surface_rho_deep=0.97)


def test_surface_rho_deep_gate_tension_releases_only_particles_under_tension(tank):
    """With the "tension" gate the ρ* rule flags a dilated bulk particle only where p^n < 0:
    the left half of the light bulk at −10 Pa is flagged, the right half at +10 Pa is not."""
    p0, lay, model = tank["p0"], tank["lay"], tank["model"]
    r, fl = np.asarray(p0.r), np.asarray(lay.fluid)
    bulk = fl & (r[:, 1] < r[fl, 1].max() - 3.5 * 0.01) & (r[:, 1] > r[fl, 1].min() + 3.5 * 0.01)
    bulk &= (r[:, 0] > r[fl, 0].min() + 3.5 * 0.01) & (r[:, 0] < r[fl, 0].max() - 3.5 * 0.01)
    left = r[:, 0] < np.median(r[bulk, 0])
    p_prev = jnp.where(jnp.asarray(left), -10.0, 10.0)
    _, flag = sg.density_and_surface(tank["pr"], p0.m * 0.94, lay, beta=model.beta, rho0=1000.0,
                                     h=tank["sim"].h, surface_divr=model.surface_divr,
                                     surface_rho_deep=0.95, surface_rho_deep_gate="tension",
                                     p_prev=p_prev)
    flag = np.asarray(flag)
    assert (bulk & left).sum() > 5 and (bulk & ~left).sum() > 5
    assert flag[bulk & left].all()
    assert not flag[bulk & ~left].any()
    assert model.replace(surface_rho_deep=0.93, surface_rho_deep_gate="tension")
    with pytest.raises(ValueError, match="surface_rho_deep_gate"):
        model.replace(surface_rho_deep_gate="pressure")
    with pytest.raises(ValueError, match="set surface_rho_deep too"):
        model.replace(surface_rho_deep_gate="tension")


def test_surface_rho_deep_gate_interior_keeps_the_row_under_the_surface(tank):
    """With the "interior" gate the ρ* rule spares a particle with a surface neighbour: in a
    bulk 6 % light, the row under the top row (ρ* ≈ 0.93 ρ0, ∇·r ≈ 1.73) stays inside the fluid,
    the bulk more than 2h under the surface and off the walls goes to the surface."""
    p0, lay, model = tank["p0"], tank["lay"], tank["model"]
    r, fl = np.asarray(p0.r), np.asarray(lay.fluid)
    dx, top_y = 0.01, r[fl, 1].max()
    off_walls = (r[:, 0] > r[fl, 0].min() + 3.5 * dx) & (r[:, 0] < r[fl, 0].max() - 3.5 * dx)
    deep = fl & off_walls & (r[:, 1] < top_y - 3.5 * dx) & (r[:, 1] > r[fl, 1].min() + 3.5 * dx)
    under = fl & off_walls & (np.abs(r[:, 1] - (top_y - dx)) < 1e-9)
    assert deep.sum() > 10 and under.sum() > 5

    def flags(gate):
        rho, flag = sg.density_and_surface(tank["pr"], p0.m * 0.94, lay, beta=model.beta,
                                           rho0=1000.0, h=tank["sim"].h,
                                           surface_divr=model.surface_divr,
                                           surface_rho_deep=0.95, surface_rho_deep_gate=gate)
        return np.asarray(rho), np.asarray(flag)

    rho, always = flags("always")
    assert rho[under].max() < 0.95 * 1000.0
    assert always[under].all() and always[deep].all()
    _, interior = flags("interior")
    assert not interior[under].any()
    assert interior[deep].all()


def test_divr_on_the_rows_and_at_the_contact_lines(tank):
    """The ∇·r values the surface threshold sits between (docs/method.md §6.1, h = 1.4 dx):
    2 in the bulk, 1.84 one row under a flat surface, 1.24 on it, 1.48 at a wall's contact
    line, and 1.73 at the water line against the floating cylinder's hull (dx = a/10), where
    ρ* = 0.945 ρ0 already fails the density test: 1.5 would solve that particle as interior;
    the preset surface_divr_body = 1.7 flags it once ∇·r has fallen by 0.035 as the hull
    descends."""
    from jisph.scenes import floating_cylinder as fc

    p0, lay = tank["p0"], tank["lay"]
    divr = np.asarray(ops.position_divergence(tank["pr"], p0.m, 1000.0))
    r, fl = np.asarray(p0.r), np.asarray(lay.fluid)
    depth = np.round((r[fl, 1].max() - r[:, 1]) / 0.01)
    x_in = (r[:, 0] > r[fl, 0].min() + 1.5 * 0.01) & (r[:, 0] < r[fl, 0].max() - 1.5 * 0.01)
    x_end = (r[:, 0] < r[fl, 0].min() + 1e-9) | (r[:, 0] > r[fl, 0].max() - 1e-9)
    assert divr[fl & (depth == 0) & x_in] == pytest.approx(1.243, abs=2e-3)
    assert divr[fl & (depth == 0) & x_end] == pytest.approx(1.476, abs=2e-3)
    assert divr[fl & (depth == 1) & x_in] == pytest.approx(1.842, abs=2e-3)
    assert divr[fl & (depth >= 3)].min() > 1.96

    model = get_model("MODEL4")
    dx = fc.RADIUS / 10
    scene = fc.build(h_over_dx=model.h_over_dx, dx=dx, width=0.3, depth=0.16)
    sim = Simulation(scene, model)
    p = sim.particles
    pr = ops.make_pairs(p.r, sim.nbrs.idx, sim.h)
    rho = np.asarray(ops.summation_density(pr, p.m, sim.h))
    divr = np.asarray(ops.position_divergence(pr, p.m, 1000.0))
    r, fl = np.asarray(p.r), np.asarray(p.kind) == Kind.FLUID
    gap = np.linalg.norm(r - np.asarray(scene.body.centre), axis=1) - fc.RADIUS
    top = np.flatnonzero(fl & (r[:, 1] > r[fl, 1].max() - 1e-9))
    i = top[np.argmin(gap[top])]  # the water-line particle against the hull
    assert gap[i] < 0.1 * dx
    assert rho[i] == pytest.approx(944.9, abs=0.5) and rho[i] < model.beta * 1000.0
    assert divr[i] == pytest.approx(1.735, abs=2e-3)
    assert model.surface_divr < divr[i] < 1.75

    # the preset surface_divr_body = 1.7 flags it once ∇·r has fallen by 0.035 (1.75: at rest)
    # and changes no flag away from the hull
    assert model.surface_divr_body == 1.7
    lay_b = sg.make_layout(scene.kind, scene.wall_of, scene.body)

    def flags(limit, dry="include"):
        return np.asarray(sg.density_and_surface(pr, p.m, lay_b, beta=model.beta, rho0=1000.0,
                                                 h=sim.h, surface_divr=model.surface_divr,
                                                 surface_divr_body=limit,
                                                 surface_divr_dry=dry)[1])

    flat, body = flags(None), flags(1.75)
    assert not flat[i] and body[i] and not flags(model.surface_divr_body)[i]
    far = gap > 2 * sim.h + 2 * dx
    assert np.array_equal(flat[far], body[far]) and flat[fl & far].any()
    assert np.array_equal(flags(model.surface_divr), flat)
    # without the dry hull above the water line in its ∇·r (the presets) it is flagged at rest,
    # with or without the body's own threshold
    assert model.surface_divr_dry == "exclude"
    assert flags(None, "exclude")[i] and flags(model.surface_divr_body, "exclude")[i]


def test_dry_walls_left_out_of_divr_flag_contact_lines_with_a_margin(tank):
    """surface_divr_dry="exclude": the dry wall above the water line no longer fills a
    contact-line particle's ∇·r (1.48 → 0.98 on the lattice), everything else keeps its value
    or stays on its side of 1.5, and the packed layout whose contact line the dry wall put
    just over 1.5 (1.506) is flagged (docs/method.md §6.1)."""
    from jisph.scenes import oscillating_gravity

    p0, lay, model = tank["p0"], tank["lay"], tank["model"]
    pr = tank["pr"]
    r, fl = np.asarray(p0.r), np.asarray(lay.fluid)

    def divr_and_flags(pr, m, lay, dry):
        _, flag = sg.density_and_surface(pr, m, lay, beta=model.beta, rho0=1000.0,
                                         h=tank["sim"].h, surface_divr=model.surface_divr,
                                         surface_divr_dry=dry)
        return np.asarray(flag)

    rho = ops.summation_density(pr, p0.m, tank["sim"].h)
    dry = lay.boundary & ops.gather(rho < model.beta * 1000.0, lay.wall_of)
    weight = jnp.where(ops.gather(dry, pr.j), 0.0, 1.0)
    divr_all = np.asarray(ops.position_divergence(pr, p0.m, 1000.0))
    divr_wet = np.asarray(ops.position_divergence(pr, p0.m, 1000.0, pair_weight=weight))
    depth = np.round((r[fl, 1].max() - r[:, 1]) / 0.01)
    x_end = (r[:, 0] < r[fl, 0].min() + 1e-9) | (r[:, 0] > r[fl, 0].max() - 1e-9)
    assert divr_all[fl & (depth == 0) & x_end] == pytest.approx(1.476, abs=2e-3)
    assert divr_wet[fl & (depth == 0) & x_end] == pytest.approx(0.984, abs=2e-3)
    assert divr_wet[fl & (depth == 1) & x_end] == pytest.approx(1.638, abs=2e-3)
    assert np.array_equal(divr_wet[fl & (depth >= 4)], divr_all[fl & (depth >= 4)])
    assert np.array_equal(divr_and_flags(pr, p0.m, lay, "exclude"),
                          divr_and_flags(pr, p0.m, lay, "include"))

    scene = oscillating_gravity.build(h_over_dx=model.h_over_dx, case="CASE2", dx=0.01,
                                      width=0.3, seed=14)
    sim = Simulation(scene, model)
    p = sim.particles
    pr14 = ops.make_pairs(p.r, sim.nbrs.idx, sim.h)
    lay14 = sg.make_layout(scene.kind, scene.wall_of, scene.body)
    r14 = np.asarray(p.r)
    corner = np.flatnonzero((np.asarray(lay14.fluid)) & (r14[:, 0] > 0.285) & (r14[:, 1] > 0.095))
    assert len(corner) == 1
    i = corner[0]
    assert np.asarray(ops.position_divergence(pr14, p.m, 1000.0))[i] == pytest.approx(1.506,
                                                                                    abs=2e-3)
    before = divr_and_flags(pr14, p.m, lay14, "include")
    after = divr_and_flags(pr14, p.m, lay14, "exclude")
    assert not before[i] and after[i]
    changed = np.flatnonzero(before != after)
    assert list(changed) == [i]


def test_contact_line_walls_are_not_solved(tank):
    p0, lay, model = tank["p0"], tank["lay"], tank["model"]
    pr = tank["pr"]
    _, surface = sg.density_and_surface(pr, p0.m, lay, beta=model.beta, rho0=1000.0,
                                        h=tank["sim"].h, surface_divr=model.surface_divr)
    cont = np.asarray(asm.ppe_unknowns(pr, surface, lay, wall_contact="continued"))
    solved = np.asarray(asm.ppe_unknowns(pr, surface, lay, wall_contact="solved"))
    wall = tank["scene"].kind == Kind.WALL
    r = np.asarray(p0.r)
    # the side walls within the support of the surface row are continued, the floor is solved
    y_surf = r[np.asarray(surface) & np.asarray(lay.fluid), 1].max()
    near = wall & (r[:, 1] > y_surf - 2 * tank["sim"].h)
    assert near.any() and not cont[near].any() and solved[near & ~np.asarray(surface)].all()
    floor = wall & (r[:, 1] < 1e-9)
    assert cont[floor].all()


def test_lumped_weights_put_the_wall_flux_in_the_wall_row(tank):
    p0, lay = tank["p0"], tank["lay"]
    pr = tank["pr"]
    unknown = jnp.asarray(np.ones(len(p0.m), bool)) & lay.in_ppe
    kappa = 0.45
    pw = np.asarray(asm.lumped_pair_weights(pr, unknown, lay, laplacian="hl", kappa=kappa))
    valid = np.asarray(pr.valid)
    bnd = np.asarray(lay.boundary)
    bj = np.asarray(ops.gather(lay.boundary, pr.j))
    assert np.all(pw[valid & ~bnd[:, None] & ~bj] == 1.0)  # fluid–fluid
    assert np.all(pw[valid & ~bnd[:, None] & bj] == 0.0)  # fluid row, boundary partner
    assert np.allclose(pw[valid & bnd[:, None] & ~bj], 4 * kappa)  # boundary row, fluid partner


def test_wall_normals_point_into_the_tank(tank):
    """Floor (0, 1), left wall (1, 0), right wall (−1, 0) beyond 2h of a corner or a wall's
    open end, the corners on the diagonal, a dummy its wall particle's; nothing on the fluid.
    Within 2h of a corner they turn towards the diagonal (by 17.6° one dx from it, measured)."""
    n = np.asarray(asm.wall_normals(tank["pr"], tank["lay"]))
    r, kind, wall_of = np.asarray(tank["p0"].r), tank["scene"].kind, tank["scene"].wall_of
    x1 = tank["scene"].config["tank"]["width"]
    wall = kind == Kind.WALL
    eps, far = 1e-9, 2 * tank["sim"].h
    floor = wall & (np.abs(r[:, 1]) < eps) & (r[:, 0] > far) & (r[:, 0] < x1 - far)
    top = r[wall, 1].max()  # the walls' open ends turn upwards too
    side = (r[:, 1] > far) & (r[:, 1] < top - far)
    left = wall & (np.abs(r[:, 0]) < eps) & side
    right = wall & (np.abs(r[:, 0] - x1) < eps) & side
    assert floor.sum() > 10 and left.sum() > 5 and right.sum() > 5
    np.testing.assert_allclose(n[floor], np.tile([0.0, 1.0], (floor.sum(), 1)), atol=1e-12)
    np.testing.assert_allclose(n[left], np.tile([1.0, 0.0], (left.sum(), 1)), atol=1e-12)
    np.testing.assert_allclose(n[right], np.tile([-1.0, 0.0], (right.sum(), 1)), atol=1e-12)
    corner = wall & (np.abs(r[:, 0]) < eps) & (np.abs(r[:, 1]) < eps)
    np.testing.assert_allclose(n[corner], [[np.sqrt(0.5), np.sqrt(0.5)]], atol=1e-12)
    next_to = wall & (np.abs(r[:, 0] - 0.01) < eps) & (np.abs(r[:, 1]) < eps)  # dx = 1 cm
    tilt = np.degrees(np.arctan2(n[next_to, 0], n[next_to, 1]))
    np.testing.assert_allclose(tilt, 17.6, atol=0.1)
    dummy = kind == Kind.DUMMY
    np.testing.assert_array_equal(n[dummy], n[wall_of[dummy]])
    np.testing.assert_array_equal(n[kind == Kind.FLUID], 0.0)


def test_dummy_offsets_are_hydrostatic(tank):
    p0, lay = tank["p0"], tank["lay"]
    g = jnp.array([0.0, -G])
    off = np.asarray(asm.dummy_offsets(p0.r, g, lay, None, rho0=1000.0))
    r = np.asarray(p0.r)
    w = tank["scene"].wall_of
    d = np.asarray(lay.dummy)
    np.testing.assert_allclose(off[d], -1000.0 * G * (r[d, 1] - r[w[d], 1]), atol=1e-9)
    assert np.all(off[~d] == 0.0)


def test_gc_gradient_of_the_hydrostatic_field_is_gravity(tank):
    """GC on ρ0 is exact for linear p wherever L = M⁻¹: every fluid particle whose support is
    full (walls and dummies carry the same field) feels exactly −g."""
    p0, lay, pr = tank["p0"], tank["lay"], tank["pr"]
    model = get_model("MODEL2")
    y_top = float(np.asarray(p0.r)[np.asarray(lay.fluid), 1].max())
    p = 1000.0 * G * (y_top - p0.r[:, 1])
    corr = sg.pressure_gradient(pr, p, p, p0.rho, p0.m, lay, model, rho0=1000.0)
    r = np.asarray(p0.r)
    inner = np.asarray(lay.fluid) & (r[:, 1] < y_top - 3 * tank["sim"].h)
    grad = np.asarray(corr.grad_p)[inner]
    np.testing.assert_allclose(grad, np.tile([0.0, -G], (inner.sum(), 1)), atol=1e-9)
    u, r_new = sg.corrector(p0, p0.u, corr.grad_p, 1e-3, lay.solved)
    np.testing.assert_allclose(np.asarray(u)[inner], np.tile([0.0, G * 1e-3], (inner.sum(), 1)),
                               atol=1e-12)


def test_time_step_takes_the_smallest_limit():
    u = jnp.array([[0.0, 2.0], [0.0, 0.0]])
    fluid = jnp.array([True, False])
    dt, limit = tc.time_step(u, fluid, jnp.array([0.0, -G]), courant=0.1, dx=0.01, h=0.014,
                             nu=0.0, dt_max=1.0)
    assert float(dt) == pytest.approx(0.1 * 0.01 / 2.0)
    assert tc.LIMITS[int(limit)] == "velocity"
    dt, limit = tc.time_step(u * 0, fluid, None, courant=0.1, dx=0.01, h=0.014, nu=1e-6,
                             dt_max=1.0)
    assert float(dt) == 1.0 and tc.LIMITS[int(limit)] == "dt_max"  # 0.125 h²/ν = 24.5 s
    dt, limit = tc.time_step(u * 0, fluid, None, courant=0.1, dx=0.01, h=0.014, nu=1e-4,
                             dt_max=1.0)
    assert float(dt) == pytest.approx(0.125 * 0.014**2 / 1e-4)
    assert tc.LIMITS[int(limit)] == "viscosity"
    dt, limit = tc.time_step(u * 0, fluid, jnp.array([0.0, -G]), courant=0.1, dx=0.01, h=0.014,
                             nu=0.0, dt_max=1.0)
    assert float(dt) == pytest.approx(0.25 * np.sqrt(0.014 / G))
    assert tc.LIMITS[int(limit)] == "body force"
    assert tc.rest_time_step(h=0.014, nu=0.0, g_max=G, dt_max=1.0) == pytest.approx(float(dt))


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
@pytest.mark.parametrize("t_end", [0.3, 1.0, 2.5, 7.0])
def test_runs_end_on_t_end_from_a_few_ulps_short(dtype, t_end):
    """The host loop (go on until finished, or until the step no longer advances) ends within
    two steps from anywhere a few ulps short of t_end, in float32 as in float64, and the step
    never advances once the loop counts the run finished."""
    eps = float(jnp.finfo(dtype).eps)
    dt_nominal = jnp.asarray(1e-4, dtype)
    for k in range(0, 60):
        t = jnp.asarray(t_end - k * eps * t_end, dtype)
        steps = 0
        while not bool(tc.finished(np.asarray(t), t_end, dtype)):
            active, dt = tc.land_on_end(t, dt_nominal, t_end, dtype)
            if not bool(active):
                break
            t, steps = t + dt, steps + 1
            assert steps <= 2, (k, float(t))
        assert abs(float(t) - t_end) <= 60 * eps * t_end
        active, _ = tc.land_on_end(t, dt_nominal, t_end, dtype)
        if bool(tc.finished(np.asarray(t), t_end, dtype)):
            assert not bool(active)


@pytest.mark.parametrize("mode,falling", [("one_sided", 0.0), ("gradient", 0.0),
                                          ("kinematic", 0.0), ("kinematic", 0.2)])
def test_a_floor_carries_the_weight_of_a_film_one_particle_thick(mode, falling):
    """Every particle of a one-row film is on the surface (p = 0), so the fluid's own gradient
    is 0 and the floor continued along it carries nothing; continued one-sidedly the floor and
    its dummies take the hydrostatic field below the film, and GC (exact for linear p) gives
    the film exactly the acceleration that cancels gravity. Falling at v onto the floor, the
    kinematic continuation adds ρ0 (v/Δt) d_n, linear in the depth too: GC gives the film
    exactly g + v/Δt, which stops it in the step (docs/method.md §6.2)."""
    from jisph.scenes.builder import SceneBuilder

    dx = 0.01
    model = get_model("MODEL2", wall_continuation=mode)
    b = SceneBuilder(dx=dx, h_over_dx=model.h_over_dx, name="film")
    b.add_tank(width=0.2, height=0.05)
    b.add_fluid((dx, dx), (0.2 - dx, dx + 1e-9))
    b.set_gravity(G)
    b.pad_domain(top=2 * dx)
    scene = b.build()
    sim = Simulation(scene, model)
    p0 = sim.particles
    pr = ops.make_pairs(p0.r, sim.nbrs.idx, sim.h)
    lay = sg.make_layout(scene.kind, scene.wall_of, None)
    _, surface = sg.density_and_surface(pr, p0.m, lay, beta=model.beta, rho0=1000.0, h=sim.h,
                                        surface_divr=model.surface_divr)
    fl = np.asarray(lay.fluid)
    assert np.asarray(surface)[fl].all()
    unknown = asm.ppe_unknowns(pr, surface, lay, wall_contact=model.wall_contact)
    system = asm.ppe_system(pr, jnp.zeros_like(pr.w), unknown, lay, lump=True)
    u = jnp.where(lay.fluid[:, None], jnp.array([0.0, -falling]), 0.0)
    dt = 1e-3
    approach = (asm.approach_increment(pr, u, dt, lay, rho0=1000.0, surface=surface)
                if mode == "kinematic" else None)
    wc = asm.wall_continuation(pr, p0.m, system.unknown, lay, rho0=1000.0, det_min=model.det_min,
                               g=jnp.array([0.0, -G]), mode=mode, approach=approach)
    p = asm.continue_pressure(wc, pr, jnp.zeros_like(p0.p), p0.r, lay)
    corr = sg.pressure_gradient(pr, p, p, p0.rho, p0.m, lay, model, rho0=1000.0,
                                m_cont=wc.m_cont)
    r = np.asarray(p0.r)
    middle = fl & (np.abs(r[:, 0] - 0.1) < 0.04)  # away from the side walls' tilted normals
    acc_y = -np.asarray(corr.grad_p)[middle, 1]
    if mode in ("one_sided", "kinematic"):
        np.testing.assert_allclose(acc_y, G + falling / dt, rtol=1e-9)
    else:
        np.testing.assert_allclose(acc_y, 0.0, atol=1e-9)
    if mode == "kinematic" and falling > 0:
        approach = np.asarray(asm.approach_increment(pr, u, dt, lay, rho0=1000.0,
                                                     surface=surface))
        assert (approach >= 0).all() and approach.max() > 0
        assert not approach[~np.asarray(lay.boundary)].any()
        # the same film flagged interior: its own PPE rows would see the approach, the walls not
        interior = jnp.zeros_like(surface)
        assert not np.asarray(asm.approach_increment(pr, u, dt, lay, rho0=1000.0,
                                                     surface=interior)).any()
        wc_i = asm.wall_continuation(
            pr, p0.m, system.unknown, lay, rho0=1000.0, det_min=model.det_min,
            g=jnp.array([0.0, -G]), mode=mode,
            approach=asm.approach_increment(pr, u, dt, lay, rho0=1000.0, surface=interior))
        p_i = asm.continue_pressure(wc_i, pr, jnp.zeros_like(p0.p), p0.r, lay)
        corr_i = sg.pressure_gradient(pr, p_i, p_i, p0.rho, p0.m, lay, model, rho0=1000.0,
                                      m_cont=wc_i.m_cont)
        np.testing.assert_allclose(-np.asarray(corr_i.grad_p)[middle, 1], G, rtol=1e-9)
        # a rigid body's hull keeps the one-sided value: the floor marked as a hull takes none
        floor = np.asarray(lay.boundary) & (r[:, 1] < 0.5 * dx)
        hull = lay._replace(body=jnp.asarray(floor))
        on_hull = np.asarray(asm.approach_increment(pr, u, dt, hull, rho0=1000.0,
                                                    surface=surface))
        assert approach[floor].max() > 0 and not on_hull[floor].any()
        np.testing.assert_array_equal(on_hull[~floor], approach[~floor])


def test_the_normal_source_acts_on_the_rows_asked_for_only(tank):
    """``normal_rows`` (a rigid body's hull, ``Model.wall_source_body``) takes the normal-only
    source on those rows and leaves every other row's relative-velocity source as it was."""
    p0, lay, pr = tank["p0"], tank["lay"], tank["pr"]
    rng = np.random.default_rng(1)
    u = jnp.where(lay.fluid[:, None], jnp.asarray(rng.normal(0.0, 0.05, p0.u.shape)), 0.0)
    unknown = jnp.asarray(np.ones(len(p0.m), bool)) & lay.in_ppe
    pw = asm.lumped_pair_weights(pr, unknown, lay, laplacian="hl", kappa=0.45)
    zero = jnp.zeros_like(p0.m)
    kw = dict(rho0=1000.0, pair_weight=pw, ecs=False, density_relaxation=0.0,
              g=jnp.array([0.0, -G]), wall_flux="body_force")

    def source(**extra):
        return np.asarray(asm.ppe_source(pr, u, p0, zero, zero, 1e-3, lay, **kw, **extra))

    normals = asm.wall_normals(pr, lay)
    relative, normal = source(), source(normals=normals)
    left = np.asarray(lay.boundary) & (np.asarray(p0.r)[:, 0] < 1e-9)
    some = source(normals=normals, normal_rows=jnp.asarray(left))
    assert np.abs(normal - relative)[left].max() > 1e-3 * np.abs(relative[left]).max()
    np.testing.assert_array_equal(some[left], normal[left])
    np.testing.assert_array_equal(some[~left], relative[~left])


def test_the_hull_source_is_the_walls_unless_chosen():
    assert get_model("MODEL4").hull_source() == "relative"
    assert get_model("MODEL4", wall_source="normal").hull_source() == "normal"
    assert get_model("MODEL4", wall_source_body="normal").hull_source() == "normal"
    assert get_model("MODEL4", wall_source="normal",
                     wall_source_body="relative").hull_source() == "relative"
    with pytest.raises(ValueError, match="wall_source_body"):
        get_model("MODEL4", wall_source_body="tangential")
    with pytest.raises(ValueError, match="wall_source_body = 'normal' needs wall_flux"):
        get_model("MODEL4", wall_source_body="normal", wall_flux="all")
