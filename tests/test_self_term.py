"""The CISPH self term on the PPE's diagonal (``Model.ppe_self_term``, docs/method.md §5.7).

The CISPH gradient's self term 2p_i L_i s_i/ρ_i² (s_i = Σ_j m_j ∇_iW_ij) moves particle i alone
for a pressure at i; the HS source of that motion is −(2/ρ0)(L_i s_i)·s_i p_i/ρ_i² in row i and
as much again over its neighbours' rows. ``"lumped"`` puts the column sum on the diagonal,
``"diagonal"`` row i's own share: both are identities of the operators, checked here to
round-off on a jittered cloud of fluid particles.
"""

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import cloud

from jisph import operators as ops
from jisph import stages as sg
from jisph.state import Kind

RHO0 = 1000.0
DT = 1e-3


@pytest.fixture(scope="module")
def jittered():
    r, pr, m, inner, h = cloud(n=20, jitter=0.2, seed=3)
    lay = sg.make_layout(np.full(len(r), Kind.FLUID), None, None)
    rho = ops.summation_density(pr, m, h)
    return pr, m, rho, lay


def _self_term_source(pr, m, rho, p):
    """The HS source of the corrector's self-term velocity Δt·2 p_i L_i s_i/ρ_i² [1/s²]."""
    lmat, _ = ops.renormalisation(ops.correction_matrix(pr, m / rho), 0.3)
    s = jnp.sum(ops.gather(m, pr.j)[..., None] * ops.grad_w(pr), axis=1)
    v = DT * 2.0 * (p / rho**2)[:, None] * jnp.einsum("nab,nb->na", lmat, s)
    return ops.hs_source(ops.density_rate(pr, v, m), RHO0, DT)


def _diag(mode, pr, m, rho, lay):
    return sg.self_term_diagonal(pr, rho, m, lay, lay.solved, mode=mode, rho0=RHO0,
                                 det_min=0.3, det_blend=1.0)


def test_lumped_diagonal_is_the_net_source_of_the_self_term(jittered):
    pr, m, rho, lay = jittered
    c = _diag("lumped", pr, m, rho, lay)
    p = 1e3 + 500.0 * np.random.default_rng(0).standard_normal(len(rho))  # any pressure
    net = float(jnp.sum(_self_term_source(pr, m, rho, jnp.asarray(p))))
    assert net == pytest.approx(-float(jnp.sum(c * p)), rel=1e-10)
    assert float(jnp.min(c)) >= 0.0 and float(jnp.max(c)) > 0.0


def test_diagonal_mode_is_row_i_own_share(jittered):
    pr, m, rho, lay = jittered
    c = np.asarray(_diag("diagonal", pr, m, rho, lay))
    for k in (0, 57, 211):
        delta = jnp.zeros(len(rho)).at[k].set(1.0)
        own = float(_self_term_source(pr, m, rho, delta)[k])
        assert own == pytest.approx(-c[k], rel=1e-10)
    lumped = np.asarray(_diag("lumped", pr, m, rho, lay))
    assert np.allclose(lumped, 2.0 * c)


def test_it_vanishes_in_a_full_lattice_support():
    r, pr, m, inner, h = cloud(n=20, jitter=0.0)
    lay = sg.make_layout(np.full(len(r), Kind.FLUID), None, None)
    c = np.asarray(_diag("lumped", pr, m, ops.summation_density(pr, m, h), lay))
    a = np.asarray(ops.laplacian_weights(pr, "hl", m=m, rho=None, rho0=RHO0, kappa=0.5, h=h))
    assert np.max(c[inner]) < 1e-12 * np.max(np.sum(a, axis=1))
    assert np.max(c[~inner]) > 1e-3 * np.max(np.sum(a, axis=1))  # the cut support's edge


def test_bad_settings_are_named():
    import jisph

    with pytest.raises(ValueError, match="ppe_self_term"):
        jisph.get_model("MODEL1", ppe_self_term="full")
    with pytest.raises(ValueError, match="gradient = 'gc'"):
        jisph.get_model("MODEL4", ppe_self_term="lumped")
    assert "PPE self term (lumped)" in jisph.get_model("MODEL1", ppe_self_term="lumped").describe()
