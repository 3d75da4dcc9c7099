"""What watches a run: the run file, the progress bar, checkpoints, and any user observer.

:meth:`jisph.driver.Simulation.run` advances chunks of steps and tells each observer what
happened; it holds none of them by hand. An observer subclasses :class:`Observer` and
overrides the hooks it needs; pass it with ``run(..., observers=[...])``. A hook that raises
stops the run like a failed check: the records up to the last accepted chunk are kept, and
every observer is closed with status ``"error"``.
"""

from __future__ import annotations

import math
import time as _time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from jisph.driver import Simulation
    from jisph.io import PathLike, RunWriter
    from jisph.model import Model
    from jisph.state import SimState

__all__ = ["ENERGY_TOLERANCE", "Checkpointing", "EnergyWarning", "EnergyWatch", "LoopCounters",
           "Observer", "OscillationWarning", "PeriodTwoWatch", "ProgressBar", "RunFile",
           "StepBudget"]


@dataclass
class LoopCounters:
    """The run loop's counters, shared with its observers.

    steps: accepted steps in this call; cg_failures: PCG solves that missed their tolerance;
    reallocations: neighbour-list reallocations (both over the whole run, a restart
    included); started: wall-clock start of this call (perf_counter, s); compile_seconds:
    of the time since, the seconds spent compiling (or loading compiled) chunks.
    """

    steps: int = 0
    cg_failures: int = 0
    reallocations: int = 0
    started: float = field(default_factory=_time.perf_counter)
    compile_seconds: float = 0.0

    def elapsed(self) -> float:
        """Wall-clock seconds of this call so far, compilation excluded."""
        return _time.perf_counter() - self.started - self.compile_seconds


class Observer:
    """A run observer: every hook does nothing unless overridden.

    start: before the first chunk; steps: the accepted steps of a chunk (times [s], probe
    values (S, P) [Pa], StepInfo fields → (S,)), also for the part of a chunk kept before a
    failure; chunk: after an accepted chunk, with its host StepInfo arrays of the advancing
    steps; complete: the run reached t_end; close: always, last (status ``"complete"`` or
    ``"error"``).
    """

    def start(self, state: SimState, nbrs: Any, counters: LoopCounters) -> None: ...

    def steps(self, t: np.ndarray, probes: np.ndarray, info: dict) -> None: ...

    def chunk(self, state: SimState, nbrs: Any, info: dict, counters: LoopCounters) -> None: ...

    def complete(self, state: SimState, nbrs: Any, counters: LoopCounters) -> None: ...

    def close(self, status: str, counters: LoopCounters) -> None: ...


class RunFile(Observer):
    """Writes the run file: every step's probes and diagnostics, snapshots every
    ``snapshot_every`` simulated seconds (None: the first and the last), the counters at the
    end. ``fresh``: the file is new, so the first state is written as a snapshot."""

    def __init__(self, writer: RunWriter, *, snapshot_every: float | None,
                 next_snapshot: float, fresh: bool) -> None:
        self.writer = writer
        self.every = snapshot_every
        self.next_snapshot = next_snapshot
        self.fresh = fresh

    def start(self, state, nbrs, counters):
        if self.fresh:
            self.writer.snapshot(float(state.t), int(state.step), state.particles)

    def steps(self, t, probes, info):
        if len(t):
            self.writer.append_steps(t, probes, info)

    def chunk(self, state, nbrs, info, counters):
        t = float(state.t)
        if t >= self.next_snapshot - 1e-12:
            self.writer.snapshot(t, int(state.step), state.particles)
            self.next_snapshot += self.every if self.every is not None else math.inf

    def complete(self, state, nbrs, counters):
        last = self.writer.f["snapshots/step"]
        if last.shape[0] == 0 or int(last[-1]) != int(state.step):
            self.writer.snapshot(float(state.t), int(state.step), state.particles)

    def close(self, status, counters):
        self.writer.set_attr("cg_failures", counters.cg_failures)
        self.writer.set_attr("neighbour_reallocations", counters.reallocations)
        self.writer.close(status)


class ProgressBar(Observer):
    """A tqdm bar over simulated time, with steps/s (compilation excluded) and the mean PCG
    iterations of the last chunk."""

    def __init__(self, t_end: float, desc: str) -> None:
        from tqdm.auto import tqdm

        self.t_end = float(t_end)
        self.bar = tqdm(
            total=self.t_end, unit="s", desc=desc,
            bar_format="{l_bar}{bar}| {n:.4f}/{total:.4f} s [{elapsed}<{remaining}{postfix}]",
        )

    def chunk(self, state, nbrs, info, counters):
        el = counters.elapsed()
        self.bar.n = min(float(state.t), self.t_end)
        cg = np.mean(info["cg_iters"]) if len(info["cg_iters"]) else 0.0
        sps = counters.steps / el if el > 0 else float("nan")
        self.bar.set_postfix_str(f"{sps:.1f} steps/s, CG {cg:.0f} it, "
                                 f"compile {counters.compile_seconds:.1f} s")

    def close(self, status, counters):
        self.bar.close()


