"""The model is one frozen pytree: its parameters are leaves, every other field is static."""

import jax
import jax.numpy as jnp
import pytest

from jisph import Simulation
from jisph.calibrate import parameter_bounds
from jisph.kernel import consistent_kappa
from jisph.model import MODEL1, MODEL3, MODEL4, PARAMETERS, Model
from jisph.scenes import hydrostatic


def test_the_leaves_are_the_parameters_and_the_rest_is_static():
    leaves, treedef = jax.tree_util.tree_flatten(MODEL4)
    assert len(leaves) == len(PARAMETERS) == 3
    assert leaves == [MODEL4.alpha_ds, consistent_kappa(MODEL4.h_over_dx), MODEL4.beta]
    doubled = jax.tree_util.tree_map(lambda v: 2 * v, MODEL4)
    assert doubled.alpha_ds == 2 * MODEL4.alpha_ds and doubled.beta == 2 * MODEL4.beta
    assert doubled.gradient == "gc" and doubled.ds and doubled.name == "MODEL4"
    assert MODEL4.same_scheme(doubled)
    assert not MODEL4.same_scheme(MODEL3)
    assert not MODEL4.same_scheme(MODEL4.replace(courant=0.05))


def test_the_gradient_has_the_model_shape():
    m = jax.tree_util.tree_map(jnp.asarray, MODEL3)
    g = jax.grad(lambda mm: mm.alpha_ds ** 2 + 3.0 * mm.kappa + 0.0 * mm.beta)(m)
    assert isinstance(g, Model)
    assert float(g.alpha_ds) == pytest.approx(2 * MODEL3.alpha_ds)
    assert float(g.kappa) == pytest.approx(3.0)
    assert float(g.beta) == 0.0


def test_with_values_takes_tracers_and_validated_checks_them():
    traced = jax.jit(lambda a: MODEL3.with_values(alpha_ds=a).alpha_ds * 2)(0.5)
    assert float(traced) == 1.0
    with pytest.raises(ValueError, match="not among the model's parameters"):
        MODEL3.with_values(courant=0.2)
    # the DS Courant rule sees a parameter set after construction
    with pytest.raises(ValueError, match="courant = 0.1 must be <= 1 - alpha_ds"):
        MODEL3.with_values(alpha_ds=0.95).validated()
    assert MODEL3.with_values(alpha_ds=jnp.asarray(0.8)).validated().alpha_ds == 0.8


def test_a_run_checks_the_model_it_is_given():
    sim = Simulation(hydrostatic.build(dx=0.05, width=0.3, depth=0.2), MODEL3)
    with pytest.raises(ValueError, match="1 - alpha_ds"):
        sim.run(0.01, model=MODEL3.with_values(alpha_ds=0.95), progress=False)
    with pytest.raises(ValueError, match="with other parameter values"):
        sim.run(0.01, model=MODEL1, progress=False)


def test_a_step_refuses_another_scheme():
    sim = Simulation(hydrostatic.build(dx=0.05, width=0.3, depth=0.2), MODEL1)
    step = sim.make_step()
    with pytest.raises(ValueError, match="differs in more than its parameters"):
        jax.eval_shape(step, sim.initial_state(), sim.nbrs, MODEL4)


def test_a_fit_stays_where_the_model_is_valid():
    lo, hi = parameter_bounds(MODEL3)["alpha_ds"]
    assert (lo, hi) == (0.0, pytest.approx(1.0 - MODEL3.courant))
    assert parameter_bounds(MODEL1)["alpha_ds"] == (0.0, 1.0)


def test_gradient_mode_smooths_only_the_switches_the_model_has():
    m4 = MODEL4.gradient_mode()
    assert (m4.ds_width, m4.gc_safeguard, m4.det_blend) == (0.01, "blend", 0.05)
    assert m4.replace(ds_width=0.0, gc_safeguard="identity", det_blend=1.0) == MODEL4
    m3 = MODEL3.gradient_mode(ds_width=0.004)
    assert (m3.ds_width, m3.gc_safeguard) == (0.004, "identity")  # CISPH: no det_min switch
    assert MODEL1.gradient_mode() == MODEL1
    with pytest.raises(ValueError, match="det_blend"):
        MODEL4.gradient_mode(det_blend=0.0)
