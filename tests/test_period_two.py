"""The projection's stability: the linearised step's eigenvalues (jisph.spectrum).

Still tank 0.3 m × 0.1 m at dx = 1 cm (290 fluid particles), float64, linearised at t = 0.
An eigenvalue of the velocity map below −1 is a period-2 mode: the pressure correction
over-corrects a divergence and the error flips sign and grows every step. For the velocity map
P = I − G A⁻¹ D (D the divergence, A the PPE Laplacian, G the corrector's gradient) that happens
where A⁻¹DG has an eigenvalue above 2 (docs/method.md §5.7). Measured (dx = 1 cm): CISPH −0.125 on
the lattice, −1.45 at jitter ε = 0.2 (−0.144 with κ = 1); GC −0.093 at ε = 0.3.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jisph
from jisph.scenes import hydrostatic
from jisph.spectrum import step_spectrum


def _sim(model, jitter, *, dtype="float64", width=0.3):
    m = jisph.get_model(model) if isinstance(model, str) else model
    scene = hydrostatic.build(h_over_dx=m.h_over_dx, dx=0.01, width=width, depth=0.1,
                              jitter=jitter, seed=0)
    return jisph.Simulation(scene, m, dtype=dtype)


@functools.cache
def _min_eig(model, jitter):
    return step_spectrum(_sim(model, jitter), k=3).extreme("SR")[0].real


def test_arnoldi_on_differences_matches_the_dense_jacobian():
    """ARPACK on forward differences finds the dense jacfwd Jacobian's extreme eigenvalue."""
    sim = _sim("MODEL1", 0.2, width=0.06)
    st = sim.run(0.002, progress=False, chunk_steps=4).state  # |u| > 0: differentiable
    spec = step_spectrum(sim, st, k=2)

    tight = jisph.Simulation(
        hydrostatic.build(h_over_dx=sim.model.h_over_dx, dx=0.01, width=0.06, depth=0.1,
                          jitter=0.2, seed=0), sim.model)
    step = tight.make_step()
    nb = tight.search.allocate(st.particles.r)
    fi = jnp.asarray(spec.particles)

    def u_map(x):
        u = st.particles.u.at[fi].set(x.reshape(-1, 2))
        out = step(st._replace(particles=st.particles._replace(u=u)), nb, tight.model)[0]
        return out.particles.u[fi].ravel()

    jac = np.asarray(jax.jit(jax.jacfwd(u_map))(st.particles.u[fi].ravel()))
    dense = np.linalg.eigvals(jac)
    assert spec.dt > 0
    assert abs(spec.extreme("SR")[0].real - dense.real.min()) < 1e-4


def test_lattice_projection_is_a_contraction():
    assert _min_eig("MODEL1", 0.0) > -0.5  # measured −0.125


def test_gc_projection_is_a_contraction_on_jittered_layouts():
    """GC's difference form has no self term: the projection stays a contraction."""
    assert _min_eig("MODEL2", 0.3) > -0.5  # measured −0.093


def test_cisph_overshoot_scales_as_one_over_kappa():
    """1 − λ_min = the largest eigenvalue of A⁻¹DG, and A ∝ κ: doubling κ halves it."""
    over_half = 1.0 - _min_eig("MODEL1", 0.2)
    over_one = 1.0 - _min_eig(jisph.get_model("MODEL1", kappa=1.0), 0.2)
    assert over_half > 2.0  # unstable at κ = ½: measured 2.45
    assert 1.7 < over_half / over_one < 2.3  # measured 2.14


@pytest.mark.xfail(strict=True, reason="CISPH's symmetric gradient over-corrects on irregular "
                   "layouts (docs/method.md §5.7, docs/known-problems.md)")
def test_cisph_projection_is_a_contraction_on_jittered_layouts():
    assert _min_eig("MODEL1", 0.2) > -1.0  # measured −1.45


def test_self_term_in_the_ppe_makes_cisph_a_contraction_on_jittered_layouts():
    """With the self term's net divergence on the PPE's diagonal (ppe_self_term="lumped") the
    operator knows what CISPH's gradient does to a pressure mode: λ_min from −1.45 to GC's level."""
    lam = _min_eig(jisph.get_model("MODEL1", ppe_self_term="lumped"), 0.2)
    assert lam > -0.5  # measured −0.077 (at dx = 5 mm, ε = 0.3: −0.165 against −7.24)


def test_bad_arguments_are_named():
    sim = _sim("MODEL1", 0.0, width=0.1)
    with pytest.raises(ValueError, match="which"):
        step_spectrum(sim, which="XX")
    with pytest.raises(ValueError, match="variables"):
        step_spectrum(sim, variables="p")
    with pytest.raises(ValueError, match="k = 0"):
        step_spectrum(sim, k=0)
    with pytest.raises(ValueError, match="float64"):
        step_spectrum(_sim("MODEL1", 0.0, width=0.1, dtype="float32"))


# --- the run's watch for it ---------------------------------------------------------------


def _watch(series, **kw):
    from jisph.observers import PeriodTwoWatch

    w = PeriodTwoWatch(["a", "b"], **kw)
    t = np.arange(len(series)) * 1e-3
    p = np.column_stack([np.full(len(series), 1000.0), series])
    for lo in range(0, len(series), 7):  # chunks of 7 steps: runs cross chunk boundaries
        w.steps(t[lo:lo + 7], p[lo:lo + 7], {})
    return w.found


def test_watch_fires_on_an_alternation_only():
    k = np.arange(60)
    assert _watch(500 + 20.0 * (-1.0) ** k * (k > 30)) is not None  # ±2 % from step 31
    assert "probe 'b'" in _watch(500 + 20.0 * (-1.0) ** k * (k > 30))
    assert _watch(500 + 400 * np.sin(2 * np.pi * k / 160)) is None  # a resolved wave
    assert _watch(500 + 900.0 * (k == 30)) is None  # an impact spike
    assert _watch(500 + 2.0 * (-1.0) ** k) is None  # |d| = 0.8 % of 500: below 1 %
    assert _watch(500 + 2.0 * (-1.0) ** k, fraction=0.002) is not None
    assert _watch(1.0 * (-1.0) ** k) is None  # near zero: judged against ¼ of probe a's 1000
    with pytest.raises(ValueError, match="steps"):
        _watch(np.zeros(10), steps=2)


def test_run_reports_the_period_two_mode_of_a_jittered_layout():
    """MODEL1 on the ε = 0.2 tank (λ_min = −1.45) warns and records it; MODEL2 (−0.09) not."""
    from jisph.observers import OscillationWarning

    with pytest.warns(OscillationWarning, match="probe 'bottom' alternates"):
        res = _sim("MODEL1", 0.2).run(0.02, progress=False, chunk_steps=20)
    assert "period-2" in res.extra["oscillation"]
    quiet = _sim("MODEL2", 0.2).run(0.02, progress=False, chunk_steps=20)
    assert quiet.extra["oscillation"] is None
