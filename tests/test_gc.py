"""Which density goes into the GC gradient: exact fields on jittered layouts (method §7)."""

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import cloud

from jisph import operators as ops
from jisph.transforms import gc_gradient, gc_renormalisation
from jisph.transforms.gc import gc_gradient_summation

RHO0 = 1000.0
G = 9.81


def _gc(pr, p, m, rho, form):
    """The GC gradient as the step evaluates it for each Model.gc_density."""
    if form == "rho0":
        vol, rho_i = m / RHO0, RHO0
    elif form == "oger":
        vol, rho_i = m / rho, rho
    else:
        lmat, _ = gc_renormalisation(ops.correction_matrix(pr, m / rho), det_min=0.3)
        return np.asarray(gc_gradient_summation(pr, p, rho, m, lmat))
    lmat, _ = gc_renormalisation(ops.correction_matrix(pr, vol), det_min=0.3)
    return np.asarray(gc_gradient(pr, p, lmat, volume=vol, rho_i=rho_i))


@pytest.mark.parametrize("jitter", [0.0, 0.1, 0.2, 0.3])
def test_rho0_form_balances_a_hydrostatic_field_to_round_off(jitter):
    r, pr, m, inner, h = cloud(n=30, h_over_dx=1.4, jitter=jitter, seed=3)
    rho = ops.summation_density(pr, m, h)
    p = RHO0 * G * (0.5 - r[:, 1])
    accel = -_gc(pr, p, m, rho, "rho0") + np.array([0.0, -G])  # corrector + gravity
    assert np.max(np.abs(accel[inner])) < 1e-10 * G


@pytest.mark.parametrize("jitter", [0.0, 0.3])
def test_rho0_form_is_exact_for_linear_and_zero_for_uniform_fields(jitter):
    r, pr, m, inner, h = cloud(n=30, h_over_dx=1.4, jitter=jitter, seed=4)
    rho = ops.summation_density(pr, m, h)
    p = 4000.0 + 250.0 * r[:, 0] - 9810.0 * r[:, 1]
    g = _gc(pr, p, m, rho, "rho0")[inner] * RHO0
    assert np.max(np.abs(g - np.array([250.0, -9810.0]))) < 1e-9 * 9810
    uniform = _gc(pr, jnp.full(len(r), 5000.0), m, rho, "rho0")
    assert np.max(np.abs(uniform)) < 1e-12 * 5000 / RHO0 / h  # every particle, edges too


def test_summation_and_oger_forms_are_not_hydrostatic_on_jittered_layouts():
    """The summation density gives ∇p/ρ − 2p∇ρ/ρ² (several m/s² off at ε = 0.2); Oger's
    1/ρ_i gives g(ρ0/ρ_i − 1) exactly."""
    r, pr, m, inner, h = cloud(n=30, h_over_dx=1.4, jitter=0.2, seed=3)
    rho = ops.summation_density(pr, m, h)
    p = RHO0 * G * (0.5 - r[:, 1])
    off_sum = -_gc(pr, p, m, rho, "summation") + np.array([0.0, -G])
    assert np.max(np.abs(off_sum[inner])) > 1.0
    off_oger = -_gc(pr, p, m, rho, "oger") + np.array([0.0, -G])
    expect = G * (RHO0 / np.asarray(rho) - 1.0)
    np.testing.assert_allclose(off_oger[inner, 1], expect[inner], atol=1e-9 * G)
    assert np.max(np.abs(expect[inner])) > 0.3  # several % density errors at ε = 0.2


def test_cisph_gradient_carries_the_density_term_off_lattice():
    """The symmetric CISPH form is not exact off the lattice: it adds
    2 p_i Σ_j m_j L_i∇W_ij/ρ_i², what keeps it repulsive under positive pressure."""
    r, pr, m, inner, h = cloud(n=30, h_over_dx=1.4, jitter=0.2, seed=3)
    rho = jnp.full(len(r), RHO0)
    lmat, _ = ops.renormalisation(ops.correction_matrix(pr, m / rho), 0.3)
    p = RHO0 * G * (0.5 - r[:, 1])
    cisph = np.asarray(ops.cisph_gradient(pr, p, rho, m, lmat))
    diff = np.asarray(ops.difference_gradient(pr, p, m / rho, lmat)) / RHO0
    extra = 2 * np.asarray(p)[:, None] / RHO0**2 * np.asarray(
        jnp.sum(ops.gather(m, pr.j)[..., None] * ops.corrected_grad_w(pr, lmat), axis=1)
    )
    np.testing.assert_allclose(cisph[inner], (diff + extra)[inner], atol=1e-9 * G)
    assert np.max(np.abs(extra[inner])) > 0.1


