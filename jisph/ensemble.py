"""Ensembles: a batch of layouts through one compiled, vmapped step, sharded over devices.

docs/method.md §10: the members are the same scene with different irregular layouts (seeds); they
share everything static (particle count and kinds, walls, probes, physics), so one step,
compiled once, advances all of them: ``vmap`` over the member axis of the state and of the
neighbour lists.

Neighbour lists. jax-md lists carry static fields (capacity, cell-list function), so every
member must use lists derived from one *template*: it is allocated on the host for the worst
member (the largest neighbour and cell occupancy over the batch) and each member's own list is
then built from it inside jit. Under ``vmap`` the ``lax.cond`` that lets jax-md skip a rebuild
becomes a select that rebuilds on every call (0.31 s vs 0.0025 s for 4 layouts in the notes).
The step therefore gets a ``neighbour_update`` that first asks, for the whole (local) batch,
whether *any* member has moved more than half the skin — a ``lax.pmax`` over the vmapped axis,
i.e. an unbatched scalar, so the ``lax.cond`` on it stays a real branch — and only then calls
jax-md's update, which inside the branch still decides per member. Each member therefore
rebuilds exactly when it would alone, and its result equals the single run to round-off.
An overflow of the shared capacity in any member (checked on the host after every chunk)
reallocates the template for all members and redoes the chunk.

Calibration over layouts. :meth:`Ensemble.probe_loss` is the differentiable ensemble-mean
probe loss (one vmapped rollout of every member, jax.checkpoint per step), which
:func:`jisph.calibrate.calibrate` accepts in place of a single simulation's.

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
from dataclasses import dataclass, field
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from jisph.driver import RunResult, Simulation, SimulationError
from jisph.grad import LossAux, ProbeLoss, step_times
from jisph.model import MODEL1, Model, ModelParams
from jisph.rollout import build_step, rollout
from jisph.scenes.builder import Scene
from jisph.state import SimState, StepInfo
from jisph.timecontrol import finished

AXIS = "batch"  # mesh axis the members are split over
MEMBER = "member"  # vmap axis inside one device's slice

__all__ = ["AXIS", "MEMBER", "Ensemble", "EnsembleResult", "default_metric"]


def default_metric(scene: Scene, res: RunResult) -> dict[str, float]:
    """RMSE [Pa] of every probe that has a theory in ``scene.theory``."""
    return {f"rmse_{name}": res.rmse(name, fn) for name, fn in scene.theory.items()
            if name in res.probes}


@dataclass
class EnsembleResult:
    """An ensemble run: one :class:`~jisph.driver.RunResult` per member, and the metrics.

    metrics: name → (B,) values over the members; mean/std: name → the mean and the standard
    deviation (ddof = 1; 0 for one member) over the members; wall_seconds: the whole run,
    compile included; compile_seconds: of that, the first chunk's (compile + run).
    """

    members: list[RunResult]
    metrics: dict[str, np.ndarray]
    wall_seconds: float
    steps: int
    reallocations: int = 0
    compile_seconds: float = 0.0
    extra: dict = field(default_factory=dict)

    @property
    def mean(self) -> dict[str, float]:
        return {k: float(np.mean(v)) for k, v in self.metrics.items()}

    @property
    def std(self) -> dict[str, float]:
        return {k: float(np.std(v, ddof=1)) if len(v) > 1 else 0.0
                for k, v in self.metrics.items()}

    def summary(self) -> str:
        """One line per metric: ``name: mean ± std (min … max) over B members``."""
        lines = []
        for k, v in self.metrics.items():
            lines.append(f"{k}: {self.mean[k]:.4g} ± {self.std[k]:.3g} "
                         f"({np.min(v):.4g} … {np.max(v):.4g}) over {len(v)} members")
        return "\n".join(lines)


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
    for name in ("dx", "rho0", "nu", "dt", "dt_max", "cg_tol", "cg_maxiter"):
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
        self._threshold_sq = (0.99 * 0.5 * self.search.skin) ** 2
        self._extra = 0
        self.template = self._allocate_template()
        self.nbrs = None  # the batched lists at the end of the last run
        self._chunks: dict = {}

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
        """Members ``build(model=model, seed=s, **build_kwargs)`` for every seed s.

        transform: applied to each built scene (e.g. ``lambda s: translate_scene(s, off)``).
        """
        scenes = [build(model=model, seed=int(s), **build_kwargs) for s in seeds]
        if transform is not None:
            scenes = [transform(s) for s in scenes]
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
        """A host-allocated list whose capacities cover every member (plus ``self._extra``)."""
        if positions is None:  # the members' own lists were allocated by their Simulation
            rs = [np.asarray(m.particles.r) for m in self.sims]
            lists = [m.nbrs for m in self.sims]
        else:
            rs = list(positions)
            lists = [self.search.allocate(jnp.asarray(r, self.dtype)) for r in rs]
        occ = [nb.max_occupancy for nb in lists]
        cells = [nb.cell_list_capacity or 0 for nb in lists]
        t = int(np.argmax(occ))
        need = max(max(occ) - occ[t], max(cells) - cells[t], 0) + self._extra
        return self.search.allocate(jnp.asarray(rs[t], self.dtype), extra_capacity=need)

    def _member_lists(self, template, r_batch):
        """Each member's own list, built from the template inside jit (batched over B)."""
        stale = template.set(reference_position=jnp.full_like(template.reference_position,
                                                               jnp.inf))
        return jax.vmap(lambda r: stale.update(self.search.shift(r)))(r_batch)

    def _neighbour_update(self, r, nbrs):
        """Rebuild-or-not decided once for the batch (a pmax over the vmapped axis)."""
        shifted = self.search.shift(r)
        d2 = jnp.max(jnp.sum((shifted - nbrs.reference_position) ** 2, axis=-1))
        need = lax.pmax((d2 > self._threshold_sq).astype(jnp.int32), MEMBER) > 0
        return lax.cond(need, lambda nb: nb.update(shifted), lambda nb: nb, nbrs)

    # -- compiled chunk --------------------------------------------------------------------

    def _chunk_fn(self, t_end: float | None, n_steps: int, capacity: tuple):
        key = (t_end, n_steps, capacity)
        if key in self._chunks:
            return self._chunks[key]
        step = build_step(self.sim, t_end=t_end, neighbour_update=self._neighbour_update)

        def member_chunk(state, nbrs, params):
            return rollout(step, state, nbrs, params, n_steps, checkpoint_every=0)

        batched = jax.vmap(member_chunk, in_axes=(0, 0, None), axis_name=MEMBER)
        if self.mesh is not None:
            batched = jax.shard_map(
                batched, mesh=self.mesh, in_specs=(P(AXIS), P(AXIS), P()),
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

        def run(params):
            return jax.vmap(member, in_axes=(0, 0, None), axis_name=MEMBER)(state0, nbrs0,
                                                                           params)

        return run

    def probe_history(self, params: ModelParams, *, n_steps: int,
                      probe: str | Sequence[str] = "wall") -> np.ndarray:
        """(B, n_steps) pressure history [Pa] of ``probe`` per member ((B, n_steps, P) for a
        sequence of P probe names), at ``params``, fixed time step, one device."""
        names = (probe,) if isinstance(probe, str) else tuple(probe)
        run = self._rollout_fn(names, n_steps, 0)
        params = jax.tree_util.tree_map(lambda v: jnp.asarray(v, self.dtype), params)
        _, nb, _, pv = jax.jit(run)(params)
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
        dt = self.sim.scene.physics.dt
        if dt is None:
            raise ValueError("probe_loss needs a fixed time step (scene built with dt=...)")
        single = isinstance(probe, str)
        names = (probe,) if single else tuple(probe)
        known = [p.name for p in self.scenes[0].probes]
        missing = [p for p in names if p not in known]
        if not names or missing:
            raise ValueError(f"probe = {missing or probe!r} not among the scene's probes {known}")
        n_steps, b, k = int(n_steps), self.size, len(names)
        times = step_times(dt, n_steps)
        tgt = np.asarray(target(times) if callable(target) else target, dtype=np.float64)
        if single and tgt.ndim >= 1 and tgt.shape[-1] == n_steps:
            tgt = tgt[..., None]
        if tgt.shape == (n_steps,):
            tgt = tgt[:, None]
        if tgt.shape in ((n_steps, 1), (n_steps, k)):
            tgt = np.broadcast_to(tgt, (b, n_steps, k))
        elif tgt.shape == (b, n_steps, 1):
            tgt = np.broadcast_to(tgt, (b, n_steps, k))
        if tgt.shape != (b, n_steps, k):
            raise ValueError(f"target has shape {tgt.shape}; expected (n_steps,), "
                             f"(n_steps, P), (B, n_steps) or (B, n_steps, P) with "
                             f"B = {b}, n_steps = {n_steps}, P = {k}")
        w = (times >= t_min - 1e-12 * dt).astype(np.float64)
        if not np.any(w):
            raise ValueError(f"t_min = {t_min} s leaves no step in the window")
        w = w / (w.sum() * k * b)
        run = self._rollout_fn(names, n_steps, checkpoint_every)
        tgt_j = jnp.asarray(tgt, self.dtype)
        w_j = jnp.asarray(w, self.dtype)
        dtype = self.dtype

        def fn(params):
            params = jax.tree_util.tree_map(lambda v: jnp.asarray(v, dtype), params)
            _, nb, infos, pv = run(params)
            loss = jnp.sum(w_j[None, :, None] * (pv - tgt_j) ** 2)
            aux = LossAux(
                probe=pv[..., 0] if single else pv,
                t=infos.t[0],
                overflow=jnp.any(nb.did_buffer_overflow.astype(bool)),
                cg_converged=jnp.all(infos.cg_converged),
                ds_active_fraction=jnp.mean(infos.ds_active_fraction, axis=0),
            )
            return loss, aux

        tgt_out = tgt[..., 0] if single else tgt
        return ProbeLoss(fn=fn, times=times, target=np.asarray(tgt_out), weights=w,
                         probe=probe if single else names)

    # -- running ---------------------------------------------------------------------------

    def run(
        self,
        t_end: float,
        *,
        chunk_steps: int = 50,
        params: ModelParams | None = None,
        metric: Callable[[Scene, RunResult], dict[str, float]] = default_metric,
    ) -> EnsembleResult:
        """Advance every member to ``t_end`` [s]; metrics per member and over the batch.

        chunk_steps: steps per jitted chunk (host checks in between); params: shared model
        parameters (default the model's); metric(scene, member RunResult) → name → value.
        A member whose state turns non-finite raises SimulationError naming it and the time.
        """
        if not t_end > 0:
            raise ValueError(f"t_end = {t_end} must be > 0 (seconds)")
        lim = self.scenes[0].t_limit
        if lim is not None and t_end >= lim[0]:
            raise ValueError(f"t_end = {t_end} must be < {lim[0]} s for this scene: {lim[1]}")
        params = self.model.params if params is None else params
        params = jax.tree_util.tree_map(lambda v: jnp.asarray(v, self.dtype), params)
        b_real = self.size
        host_state = self._fetch(self.initial_state())
        state = self._place(host_state)
        template = self.template
        nbrs = self._place_lists(template, host_state.particles.r)
        names = [p.name for p in self.scenes[0].probes]
        times = [[] for _ in range(b_real)]
        probes = [[] for _ in range(b_real)]
        infos_rec = [[] for _ in range(b_real)]
        reallocations = 0
        steps = 0
        compile_s = 0.0
        t0 = _time.perf_counter()
        while True:
            t_host = np.asarray(self._fetch(state.t))[:b_real]
            if np.all(finished(t_host, t_end, self.dtype)):
                break
            cap = (template.max_occupancy, template.cell_list_capacity)
            chunk = self._chunk_fn(t_end, chunk_steps, cap)
            tc = _time.perf_counter()
            new_state, new_nbrs, infos, pvals = chunk(state, nbrs, params)
            overflow = self._fetch(new_nbrs.did_buffer_overflow)
            if not compile_s:
                compile_s = _time.perf_counter() - tc
            if np.any(overflow):
                reallocations += 1
                if reallocations > 20:
                    raise SimulationError("shared neighbour list keeps overflowing")
                host_state = self._fetch(state)
                self._extra += max(4, int(0.25 * template.max_occupancy))
                template = self._allocate_template(list(host_state.particles.r[:b_real]))
                self.template = template
                nbrs = self._place_lists(template, host_state.particles.r)
                continue  # redo the chunk for everyone with the larger capacity
            infos = self._fetch(infos)
            pvals = self._fetch(pvals)
            for b in range(b_real):
                active = infos.dt[b] > 0
                fin = infos.finite[b][active]
                sel = np.flatnonzero(active)
                if not np.all(fin):
                    k = int(np.argmin(fin))
                    raise SimulationError(
                        f"member {b}: non-finite state at t = {float(infos.t[b][sel[k]]):.6g} s"
                    )
                times[b].append(infos.t[b][sel])
                probes[b].append(pvals[b][sel])
                infos_rec[b].append({k_: np.asarray(getattr(infos, k_)[b])[sel]
                                     for k_ in StepInfo._fields})
                steps += len(sel)
            state, nbrs = new_state, new_nbrs
            if not np.any(infos.dt[:b_real] > 0):  # no member advances: all are at t_end
                break
        wall = _time.perf_counter() - t0
        self.nbrs = nbrs
        final = self._fetch(state)
        members = []
        for b in range(b_real):
            tb = np.concatenate(times[b]) if times[b] else np.zeros(0)
            pb = np.concatenate(probes[b]) if probes[b] else np.zeros((0, len(names)))
            ib = {k: np.concatenate([r[k] for r in infos_rec[b]]) if infos_rec[b] else np.zeros(0)
                  for k in StepInfo._fields}
            st_b = jax.tree_util.tree_map(lambda x, b=b: x[b], final)
            members.append(RunResult(
                time=tb, probes={n: pb[:, i] for i, n in enumerate(names)}, info=ib,
                state=st_b, wall_seconds=wall, steps=len(tb),
            ))
        keys: list[str] = []
        rows = []
        for b, res in enumerate(members):
            row = metric(self.scenes[b], res)
            rows.append(row)
            keys += [k for k in row if k not in keys]
        metrics = {k: np.asarray([r.get(k, np.nan) for r in rows], float) for k in keys}
        return EnsembleResult(
            members=members, metrics=metrics, wall_seconds=wall, steps=steps,
            reallocations=reallocations, compile_seconds=compile_s,
            extra={"devices": len(self.devices), "padded_size": self.padded_size,
                   "capacity": int(template.max_occupancy)},
        )

    def _place_lists(self, template, r_batch):
        build = jax.jit(partial(self._member_lists, template))
        if self.mesh is None:
            return build(jnp.asarray(r_batch))
        r = self._place(np.asarray(r_batch))
        return build(r)
