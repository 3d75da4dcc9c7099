"""Run files (HDF5, h5py); their XDMF sidecar for ParaView is written by :mod:`jisph.xdmf`.

HDF5 layout (format ``jisph-run/1``)::

    /                     attrs: format, jisph_version, created, run_id, status, config (JSON),
                          scene, model, dtype, probe_names (JSON list, the probe order)
    /probes/time          (T,) simulated time after each step [s]
    /probes/<name>        (T,) probe pressure [Pa]
    /diagnostics/<field>  (T,) per-step StepInfo fields (dt [s], cg_iters, cg_residual, ...)
    /snapshots/time       (S,) [s];  /snapshots/step (S,)
    /snapshots/r          (S, N, 2) positions [m];  u (S, N, 2) [m/s];  p (S, N) [Pa];
    /snapshots/rho        (S, N) [kg/m³];  /snapshots/surface (S, N) uint8 (1: free surface)
    /particles/kind, /particles/m [kg/m], /particles/d0 [m]   static per-particle data

``run.xdmf`` beside ``run.h5`` (XDMF 3) describes the snapshots as a temporal collection of
Polyvertex grids, so ParaView opens them as a time series (open the ``.xdmf``, pick the
"Xdmf3 Reader"). It is rewritten after every snapshot and only ever lists rows already
flushed to the HDF5 file.

Crash safety: the file is written in HDF5 SWMR mode (file format 1.10), so it is consistent
on disk at every moment, and flushed after every chunk. ``/probes/time`` and
``/snapshots/time`` are extended last (after a flush) and act as commit markers: :func:`load`
keeps only rows they cover. A killed run's file still carries the "open for writing" mark
of SWMR: :func:`load` reads it anyway; :func:`recover` rewrites it as a normal closed file
(needed before ParaView or other HDF5 tools open it, or use ``h5clear -s``).
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from numpy.typing import ArrayLike

#: A file path.
PathLike = str | os.PathLike

FORMAT = "jisph-run/1"
#: HDF5 file-format bounds: 1.10 is the oldest with SWMR, and HDF5 >= 1.10 (ParaView 5.6+)
#: reads the files.
_LIBVER = ("v110", "v110")
_SNAP_FIELDS = ("r", "u", "p", "rho", "surface")
_GROUPS = ("probes", "diagnostics", "snapshots", "particles")


def _json(obj) -> str:
    return json.dumps(obj, default=lambda o: o.tolist() if hasattr(o, "tolist") else repr(o))


def _attr(v):
    return v if isinstance(v, str | int | float | np.integer | np.floating) else _json(v)


def _open_read(path: Path) -> h5py.File:
    """Open an HDF5 file for reading, also one left "open for writing" by a killed SWMR writer."""
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        try:
            return h5py.File(path, "r", swmr=True)
        except OSError:
            pass
        raise ValueError(f"{path} is not a readable HDF5 file ({exc})") from exc


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class RunWriter:
    """Incremental, crash-safe writer of one run file (see the module docstring for the layout).

    path: the ``.h5`` file (its directory is created); attrs: root attributes (non-scalars are
    stored as JSON); probe_names: probe datasets under /probes; info_fields: datasets under
    /diagnostics; particles: a :class:`~jisph.state.Particles` for the static /particles data.
    xdmf: also write the ParaView sidecar ``<path>.xdmf``.
    Raises OSError naming the path when it cannot be written.
    """

    def __init__(self, path: PathLike, *, attrs: dict, probe_names: Sequence[str],
                 info_fields: Sequence[str], particles: Any, xdmf: bool = True) -> None:
        path = Path(path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            f = h5py.File(path, "w", libver=_LIBVER)
        except OSError as exc:
            raise OSError(
                f"cannot write the run file {path}: {exc} (the output directory must be a "
                "writable directory)"
            ) from exc
        self.f = f
        self.path = path
        self.xdmf_path = path.with_suffix(".xdmf") if xdmf else None
        self.run_id = uuid.uuid4().hex
        f.attrs["format"] = FORMAT
        f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat()
        f.attrs["run_id"] = self.run_id
        f.attrs["status"] = "running"
        for k, v in attrs.items():
            f.attrs[k] = _attr(v)
        self.probe_names = list(probe_names)
        f.attrs["probe_names"] = json.dumps(self.probe_names)  # column order of append_steps
        g = f.create_group("probes")
        g.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(4096,))
        for name in self.probe_names:
            g.create_dataset(name, shape=(0,), maxshape=(None,), dtype="f8", chunks=(4096,))
        d = f.create_group("diagnostics")
        for name in info_fields:
            d.create_dataset(name, shape=(0,), maxshape=(None,), dtype="f8", chunks=(4096,))
        pg = f.create_group("particles")
        for k in ("kind", "m", "d0"):
            pg.create_dataset(k, data=np.asarray(getattr(particles, k)))
        n = int(particles.r.shape[0])
        s = f.create_group("snapshots")
        s.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8", chunks=(1024,))
        s.create_dataset("step", shape=(0,), maxshape=(None,), dtype="i8", chunks=(1024,))
        for k, shape, dt in (
            ("r", (n, 2), "f8"), ("u", (n, 2), "f8"), ("p", (n,), "f8"), ("rho", (n,), "f8"),
            ("surface", (n,), "u1"),
        ):
            s.create_dataset(k, shape=(0, *shape), maxshape=(None, *shape), dtype=dt,
                             chunks=(1, *shape))
        self._start_swmr()
        self.write_xdmf()

    def _start_swmr(self) -> None:
        self.f.swmr_mode = True
        self._attrs: dict = {}
        self.f.flush()

    @classmethod
    def resume(cls, path: PathLike, *, run_id: str, n_steps: int, n_snapshots: int,
               xdmf: bool = True) -> RunWriter:
        """Reopen the run file of a checkpointed run to continue it.

        Rows after the checkpoint (``n_steps`` per-step rows, ``n_snapshots`` snapshots) are
        dropped. The file must carry ``run_id`` (it belongs to the checkpointed run).
        A file left open for writing by a killed run is first :func:`recover`-ed.
        """
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"the run file {path} of the checkpointed run is missing")
        with _open_read(path) as f:
            fmt = f.attrs.get("format")
            got = f.attrs.get("run_id")
        if fmt != FORMAT:
            raise ValueError(
                f"{path} is not a jisph run file (format {fmt!r}, expected {FORMAT!r})"
            )
        if got != run_id:
            raise ValueError(
                f"{path} belongs to another run (run_id {got!r}, the checkpoint expects "
                f"{run_id!r}); pass out= to start a new run file"
            )
        try:
            f = h5py.File(path, "r+", libver=_LIBVER)
        except OSError:
            recover(path)
            f = h5py.File(path, "r+", libver=_LIBVER)
        self = cls.__new__(cls)
        self.f, self.path, self.run_id = f, path, run_id
        self.xdmf_path = path.with_suffix(".xdmf") if xdmf else None
        names = f.attrs.get("probe_names")
        self.probe_names = (json.loads(names) if isinstance(names, str)
                            else [k for k in f["probes"] if k != "time"])
        for group, n in (("probes", n_steps), ("diagnostics", n_steps),
                         ("snapshots", n_snapshots)):
            for ds in f[group].values():
                if ds.shape[0] < n:
                    f.close()
                    raise ValueError(
                        f"{path}:/{group}/{ds.name.rsplit('/', 1)[-1]} has {ds.shape[0]} rows, "
                        f"fewer than the {n} the checkpoint recorded"
                    )
                ds.resize(n, axis=0)
        f.attrs["status"] = "running"
        self._start_swmr()
        self.write_xdmf()
        return self

    @staticmethod
    def _extend(ds, values):
        values = np.asarray(values)
        k = ds.shape[0]
        ds.resize(k + values.shape[0], axis=0)
        ds[k:] = values

    @property
    def n_steps(self) -> int:
        """Committed per-step rows (length of /probes/time)."""
        return int(self.f["probes/time"].shape[0])

    @property
    def n_snapshots(self) -> int:
        """Committed snapshots (length of /snapshots/time)."""
        return int(self.f["snapshots/time"].shape[0])

    def append_steps(self, time: ArrayLike, probes: np.ndarray, info: dict) -> None:
        """Per-step records: time (T,) [s], probes (T, P) [Pa], info field → (T,)."""
        for i, name in enumerate(self.probe_names):
            self._extend(self.f[f"probes/{name}"], probes[:, i])
        for k, v in info.items():
            self._extend(self.f[f"diagnostics/{k}"], np.asarray(v, dtype=np.float64))
        self.f.flush()
        self._extend(self.f["probes/time"], time)  # commit marker, after the data
        self.f.flush()

    def snapshot(self, t: float, step: int, particles: Any) -> None:
        """Append the particle fields at time t [s] (after ``step`` steps); refresh the XDMF."""
        s = self.f["snapshots"]
        self._extend(s["step"], [step])
        for k in _SNAP_FIELDS:
            v = np.asarray(getattr(particles, k))
            if k == "surface":
                v = v.astype(np.uint8)
            self._extend(s[k], v[None])
        self.f.flush()
        self._extend(s["time"], [t])  # commit marker, after the data
        self.f.flush()
        self.write_xdmf()

    def write_xdmf(self) -> Path | None:
        """Rewrite the XDMF sidecar for the snapshots committed so far."""
        if self.xdmf_path is None:
            return None
        s = self.f["snapshots"]
        times = s["time"][()]
        from jisph.xdmf import xdmf_text

        text = xdmf_text(
            self.path.name, times, n=int(s["p"].shape[1]),
            shapes={k: s[k].shape for k in _SNAP_FIELDS},
        )
        _atomic_write_text(self.xdmf_path, text)
        return self.xdmf_path

    def set_attr(self, key: str, value: Any) -> None:
        """Set a root attribute (written when the file is closed)."""
        self._attrs[key] = _attr(value)

    def close(self, status: str = "complete") -> None:
        """Close the file, recording ``status`` and the pending attributes."""
        if not self.f.id.valid:
            return
        self.f.close()
        with h5py.File(self.path, "r+", libver=_LIBVER) as f:
            for k, v in self._attrs.items():
                f.attrs[k] = v
            f.attrs["status"] = status


def recover(path: PathLike) -> Path:
    """Rewrite a run file left open by a killed writer as a normally closed file, in place.

    Keeps every dataset and attribute (the committed rows and any uncommitted tail; :func:`load`
    ignores the tail). Other HDF5 tools (ParaView, h5dump) can open the file afterwards.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".recover.tmp")
    with _open_read(path) as src, h5py.File(tmp, "w", libver=_LIBVER) as dst:
        for k, v in src.attrs.items():
            dst.attrs[k] = v
        for k in src:
            src.copy(src[k], dst, name=k)
    os.replace(tmp, path)
    return path


