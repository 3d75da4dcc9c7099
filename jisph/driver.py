"""Running a scene: lax.scan chunks, neighbour overflow recovery, NaN guard, probes, HDF5.

Host-side checks after every jitted chunk (they cannot raise inside jit):
neighbour/cell-list overflow → reallocate larger and redo the chunk; a particle outside the
search box → DomainError; a fluid particle through a tank wall → WallCrossingError; a
non-finite state → SimulationError naming the step and time;
a PCG solve that missed its tolerance → a warning (or an error) naming the step and time.
"""

from __future__ import annotations

import json
import time as _time
import warnings
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from jisph import operators as ops
from jisph._version import __version__
from jisph.kernel import lattice_sum
from jisph.model import MODEL1, Model
from jisph.neighbours import DomainError, NeighbourSearch, default_skin
from jisph.ppe import free_surface
from jisph.rollout import build_step, rollout
from jisph.scenes.builder import Scene
from jisph.state import Kind, Particles, SimState, StepInfo
from jisph.timecontrol import finished

DTYPES = ("float32", "float64")


class SimulationError(RuntimeError):
    """The run cannot go on (non-finite state, failed solve with on_cg_failure='raise')."""


class WallCrossingError(SimulationError):
    """A fluid particle went through a tank wall (a blow-up: walls are impermeable)."""


def wall_crossing(r: np.ndarray, kind: np.ndarray, tank: dict | None) -> str | None:
    """Which fluid particle, if any, is past a tank wall line below the wall top (or anywhere,
    for a closed tank), described in words; None when every fluid particle is inside.

    A particle that went over the top of an open tank and fell outside is past the line too:
    either way the fluid has left the tank, which no scene here expects.
    """
    if tank is None:
        return None
    x0, y0 = tank["x0"], tank["y0"]
    x1, y1 = x0 + tank["width"], y0 + tank["height"]
    rf = r[kind == Kind.FLUID]
    below_top = np.ones(len(rf), bool) if tank.get("closed") else rf[:, 1] < y1
    sides = {
        "left": (rf[:, 0] < x0) & below_top,
        "right": (rf[:, 0] > x1) & below_top,
        "bottom": rf[:, 1] < y0,
    }
    if tank.get("closed"):
        sides["lid"] = rf[:, 1] > y1
    for name, bad in sides.items():
        if np.any(bad):
            i = int(np.flatnonzero(kind == Kind.FLUID)[np.argmax(bad)])
            return f"fluid particle {i} at ({r[i, 0]:.6g}, {r[i, 1]:.6g}) is past the {name} wall"
    return None


class CGWarning(UserWarning):
    """A PCG solve missed its tolerance."""


def _resolve_dtype(dtype: str):
    if dtype not in DTYPES:
        raise ValueError(f"dtype = {dtype!r} is not one of {', '.join(DTYPES)}")
    if dtype == "float64" and not jax.config.jax_enable_x64:
        raise ValueError(
            "dtype = 'float64' needs 64-bit JAX: call jax.config.update('jax_enable_x64', True) "
            "before building the simulation"
        )
    return jnp.float64 if dtype == "float64" else jnp.float32


@dataclass
class RunResult:
    """What a run returns. time [s] (T,); probes name → (T,) [Pa]; info field → (T,)."""

    time: np.ndarray
    probes: dict
    info: dict
    state: SimState
    wall_seconds: float
    steps: int
    path: str | None = None
    cg_failures: int = 0
    reallocations: int = 0
    extra: dict = field(default_factory=dict)

    @property
    def steps_per_second(self) -> float:
        return self.steps / self.wall_seconds if self.wall_seconds > 0 else float("nan")

    def rmse(self, name: str, theory, t_min: float = 0.0) -> float:
        """RMSE [Pa] of probe ``name`` against theory(t) over t ≥ t_min."""
        sel = self.time >= t_min
        err = self.probes[name][sel] - np.asarray(theory(self.time[sel]))
        return float(np.sqrt(np.mean(err**2)))


