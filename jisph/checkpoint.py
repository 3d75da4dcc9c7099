"""Checkpoint and restart: a stopped run continues bit for bit (same device, dtype, chunk_steps).

A checkpoint file (HDF5, format ``jisph-checkpoint/1``) holds everything the time loop
carries at a chunk boundary::

    /                       attrs: format, jisph_version, created, status, config (JSON of
                            Simulation.config()), t_end [s], chunk_steps, snapshot_every [s]
                            (NaN: none), next_snapshot [s], cg_failures, reallocations,
                            run_file, run_id, n_steps, n_snapshots (rows of the run file
                            that belong to the checkpointed state), the model parameters (JSON)
    /state/particles/<f>    every Particles field (r [m], u [m/s], p [Pa], rho, m, kind, d0,
                            surface), in the run's dtype
    /state/t [s], /state/step
    /state/body/<f>         in scenes with a rigid body: every RigidBody field (centre [m],
                            theta [rad], velocity [m/s], omega [rad/s], accel, force [N/m],
                            torque [N m/m], offset [m])
    /neighbours/idx, /neighbours/reference_position, /neighbours/error_code
                            attrs max_occupancy, cell_list_capacity (-1: none), format

It is replaced atomically (written beside, then renamed), so a run killed while writing one
keeps the previous checkpoint. Use ``Simulation.run(..., checkpoint=PATH,
checkpoint_every=SECONDS)`` to write them and ``Simulation.restart`` (or ``Simulation.run(t_end,
restart_from=PATH, chunk_steps=...)``) to continue.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import json
import math
import os
import re
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import h5py
import jax
import jax.numpy as jnp
import numpy as np
from jax_md.partition import PartitionError

from jisph._version import __version__
from jisph.model import PARAMETERS, Model
from jisph.rigid import RigidBody
from jisph.state import Particles, SimState

if TYPE_CHECKING:
    from jisph.driver import Simulation
    from jisph.io import PathLike, RunWriter

FORMAT = "jisph-checkpoint/1"


class CheckpointError(ValueError):
    """A checkpoint file is missing parts, foreign, or does not fit the simulation."""


@dataclasses.dataclass
class Resume:
    """A checkpoint read back and fitted to a simulation (what ``run(restart_from=)`` uses)."""

    path: Path
    state: SimState
    nbrs: Any
    model: Model
    t_end: float
    chunk_steps: int
    snapshot_every: float | None
    next_snapshot: float
    cg_failures: int
    reallocations: int
    run_file: str | None
    run_id: str | None
    n_steps: int
    n_snapshots: int
    status: str

    def open_writer(self, out: PathLike | None = None) -> RunWriter | None:
        """The checkpointed run's file, reopened to continue, if ``out`` is None or that file.

        Returns None when the checkpointed run wrote no file or ``out`` names another file
        (the caller then starts a new run file).
        """
        if self.run_file is None:
            return None
        if out is not None and Path(out).resolve() != Path(self.run_file).resolve():
            return None
        from jisph.io import RunWriter

        return RunWriter.resume(self.run_file, run_id=self.run_id, n_steps=self.n_steps,
                                n_snapshots=self.n_snapshots)


def _normal(obj):
    """JSON round trip with function reprs' addresses removed, for comparing configs."""
    text = json.dumps(obj, default=repr, sort_keys=True)
    return json.loads(re.sub(r" at 0x[0-9a-fA-F]+", "", text))