class StepBudget(Observer):
    """Stops the run (``exception``, default RuntimeError) once it has taken more than
    ``budget`` steps: a guard against a collapsing time step."""

    def __init__(self, budget: int, exception: type[Exception] = RuntimeError) -> None:
        if budget < 1:
            raise ValueError(f"budget = {budget} must be >= 1 (steps)")
        self.budget = int(budget)
        self.exception = exception

    def chunk(self, state, nbrs, info, counters):
        if counters.steps > self.budget:
            raise self.exception(f"step budget {self.budget} exhausted at t = "
                                 f"{float(state.t):.6g} s")


class Checkpointing(Observer):
    """Writes checkpoints while the run goes on: at the start, at chunk boundaries every
    ``every`` wall-clock seconds (None: only at the end of the run and when it stops on an
    exception or Ctrl-C; 0: after every chunk), and at the end."""

    def __init__(self, path: PathLike, every: float | None, *, sim: Simulation, t_end: float,
                 chunk_steps: int, snapshot_every: float | None, model: Model,
                 run_file: RunFile | None) -> None:
        if every is not None and not every >= 0:
            raise ValueError(f"checkpoint_every = {every} must be >= 0 (seconds) or None")
        self.path = Path(path)
        if self.path.is_dir():
            raise OSError(f"cannot write the checkpoint {self.path}: it is a directory")
        self.every = every
        self.run_file = run_file
        writer = None if run_file is None else run_file.writer
        self.common = dict(sim=sim, model=model, t_end=t_end, chunk_steps=chunk_steps,
                           snapshot_every=snapshot_every, writer=writer)
        self._last: dict | None = None
        self._t_saved = _time.perf_counter()

    def _mark(self, state, nbrs, counters: LoopCounters, force: bool = False) -> None:
        """Record an accepted chunk boundary; write a checkpoint if due (or ``force``)."""
        w = self.common["writer"]
        again = self._last is not None and state is self._last["state"]
        self._last = dict(
            state=state, nbrs=nbrs,
            next_snapshot=math.inf if self.run_file is None else self.run_file.next_snapshot,
            cg_failures=counters.cg_failures, reallocations=counters.reallocations,
            n_steps=None if w is None else w.n_steps,
            n_snapshots=None if w is None else w.n_snapshots,
        )
        due = self.every is not None and _time.perf_counter() - self._t_saved >= self.every
        if force or (due and not again):  # the same state again: left to close()
            self._save("running")

    def _save(self, status: str) -> None:
        from jisph.checkpoint import save_checkpoint

        last, c = self._last, self.common
        save_checkpoint(
            self.path, c["sim"], last["state"], last["nbrs"], model=c["model"],
            t_end=c["t_end"], chunk_steps=c["chunk_steps"], snapshot_every=c["snapshot_every"],
            next_snapshot=last["next_snapshot"], cg_failures=last["cg_failures"],
            reallocations=last["reallocations"], writer=c["writer"], n_steps=last["n_steps"],
            n_snapshots=last["n_snapshots"], status=status,
        )
        self._t_saved = _time.perf_counter()

    def start(self, state, nbrs, counters):
        self._mark(state, nbrs, counters, force=True)

    def chunk(self, state, nbrs, info, counters):
        self._mark(state, nbrs, counters)

    def complete(self, state, nbrs, counters):
        self._mark(state, nbrs, counters)

    def close(self, status, counters):
        """Save the last accepted chunk boundary. A failing save after an exception only
        warns, so that it does not hide the original error."""
        if self._last is None:
            return
        if status == "complete":
            self._save(status)
            return
        try:
            self._save(status)
        except Exception as exc:  # noqa: BLE001
            warnings.warn(f"could not write the checkpoint {self.path}: {exc}", stacklevel=2)


class OscillationWarning(UserWarning):
    """A probe's pressure alternates from step to step: a period-2 mode (docs/method.md §5.7)."""


