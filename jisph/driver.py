"""Running a scene: the host loop over jitted chunks of steps (jisph.rollout) and its checks.

After every chunk (checks cannot raise inside jit, see jisph.results.check_chunk): a
neighbour/cell-list overflow reallocates the list larger and redoes the chunk; a non-finite
state, a Δt below the floor, a particle outside the search box or through a tank wall stops
the run naming the step and time; a missed PCG tolerance warns (or stops). The run file,
progress bar and checkpoints observe the loop (jisph.observers).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jisph import energy
from jisph._version import __version__
from jisph.kernel import lattice_sum
from jisph.model import MODEL1, Model
from jisph.neighbours import NeighbourSearch, default_skin
from jisph.observers import (
    ENERGY_TOLERANCE,
    Checkpointing,
    EnergyWatch,
    LoopCounters,
    Observer,
    PeriodTwoWatch,
    ProgressBar,
    RunFile,
)
from jisph.results import (
    CGWarning,
    RunRecords,
    RunResult,
    SimulationError,
    WallCrossingError,
    check_chunk,
    wall_crossing,
)
from jisph.rollout import Executables, build_step, rollout
from jisph.scenes.builder import Scene
from jisph.state import Kind, Particles, SimState, StepInfo
from jisph.step import resolve_preconditioner
from jisph.timecontrol import dt_floor, finished

__all__ = ["BLOCKED_REBUILD_MIN_PARTICLES", "DTYPES", "CGWarning", "RunResult", "Simulation",
           "SimulationError", "WallCrossingError", "wall_crossing"]

DTYPES = ("float32", "float64")


def _resolve_dtype(dtype: str):
    if dtype not in DTYPES:
        raise ValueError(f"dtype = {dtype!r} is not one of {', '.join(DTYPES)}")
    if dtype == "float64" and not jax.config.jax_enable_x64:
        raise ValueError(
            "dtype = 'float64' needs 64-bit JAX: call jax.config.update('jax_enable_x64', True) "
            "before building the simulation"
        )
    return jnp.float64 if dtype == "float64" else jnp.float32


#: ``Simulation(rebuild_blocks=None)`` rebuilds the neighbour list by row blocks from this
#: many particles on (docs/performance.md, *Memory*)
BLOCKED_REBUILD_MIN_PARTICLES = 4_000


class Simulation:
    """A scene and a model, compiled for one dtype.

    skin: neighbour-list skin [m] (default 0.5h); capacity_multiplier: spare neighbour slots;
    rebuild_blocks: row blocks of the neighbour rebuild inside jit (1: jax-md's own; see
    :class:`~jisph.neighbours.NeighbourSearch`; None: 8 from BLOCKED_REBUILD_MIN_PARTICLES
    particles on, 1 below, where the memory does not matter and a blocked rebuild costs
    about 1 s more to compile).
    """

    def __init__(
        self,
        scene: Scene,
        model: Model = MODEL1,
        *,
        dtype: str = "float64",
        skin: float | None = None,
        capacity_multiplier: float = 1.3,
        pack_pairs: bool | None = None,
        rebuild_blocks: int | None = None,
    ):
        """pack_pairs: pack the pairs inside the support each step (see step.make_step;
        None: only from PACK_MIN_PARTICLES particles on, where it was measured to pay)."""
        self.scene = scene
        self.pack_pairs = pack_pairs
        self.model = model
        self.dtype_name = dtype
        self.dtype = _resolve_dtype(dtype)
        if abs(model.h_over_dx - scene.h_over_dx) > 1e-12:
            raise ValueError(
                f"model h_over_dx = {model.h_over_dx} differs from the scene's "
                f"{scene.h_over_dx}: build the scene with the model's h_over_dx"
            )
        dx = scene.physics.dx
        self.h = model.h_over_dx * dx
        skin = default_skin(self.h) if skin is None else skin
        self.search = NeighbourSearch(
            cutoff=2.0 * self.h,
            skin=skin,
            lower=scene.lower,
            upper=scene.upper,
            capacity_multiplier=capacity_multiplier,
            rebuild_blocks=(rebuild_blocks if rebuild_blocks is not None else
                            8 if scene.n >= BLOCKED_REBUILD_MIN_PARTICLES else 1),
        )
        rho0 = scene.physics.rho0
        n = scene.n
        dt_ = self.dtype
        self.particles = Particles(
            r=jnp.asarray(scene.r, dt_),
            u=jnp.asarray(scene.u, dt_),
            p=jnp.asarray(scene.p, dt_),
            rho=jnp.full((n,), rho0, dt_),
            m=jnp.full((n,), rho0 * dx * dx / lattice_sum(model.h_over_dx), dt_),
            kind=jnp.asarray(scene.kind, jnp.int32),
            d0=jnp.full((n,), dx, dt_),
            surface=jnp.zeros((n,), bool),
        )
        self.nbrs = self.search.allocate(self.particles.r)
        self._chunks: dict = {}
        self._executables = Executables()
        self._extra_capacity = 0

    def initial_state(self) -> SimState:
        body = None
        if self.scene.body is not None:
            from jisph.rigid import initial_body

            on_body = self.scene.kind == Kind.BODY
            body = initial_body(self.scene.body, self.scene.r[on_body], self.dtype)
        return SimState(
            particles=self.particles,
            t=jnp.asarray(0.0, self.dtype),
            step=jnp.asarray(0, jnp.int32),
            body=body,
        )

    def make_step(self, t_end: float | None = None):
        """The pure step of this simulation (jisph.rollout.build_step), recording every probe,
        jitted: ``step(state, nbrs, model, end=t_end) -> (state, nbrs, info, probes)``.

        Jitted because an uncompiled step called in a loop compiles every operation on its own
        (minutes and gigabytes over a few hundred steps); inside ``jit``, ``grad``, ``vmap`` or
        ``lax.scan`` it traces like the pure function it wraps."""
        return jax.jit(build_step(self, t_end=t_end))

    def chunk_fn(self, n_steps: int):
        """Jitted ``(state, nbrs, model, t_end) -> (state, nbrs, infos, probes)`` over n_steps,
        the last step landing on ``t_end`` [s] (a scalar of the simulation's dtype). t_end is
        traced, so runs of one simulation to any end share one executable per chunk length."""
        if n_steps not in self._chunks:
            step = self.make_step()

            def chunk(state, nbrs, params, t_end):
                return rollout(functools.partial(step, end=t_end), state, nbrs, params, n_steps,
                               checkpoint_every=0)

            self._chunks[n_steps] = jax.jit(chunk)
        return self._chunks[n_steps]

    # -- what calibration and losses use (an Ensemble has the same three methods) ---------

    def probe_history(self, model: Model, *, n_steps: int, probe="wall") -> np.ndarray:
        """Pressure history [Pa] of ``probe`` in a fixed-step run of ``model`` (this
        simulation's model with other parameter values, possibly traced): (n_steps,) for
        one probe name, (n_steps, P) for a sequence of P names. Raises RuntimeError if the
        neighbour list overflowed (then :meth:`grow_neighbour_capacity`)."""
        names = (probe,) if isinstance(probe, str) else tuple(probe)
        step = build_step(self, probes=names)
        params = self.as_traced(model)

        @jax.jit
        def run(p):
            _, nb, _, pv = rollout(step, self.initial_state(), self.nbrs, p, n_steps,
                                   checkpoint_every=0)
            return pv, nb.did_buffer_overflow

        hist, overflow = run(params)
        if bool(overflow):
            raise RuntimeError("neighbour list overflowed during the run: call "
                               "grow_neighbour_capacity() or raise capacity_multiplier")
        hist = np.asarray(hist)
        return hist[:, 0] if isinstance(probe, str) else hist

    def dt_floor(self, t: float = 0.0) -> float:
        """The default Δt floor [s] at time t (:func:`jisph.timecontrol.dt_floor`)."""
        return dt_floor(self.scene.physics, h=self.h, nu=self.scene.physics.nu + self.model.nu_num,
                        t=t)

    def as_traced(self, model: Model) -> Model:
        """``model``'s parameters as arrays of this simulation's dtype, for the compiled step;
        ``model`` must be this simulation's up to its parameters' values."""
        if not self.model.same_scheme(model):
            raise ValueError(f"model {model.name!r} ({model.describe()}) is not this "
                             f"simulation's {self.model.name!r} ({self.model.describe()}) "
                             "with other parameter values: build a Simulation for it")
        return jax.tree_util.tree_map(lambda v: jnp.asarray(v, self.dtype), model)

    def probe_loss(self, target, **kwargs):
        """:func:`jisph.grad.make_probe_loss` for this simulation."""
        from jisph.grad import make_probe_loss

        return make_probe_loss(self, target, **kwargs)

    def grow_neighbour_capacity(self) -> None:
        """Reallocate the initial neighbour list with a quarter more slots."""
        extra = max(4, int(0.25 * self.search.capacity(self.nbrs)))
        self.nbrs = self.search.allocate(self.particles.r, extra_capacity=extra)

    def restart(self, path, *, t_end: float | None = None, **run_kwargs) -> RunResult:
        """Continue the run checkpointed at ``path`` (this simulation built like the original).

        t_end [s] defaults to the checkpointed run's; chunk_steps and snapshot_every default to
        the checkpointed ones (the same chunk_steps keeps the continuation bit for bit). The run
        file is continued in place unless ``out=`` names another one; pass ``checkpoint=`` to
        keep checkpointing (it may be the same path). Other keywords go to :meth:`run`.
        """
        from jisph.checkpoint import resume_arguments

        t_end, kw = resume_arguments(path, t_end, run_kwargs)
        return self.run(t_end, restart_from=path, **kw)

    def run(
        self,
        t_end: float,
        *,
        out=None,
        chunk_steps: int = 50,
        snapshot_every: float | None = None,
        progress: bool = True,
        on_cg_failure: str = "warn",
        state: SimState | None = None,
        model: Model | None = None,
        checkpoint=None,
        checkpoint_every: float | None = None,
        restart_from=None,
        observers: Sequence[Observer] = (),
        dt_min: float | None = None,
        energy_tolerance: float = ENERGY_TOLERANCE,
    ) -> RunResult:
        """Advance to ``t_end`` [s]; write ``out`` (HDF5) if given.

        snapshot_every: simulated seconds between particle snapshots (None: first and last).
        on_cg_failure: ``"warn"`` or ``"raise"`` when a PCG solve misses its tolerance.
        checkpoint: checkpoint file (HDF5) written at chunk boundaries every
        ``checkpoint_every`` wall-clock seconds (None: only at the end and when the run stops
        on an exception; 0: after every chunk). restart_from: continue the run checkpointed
        there (state, neighbour list, model parameters, counters; its run file is continued in
        place unless ``out`` names another); use the checkpointed chunk_steps to continue bit
        for bit, or :meth:`restart`, which does. model: this simulation's model with other
        parameter values (e.g. a calibrated alpha_ds), validated as a new model would be
        (default: the simulation's, or the checkpoint's). observers: more
        :class:`~jisph.observers.Observer` s, told after the run file, the progress bar and
        the checkpoints. dt_min: the Δt floor [s]: a step whose adaptive Δt falls below it
        stops the run with SimulationError naming the step, the time, the limiting criterion
        and the fastest particle (default :meth:`dt_floor`; 0: none). energy_tolerance: warn
        (EnergyWarning) once the scheme has made this fraction of the run's energy scale, energy
        no force gave the fluid (:class:`~jisph.observers.EnergyWatch`, docs/method.md §4.1);
        the result's ``extra["energy_created"]`` is the largest fraction made (from this call's
        start state: a restart starts a new budget).
        """
        if not t_end > 0:
            raise ValueError(f"t_end = {t_end} must be > 0 (seconds)")
        if self.scene.t_limit is not None and t_end >= self.scene.t_limit[0]:
            lim, why = self.scene.t_limit
            raise ValueError(f"t_end = {t_end} must be < {lim} s for this scene: {why}")
        if chunk_steps < 1:
            raise ValueError(f"chunk_steps = {chunk_steps} must be >= 1")
        if on_cg_failure not in ("warn", "raise"):
            raise ValueError(f"on_cg_failure = {on_cg_failure!r} is not one of warn, raise")
        if snapshot_every is not None and not snapshot_every > 0:
            raise ValueError(f"snapshot_every = {snapshot_every} must be > 0 (seconds) or None")
        resume = None
        if restart_from is not None:
            from jisph.checkpoint import load_checkpoint

            if state is not None:
                raise ValueError("pass either state= or restart_from=, not both")
            resume = load_checkpoint(restart_from, self, chunk_steps=chunk_steps)
            state, model = resume.state, resume.model if model is None else model
        state = self.initial_state() if state is None else state
        params = self.as_traced(self.model if model is None else model.validated())
        dt_min = self.dt_floor(float(state.t)) if dt_min is None else float(dt_min)
        if not dt_min >= 0:
            raise ValueError(f"dt_min = {dt_min} must be >= 0 (seconds)")
        if not 0 < energy_tolerance < 1:
            raise ValueError(f"energy_tolerance = {energy_tolerance} must be in (0, 1) (a "
                             "fraction of the run's energy scale)")
        nbrs = self.nbrs if resume is None else resume.nbrs
        counters = LoopCounters()
        if resume is not None:
            counters.cg_failures, counters.reallocations = resume.cg_failures, resume.reallocations
        watch = self._observers(out, state, t_end, resume=resume, snapshot_every=snapshot_every,
                                progress=progress, checkpoint=checkpoint,
                                checkpoint_every=checkpoint_every, chunk_steps=chunk_steps,
                                model=params, energy_tolerance=energy_tolerance) + list(observers)
        records = RunRecords([p.name for p in self.scene.probes])
        t_end_traced = jnp.asarray(t_end, self.dtype)
        status = "error"
        try:
            for o in watch:
                o.start(state, nbrs, counters)
            while not finished(float(state.t), t_end, self.dtype):
                compiled = self._executables.compile_seconds
                new_state, new_nbrs, infos, pvals = self._executables(
                    self.chunk_fn(chunk_steps), state, nbrs, params, t_end_traced)
                counters.compile_seconds += self._executables.compile_seconds - compiled
                if bool(new_nbrs.did_buffer_overflow):
                    nbrs = self._reallocate(state, nbrs, counters)
                    continue  # redo the chunk with the larger list
                infos = jax.tree_util.tree_map(np.asarray, infos)
                active = infos.dt > 0
                upto, error = check_chunk(self.search, self.scene, self.model.name, state,
                                          new_state, infos, active, on_cg_failure=on_cg_failure,
                                          counters=counters, dt_min=dt_min)
                rows = records.add(infos, np.asarray(pvals), active, upto)
                for o in watch:
                    o.steps(*rows)
                if error is not None:
                    raise error
                counters.steps += int(np.sum(active))
                state, nbrs = new_state, new_nbrs
                for o in watch:
                    o.chunk(state, nbrs, rows[2], counters)
                if not np.any(active):  # the step no longer advances: t is at t_end
                    break
            for o in watch:
                o.complete(state, nbrs, counters)
            status = "complete"
        finally:
            for o in watch:
                o.close(status, counters)
        self.nbrs = nbrs
        return RunResult(
            **records.result(), state=state, wall_seconds=counters.elapsed(),
            compile_seconds=counters.compile_seconds, steps=counters.steps,
            path=None if out is None else str(out),
            cg_failures=counters.cg_failures, reallocations=counters.reallocations,
            extra={"oscillation": next((o.found for o in watch
                                        if isinstance(o, PeriodTwoWatch)), None),
                   **next(({"energy": o.found, "energy_created": o.created}
                           for o in watch if isinstance(o, EnergyWatch)), {})},
        )

    def _observers(self, out, state, t_end, *, resume, snapshot_every, progress, checkpoint,
                   checkpoint_every, chunk_steps, model,
                   energy_tolerance: float = ENERGY_TOLERANCE) -> list[Observer]:
        """The run file, progress bar and checkpoints a run asked for, in that order."""
        watch: list[Observer] = []
        writer = None if resume is None else resume.open_writer(out)
        run_file = None
        every = snapshot_every if snapshot_every is not None else np.inf
        if writer is not None:  # the checkpointed run's own file, continued
            run_file = RunFile(writer, snapshot_every=snapshot_every,
                               next_snapshot=resume.next_snapshot, fresh=False)
        elif out is not None:
            from jisph.io import RunWriter

            writer = RunWriter(
                out,
                attrs={
                    "jisph_version": __version__,
                    "scene": self.scene.name,
                    "model": self.model.name,
                    "dtype": self.dtype_name,
                    "config": json.dumps(self.config(t_end), default=repr),
                },
                probe_names=[p.name for p in self.scene.probes],
                info_fields=StepInfo._fields,
                particles=state.particles,
            )
            start = 0.0 if resume is None else float(state.t)
            run_file = RunFile(writer, snapshot_every=snapshot_every, next_snapshot=start + every,
                               fresh=True)
        if run_file is not None:
            watch.append(run_file)
        if progress:
            watch.append(ProgressBar(t_end, self.scene.name))
        watch.append(PeriodTwoWatch([p.name for p in self.scene.probes]))
        watch.append(EnergyWatch(*self.energy_scale(state), fraction=energy_tolerance))
        if checkpoint is not None:
            watch.append(Checkpointing(checkpoint, checkpoint_every, sim=self, t_end=t_end,
                                       chunk_steps=chunk_steps, snapshot_every=snapshot_every,
                                       model=model, run_file=run_file))
        return watch

    def energy_scale(self, state: SimState) -> tuple[float, float]:
        """(E_k⁰, scale) [J/m] of a run from ``state`` for its EnergyWatch: the kinetic energy
        now, and that plus M|g(t)|H, H the fluid's height (docs/method.md §4.1)."""
        p = state.particles
        fluid = self.scene.kind == Kind.FLUID
        body = state.body if self.scene.body is not None else None
        ke0 = float(energy.kinetic_energy(p.u, p.m, fluid, body=body, spec=self.scene.body))
        scale = ke0
        gravity = self.scene.physics.gravity
        if gravity is not None and np.any(fluid):
            y = np.asarray(p.r)[fluid, 1]
            g = float(np.linalg.norm(np.asarray(gravity(state.t))))
            scale += float(np.sum(np.asarray(p.m)[fluid])) * g * float(np.ptp(y))
        return ke0, scale

    def _reallocate(self, state, nbrs, counters: LoopCounters):
        """A larger neighbour list after an overflow (spare slots accumulate, so the capacity
        grows geometrically); SimulationError after 20 in one run."""
        counters.reallocations += 1
        if counters.reallocations > 20:
            raise SimulationError("neighbour list keeps overflowing after 20 reallocations "
                                  f"(capacity {self.search.capacity(nbrs)})")
        self._extra_capacity += max(4, int(0.25 * self.search.capacity(nbrs)))
        return self.search.allocate(state.particles.r, extra_capacity=self._extra_capacity)

    def config(self, t_end: float | None = None) -> dict:
        """Everything that defines the run, for the HDF5 attributes."""
        s = self.scene
        ph = s.physics
        return {
            "scene": s.name,
            "scene_config": s.config,
            "model": self.model.to_dict(),
            "dtype": self.dtype_name,
            "t_end": t_end,
            "physics": {
                "dx": ph.dx,
                "rho0": ph.rho0,
                "nu": ph.nu,
                "dt": ph.dt,
                "dt_max": ph.dt_max,
                "cg_tol": ph.cg_tol,
                "cg_maxiter": ph.cg_maxiter,
                "cg_preconditioner": ph.cg_preconditioner,
                "cg_preconditioner_used": resolve_preconditioner(ph.cg_preconditioner, s.n),
                "cg_coarse_cell": ph.cg_coarse_cell,
                "cg_warm_start": ph.cg_warm_start,
                "gravity": s.config.get("gravity"),
            },
            "h": self.h,
            "skin": self.search.skin,
            "n_particles": s.n,
            "n_fluid": s.count(Kind.FLUID),
            "probes": [p._asdict() for p in s.probes],
        }
