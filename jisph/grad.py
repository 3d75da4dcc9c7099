"""Differentiable rollouts: ``lax.scan`` with rematerialisation, probe losses, FD checks
(docs/method.md §10). Scenes made for a loss (moved, or with a probe on every particle):
:mod:`jisph.scenes.edit`.

A rollout scans the pure step of :func:`jisph.step.make_step` over a fixed number of steps.
Reverse-mode AD through a plain scan stores every intermediate of every step (pair arrays,
kernel values, …): memory then grows like ``n_steps × (whole step)``. Here each step (or each
block of ``checkpoint_every`` steps) is wrapped in :func:`jax.checkpoint`, so the backward
pass keeps only the scan *carry* (state and neighbour list) at the block boundaries and
recomputes each block's interior when it gets there. With blocks of about √n steps the stored
carries also grow only like √n. The PPE solve is differentiated implicitly (its derivative
is a second, transposed PCG solve, see :mod:`jisph.ppe`), never through the PCG loop.

What is differentiable, and what is not:

- ``alpha_ds`` (DS radius) and ``kappa`` (HL Laplacian factor) enter the arithmetic and have
  a useful derivative. The loss is only *piecewise* smooth in ``alpha_ds``: DS acts on the
  pairs closer than α d, and a pair switching in or out of that set (at some step) is a kink
  in the loss. Central differences must not straddle one (see tests/test_grad.py).
- ``beta`` (free-surface threshold) enters only through comparisons ρ < βρ0: its AD
  derivative is exactly 0, and the true loss is piecewise constant (a jump each time a
  particle changes surface status). It is a leaf of :class:`~jisph.model.Model` for
  uniformity, not for fitting.
- The neighbour list (cutoff, box) passes through ``stop_gradient`` inside jax-md: a
  parameter that should move the support must enter the kernel, not the list.
- An overflow of the fixed-capacity neighbour list inside the rollout raises nothing: every
  function here returns the final list (or its overflow flag) so the caller can check it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from jisph.model import PARAMETERS, Model
from jisph.rollout import build_step, rollout
from jisph.scenes.builder import Scene
from jisph.state import SimState

__all__ = [
    "LossAux",
    "ProbeLoss",
    "build_step",
    "central_difference",
    "make_probe_loss",
    "rollout",
    "step_times",
]


def step_times(dt: float, n_steps: int, t0: float = 0.0) -> np.ndarray:
    """Times [s] after each of ``n_steps`` fixed steps of ``dt`` [s] from ``t0``."""
    return t0 + dt * np.arange(1, int(n_steps) + 1)


class LossAux(NamedTuple):
    """What a probe loss returns beside its value.

    probe: (n_steps,) probe pressure history [Pa] ((n_steps, P) for several probes);
    t: (n_steps,) times [s];
    overflow: neighbour-list overflow flag (True: the result is invalid, reallocate);
    cg_converged: every PCG solve met its tolerance; ds_active_fraction: (n_steps,) DS
    active pair fraction (its changes mark where the loss has kinks in alpha_ds).
    """

    probe: Array
    t: Array
    overflow: Array
    cg_converged: Array
    ds_active_fraction: Array


class ProbeLoss(NamedTuple):
    """A probe loss and what it was built from (see :func:`make_probe_loss`)."""

    fn: Callable[[Model], tuple[Array, LossAux]]
    times: np.ndarray
    target: np.ndarray
    weights: np.ndarray
    probe: str | tuple[str, ...]


def make_probe_loss(
    sim,
    target: Callable[[np.ndarray], np.ndarray] | np.ndarray,
    *,
    n_steps: int,
    probe: str | Sequence[str] = "wall",
    t_min: float = 0.0,
    checkpoint_every: int = 1,
    state: SimState | None = None,
    nbrs=None,
) -> ProbeLoss:
    """Loss(params) = mean over steps with t ≥ t_min (and over probes) of (p − target)² [Pa²].

    sim: a :class:`~jisph.driver.Simulation` with a *fixed* time step (``scene.physics.dt``),
    so that the step times do not depend on the parameters and the target can be evaluated
    once on the host. probe: a probe name of the scene, or several (a pressure-field loss;
    see :func:`with_particle_probes`). target: t [s] → pressure [Pa] (e.g.
    ``scene.theory["wall"]``; for several probes it may return (n_steps,) — the same target
    for all — or (n_steps, P)), or the target pressures [Pa] as an (n_steps,) or
    (n_steps, P) array. checkpoint_every: see :func:`rollout`. state, nbrs: start (default:
    the scene's initial state and the simulation's list).

    Returns a :class:`ProbeLoss`; ``fn(params) -> (loss, LossAux)`` is pure and jittable,
    for ``jax.value_and_grad(fn, has_aux=True)``. It does not check the overflow flag: the
    caller must (``aux.overflow``).
    """
    t0 = 0.0 if state is None else float(state.t)
    names, _, times, tgt, w = loss_window(sim.scene, target, n_steps=n_steps, probe=probe,
                                               t_min=t_min, t0=t0)
    step = build_step(sim, probes=names)
    state0 = sim.initial_state() if state is None else state
    nbrs0 = sim.nbrs if nbrs is None else nbrs

    def run(params):
        return rollout(step, state0, nbrs0, params, len(times),
                       checkpoint_every=checkpoint_every)

    return window_loss(run, times, tgt, w, dtype=sim.dtype, probe=probe, names=names)


def loss_window(scene: Scene, target, *, n_steps: int, probe, t_min: float, t0: float = 0.0,
                batch: int | None = None):
    """What a probe loss compares: (probe names, one probe?, step times [s], target [Pa] as
    (n_steps, P), or (B, n_steps, P) for a ``batch`` of B members, step weights (n_steps,)).

    target: t [s] → p [Pa], or pressures [Pa] of shape (n_steps,), (n_steps, P), and for a
    batch also (B, n_steps) or (B, n_steps, P). The weights average over the steps with
    t ≥ t_min, the probes and the members.
    """
    dt = scene.physics.dt
    if dt is None:
        raise ValueError(
            "a probe loss needs a fixed time step (scene built with dt=...): with the "
            "adaptive step the probe times would depend on the parameters"
        )
    single = isinstance(probe, str)
    names = (probe,) if single else tuple(probe)
    known = [p.name for p in scene.probes]
    missing = [p for p in names if p not in known]
    if not names or missing:
        raise ValueError(f"probe = {missing or probe!r} not among the scene's probes {known}")
    n, k = int(n_steps), len(names)
    times = step_times(dt, n, t0)
    tgt = np.asarray(target(times) if callable(target) else target, dtype=np.float64)
    if single and tgt.ndim >= 1 and tgt.shape[-1] == n:
        tgt = tgt[..., None]
    if tgt.shape == (n,):
        tgt = tgt[:, None]
    shape = (n, k) if batch is None else (batch, n, k)
    if tgt.shape in ((n, 1), (n, k)) or (batch is not None and tgt.shape == (batch, n, 1)):
        tgt = np.broadcast_to(tgt, shape)
    if tgt.shape != shape:
        allowed = f"({n},) or ({n}, {k})" + ("" if batch is None else
                                             f", ({batch}, {n}) or ({batch}, {n}, {k})")
        raise ValueError(f"target has shape {tgt.shape}; expected {allowed} (n_steps = {n}, "
                         f"P = {k} probes" + ("" if batch is None else f", B = {batch}") + ")")
    w = (times >= t_min - 1e-12 * dt).astype(np.float64)
    if not np.any(w):
        raise ValueError(f"t_min = {t_min} s leaves no step in the window (t ≤ {times[-1]:.4g} s)")
    w = w / (w.sum() * k * (1 if batch is None else batch))
    return names, single, times, tgt, w


def window_loss(run: Callable, times: np.ndarray, tgt: np.ndarray, w: np.ndarray, *, dtype,
                probe, names: tuple[str, ...]) -> ProbeLoss:
    """The :class:`ProbeLoss` of ``run(model) -> (state, nbrs, infos, probe values)`` (one
    rollout, or a vmapped batch of them: then every output has a leading member axis) against
    the target of :func:`loss_window`."""
    batched = tgt.ndim == 3
    single = isinstance(probe, str)
    tgt_j = jnp.asarray(tgt, dtype)
    w_j = jnp.asarray(w, dtype)

    def fn(params: Model):
        params = jax.tree_util.tree_map(lambda v: jnp.asarray(v, dtype), params)
        _, nb, infos, pv = run(params)
        aux = LossAux(
            probe=pv[..., 0] if single else pv,
            t=infos.t[0] if batched else infos.t,
            overflow=jnp.any(nb.did_buffer_overflow.astype(bool)),
            cg_converged=jnp.all(infos.cg_converged),
            ds_active_fraction=(jnp.mean(infos.ds_active_fraction, axis=0) if batched
                                else infos.ds_active_fraction),
        )
        return jnp.sum(w_j[:, None] * (pv - tgt_j) ** 2), aux

    return ProbeLoss(fn=fn, times=times, target=np.asarray(tgt[..., 0] if single else tgt),
                     weights=w, probe=probe if single else names)


def central_difference(
    f: Callable[[Model], Array],
    params: Model,
    field: str,
    eps: float,
) -> float:
    """(f(θ + ε e_field) − f(θ − ε e_field)) / 2ε for one field of ``params``.

    f: params → scalar (the first output is used if f returns a tuple); eps: absolute step in
    the field's units. Truncation error is O(ε²·f'''), round-off O(δf/ε) with δf the noise
    of f (PCG tolerance × |f|): choose ε where both are small, and where no kink of a
    piecewise-smooth f lies within ±ε.
    """
    def value(p):
        out = f(p)
        return float(out[0] if isinstance(out, tuple) else out)

    if field not in PARAMETERS:
        raise ValueError(f"field = {field!r} is not one of the model's parameters {PARAMETERS}")
    leaf = dict(zip(PARAMETERS, jax.tree_util.tree_leaves(params), strict=True))[field]
    base = float(leaf)

    def shifted(v: float):
        # the leaf's own type: a Python float beside array leaves would retrace a jitted f
        return jnp.asarray(v, jnp.result_type(leaf)) if hasattr(leaf, "dtype") else v

    plus = value(params.with_values(**{field: shifted(base + eps)}))
    minus = value(params.with_values(**{field: shifted(base - eps)}))
    return (plus - minus) / (2.0 * eps)