class PeriodTwoWatch(Observer):
    """Warns once when a probe's pressure alternates from step to step.

    The step-to-step part of a probe, d_k = p_k − (p_{k−1} + p_{k+1})/2, flips sign every
    step in a period-2 mode and stays near zero in a resolved flow (a wave sampled 160 times a
    period gives 8e-4 of its amplitude). The watch fires when ``steps`` consecutive d_k
    alternate in sign with |d_k| above ``fraction`` of that probe's scale: its median |p| over
    the window, but at least a quarter of the largest probe's (so a probe that sits near zero,
    at the surface, is not judged by its own noise). Probes are pressures [Pa] or forces [N/m];
    each is judged in its own units. ``found`` keeps the message; the run goes on.
    """

    def __init__(self, names, *, steps: int = 8, fraction: float = 0.01):
        if not (isinstance(steps, int) and steps >= 3):
            raise ValueError(f"steps = {steps!r} must be an integer >= 3")
        if not 0 < fraction < 1:
            raise ValueError(f"fraction = {fraction} must be in (0, 1)")
        self.names = list(names)
        self.need = steps
        self.fraction = fraction
        self.found: str | None = None
        self._t = np.zeros(0)
        self._p = np.zeros((0, len(self.names)))

    def steps(self, t: np.ndarray, probes: np.ndarray, info: dict) -> None:
        if self.found is not None or not self.names or len(t) == 0:
            return
        tt = np.concatenate([self._t, t])
        p = np.concatenate([self._p, probes.reshape(len(t), -1)])
        self._t, self._p = tt[-(self.need + 2):], p[-(self.need + 2):]
        if len(tt) < self.need + 2:
            return
        own = np.median(np.abs(p), axis=0)
        if not np.max(own) > 0:
            return
        scale = np.maximum(own, 0.25 * np.max(own))
        d = p[1:-1] - 0.5 * (p[:-2] + p[2:])
        flips = (np.sign(d[1:]) * np.sign(d[:-1]) < 0) & (np.abs(d[1:]) > self.fraction * scale)
        run = np.zeros((len(flips) + 1, flips.shape[1]), dtype=int)
        for k in range(len(flips)):  # consecutive flips ending at d[k + 1]
            run[k + 1] = np.where(flips[k], run[k] + 1, 0)
        hit = np.argwhere(run >= self.need - 1)
        if len(hit) == 0:
            return
        k, j = hit[0]
        start = k - self.need + 1
        amp = float(np.median(np.abs(d[start:k + 1, j])))
        self.found = (
            f"probe {self.names[j]!r} alternates from step to step by about ±{amp:.3g} "
            f"({amp / scale[j]:.1%} of its typical {scale[j]:.3g}; Pa, or N/m for a force) over "
            f"{self.need} steps from t = {float(tt[start + 1]):.6g} s: a period-2 mode, "
            "the flow is no longer resolved in time (docs/method.md §5.7)"
        )
        warnings.warn(self.found, OscillationWarning, stacklevel=2)


#: the EnergyWatch's default threshold, a fraction of the run's energy scale (docs/method.md §4.1)
ENERGY_TOLERANCE = 1e-2


class EnergyWarning(UserWarning):
    """The run has made kinetic energy that no force gave it (docs/method.md §4.1)."""


class EnergyWatch(Observer):
    """Warns once when the scheme makes energy.

    With fixed walls the fluid's kinetic energy can grow only by the body force's work, so the
    excess ``E_k − E_k⁰ − ΣW_b`` (StepInfo.kinetic_energy and body_force_work) can only fall in
    the exact flow. The watch fires when the excess rises more than ``fraction`` of ``scale``
    [J/m] above its lowest value so far: a still tank that starts to churn, a mode that grows
    slowly where no probe looks. ``scale``: the run's energy scale (the driver passes E_k⁰ plus
    M g times the fluid's height); 0 switches the watch off. ``created`` is the largest rise so
    far as a fraction of ``scale``; ``found`` keeps the message; the run goes on.
    """

    def __init__(self, kinetic_energy_0: float, scale: float, *,
                 fraction: float = ENERGY_TOLERANCE):
        if not 0 < fraction < 1:
            raise ValueError(f"fraction = {fraction} must be in (0, 1)")
        if not scale >= 0:
            raise ValueError(f"scale = {scale} must be >= 0 (J/m)")
        self.ke0 = float(kinetic_energy_0)
        self.scale = float(scale)
        self.fraction = fraction
        self.created = 0.0
        self.found: str | None = None
        self._work = 0.0
        self._low = 0.0
        self._t_low: float | None = None
        self._ke_low = self.ke0

    def steps(self, t: np.ndarray, probes: np.ndarray, info: dict) -> None:
        if not self.scale > 0:
            return
        for tk, ke, w in zip(t, info["kinetic_energy"], info["body_force_work"], strict=True):
            self._work += float(w)
            excess = float(ke) - self.ke0 - self._work
            if excess < self._low:
                self._low, self._t_low, self._ke_low = excess, float(tk), float(ke)
            rise = (excess - self._low) / self.scale
            self.created = max(self.created, rise)
            if self.found is None and rise > self.fraction:
                since = "the start" if self._t_low is None else f"t = {self._t_low:.6g} s"
                self.found = (
                    f"the flow has gained {rise * self.scale:.3g} J/m of energy that no force "
                    f"gave it ({rise:.2%} of the run's energy scale {self.scale:.3g} J/m) "
                    f"between {since} and t = {float(tk):.6g} s (kinetic energy "
                    f"{self._ke_low:.3g} → {float(ke):.3g} J/m; the rest is work against the "
                    "body force): the scheme is making energy, a churn or a growing mode "
                    "(docs/method.md §4.1)"
                )
                warnings.warn(self.found, EnergyWarning, stacklevel=2)
