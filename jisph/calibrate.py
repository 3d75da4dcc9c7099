"""Calibrating model parameters (α_ds first) with optax against a probe history (docs/method.md
§10).

The loss is the mean squared error [Pa²] of one probe's pressure history against a target
history over a window of a fixed-step run (:func:`jisph.grad.make_probe_loss`). Its gradient
flows through the whole rollout (``lax.scan`` with :func:`jax.checkpoint`) and through the PPE
(an implicit, transposed PCG solve). The fitted parameters stay in their open ranges through a
scaled sigmoid, θ = lo + (hi − lo)·σ(z), and Adam works on the unconstrained z.

Any scene, probe and target work: ``target`` is a callable t [s] → p [Pa] (e.g. the
oscillating-gravity theory ``scene.theory["wall"]``), an array of target pressures, or the
history of a twin run (:func:`twin_target`).

What limits a fit of α_ds: DS acts only on pairs closer than α_ds·d, so where no pair ever
comes that close the loss is flat in α_ds and its gradient is exactly 0 (a regular lattice at
rest: nothing to calibrate). Where DS acts, the loss is piecewise smooth (a kink each time a
pair switches in or out); Adam copes with the kinks, a decaying learning rate with the cusp
of a twin experiment's minimum. ``beta`` enters only through comparisons (AD gradient ≡ 0):
it can be listed in ``fit`` but will not move.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jisph.model import PARAMETERS, Model

#: Open interval each model parameter is kept in by the sigmoid transform (alpha_ds's upper
#: end is lowered to 1 − C_u for a model with DS on, see :func:`parameter_bounds`).
BOUNDS: dict[str, tuple[float, float]] = {
    "alpha_ds": (0.0, 1.0),
    "kappa": (0.0, 2.0),
    "beta": (0.0, 1.0),
}

__all__ = ["BOUNDS", "CalibrationResult", "calibrate", "from_unconstrained", "parameter_bounds",
           "probe_history", "to_unconstrained", "twin_target"]


def parameter_bounds(model: Model) -> dict[str, tuple[float, float]]:
    """The open interval of each parameter a fit of ``model`` stays in: :data:`BOUNDS`, with
    alpha_ds below 1 − C_u when DS is on (ordinary motion must not trigger DS,
    docs/method.md §4), so that a fitted model is a valid one."""
    out = dict(BOUNDS)
    if model.ds:
        out["alpha_ds"] = (BOUNDS["alpha_ds"][0], 1.0 - model.courant)
    return out


def to_unconstrained(name: str, value: float, bounds=BOUNDS) -> float:
    """z = logit((θ − lo)/(hi − lo)) for a parameter θ in (lo, hi) = bounds[name]."""
    lo, hi = bounds[name]
    s = (float(value) - lo) / (hi - lo)
    if not 0.0 < s < 1.0:
        raise ValueError(f"{name} = {value} is outside the open range ({lo}, {hi})")
    return float(np.log(s) - np.log1p(-s))


def from_unconstrained(name: str, z, bounds=BOUNDS):
    """θ = lo + (hi − lo)·σ(z) (works on floats and JAX arrays)."""
    lo, hi = bounds[name]
    return lo + (hi - lo) * jax.nn.sigmoid(z)


def probe_history(
    sim, model: Model, *, n_steps: int, probe: str | Sequence[str] = "wall"
) -> np.ndarray:
    """Pressure history [Pa] of ``probe`` in a fixed-step run of ``model`` (a Simulation:
    (n_steps[, P]); an Ensemble: (B, n_steps[, P])). Raises RuntimeError if the neighbour list
    overflowed."""
    return sim.probe_history(model, n_steps=n_steps, probe=probe)


def twin_target(
    sim, alpha_ds: float, *, n_steps: int, probe: str | Sequence[str] = "wall"
) -> np.ndarray:
    """Target history [Pa] for a twin experiment: the same run with α_ds = ``alpha_ds``."""
    return probe_history(sim, sim.model.replace(alpha_ds=float(alpha_ds)), n_steps=n_steps,
                         probe=probe)


@dataclass
class CalibrationResult:
    """The outcome of :func:`calibrate`.

    model: the simulation's model at the best iterate (lowest loss), validated;
    loss: its loss [Pa²]; history: per iteration ``loss`` [Pa²], one column per fitted field
    (its value) and ``grad_<field>`` (dloss/dθ [Pa² per unit θ]); initial_loss [Pa²];
    times [s], target [Pa], initial and fitted probe histories [Pa] ((n_steps,), or
    (n_steps, P) for P probes);
    wall_seconds: total, compile included.
    """

    model: Model
    loss: float
    initial_loss: float
    iterations: int
    fit: tuple[str, ...]
    history: dict[str, np.ndarray]
    times: np.ndarray
    target: np.ndarray
    initial_probe: np.ndarray
    fitted_probe: np.ndarray
    wall_seconds: float
    extra: dict = field(default_factory=dict)

    def value(self, name: str = "alpha_ds") -> float:
        return float(dict(zip(PARAMETERS, jax.tree_util.tree_leaves(self.model),
                              strict=True))[name])

    def rmse(self) -> tuple[float, float]:
        """RMSE [Pa] of the probe against the target, (initial, fitted), over all steps."""
        before = float(np.sqrt(np.mean((self.initial_probe - self.target) ** 2)))
        after = float(np.sqrt(np.mean((self.fitted_probe - self.target) ** 2)))
        return before, after

    def to_csv(self, path) -> None:
        """Write the loss curve: iteration, loss, fitted values, gradients."""
        cols = ["loss", *self.fit, *[f"grad_{f}" for f in self.fit]]
        data = np.column_stack([np.arange(self.iterations)] + [self.history[c] for c in cols])
        np.savetxt(path, data, delimiter=",", header=",".join(["iteration", *cols]),
                   comments="")


def calibrate(
    sim,
    target: Callable[[np.ndarray], np.ndarray] | np.ndarray,
    *,
    n_steps: int,
    probe: str | Sequence[str] = "wall",
    fit: Sequence[str] = ("alpha_ds",),
    init: dict[str, float] | None = None,
    learning_rate: float = 0.1,
    final_learning_rate: float = 0.005,
    max_iters: int = 60,
    t_min: float = 0.0,
    checkpoint_every: int = 1,
    tol: float = 0.0,
    callback: Callable[[int, dict], None] | None = None,
) -> CalibrationResult:
    """Fit ``fit`` (parameters of the simulation's :class:`~jisph.model.Model`) by Adam on a
    probe MSE.

    sim: a :class:`~jisph.driver.Simulation` whose scene has a fixed time step, or a
    :class:`~jisph.ensemble.Ensemble` (the loss is then the mean over its members, see
    :meth:`~jisph.ensemble.Ensemble.probe_loss`); target:
    t [s] → p [Pa], or the target pressures [Pa] (see :func:`jisph.grad.make_probe_loss`);
    n_steps: horizon (steps); probe: the scene probe compared, or several (the loss is then
    the mean over steps and probes); init: start values (default: the model's), e.g.
    ``{"alpha_ds": 0.6}``; learning_rate → final_learning_rate: a cosine decay over
    max_iters Adam steps, in the unconstrained (logit) coordinates; t_min: the loss window
    starts at t_min [s]; checkpoint_every: see :func:`jisph.grad.rollout`; tol: stop early
    once the loss is ≤ tol [Pa²]; callback(i, row) after each iteration.

    Every iteration checks, on the host, the neighbour-list overflow flag (overflow: the list
    is reallocated with more room and the iteration redone) and that loss and gradient are
    finite (else RuntimeError). The best iterate is returned, not the last.
    """
    fit = tuple(fit)
    bad = [f for f in fit if f not in BOUNDS]
    if not fit or bad:
        raise ValueError(f"fit = {fit!r}: choose fields from {', '.join(BOUNDS)}")
    if max_iters < 1:
        raise ValueError(f"max_iters = {max_iters} must be >= 1")
    if not (learning_rate > 0 and final_learning_rate > 0):
        raise ValueError("learning rates must be > 0")
    base = sim.model
    bounds = parameter_bounds(base)
    start = {f: float(v) for f, v in zip(PARAMETERS, jax.tree_util.tree_leaves(base), strict=True)
             if f in fit}
    for k, v in (init or {}).items():
        if k not in fit:
            raise ValueError(f"init names {k!r}, which is not fitted (fit = {fit})")
        start[k] = float(v)
    z0 = {f: to_unconstrained(f, start[f], bounds) for f in fit}
    dtype = sim.dtype

    def to_params(z):
        return base.with_values(**{f: from_unconstrained(f, z[f], bounds) for f in fit})

    schedule = optax.cosine_decay_schedule(
        learning_rate, decay_steps=max(max_iters - 1, 1),
        alpha=final_learning_rate / learning_rate,
    )
    opt = optax.adam(schedule)

    def build():
        loss = sim.probe_loss(target, n_steps=n_steps, probe=probe, t_min=t_min,
                    checkpoint_every=checkpoint_every)

        def objective(z):
            return loss.fn(to_params(z))

        vg = jax.value_and_grad(objective, has_aux=True)

        @jax.jit
        def iterate(z, opt_state):
            (value, aux), g = vg(z)
            updates, opt_state = opt.update(g, opt_state, z)
            return optax.apply_updates(z, updates), opt_state, value, aux, g

        return loss, iterate

    t0 = _time.perf_counter()
    loss, iterate = build()
    z = {f: jnp.asarray(v, dtype) for f, v in z0.items()}
    opt_state = opt.init(z)
    rows: list[dict] = []
    best = (np.inf, None, None)
    first_probe = None
    reallocations = 0
    i = 0
    while i < max_iters:
        theta = {f: float(from_unconstrained(f, z[f], bounds)) for f in fit}
        z_new, opt_new, value, aux, g = iterate(z, opt_state)
        if bool(aux.overflow):
            reallocations += 1
            if reallocations > 5:
                raise RuntimeError("neighbour list keeps overflowing during calibration")
            sim.grow_neighbour_capacity()
            loss, iterate = build()
            continue
        value = float(value)
        # dloss/dθ = dloss/dz / (dθ/dz), dθ/dz = (θ − lo)(hi − θ)/(hi − lo)
        grads = {}
        for f in fit:
            lo, hi = bounds[f]
            dtheta = (theta[f] - lo) * (hi - theta[f]) / (hi - lo)
            grads[f] = float(g[f]) / dtheta if dtheta > 0 else float("nan")
        if not (np.isfinite(value) and all(np.isfinite(float(g[f])) for f in fit)):
            raise RuntimeError(
                f"non-finite loss or gradient at iteration {i} ({theta}): loss {value}, "
                f"gradient {grads}: look for a sqrt/division at 0 in the step's derivative "
                "(a 0/0 where two particles coincide, say)"
            )
        if first_probe is None:
            first_probe = np.asarray(aux.probe)
        row = {"loss": value, **theta, **{f"grad_{f}": grads[f] for f in fit}}
        rows.append(row)
        if value < best[0]:
            best = (value, dict(theta), np.asarray(aux.probe))
        if callback is not None:
            callback(i, row)
        i += 1
        if value <= tol:
            break
        z, opt_state = z_new, opt_new
    history = {k: np.asarray([r[k] for r in rows]) for k in rows[0]}
    best_loss, best_theta, best_probe = best
    return CalibrationResult(
        model=base.replace(**best_theta),
        loss=float(best_loss),
        initial_loss=float(history["loss"][0]),
        iterations=len(rows),
        fit=fit,
        history=history,
        times=loss.times,
        target=loss.target,
        initial_probe=first_probe,
        fitted_probe=best_probe,
        wall_seconds=_time.perf_counter() - t0,
        extra={"reallocations": reallocations, "start": start},
    )
