"""The one stepping engine: the pure step of a simulation, scanned over a number of steps.

:func:`build_step` makes the step of a :class:`~jisph.driver.Simulation`; :func:`rollout`
scans it with ``lax.scan``, optionally rematerialised for reverse-mode AD. The driver's
chunks, the ensemble's vmapped chunks, the differentiable losses and the calibration all run
through these two functions.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import jax
import jax.numpy as jnp

from jisph.model import Model
from jisph.state import SimState
from jisph.step import make_step

__all__ = ["Executables", "build_step", "rollout"]


def build_step(
    sim,
    *,
    probes: tuple[str, ...] | None = None,
    t_end: float | None = None,
    neighbour_update: Callable | None = None,
) -> Callable:
    """The pure step of a :class:`~jisph.driver.Simulation`, recording only ``probes``.

    probes: names of the scene probes to record, in this order (None: all, as
    ``sim.make_step``). A loss on one probe should record only that one: the others cost
    work in every step (a kernel-interpolated probe is a P × N sum) and their derivatives
    are computed even when unused. t_end, neighbour_update: see :func:`jisph.step.make_step`.
    """
    s = sim.scene
    chosen = s.probes
    if probes is not None:
        by_name = {p.name: p for p in s.probes}
        missing = [n for n in probes if n not in by_name]
        if missing:
            raise ValueError(f"probe(s) {missing} not in the scene's probes {list(by_name)}")
        chosen = tuple(by_name[n] for n in probes)
    return make_step(
        model=sim.model, physics=s.physics, search=sim.search, kind=s.kind,
        wall_of=s.wall_of, probes=chosen, t_end=t_end, dtype=sim.dtype,
        neighbour_update=neighbour_update, body=s.body, pack_pairs=sim.pack_pairs,
    )


def _scan_steps(step: Callable, state, nbrs, params, n: int, remat: bool):
    def body(carry, _):
        st, nb = carry
        st, nb, info, pv = step(st, nb, params)
        return (st, nb), (info, pv)

    if remat:
        body = jax.checkpoint(body, prevent_cse=False)
    (state, nbrs), (infos, pvals) = jax.lax.scan(body, (state, nbrs), None, length=n)
    return state, nbrs, infos, pvals


def rollout(
    step: Callable,
    state: SimState,
    nbrs,
    params: Model,
    n_steps: int,
    *,
    checkpoint_every: int = 1,
):
    """Advance ``n_steps`` with ``step``; returns ``(state, nbrs, infos, probe_values)``.

    infos: :class:`~jisph.state.StepInfo` with a leading (n_steps,) axis; probe_values:
    (n_steps, n_probes) pressures [Pa] after each step.

    checkpoint_every: 0 — no rematerialisation (reverse mode stores every intermediate of
    every step; fastest, most memory); 1 — each step is a :func:`jax.checkpoint` (the
    backward pass stores one carry per step and recomputes that step); k > 1 — blocks of k
    steps, each block a checkpoint around an inner scan (stores n/k carries plus, while one
    block is being differentiated, k carries of that block; k ≈ √n minimises the total).
    The forward values are identical in all three modes.
    """
    n_steps = int(n_steps)
    k = int(checkpoint_every)
    if n_steps < 1:
        raise ValueError(f"n_steps = {n_steps} must be >= 1")
    if k < 0:
        raise ValueError(f"checkpoint_every = {k} must be >= 0")
    if k <= 1:
        return _scan_steps(step, state, nbrs, params, n_steps, remat=k == 1)

    n_blocks, rest = divmod(n_steps, k)

    def block(carry, _):
        st, nb = carry
        st, nb, infos, pvals = _scan_steps(step, st, nb, params, k, remat=True)
        return (st, nb), (infos, pvals)

    block = jax.checkpoint(block, prevent_cse=False)
    parts = []
    if n_blocks:
        (state, nbrs), (infos, pvals) = jax.lax.scan(
            block, (state, nbrs), None, length=n_blocks
        )
        flat = jax.tree_util.tree_map(lambda a: a.reshape((n_blocks * k,) + a.shape[2:]),
                                      (infos, pvals))
        parts.append(flat)
    if rest:
        state, nbrs, infos, pvals = _scan_steps(step, state, nbrs, params, rest, remat=True)
        parts.append((infos, pvals))
    infos, pvals = jax.tree_util.tree_map(lambda *a: jnp.concatenate(a), *parts)
    return state, nbrs, infos, pvals


class Executables:
    """Ahead-of-time compiled calls of jitted functions, one per function and argument
    signature, with the seconds spent compiling (or loading from JAX's persistent cache), so
    that a run can report its speed without compilation."""

    def __init__(self) -> None:
        self._cache: dict = {}
        self.compile_seconds = 0.0

    def __call__(self, fn: Callable, *args):
        """``fn(*args)``, through an executable compiled for ``args``' shapes and dtypes."""
        if not hasattr(fn, "lower"):  # not a jitted function: call it as it is
            return fn(*args)
        leaves, tree = jax.tree_util.tree_flatten(args)
        key = (fn, tree, tuple((jnp.shape(x), jnp.result_type(x), getattr(x, "weak_type", False),
                                getattr(x, "sharding", None)) for x in leaves))
        exe = self._cache.get(key)
        if exe is None:
            t0 = time.perf_counter()
            exe = fn.lower(*args).compile()
            self.compile_seconds += time.perf_counter() - t0
            self._cache[key] = exe
        return exe(*args)
