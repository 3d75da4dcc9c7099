"""What a run produces and how it fails: its records, its result, its errors."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from jisph.neighbours import DomainError
from jisph.state import Kind, SimState, StepInfo

if TYPE_CHECKING:
    from jisph.neighbours import NeighbourSearch
    from jisph.observers import LoopCounters
    from jisph.scenes.builder import Scene

__all__ = ["CGWarning", "EnsembleResult", "RunRecords", "RunResult", "SimulationError",
           "WallCrossingError", "check_chunk", "default_metric", "wall_crossing"]


class SimulationError(RuntimeError):
    """The run cannot go on (non-finite state, failed solve with on_cg_failure='raise')."""


class WallCrossingError(SimulationError):
    """A fluid particle went through a tank wall (a blow-up: walls are impermeable)."""


def wall_crossing(r: np.ndarray, kind: np.ndarray, tank: dict | list | None) -> str | None:
    """Which fluid particle, if any, is past a tank wall line below the wall top (or anywhere,
    for a closed tank), described in words; None when every fluid particle is inside.
    ``tank``: a scene's tank (config["tank"]), or the list of its tanks (config["tanks"]); with
    several, a particle is past a wall when it is inside none of them.

    A particle that went over the top of an open tank and fell outside is past the line too:
    either way the fluid has left the tank, which no scene here expects.
    """
    if not tank:
        return None
    tanks = [tank] if isinstance(tank, dict) else list(tank)
    fluid_i = np.flatnonzero(kind == Kind.FLUID)
    rf = r[fluid_i]
    inside_one = np.zeros(len(rf), bool)
    first: dict[str, np.ndarray] = {}
    for tk in tanks:
        x0, y0 = tk["x0"], tk["y0"]
        x1, y1 = x0 + tk["width"], y0 + tk["height"]
        below_top = np.ones(len(rf), bool) if tk.get("closed") else rf[:, 1] < y1
        sides = {
            "left": (rf[:, 0] < x0) & below_top,
            "right": (rf[:, 0] > x1) & below_top,
            "bottom": rf[:, 1] < y0,
        }
        if tk.get("closed"):
            sides["lid"] = rf[:, 1] > y1
        bad = np.zeros(len(rf), bool)
        for name, b in sides.items():
            bad |= b
            first.setdefault(name, np.zeros(len(rf), bool))
            first[name] |= b
        inside_one |= ~bad
    crossed = ~inside_one
    if not np.any(crossed):
        return None
    k = int(np.argmax(crossed))
    i = int(fluid_i[k])
    name = next(n for n, b in first.items() if b[k])
    return f"fluid particle {i} at ({r[i, 0]:.6g}, {r[i, 1]:.6g}) is past the {name} wall"


class CGWarning(UserWarning):
    """A PCG solve missed its tolerance."""


@dataclass
class RunResult:
    """What a run returns. time [s] (T,); probes name → (T,) [Pa]; info field → (T,);
    wall_seconds: the run's wall-clock time without compilation; compile_seconds: the time
    spent compiling (or loading from JAX's persistent cache) its chunks."""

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
    compile_seconds: float = 0.0

    @property
    def steps_per_second(self) -> float:
        """Accepted steps per wall-clock second, compilation excluded."""
        return self.steps / self.wall_seconds if self.wall_seconds > 0 else float("nan")

    def rmse(self, name: str, theory, t_min: float = 0.0) -> float:
        """RMSE [Pa] of probe ``name`` against theory(t) over t ≥ t_min."""
        sel = self.time >= t_min
        err = self.probes[name][sel] - np.asarray(theory(self.time[sel]))
        return float(np.sqrt(np.mean(err**2)))


class RunRecords:
    """The accepted steps of a run, kept in memory for its RunResult."""

    def __init__(self, names: list[str]) -> None:
        self.names = names
        self.times: list[np.ndarray] = []
        self.probes: list[np.ndarray] = []
        self.infos: list[dict] = []

    def add(self, infos, pvals: np.ndarray, active: np.ndarray, upto: int | None):
        """Keep the advancing steps (the first ``upto`` of them, if given); returns them as
        (t, probe values, StepInfo fields)."""
        sel = np.flatnonzero(active)
        if upto is not None:
            sel = sel[:upto]
        row = {k: np.asarray(getattr(infos, k))[sel] for k in StepInfo._fields}
        self.times.append(row["t"])
        self.probes.append(pvals[sel])
        self.infos.append(row)
        return row["t"], pvals[sel], row

    def result(self) -> dict:
        def cat(parts):
            return np.concatenate(parts) if parts else np.zeros(0)

        return dict(
            time=cat(self.times),
            probes={n: cat([r[:, i] for r in self.probes]) for i, n in enumerate(self.names)},
            info={k: cat([r[k] for r in self.infos]) for k in StepInfo._fields},
        )


def default_metric(scene: Scene, res: RunResult) -> dict[str, float]:
    """RMSE [Pa] of every probe that has a theory in ``scene.theory``."""
    return {f"rmse_{name}": res.rmse(name, fn) for name, fn in scene.theory.items()
            if name in res.probes}


@dataclass
class EnsembleResult:
    """An ensemble run: one :class:`RunResult` per member, and the metrics.

    metrics: name → (B,) values over the members; mean/std: name → the mean and the standard
    deviation (ddof = 1; 0 for one member) over the members; wall_seconds: the whole run,
    compilation excluded; compile_seconds: the time spent compiling (or loading) its chunks.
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


def check_chunk(search: NeighbourSearch, scene: Scene, model_name: str, state: SimState,
                new_state: SimState, infos, active: np.ndarray, *, on_cg_failure: str,
                counters: LoopCounters, dt_min: float = 0.0) -> tuple[int | None, Exception | None]:
    """The host checks after a chunk (non-finite state, a time step below ``dt_min`` [s], PCG
    failures, the search box, the tank walls): (how many advancing steps to keep, None for all;
    the error to raise once they are recorded, or None)."""
    from jisph.timecontrol import LIMITS

    step0 = int(state.step)
    small = infos.dt_nominal[active] < dt_min
    if np.any(small):
        k = int(np.argmax(small))
        i = int(infos.fastest[active][k])
        u = np.asarray(new_state.particles.u)[i]
        r = np.asarray(new_state.particles.r)[i]
        return k, SimulationError(
            f"time step {float(infos.dt_nominal[active][k]):.3g} s below dt_min = {dt_min:.3g} s "
            f"at step {step0 + k + 1}, t = {float(infos.t[active][k]):.6g} s (model {model_name}): "
            f"limited by the {LIMITS[int(infos.dt_limit[active][k])]}; the fastest fluid "
            f"particle was {i}, at the chunk's end at ({r[0]:.6g}, {r[1]:.6g}) with "
            f"|u| = {float(np.linalg.norm(u)):.3g} m/s; records up to the previous step are kept"
        )
    finite = infos.finite[active]
    if not np.all(finite):
        k = int(np.argmin(finite))
        return k, SimulationError(
            f"non-finite state at step {step0 + k + 1}, t = {float(infos.t[active][k]):.6g} "
            f"s (model {model_name}); records up to the previous step are kept"
        )
    failed = active & ~infos.cg_converged.astype(bool)
    if np.any(failed):
        counters.cg_failures += int(np.sum(failed))
        k = int(np.argmax(failed))
        msg = (f"PCG missed tol at step {step0 + k + 1}, t = {float(infos.t[k]):.6g} s: "
               f"{int(infos.cg_iters[k])} iterations, "
               f"residual {float(infos.cg_residual[k]):.3g}")
        if on_cg_failure == "raise":
            return None, SimulationError(msg)
        warnings.warn(msg, CGWarning, stacklevel=4)
    r_new = np.asarray(new_state.particles.r)
    where = f" at step {int(new_state.step)}, t = {float(new_state.t):.6g} s"
    try:
        search.check_inside(r_new, where=where)
    except DomainError as exc:
        if not np.any(failed):
            return None, exc
        err = DomainError(f"{exc} — after {int(np.sum(failed))} failed PCG solve(s) in "
                          "this chunk: the run has most likely blown up")
        err.__cause__ = exc
        return None, err
    crossed = wall_crossing(r_new, scene.kind,
                            scene.config.get("tanks") or scene.config.get("tank"))
    if crossed is not None:
        return None, WallCrossingError(
            f"{crossed}{where} (model {model_name}): the run has blown up; records "
            "up to this chunk are kept"
        )
    return None, None
