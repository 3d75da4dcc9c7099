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

from jisph.model import ModelParams

#: Open interval each ModelParams field is kept in by the sigmoid transform.
BOUNDS: dict[str, tuple[float, float]] = {
    "alpha_ds": (0.0, 1.0),
    "kappa": (0.0, 2.0),
    "beta": (0.0, 1.0),
}

__all__ = ["BOUNDS", "CalibrationResult", "calibrate", "from_unconstrained", "probe_history",
           "to_unconstrained", "twin_target"]


def to_unconstrained(name: str, value: float) -> float:
    """z = logit((θ − lo)/(hi − lo)) for a parameter θ in (lo, hi)."""
    lo, hi = BOUNDS[name]
    s = (float(value) - lo) / (hi - lo)
    if not 0.0 < s < 1.0:
        raise ValueError(f"{name} = {value} is outside the open range ({lo}, {hi})")
    return float(np.log(s) - np.log1p(-s))


def from_unconstrained(name: str, z):
    """θ = lo + (hi − lo)·σ(z) (works on floats and JAX arrays)."""
    lo, hi = BOUNDS[name]
    return lo + (hi - lo) * jax.nn.sigmoid(z)


def probe_history(
    sim, params: ModelParams, *, n_steps: int, probe: str | Sequence[str] = "wall"
) -> np.ndarray:
    """Pressure history [Pa] of ``probe`` in a fixed-step run at ``params`` (a Simulation:
    (n_steps[, P]); an Ensemble: (B, n_steps[, P])). Raises RuntimeError if the neighbour list
    overflowed."""
    return sim.probe_history(params, n_steps=n_steps, probe=probe)


def twin_target(
    sim, alpha_ds: float, *, n_steps: int, probe: str | Sequence[str] = "wall"
) -> np.ndarray:
    """Target history [Pa] for a twin experiment: the same run with α_ds = ``alpha_ds``."""
    params = sim.model.params._replace(alpha_ds=float(alpha_ds))
    return probe_history(sim, params, n_steps=n_steps, probe=probe)