def _read_run(f: h5py.File, path: Path) -> dict:
    fmt = f.attrs.get("format")
    if isinstance(fmt, bytes):
        fmt = fmt.decode()
    if fmt != FORMAT:
        raise ValueError(
            f"{path} is not a jisph run file: root attribute 'format' is {fmt!r}, "
            f"expected {FORMAT!r}"
        )
    out: dict = {"attrs": {k: f.attrs[k] for k in f.attrs}}
    for key in _GROUPS:
        if key not in f or not isinstance(f[key], h5py.Group):
            raise ValueError(f"{path} lacks the group /{key} of a jisph run file")
        out[key] = {k: f[key][k][()] for k in f[key]}
    for key, need in (("probes", ("time",)), ("snapshots", ("time", "step", *_SNAP_FIELDS)),
                      ("particles", ("kind", "m", "d0"))):
        missing = [k for k in need if k not in out[key]]
        if missing:
            raise ValueError(
                f"{path} lacks /{key}/{missing[0]} (expected {', '.join(need)} in /{key})"
            )
    return out


def load(path: PathLike) -> dict:
    """Read a run file into a dict of NumPy arrays and attributes.

    Returns ``{"attrs", "config", "probes", "diagnostics", "snapshots", "particles"}``
    (units as in the module docstring; /snapshots/surface comes back as bool). Only committed
    rows are returned, so a file from a killed or failed run reads back as far as it got
    (``attrs["status"]`` is then ``"running"`` or ``"error"``).

    Raises FileNotFoundError for a missing file and ValueError, naming the file and the key,
    for a file that is not HDF5, not a jisph run file, or lacks part of the layout.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such run file: {path}")
    if path.is_dir():
        raise ValueError(f"{path} is a directory, expected a jisph run file (.h5)")
    f = _open_read(path)
    with f:
        try:
            out = _read_run(f, path)
        except ValueError as exc:
            if str(path) in str(exc):
                raise
            raise ValueError(f"{path} is a damaged HDF5/jisph run file: {exc}") from exc
        except (OSError, KeyError, RuntimeError, TypeError) as exc:
            raise ValueError(f"{path} is a damaged HDF5/jisph run file: {exc}") from exc
    # keep only committed rows (the time datasets are extended last)
    n_t = len(out["probes"]["time"])
    for key in ("probes", "diagnostics"):
        out[key] = {k: v[:n_t] for k, v in out[key].items()}
    n_s = len(out["snapshots"]["time"])
    out["snapshots"] = {k: v[:n_s] for k, v in out["snapshots"].items()}
    out["snapshots"]["surface"] = out["snapshots"]["surface"].astype(bool)
    cfg = out["attrs"].get("config")
    if isinstance(cfg, str):
        try:
            out["config"] = json.loads(cfg)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: root attribute 'config' is not valid JSON: {exc}") from exc
    return out


# --------------------------------------------------------------------------- run configs