def test_blend_safeguard_is_continuous_at_det_min_with_any_width():
    """"blend" goes from I at det_min to M⁻¹ at (1 + det_blend)·det_min; "identity" jumps at
    det_min (the jump that makes a long rollout's loss piecewise, docs/method.md §8)."""
    det_min = 0.3

    def lmat(det, safeguard, blend=1.0):
        m = jnp.asarray([[[det, 0.0], [0.0, 1.0]]])  # det M = det
        return np.asarray(gc_renormalisation(m, det_min, safeguard, blend)[0][0])

    below, above = det_min * (1 - 1e-9), det_min * (1 + 1e-9)
    jump = np.abs(lmat(above, "identity") - lmat(below, "identity")).max()
    assert jump == pytest.approx(1 / det_min - 1, rel=1e-6)  # M⁻¹ − I at det_min
    for blend in (1.0, 0.05):
        assert np.abs(lmat(above, "blend", blend) - lmat(below, "blend", blend)).max() < 1e-6
        assert np.allclose(lmat(below, "blend", blend), np.eye(2))
        top = det_min * (1 + blend)
        assert np.allclose(lmat(top, "blend", blend), np.diag([1 / top, 1.0]))
        mid = det_min * (1 + blend / 2)
        half = 0.5 * np.diag([1 / mid, 1.0]) + 0.5 * np.eye(2)
        assert np.allclose(lmat(mid, "blend", blend), half)


def _stage_gradient(pr, p, m, rho, gc_density):
    """⟨∇p/ρ⟩ as the step's corrector stage evaluates it (all particles fluid)."""
    from jisph import stages
    from jisph.model import MODEL4

    lay = stages.make_layout(np.zeros(len(p), np.int32), None, None)
    model = MODEL4.replace(gc_density=gc_density)
    corr = stages.pressure_gradient(pr, p, p, rho, m, lay, model, rho0=RHO0)
    return np.asarray(corr.grad_p)


def test_tension_form_is_rho0_under_compression_and_summation_under_tension():
    """gc_density="tension" (method §7): ρ̂ = ρ where p < 0, ρ0 elsewhere. A field with p ≥ 0
    gets the exact ρ0 gradient (hydrostatic balance to round-off at ε = 0.2), a field with
    p < 0 the summation form, whose −2p∇ρ/ρ² then pushes towards thinner places."""
    r, pr, m, inner, h = cloud(n=30, h_over_dx=1.4, jitter=0.2, seed=3)
    rho = ops.summation_density(pr, m, h)
    p_pos = RHO0 * G * (0.5 - r[:, 1])  # 2.1–4.9 kPa: compression everywhere
    assert float(jnp.min(p_pos)) > 0
    tension = _stage_gradient(pr, p_pos, m, rho, "tension")
    np.testing.assert_allclose(tension, _stage_gradient(pr, p_pos, m, rho, "rho0"), rtol=0,
                               atol=1e-12 * G)
    accel = -tension + np.array([0.0, -G])
    assert np.max(np.abs(accel[inner])) < 1e-10 * G
    p_neg = -p_pos
    np.testing.assert_allclose(_stage_gradient(pr, p_neg, m, rho, "tension"),
                               _stage_gradient(pr, p_neg, m, rho, "summation"), rtol=1e-12,
                               atol=1e-12 * G)
    # a uniform tension: the ρ0 form gives no force at all, the tension form pushes each
    # particle down the density gradient (a = 2p∇ρ/ρ², p < 0)
    uniform = jnp.full(len(r), -2000.0)
    a_t = -_stage_gradient(pr, uniform, m, rho, "tension")
    assert np.max(np.abs(_stage_gradient(pr, uniform, m, rho, "rho0"))) < 1e-9
    grad_rho = np.asarray(ops.difference_gradient(pr, rho, m / rho,
                                                  jnp.broadcast_to(jnp.eye(2), (len(r), 2, 2))))
    along = np.sum(a_t[inner] * grad_rho[inner], axis=1)
    strong = np.linalg.norm(grad_rho[inner], axis=1) > np.median(
        np.linalg.norm(grad_rho[inner], axis=1))
    assert np.mean(along[strong] < 0) > 0.9  # away from denser places