@dataclass
class CalibrationResult:
    """The outcome of :func:`calibrate`.

    params: the best iterate (lowest loss) as ModelParams; loss: its loss [Pa²];
    history: per iteration ``loss`` [Pa²], one column per fitted field (its value) and
    ``grad_<field>`` (dloss/dθ [Pa² per unit θ]); initial_loss [Pa²]; times [s], target [Pa],
    initial and fitted probe histories [Pa] ((n_steps,), or (n_steps, P) for P probes);
    wall_seconds: total, compile included.
    """

    params: ModelParams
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
        return float(getattr(self.params, name))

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
    """Fit ``fit`` (fields of :class:`~jisph.model.ModelParams`) by Adam on a probe MSE.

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
    base = sim.model.params
    start = {f: float(getattr(base, f)) for f in fit}
    for k, v in (init or {}).items():
        if k not in fit:
            raise ValueError(f"init names {k!r}, which is not fitted (fit = {fit})")
        start[k] = float(v)
    z0 = {f: to_unconstrained(f, start[f]) for f in fit}
    dtype = sim.dtype

    def to_params(z):
        return base._replace(**{f: from_unconstrained(f, z[f]) for f in fit})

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
        theta = {f: float(from_unconstrained(f, z[f])) for f in fit}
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
            lo, hi = BOUNDS[f]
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
        params=base._replace(**best_theta),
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


# -- command line (``jisph calibrate``; registered in jisph/cli.py) ------------------------


def add_parser(sub) -> None:
    """Register the ``calibrate`` subcommand on an argparse subparsers object."""
    c = sub.add_parser(
        "calibrate",
        help="fit alpha_ds (Adam through the solver) to a probe's theory or a twin run",
        description="Fit alpha_ds so that a probe's pressure history matches the scene's "
                    "theory (default) or a twin run at --twin ALPHA (docs/method.md §10). Writes "
                    "loss.csv, result.json and calibration.png to --out.",
    )
    c.add_argument("scene", help="scene name, e.g. oscillating-gravity")
    c.add_argument("--model", default="MODEL3", help="MODEL1..MODEL4 (default MODEL3; DS on)")
    c.add_argument("--case", default=None, help="oscillating-gravity case, CASE1..CASE4")
    c.add_argument("--dx", type=float, default=None, help="particle spacing [m]")
    c.add_argument("--width", type=float, default=None, help="tank width [m]")
    c.add_argument("--depth", type=float, default=None, help="water depth [m]")
    c.add_argument("--jitter", type=float, default=None, help="irregular-layout jitter ε")
    c.add_argument("--seed", type=int, default=None, help="layout seed")
    c.add_argument("--layout", default=None, choices=["relaxed", "jittered"],
                   help="irregular layout: packed after the jitter (relaxed) or not")
    c.add_argument("--dt", type=float, default=None, help="fixed time step [s]")
    c.add_argument("--probe", default=None, help="probe name (default: the scene's first)")
    c.add_argument("--steps", type=int, default=50, help="horizon in steps (default 50)")
    c.add_argument("--t-min", type=float, default=0.0, help="loss window start [s]")
    c.add_argument("--alpha0", type=float, default=0.6, help="start value (default 0.6)")
    c.add_argument("--twin", type=float, default=None, metavar="ALPHA",
                   help="target = the same run at alpha_ds = ALPHA (twin experiment)")
    c.add_argument("--iters", type=int, default=40, help="Adam iterations (default 40)")
    c.add_argument("--lr", type=float, default=0.15, help="initial learning rate (logit units)")
    c.add_argument("--final-lr", type=float, default=0.005, help="final learning rate")
    c.add_argument("--offset", default="0,0", metavar="DX,DY",
                   help="rigid translation of the scene [m] (jisph.grad.translate_scene; "
                        "default 0,0)")
    c.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    c.add_argument("--out", default="out/calibrate", help="output directory")


def cli_main(args) -> int:
    """Run ``jisph calibrate`` from parsed arguments."""
    import json
    from pathlib import Path

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    from jisph.driver import Simulation
    from jisph.grad import translate_scene
    from jisph.model import get_model
    from jisph.scenes import build_scene

    model = get_model(args.model)
    if not model.ds:
        raise ValueError(f"model {model.name} has no DS: alpha_ds does nothing to calibrate")
    opts = ("case", "dx", "width", "depth", "jitter", "seed", "layout", "dt")
    scene = build_scene(args.scene, model, **{k: getattr(args, k) for k in opts})
    off = tuple(float(v) for v in str(args.offset).split(","))
    if len(off) != 2:
        raise ValueError(f"--offset {args.offset!r}: give two numbers DX,DY")
    if any(off):
        scene = translate_scene(scene, off)
    probe = args.probe or scene.probes[0].name
    sim = Simulation(scene, model, dtype=args.dtype)
    print(scene.summary())
    if args.twin is not None:
        target = twin_target(sim, args.twin, n_steps=args.steps, probe=probe)
        what = f"twin run at alpha_ds = {args.twin}"
    else:
        if probe not in scene.theory:
            raise ValueError(f"probe {probe!r} has no theory in scene {args.scene!r}: "
                             "give --twin ALPHA")
        target = scene.theory[probe]
        what = "theory"
    print(f"model {model.name}, probe {probe!r} vs {what}, {args.steps} steps of "
          f"{scene.physics.dt} s, alpha_ds from {args.alpha0}")

    def report(i, row):
        print(f"  iter {i:3d}  alpha_ds {row['alpha_ds']:.5f}  loss {row['loss']:.6g} Pa²  "
              f"dL/dalpha {row['grad_alpha_ds']:.4g}", flush=True)

    res = calibrate(sim, target, n_steps=args.steps, probe=probe, init={"alpha_ds": args.alpha0},
                    learning_rate=args.lr, final_learning_rate=args.final_lr,
                    max_iters=args.iters, t_min=args.t_min, callback=report)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    res.to_csv(out / "loss.csv")
    before, after = res.rmse()
    summary = {
        "scene": scene.name, "config": scene.config, "model": model.name, "probe": probe,
        "target": what, "n_steps": args.steps, "dt": scene.physics.dt, "dtype": args.dtype,
        "alpha_start": args.alpha0, "alpha_fitted": res.value(), "loss_start": res.initial_loss,
        "loss_fitted": res.loss, "rmse_start": before, "rmse_fitted": after,
        "iterations": res.iterations, "wall_seconds": res.wall_seconds,
    }
    (out / "result.json").write_text(json.dumps(summary, indent=2, default=repr))
    png = plot_calibration(res, out / "calibration.png")
    print(f"alpha_ds {args.alpha0} -> {res.value():.5f}; loss {res.initial_loss:.6g} -> "
          f"{res.loss:.6g} Pa²; RMSE {before:.3f} -> {after:.3f} Pa "
          f"({res.iterations} iterations, {res.wall_seconds:.1f} s)")
    print(f"wrote {out / 'loss.csv'}, {out / 'result.json'} and {png}")
    return 0


def plot_calibration(res: CalibrationResult, path):
    """Loss curve, parameter path and probe histories (before/after/target) as one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(13, 3.6))
    it = np.arange(res.iterations)
    ax[0].semilogy(it, np.maximum(res.history["loss"], 1e-300))
    ax[0].set(xlabel="iteration", ylabel="loss [Pa²]", title="loss")
    for f in res.fit:
        ax[1].plot(it, res.history[f], label=f)
    ax[1].set(xlabel="iteration", ylabel="value", title="parameters")
    ax[1].legend()
    def first(a):  # (n,) | (n, P) | (B, n) | (B, n, P) -> the first history
        a = np.asarray(a)
        if a.ndim == 3 or (a.ndim == 2 and a.shape[0] != len(res.times)):
            a = a[0]
        return a if a.ndim == 1 else a[:, 0]

    ax[2].plot(res.times, first(res.target), "k-", label="target")
    ax[2].plot(res.times, first(res.initial_probe), "--", label="start")
    ax[2].plot(res.times, first(res.fitted_probe), ":", label="fitted")
    ax[2].set(xlabel="t [s]", ylabel="p [Pa]", title="probe (the first one)")
    ax[2].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
