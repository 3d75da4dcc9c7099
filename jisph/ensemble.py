"""Ensembles: a batch of layouts through one compiled, vmapped step, sharded over devices.

docs/method.md §10: the members are the same scene with different irregular layouts (seeds); they
share everything static (particle count and kinds, walls, probes, physics), so one step,
compiled once, advances all of them: ``vmap`` over the member axis of the state and of the
neighbour lists.

Neighbour lists. jax-md lists carry static fields (capacity, cell-list function), so every
member uses lists derived from one *template*, allocated for the worst member
(:meth:`~jisph.neighbours.NeighbourSearch.allocate_shared`) and rebuilt per member inside jit.
Under ``vmap`` jax-md's rebuild ``lax.cond`` becomes a select that rebuilds on every call, so
the step gets :meth:`~jisph.neighbours.NeighbourSearch.batch_update`: a ``lax.pmax`` over the
member axis asks whether *any* member moved more than half the skin, an unbatched scalar that
keeps the ``lax.cond`` a real branch; inside it jax-md still decides per member, so each member
rebuilds exactly when it would alone. An overflow of the shared capacity in any member
reallocates the template for all members and redoes the chunk.

Calibration over layouts: :meth:`Ensemble.probe_loss`, the ensemble-mean probe loss, goes to
:func:`jisph.calibrate.calibrate` in place of a single simulation's.

Devices. With more than one device (``jax.devices()``), the batch is split over a 1-D
:class:`jax.sharding.Mesh` (axis ``"batch"``) with ``jax.shard_map``: each device advances
its own slice of members, with its own rebuild decision; nothing is communicated between
devices during a chunk. A batch that does not divide evenly is padded with copies of the last
member, whose results are dropped. On CPU, ``XLA_FLAGS=--xla_force_host_platform_device_count=4``
(set before JAX is imported) gives four host devices to test with.

Multi-host use (several processes, e.g. one per node, each with its own accelerators):
call ``jax.distributed.initialize()`` (coordinator address, number of processes and process
id, or nothing under SLURM/TPU pods) in every process *before* anything else touches JAX;
then ``jax.devices()`` lists the devices of all processes and the same
``Ensemble(..., devices=jax.devices())`` builds one global mesh. Every process must build
the same members in the same order (same seeds); the stacked host arrays are placed with
:func:`jax.make_array_from_callback`, which only transfers the shards each process owns,
and results are fetched with ``jax.experimental.multihost_utils.process_allgather``
(:meth:`Ensemble.run` does this when ``jax.process_count() > 1``). Run the same script in
every process.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Sequence
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from jisph.driver import Simulation
from jisph.grad import ProbeLoss, loss_window, window_loss
from jisph.model import MODEL1, Model
from jisph.observers import LoopCounters
from jisph.results import (
    EnsembleResult,
    RunRecords,
    RunResult,
    SimulationError,
    check_chunk,
    default_metric,
)
from jisph.rollout import Executables, build_step, rollout
from jisph.scenes.builder import Scene
from jisph.state import SimState
from jisph.timecontrol import finished

AXIS = "batch"  # mesh axis the members are split over
MEMBER = "member"  # vmap axis inside one device's slice

__all__ = ["AXIS", "MEMBER", "Ensemble", "EnsembleResult", "default_metric"]


def _same_statics(a: Scene, b: Scene) -> str | None:
    """Why b cannot share a's compiled step (None if it can)."""
    if a.n != b.n:
        return f"particle count {b.n} != {a.n}"
    for name in ("kind", "wall_of"):
        if not np.array_equal(getattr(a, name), getattr(b, name)):
            return f"{name} differs"
    if a.probes != b.probes:
        return "probes differ"
    if not np.allclose(a.lower, b.lower) or not np.allclose(a.upper, b.upper):
        return "domain (lower/upper) differs"
    pa, pb = a.physics, b.physics
    for name in ("dx", "rho0", "nu", "dt", "dt_max", "cg_tol", "cg_maxiter", "cg_preconditioner",
                 "cg_coarse_cell", "cg_warm_start"):
        if getattr(pa, name) != getattr(pb, name):
            return f"physics.{name} differs"
    if a.config.get("gravity") != b.config.get("gravity"):
        return "gravity differs"
    if a.h_over_dx != b.h_over_dx:
        return "h_over_dx differs"
    return None


def _stack(trees):
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *trees)


