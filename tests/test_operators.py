"""Operators against analytic values on regular and jittered lattices (docs/method.md §4–5).

Tolerances. At fixed h/dx an SPH Laplacian of a quadratic has a lattice quadrature error that
does not shrink with dx: on the regular lattice at h = 1.3dx we measure hl 4.08, hl_kernel 4.30,
shao_lo 3.81 for ∇²(x²+y²) = 4 (docs/method.md §5.3 quotes 4.1 / 4.35 / 3.85). The bounds below are
those values plus a margin. On a jittered lattice (ε = 0.1) the pointwise values scatter
(std ≈ 2–4 for an exact 4: the Laplacians are not consistent on disordered particles); the
interior mean stays within the regular-lattice bounds, and we also bound the scatter so that
a regression is seen.
"""

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import cloud

from jisph import operators as ops

RHO0 = 1000.0
LAPLACIAN_BOUNDS = {"hl": (0.10, 2.6), "hl_kernel": (0.35, 4.8), "shao_lo": (0.25, 4.0)}


@pytest.fixture(scope="module", params=[0.0, 0.1], ids=["regular", "jittered"])
def cl(request):
    return request.param, cloud(n=30, jitter=request.param)


@pytest.mark.parametrize("variant", ["hl", "hl_kernel", "shao_lo"])
def test_laplacian_of_quadratic(cl, variant):
    jit, (r, pr, m, inner, h) = cl
    rho = ops.summation_density(pr, m, h)
    a = ops.laplacian_weights(pr, variant, m=m, rho=rho, rho0=RHO0, kappa=0.5, h=h)
    lap = np.asarray(ops.apply_weights(a, pr.j, jnp.sum(r**2, axis=1)))[inner] * RHO0
    bound, scatter = LAPLACIAN_BOUNDS[variant]
    assert abs(lap.mean() - 4.0) < bound
    if jit == 0.0:
        assert lap.std() < 0.01
    else:
        assert lap.std() < scatter


def test_laplacian_weights_symmetric(cl):
    _, (r, pr, m, inner, h) = cl
    rho = ops.summation_density(pr, m, h)
    for variant in ("hl", "hl_kernel", "shao_lo"):
        a = np.asarray(ops.laplacian_weights(pr, variant, m=m, rho=rho, rho0=RHO0, kappa=0.5, h=h))
        j = np.asarray(pr.j)
        n = len(r)
        dense = np.zeros((n, n))
        rows = np.repeat(np.arange(n), j.shape[1])
        ok = j.ravel() < n
        dense[rows[ok], j.ravel()[ok]] = a.ravel()[ok]
        assert np.allclose(dense, dense.T, atol=1e-12 * np.abs(dense).max())


def test_corrected_gradient_of_linear_field_is_exact(cl):
    _, (r, pr, m, inner, h) = cl
    rho = ops.summation_density(pr, m, h)
    vol = m / rho
    lmat, det = ops.renormalisation(ops.correction_matrix(pr, vol), det_min=0.0)
    phi = 3.0 * r[:, 0] - 2.0 * r[:, 1] + 0.7
    g = np.asarray(ops.difference_gradient(pr, phi, vol, lmat))
    # exact everywhere L = M⁻¹ exists, boundary particles included
    assert np.max(np.abs(g - np.array([3.0, -2.0]))) < 1e-10


def test_cisph_gradient_of_linear_pressure():
    # regular lattice: Σ_j ∇W_ij = 0 by symmetry, so the symmetric form is exact in the bulk
    r, pr, m, inner, h = cloud(n=30)
    rho = ops.summation_density(pr, m, h)
    lmat, _ = ops.renormalisation(ops.correction_matrix(pr, m / rho), det_min=0.3)
    p = 5000.0 - 9810.0 * r[:, 1] + 100.0 * r[:, 0]
    g = np.asarray(ops.cisph_gradient(pr, p, rho, m, lmat))[inner] * RHO0
    assert np.max(np.abs(g - np.array([100.0, -9810.0]))) < 1e-8 * 9810