def _diff(a, b, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _diff(a.get(k), b.get(k), f"{prefix}.{k}" if prefix else str(k))
        return out
    return [] if a == b else [f"{prefix or '<root>'}: checkpoint {a!r}, simulation {b!r}"]


def save_checkpoint(
    path: PathLike,
    sim: Simulation,
    state: SimState,
    nbrs: Any,
    *,
    model: Model,
    t_end: float,
    chunk_steps: int,
    snapshot_every: float | None = None,
    next_snapshot: float = math.inf,
    cg_failures: int = 0,
    reallocations: int = 0,
    writer: RunWriter | None = None,
    n_steps: int | None = None,
    n_snapshots: int | None = None,
    status: str = "running",
) -> Path:
    """Write a checkpoint of ``state`` (at a chunk boundary) and ``nbrs``; returns its path.

    t_end: the run's end time [s]; snapshot_every / next_snapshot [s]: the snapshot schedule;
    writer: the run's open file, whose committed rows (or n_steps / n_snapshots) belong to
    ``state``. Raises OSError naming the path when it cannot be written.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        f = h5py.File(tmp, "w")
    except OSError as exc:
        raise OSError(f"cannot write the checkpoint {path}: {exc}") from exc
    with f:
        a = f.attrs
        a["format"] = FORMAT
        a["jisph_version"] = __version__
        a["created"] = _dt.datetime.now(_dt.UTC).isoformat()
        a["status"] = status
        a["config"] = json.dumps(sim.config(None), default=repr)
        a["t_end"] = float(t_end)
        a["chunk_steps"] = int(chunk_steps)
        a["snapshot_every"] = math.nan if snapshot_every is None else float(snapshot_every)
        a["next_snapshot"] = float(next_snapshot)
        a["cg_failures"] = int(cg_failures)
        a["reallocations"] = int(reallocations)
        a["run_file"] = "" if writer is None else str(Path(writer.path).resolve())
        a["run_id"] = "" if writer is None else writer.run_id
        if writer is not None:
            n_steps = writer.n_steps if n_steps is None else n_steps
            n_snapshots = writer.n_snapshots if n_snapshots is None else n_snapshots
        a["n_steps"] = int(n_steps or 0)
        a["n_snapshots"] = int(n_snapshots or 0)
        leaves = jax.tree_util.tree_leaves(model)
        a["params"] = json.dumps({k: float(np.asarray(v))
                                  for k, v in zip(PARAMETERS, leaves, strict=True)})
        a["params_dtype"] = str(np.asarray(leaves[0]).dtype)
        g = f.create_group("state")
        pg = g.create_group("particles")
        for k, v in state.particles._asdict().items():
            pg.create_dataset(k, data=np.asarray(v))
        g.create_dataset("t", data=np.asarray(state.t))
        g.create_dataset("step", data=np.asarray(state.step))
        if state.body is not None:
            bg = g.create_group("body")
            for k, v in state.body._asdict().items():
                bg.create_dataset(k, data=np.asarray(v))
        ng = f.create_group("neighbours")
        ng.create_dataset("idx", data=np.asarray(nbrs.idx))
        ng.create_dataset("reference_position", data=np.asarray(nbrs.reference_position))
        ng.create_dataset("error_code", data=np.asarray(nbrs.error.code))
        ng.attrs["max_occupancy"] = int(nbrs.max_occupancy)
        ng.attrs["cell_list_capacity"] = (
            -1 if nbrs.cell_list_capacity is None else int(nbrs.cell_list_capacity)
        )
        ng.attrs["format"] = str(nbrs.format.name)
    os.replace(tmp, path)
    return path


def read_checkpoint(path: PathLike) -> dict:
    """A checkpoint file as ``{"attrs", "particles", "t", "step", "body", "neighbours"}``
    (NumPy; "body" is None for a scene without a rigid body).

    Raises FileNotFoundError for a missing file and :class:`CheckpointError` (a ValueError),
    naming the file and key, for a file that is not HDF5, not a checkpoint, or incomplete.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such checkpoint file: {path}")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise CheckpointError(f"{path} is not a readable HDF5 file ({exc})") from exc
    with f:
        fmt = f.attrs.get("format")
        if fmt != FORMAT:
            hint = " (that is a run file; pass the checkpoint file)" if fmt == "jisph-run/1" else ""
            raise CheckpointError(
                f"{path} is not a jisph checkpoint: root attribute 'format' is {fmt!r}, "
                f"expected {FORMAT!r}{hint}"
            )
        need = [f"state/particles/{k}" for k in Particles._fields] + [
            "state/t", "state/step", "neighbours/idx", "neighbours/reference_position",
            "neighbours/error_code",
        ]
        for key in need:
            if key not in f:
                raise CheckpointError(f"{path} lacks /{key} (a damaged checkpoint)")
        attrs = {k: f.attrs[k] for k in f.attrs}
        for key in ("config", "t_end", "chunk_steps", "params", "n_steps", "n_snapshots"):
            if key not in attrs:
                raise CheckpointError(f"{path} lacks the root attribute {key!r}")
        if "state/body" in f:
            for k in RigidBody._fields:
                if f"state/body/{k}" not in f:
                    raise CheckpointError(f"{path} lacks /state/body/{k} (a damaged checkpoint)")
        try:
            return {
                "attrs": attrs,
                "particles": {k: f[f"state/particles/{k}"][()] for k in Particles._fields},
                "t": f["state/t"][()],
                "step": f["state/step"][()],
                "body": ({k: f[f"state/body/{k}"][()] for k in f["state/body"]}
                         if "state/body" in f else None),
                "neighbours": {
                    **{k: f[f"neighbours/{k}"][()] for k in f["neighbours"]},
                    **{k: f["neighbours"].attrs[k] for k in f["neighbours"].attrs},
                },
            }
        except (OSError, KeyError) as exc:
            raise CheckpointError(f"{path} is a damaged checkpoint: {exc}") from exc


def load_checkpoint(path: PathLike, sim: Simulation, *, chunk_steps: int | None = None) -> Resume:
    """Read a checkpoint and fit it to ``sim`` (same scene, model and dtype).

    The neighbour list is rebuilt with the checkpoint's idx, reference positions, capacity and
    cell-list capacity, so the summation order, hence every bit, is the same.
    Raises :class:`CheckpointError` listing what differs when the checkpoint belongs to
    another configuration; warns when ``chunk_steps`` differs from the checkpointed run's.
    """
    path = Path(path)
    ck = read_checkpoint(path)
    a = ck["attrs"]
    if chunk_steps is not None and int(chunk_steps) != int(a["chunk_steps"]):
        warnings.warn(
            f"chunk_steps = {chunk_steps} differs from the checkpointed run's "
            f"{int(a['chunk_steps'])} ({path}): the continuation may differ in the last bits; "
            "Simulation.restart() uses the checkpointed value",
            stacklevel=3,
        )
    try:
        saved_cfg = json.loads(a["config"])
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"{path}: root attribute 'config' is not valid JSON") from exc
    diffs = _diff(_normal(saved_cfg), _normal(sim.config(None)))
    if diffs:
        raise CheckpointError(
            f"{path} was written by another configuration; build the Simulation with the same "
            "scene, model and dtype. Differences: " + "; ".join(diffs[:8])
            + (f" (and {len(diffs) - 8} more)" if len(diffs) > 8 else "")
        )
    kind = np.asarray(sim.scene.kind)
    pk = ck["particles"]
    if pk["kind"].shape != kind.shape or not np.array_equal(pk["kind"], kind):
        raise CheckpointError(
            f"{path}: /state/particles/kind differs from the scene's particle kinds"
        )
    parts = Particles(**{k: jnp.asarray(v) for k, v in pk.items()})
    if parts.r.dtype != jnp.dtype(sim.dtype):
        raise CheckpointError(
            f"{path}: /state/particles/r has dtype {parts.r.dtype}, the simulation uses "
            f"{jnp.dtype(sim.dtype)}"
        )
    body = None
    if sim.scene.body is not None:
        if ck["body"] is None:
            raise CheckpointError(f"{path} lacks /state/body, but the scene has a rigid body")
        body = RigidBody(**{k: jnp.asarray(ck["body"][k]) for k in RigidBody._fields})
    elif ck["body"] is not None:
        raise CheckpointError(f"{path} holds a rigid body (/state/body), the scene has none")
    state = SimState(particles=parts, t=jnp.asarray(ck["t"]), step=jnp.asarray(ck["step"]),
                     body=body)
    nb = ck["neighbours"]
    fresh = sim.search.allocate(parts.r)
    if fresh.format.name != nb.get("format", fresh.format.name):
        raise CheckpointError(
            f"{path}: neighbour list format {nb['format']} differs from {fresh.format.name}"
        )
    cap = int(nb["cell_list_capacity"])
    nbrs = dataclasses.replace(
        fresh,
        idx=jnp.asarray(nb["idx"]),
        reference_position=jnp.asarray(nb["reference_position"]),
        error=PartitionError(jnp.asarray(nb["error_code"], jnp.uint8)),
        max_occupancy=int(nb["max_occupancy"]),
        cell_list_capacity=None if cap < 0 else cap,
    )
    pdtype = a.get("params_dtype", "float64")
    model = sim.model.with_values(
        **{k: jnp.asarray(v, pdtype) for k, v in json.loads(a["params"]).items()}
    )
    every = float(a.get("snapshot_every", math.nan))
    return Resume(
        path=path, state=state, nbrs=nbrs, model=model, t_end=float(a["t_end"]),
        chunk_steps=int(a["chunk_steps"]),
        snapshot_every=None if math.isnan(every) else every,
        next_snapshot=float(a.get("next_snapshot", math.inf)),
        cg_failures=int(a.get("cg_failures", 0)), reallocations=int(a.get("reallocations", 0)),
        run_file=str(a.get("run_file", "")) or None, run_id=str(a.get("run_id", "")) or None,
        n_steps=int(a["n_steps"]), n_snapshots=int(a["n_snapshots"]),
        status=str(a.get("status", "")),
    )


def resume_arguments(path: PathLike, t_end: float | None, run_kwargs: dict) -> tuple[float, dict]:
    """(t_end, run keywords) that continue the run checkpointed at ``path`` (used by
    :meth:`jisph.driver.Simulation.restart`): t_end [s] defaults to the checkpointed run's;
    chunk_steps and snapshot_every default to the checkpointed ones (the same chunk_steps keeps
    the continuation bit for bit). Raises ValueError if the run is already at t_end."""
    ck = read_checkpoint(path)
    a = ck["attrs"]
    every = float(a.get("snapshot_every", math.nan))
    kw = dict(run_kwargs)
    kw.setdefault("chunk_steps", int(a["chunk_steps"]))
    kw.setdefault("snapshot_every", None if math.isnan(every) else every)
    t_end = float(a["t_end"]) if t_end is None else t_end
    if float(ck["t"]) >= t_end * (1 - 1e-12):
        raise ValueError(
            f"{path}: the checkpointed run is already at t = {float(ck['t']):.6g} s >= t_end = "
            f"{t_end:.6g} s; pass a larger t_end to extend it"
        )
    return t_end, kw