class Ensemble:
    """B members (same scene, different layouts) advanced together by one vmapped step.

    scenes: the members (static parts must agree, see :func:`_same_statics`); model, dtype,
    skin [m], capacity_multiplier: as for :class:`~jisph.driver.Simulation`; devices: the
    devices to shard the batch over (default ``jax.devices()``; one device: no sharding).
    """

    def __init__(
        self,
        scenes: Sequence[Scene],
        model: Model = MODEL1,
        *,
        dtype: str = "float64",
        skin: float | None = None,
        capacity_multiplier: float = 1.3,
        devices: Sequence | None = None,
    ):
        scenes = list(scenes)
        if not scenes:
            raise ValueError("an ensemble needs at least one member")
        for i, s in enumerate(scenes[1:], 1):
            why = _same_statics(scenes[0], s)
            if why:
                raise ValueError(f"member {i} cannot share member 0's step: {why}")
        self.scenes = scenes
        self.model = model
        self.sims = [Simulation(s, model, dtype=dtype, skin=skin,
                                capacity_multiplier=capacity_multiplier) for s in scenes]
        self.sim = self.sims[0]
        self.search = self.sim.search
        self.dtype = self.sim.dtype
        devices = list(jax.devices() if devices is None else devices)
        self.devices = devices
        self.mesh = Mesh(np.asarray(devices), (AXIS,)) if len(devices) > 1 else None
        n_dev = len(devices)
        self.size = len(scenes)
        self.padded_size = n_dev * math.ceil(self.size / n_dev)
        pad = [self.sims[-1]] * (self.padded_size - self.size)
        self._members = self.sims + pad
        self._extra = 0
        self.template = self._allocate_template()
        self.nbrs = None  # the batched lists at the end of the last run
        self._chunks: dict = {}
        self._executables = Executables()

    @classmethod
    def from_seeds(
        cls,
        build: Callable[..., Scene],
        seeds: Sequence[int],
        model: Model = MODEL1,
        *,
        dtype: str = "float64",
        devices: Sequence | None = None,
        skin: float | None = None,
        capacity_multiplier: float = 1.3,
        transform: Callable[[Scene], Scene] | None = None,
        **build_kwargs,
    ) -> Ensemble:
        """Members ``build(h_over_dx=model.h_over_dx, seed=s, **build_kwargs)`` for every seed s.

        transform: applied to each built scene (e.g. ``lambda s: translate_scene(s, off)``).
        """
        kw, tf = {"h_over_dx": model.h_over_dx, **build_kwargs}, transform or (lambda s: s)
        scenes = [tf(build(seed=int(s), **kw)) for s in seeds]
        ens = cls(scenes, model, dtype=dtype, devices=devices, skin=skin,
                  capacity_multiplier=capacity_multiplier)
        ens.seeds = [int(s) for s in seeds]
        return ens

    # -- neighbour lists -------------------------------------------------------------------

    def grow_neighbour_capacity(self) -> None:
        """Reallocate the shared list with a quarter more slots."""
        self.set_extra_capacity(self._extra + max(4, self.template.max_occupancy // 4))

    def set_extra_capacity(self, extra: int) -> None:
        """Reallocate the shared list with ``extra`` slots beyond the worst member's need
        (neighbour and cell buffers; negative values undersize it, which tests use to force
        the overflow-and-redo path)."""
        self._extra = int(extra)
        self.template = self._allocate_template()

    def _allocate_template(self, positions: Sequence | None = None):
        """The shared list: it covers every member (plus ``self._extra`` slots)."""
        if positions is None:  # the members' own lists were allocated by their Simulation
            return self.search.allocate_shared([m.particles.r for m in self.sims],
                                               [m.nbrs for m in self.sims], self._extra)
        return self.search.allocate_shared([jnp.asarray(r, self.dtype) for r in positions],
                                           extra=self._extra)

    def _member_lists(self, template, r_batch):
        return self.search.batch_lists(template, r_batch)

    def _neighbour_update(self, r, nbrs):
        return self.search.batch_update(r, nbrs, MEMBER)

    # -- compiled chunk --------------------------------------------------------------------

    def _chunk_fn(self, n_steps: int, capacity: tuple, *, land: bool = True):
        """Jitted ``(state, nbrs, model, t_end)`` over n_steps for every member; t_end [s] is
        traced (shared by the members), and ignored with ``land=False`` (no landing)."""
        key = (n_steps, capacity, land)
        if key in self._chunks:
            return self._chunks[key]

        step = build_step(self.sim, neighbour_update=self._neighbour_update)

        def member_chunk(state, nbrs, params, t_end):
            return rollout(partial(step, end=t_end if land else None), state, nbrs,
                           params, n_steps, checkpoint_every=0)

        batched = jax.vmap(member_chunk, in_axes=(0, 0, None, None), axis_name=MEMBER)
        if self.mesh is not None:
            batched = jax.shard_map(
                batched, mesh=self.mesh, in_specs=(P(AXIS), P(AXIS), P(), P()),
                out_specs=(P(AXIS), P(AXIS), P(AXIS), P(AXIS)), check_vma=False,
            )
        fn = jax.jit(batched)
        self._chunks[key] = fn
        return fn

    def _place(self, tree):
        """Put a stacked (B, …) pytree on the mesh, split over the batch axis."""
        if self.mesh is None:
            return tree
        sharding = NamedSharding(self.mesh, P(AXIS))

        def put(x):
            x = np.asarray(x)
            return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])

        return jax.tree_util.tree_map(put, tree)

    @staticmethod
    def _fetch(tree):
        if jax.process_count() > 1:
            from jax.experimental import multihost_utils

            tree = multihost_utils.process_allgather(tree, tiled=True)
        return jax.tree_util.tree_map(np.asarray, tree)

    def initial_state(self) -> SimState:
        """The stacked (padded) initial states, (B_padded, …) leaves."""
        return _stack([m.initial_state() for m in self._members])

    # -- differentiable ensemble losses (calibration over layouts) --------------------------

    def _rollout_fn(self, probes: tuple[str, ...], n_steps: int, checkpoint_every: int):
        step = build_step(self.sim, probes=probes, neighbour_update=self._neighbour_update)
        state0 = _stack([m.initial_state() for m in self.sims])
        nbrs0 = jax.jit(partial(self._member_lists, self.template))(state0.particles.r)

        def member(st, nb, params):
            return rollout(step, st, nb, params, n_steps, checkpoint_every=checkpoint_every)

        batched = jax.vmap(member, in_axes=(0, 0, None), axis_name=MEMBER)
        return lambda params: batched(state0, nbrs0, params)

    def probe_history(self, model: Model, *, n_steps: int,
                      probe: str | Sequence[str] = "wall") -> np.ndarray:
        """(B, n_steps) pressure history [Pa] of ``probe`` per member ((B, n_steps, P) for a
        sequence of P probe names), for ``model`` (the ensemble's with other parameter
        values), fixed time step, one device."""
        names = (probe,) if isinstance(probe, str) else tuple(probe)
        run = self._rollout_fn(names, n_steps, 0)
        _, nb, _, pv = jax.jit(run)(self.sim.as_traced(model))
        if bool(np.any(np.asarray(nb.did_buffer_overflow))):
            raise RuntimeError("shared neighbour list overflowed: set_extra_capacity(more)")
        pv = np.asarray(pv)
        return pv[..., 0] if isinstance(probe, str) else pv

    def probe_loss(
        self,
        target: Callable[[np.ndarray], np.ndarray] | np.ndarray,
        *,
        n_steps: int,
        probe: str | Sequence[str] = "wall",
        t_min: float = 0.0,
        checkpoint_every: int = 1,
    ) -> ProbeLoss:
        """The ensemble mean of :func:`jisph.grad.make_probe_loss` over the members [Pa²].

        One vmapped, differentiable rollout of all B members (one device, not sharded).
        target: t [s] → p [Pa] (the same for every member), or an array of shape (n_steps,),
        (n_steps, P), (B, n_steps) or (B, n_steps, P) (e.g. :meth:`probe_history` of a twin).
        A loss averaged over layouts is what a calibration on irregular layouts should fit
        (one layout is one sample), and it is smoother in α_ds than any single member's.
        """
        names, _, times, tgt, w = loss_window(self.scenes[0], target, n_steps=n_steps,
                                              probe=probe, t_min=t_min, batch=self.size)
        run = self._rollout_fn(names, len(times), checkpoint_every)
        return window_loss(run, times, tgt, w, dtype=self.dtype, probe=probe, names=names)

    # -- running ---------------------------------------------------------------------------

    def run(
        self,
        t_end: float,
        *,
        chunk_steps: int = 50,
        model: Model | None = None,
        on_cg_failure: str = "warn",
        dt_min: float | None = None,
        metric: Callable[[Scene, RunResult], dict[str, float]] = default_metric,
    ) -> EnsembleResult:
        """Advance every member to ``t_end`` [s]; metrics per member and over the batch.

        chunk_steps: steps per jitted chunk (host checks in between); model: the ensemble's
        model with other parameter values, shared by every member (default the ensemble's);
        metric(scene, member RunResult) → name → value. Each member is checked as a single
        run is (:func:`jisph.results.check_chunk`, with on_cg_failure and dt_min as for
        :meth:`Simulation.run`); a failing member stops the ensemble, named by its index.
        """
        if not t_end > 0:
            raise ValueError(f"t_end = {t_end} must be > 0 (seconds)")
        if on_cg_failure not in ("warn", "raise"):
            raise ValueError(f"on_cg_failure = {on_cg_failure!r} is not one of warn, raise")
        lim = self.scenes[0].t_limit
        if lim is not None and t_end >= lim[0]:
            raise ValueError(f"t_end = {t_end} must be < {lim[0]} s for this scene: {lim[1]}")
        params = self.sim.as_traced(self.model if model is None else model.validated())
        b_real = self.size
        floor = self.sim.dt_floor() if dt_min is None else float(dt_min)
        host_state = self._fetch(self.initial_state())
        state = self._place(host_state)
        template = self.template
        nbrs = self._place_lists(template, host_state.particles.r)
        records = [RunRecords([p.name for p in self.scenes[0].probes]) for _ in range(b_real)]
        counters = LoopCounters()
        t_end_traced = jnp.asarray(t_end, self.dtype)
        compile_s = 0.0
        t0 = _time.perf_counter()
        while True:
            t_host = np.asarray(self._fetch(state.t))[:b_real]
            if np.all(finished(t_host, t_end, self.dtype)):
                break
            cap = (template.max_occupancy, template.cell_list_capacity)
            chunk = self._chunk_fn(chunk_steps, cap)
            before = self._executables.compile_seconds
            new_state, new_nbrs, infos, pvals = self._executables(chunk, state, nbrs, params,
                                                                  t_end_traced)
            compile_s += self._executables.compile_seconds - before
            overflow = self._fetch(new_nbrs.did_buffer_overflow)
            if np.any(overflow):
                counters.reallocations += 1
                if counters.reallocations > 20:
                    raise SimulationError("shared neighbour list keeps overflowing")
                host_state = self._fetch(state)
                self._extra += max(4, int(0.25 * template.max_occupancy))
                template = self._allocate_template(list(host_state.particles.r[:b_real]))
                self.template = template
                nbrs = self._place_lists(template, host_state.particles.r)
                continue  # redo the chunk for everyone with the larger capacity
            infos, pvals = self._fetch(infos), self._fetch(pvals)
            old_host, new_host = self._fetch(state), self._fetch(new_state)
            for b in range(b_real):
                info_b = jax.tree_util.tree_map(lambda x, b=b: x[b], infos)
                active = info_b.dt > 0
                upto, error = check_chunk(
                    self.search, self.scenes[b], self.model.name,
                    jax.tree_util.tree_map(lambda x, b=b: x[b], old_host),
                    jax.tree_util.tree_map(lambda x, b=b: x[b], new_host),
                    info_b, active, on_cg_failure=on_cg_failure, counters=counters,
                    dt_min=floor,
                )
                records[b].add(info_b, pvals[b], active, upto)
                if error is not None:
                    raise type(error)(f"member {b}: {error}") from error
                counters.steps += int(np.sum(active))
            state, nbrs = new_state, new_nbrs
            if not np.any(infos.dt[:b_real] > 0):  # no member advances: all are at t_end
                break
        wall = _time.perf_counter() - t0 - compile_s
        self.nbrs = nbrs
        final = self._fetch(state)
        members = [
            RunResult(**rec.result(), state=jax.tree_util.tree_map(lambda x, b=b: x[b], final),
                      wall_seconds=wall, compile_seconds=compile_s,
                      steps=len(rec.result()["time"]))
            for b, rec in enumerate(records)
        ]
        keys: list[str] = []
        rows = []
        for b, res in enumerate(members):
            row = metric(self.scenes[b], res)
            rows.append(row)
            keys += [k for k in row if k not in keys]
        metrics = {k: np.asarray([r.get(k, np.nan) for r in rows], float) for k in keys}
        return EnsembleResult(
            members=members, metrics=metrics, wall_seconds=wall, steps=counters.steps,
            reallocations=counters.reallocations, compile_seconds=compile_s,
            extra={"devices": len(self.devices), "padded_size": self.padded_size,
                   "capacity": int(template.max_occupancy)},
        )

    def _place_lists(self, template, r_batch):
        build = jax.jit(partial(self._member_lists, template))
        if self.mesh is None:
            return build(jnp.asarray(r_batch))
        r = self._place(np.asarray(r_batch))
        return build(r)