class Simulation:
    """A scene and a model, compiled for one dtype.

    skin: neighbour-list skin [m] (default 0.5h); capacity_multiplier: spare neighbour slots.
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
        self._check_free_surface()
        self._chunks: dict = {}
        self._extra_capacity = 0

    def _check_free_surface(self) -> None:
        pr = ops.make_pairs(self.particles.r, self.nbrs.idx, self.h)
        rho = ops.summation_density(pr, self.particles.m, self.h)
        surf = free_surface(rho, self.particles.kind, self.model.beta, self.scene.physics.rho0)
        self.initial_density = np.asarray(rho)
        if not bool(jnp.any(surf)):
            raise ValueError(
                "the domain has no free surface (no particle with ρ < β ρ0): the PPE would be "
                "singular; leave an open surface or lower beta"
            )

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
        """The pure step of this simulation (jisph.rollout.build_step), recording every probe."""
        return build_step(self, t_end=t_end)

    def chunk_fn(self, t_end: float, n_steps: int):
        """Jitted ``(state, nbrs, params) -> (state, nbrs, infos, probes)`` over n_steps."""
        key = (t_end, n_steps)
        if key not in self._chunks:
            step = self.make_step(t_end)

            def chunk(state, nbrs, params):
                return rollout(step, state, nbrs, params, n_steps, checkpoint_every=0)

            self._chunks[key] = jax.jit(chunk)
        return self._chunks[key]

    # -- what calibration and losses use (an Ensemble has the same three methods) ---------

    def probe_history(self, params, *, n_steps: int, probe="wall") -> np.ndarray:
        """Pressure history [Pa] of ``probe`` in a fixed-step run at ``params``: (n_steps,) for
        one probe name, (n_steps, P) for a sequence of P names. Raises RuntimeError if the
        neighbour list overflowed (then :meth:`grow_neighbour_capacity`)."""
        names = (probe,) if isinstance(probe, str) else tuple(probe)
        step = build_step(self, probes=names)
        params = jax.tree_util.tree_map(lambda v: jnp.asarray(v, self.dtype), params)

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
        params=None,
        checkpoint=None,
        checkpoint_every: float | None = None,
        restart_from=None,
    ) -> RunResult:
        """Advance to ``t_end`` [s]; write ``out`` (HDF5) if given.

        snapshot_every: simulated seconds between particle snapshots (None: first and last).
        on_cg_failure: ``"warn"`` or ``"raise"`` when a PCG solve misses its tolerance.
        checkpoint: checkpoint file (HDF5) written at chunk boundaries every
        ``checkpoint_every`` wall-clock seconds (None: only at the end and when the run stops
        on an exception; 0: after every chunk). restart_from: continue the run checkpointed
        there (state, neighbour list, params, counters; its run file is continued in place
        unless ``out`` names another); use the checkpointed chunk_steps to continue bit for
        bit, or :meth:`restart`, which does.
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
            state, params = resume.state, resume.params if params is None else params
        state = self.initial_state() if state is None else state
        params = self.model.params if params is None else params
        params = jax.tree_util.tree_map(lambda v: jnp.asarray(v, self.dtype), params)
        nbrs = self.nbrs if resume is None else resume.nbrs
        names = [p.name for p in self.scene.probes]
        writer = None if resume is None else resume.open_writer(out)
        resumed_writer = writer is not None
        if out is not None and writer is None:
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
                probe_names=names,
                info_fields=StepInfo._fields,
                particles=state.particles,
            )
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(
                total=float(t_end),
                unit="s",
                desc=self.scene.name,
                bar_format="{l_bar}{bar}| {n:.4f}/{total:.4f} s [{elapsed}<{remaining}{postfix}]",
            )
        times, probe_rows, info_rows = [], [], []
        cg_failures = 0
        reallocations = 0
        next_snap = 0.0
        status = "error"
        t0 = _time.perf_counter()
        steps_done = 0
        ckpt = None
        try:
            if writer is not None and not resumed_writer:
                writer.snapshot(float(state.t), int(state.step), state.particles)
                next_snap = snapshot_every if snapshot_every is not None else np.inf
            if resume is not None:
                cg_failures, reallocations = resume.cg_failures, resume.reallocations
                next_snap = (
                    resume.next_snapshot
                    if resumed_writer
                    else float(state.t) + (snapshot_every or np.inf)
                )
            def mark(force: bool = False) -> None:
                ckpt.mark(state, nbrs, next_snapshot=next_snap, cg_failures=cg_failures,
                          reallocations=reallocations, force=force)

            if checkpoint is not None:
                from jisph.checkpoint import Checkpointer

                ckpt = Checkpointer(
                    checkpoint,
                    checkpoint_every,
                    sim=self,
                    t_end=t_end,
                    chunk_steps=chunk_steps,
                    snapshot_every=snapshot_every,
                    params=params,
                    writer=writer,
                )
                mark(force=True)
            while not finished(float(state.t), t_end, self.dtype):
                chunk = self.chunk_fn(t_end, chunk_steps)
                new_state, new_nbrs, infos, pvals = chunk(state, nbrs, params)
                if bool(new_nbrs.did_buffer_overflow):
                    reallocations += 1
                    if reallocations > 20:
                        raise SimulationError(
                            "neighbour list keeps overflowing after 20 reallocations "
                            f"(capacity {self.search.capacity(nbrs)})"
                        )
                    # spare slots accumulate, so the capacity grows geometrically
                    self._extra_capacity += max(4, int(0.25 * self.search.capacity(nbrs)))
                    nbrs = self.search.allocate(
                        state.particles.r, extra_capacity=self._extra_capacity
                    )
                    continue  # redo the chunk with the larger list
                infos = jax.tree_util.tree_map(np.asarray, infos)
                pvals = np.asarray(pvals)
                active = infos.dt > 0
                finite = infos.finite[active]
                step0 = int(state.step)
                if not np.all(finite):
                    k = int(np.argmin(finite))
                    bad_t = float(infos.t[active][k])
                    self._record(writer, times, probe_rows, info_rows, infos, pvals, active, k)
                    raise SimulationError(
                        f"non-finite state at step {step0 + k + 1}, t = {bad_t:.6g} s "
                        f"(model {self.model.name}); records up to the previous step are kept"
                    )
                failed = active & ~infos.cg_converged.astype(bool)
                if np.any(failed):
                    cg_failures += int(np.sum(failed))
                    k = int(np.argmax(failed))
                    msg = (
                        f"PCG missed tol at step {step0 + k + 1}, t = {float(infos.t[k]):.6g} s: "
                        f"{int(infos.cg_iters[k])} iterations, "
                        f"residual {float(infos.cg_residual[k]):.3g}"
                    )
                    if on_cg_failure == "raise":
                        self._record(
                            writer, times, probe_rows, info_rows, infos, pvals, active, None
                        )
                        raise SimulationError(msg)
                    warnings.warn(msg, CGWarning, stacklevel=2)
                try:
                    self.search.check_inside(
                        np.asarray(new_state.particles.r),
                        where=f" at step {int(new_state.step)}, t = {float(new_state.t):.6g} s",
                    )
                except DomainError as exc:
                    self._record(writer, times, probe_rows, info_rows, infos, pvals, active, None)
                    if np.any(failed):
                        raise DomainError(
                            f"{exc} — after {int(np.sum(failed))} failed PCG solve(s) in this "
                            "chunk: the run has most likely blown up"
                        ) from exc
                    raise
                crossed = wall_crossing(
                    np.asarray(new_state.particles.r), self.scene.kind,
                    self.scene.config.get("tank"),
                )
                if crossed is not None:
                    self._record(writer, times, probe_rows, info_rows, infos, pvals, active, None)
                    raise WallCrossingError(
                        f"{crossed} at step {int(new_state.step)}, t = {float(new_state.t):.6g} s "
                        f"(model {self.model.name}): the run has blown up; records up to this "
                        "chunk are kept"
                    )
                self._record(writer, times, probe_rows, info_rows, infos, pvals, active, None)
                steps_done += int(np.sum(active))
                state, nbrs = new_state, new_nbrs
                t_now = float(state.t)
                if writer is not None and t_now >= next_snap - 1e-12:
                    writer.snapshot(t_now, int(state.step), state.particles)
                    next_snap += snapshot_every if snapshot_every is not None else np.inf
                if bar is not None:
                    el = _time.perf_counter() - t0
                    bar.n = min(t_now, t_end)
                    bar.set_postfix_str(
                        f"{steps_done / el:.1f} steps/s, "
                        f"CG {np.mean(infos.cg_iters[active]):.0f} it"
                    )
                if ckpt is not None:
                    mark()
                if not np.any(active):  # the step no longer advances: t is at t_end
                    break
            if writer is not None:
                last = writer.f["snapshots/step"]
                if last.shape[0] == 0 or int(last[-1]) != int(state.step):
                    writer.snapshot(float(state.t), int(state.step), state.particles)
            if ckpt is not None:
                mark()
            status = "complete"
        finally:
            if bar is not None:
                bar.close()
            if writer is not None:
                writer.set_attr("cg_failures", cg_failures)
                writer.set_attr("neighbour_reallocations", reallocations)
                writer.close(status)
            if ckpt is not None:
                ckpt.finish(status)
        self.nbrs = nbrs
        wall = _time.perf_counter() - t0
        info = {
            k: np.concatenate([r[k] for r in info_rows]) if info_rows else np.zeros(0)
            for k in StepInfo._fields
        }
        probes = {
            n_: np.concatenate([r[:, i] for r in probe_rows]) if probe_rows else np.zeros(0)
            for i, n_ in enumerate(names)
        }
        return RunResult(
            time=np.concatenate(times) if times else np.zeros(0),
            probes=probes,
            info=info,
            state=state,
            wall_seconds=wall,
            steps=steps_done,
            path=None if out is None else str(out),
            cg_failures=cg_failures,
            reallocations=reallocations,
        )

    @staticmethod
    def _record(writer, times, probe_rows, info_rows, infos, pvals, active, upto):
        sel = np.flatnonzero(active)
        if upto is not None:
            sel = sel[:upto]
        row = {k: np.asarray(getattr(infos, k))[sel] for k in StepInfo._fields}
        times.append(row["t"])
        probe_rows.append(pvals[sel])
        info_rows.append(row)
        if writer is not None and len(sel):
            writer.append_steps(row["t"], pvals[sel], row)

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
                "gravity": s.config.get("gravity"),
            },
            "h": self.h,
            "skin": self.search.skin,
            "n_particles": s.n,
            "n_fluid": s.count(Kind.FLUID),
            "probes": [p._asdict() for p in s.probes],
        }