def test_cisph_gradient_offset_error_off_lattice():
    """Off-lattice the symmetric form carries 2 p_i/ρ_i² Σ_j m_j L_i∇W_ij on top of the
    antisymmetric (GC) form; check that decomposition to round-off, and that the extra term is
    what makes it inexact (it vanishes for p ≡ 0 offset on a regular lattice, above)."""
    from jisph.transforms.gc import gc_gradient_summation as gc_gradient

    r, pr, m, inner, h = cloud(n=30, jitter=0.1)
    rho = ops.summation_density(pr, m, h)
    lmat, _ = ops.renormalisation(ops.correction_matrix(pr, m / rho), det_min=0.3)
    p = 5000.0 - 9810.0 * r[:, 1]
    cis = np.asarray(ops.cisph_gradient(pr, p, rho, m, lmat))
    gc = np.asarray(gc_gradient(pr, p, rho, m, lmat))
    sum_lw = np.asarray(jnp.sum(ops.gather(m, pr.j)[..., None] * ops.corrected_grad_w(pr, lmat), 1))
    extra = 2 * np.asarray(p / rho**2)[:, None] * sum_lw
    assert np.allclose(cis, gc + extra, rtol=1e-10, atol=1e-12 * np.abs(cis).max())
    assert np.abs(extra[inner]).mean() > 0.1 * 9.81  # the offset term is not small off-lattice


def test_density_rate_of_linear_velocity(cl):
    jit, (r, pr, m, inner, h) = cl
    rho = ops.summation_density(pr, m, h)
    a = jnp.asarray([[0.3, 0.2], [-0.1, 0.5]])
    u = r @ a.T + jnp.asarray([0.1, -0.2])
    drho = np.asarray(ops.density_rate(pr, u, m))[inner]
    expected = -np.asarray(rho)[inner] * float(jnp.trace(a))
    rel = np.abs(drho - expected) / np.abs(expected)
    # the uncorrected divergence carries the lattice moment of F r⊗r, M = 1.037 I at h = 1.3dx
    # (regular lattice, measured): bound 4 %; jittered adds a scatter of a few %
    assert rel.mean() < (0.04 if jit == 0 else 0.05)
    assert rel.max() < (0.04 if jit == 0 else 0.2)


def test_summation_density_of_lattice_is_rho0():
    r, pr, m, inner, h = cloud(n=30)
    rho = np.asarray(ops.summation_density(pr, m, h))[inner]
    assert np.allclose(rho, RHO0, rtol=1e-12)


def test_viscosity():
    r, pr, m, inner, h = cloud(n=30)
    rho = ops.summation_density(pr, m, h)
    nu = 1e-6
    lin = jnp.stack([r[:, 1] * 2.0, r[:, 0]], axis=1)
    acc = np.asarray(ops.viscous_acceleration(pr, lin, rho, m, nu, h))[inner]
    assert np.max(np.abs(acc)) < 1e-12  # ∇²u = 0
    quad = jnp.stack([r[:, 1] ** 2, jnp.zeros(len(r))], axis=1)
    acc = np.asarray(ops.viscous_acceleration(pr, quad, rho, m, nu, h))[inner]
    # ∇²u = (2, 0): Morris form on the lattice within 5 % (same quadrature error as shao_lo)
    assert np.allclose(acc[:, 0], 2.0 * nu, rtol=0.05)
    assert np.max(np.abs(acc[:, 1])) < 1e-12


def test_interpolation_reproduces_linear_field():
    r, pr, m, inner, h = cloud(n=30)
    rho = ops.summation_density(pr, m, h)
    phi = 2.0 * r[:, 0] + r[:, 1]
    pts = jnp.asarray([[0.12, 0.13], [0.1, 0.1]])
    val = np.asarray(ops.interpolate(pts, r, phi, m / rho, h, jnp.ones(len(r), bool)))
    assert np.allclose(val, [0.37, 0.3], rtol=1e-3)
