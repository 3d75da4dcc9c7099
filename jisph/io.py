"""HDF5 run files (h5py). Layout (format ``jisph-run/1``)::

    /                     attrs: format, jisph_version, created, status, config (JSON), scene, model
    /probes/time          (T,) simulated time after each step [s]
    /probes/<name>        (T,) probe pressure [Pa]
    /diagnostics/<field>  (T,) per-step StepInfo fields (dt, cg_iters, cg_residual, ...)
    /snapshots/time       (S,) [s];  /snapshots/step (S,)
    /snapshots/r          (S, N, 2) positions [m];  u (S, N, 2) [m/s];  p, rho (S, N)
    /snapshots/surface    (S, N) bool
    /particles/kind, /particles/m, /particles/d0   static per-particle data

Every dataset is resizable and the file is flushed after each chunk, so a run that stops
early (error, kill) leaves everything written before readable.
"""

from __future__ import annotations

import datetime as _dt
import json
from pathlib import Path

import h5py
import numpy as np

FORMAT = "jisph-run/1"
_SNAP_FIELDS = ("r", "u", "p", "rho", "surface")


def _json(obj) -> str:
    return json.dumps(obj, default=lambda o: o.tolist() if hasattr(o, "tolist") else repr(o))


class RunWriter:
    """Incremental writer of one run file."""

    def __init__(self, path, *, attrs: dict, probe_names, info_fields, particles):
        path = Path(path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self.f = h5py.File(path, "w")
        except OSError as exc:
            raise OSError(f"cannot write the run file {path}: {exc}") from exc
        self.path = path
        f = self.f
        f.attrs["format"] = FORMAT
        f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat()
        f.attrs["status"] = "running"
        for k, v in attrs.items():
            f.attrs[k] = v if isinstance(v, str | int | float) else _json(v)
        self.probe_names = list(probe_names)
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
        s.create_dataset("time", shape=(0,), maxshape=(None,), dtype="f8")
        s.create_dataset("step", shape=(0,), maxshape=(None,), dtype="i8")
        for k, shape, dt in (
            ("r", (n, 2), "f8"), ("u", (n, 2), "f8"), ("p", (n,), "f8"), ("rho", (n,), "f8"),
            ("surface", (n,), "bool"),
        ):
            s.create_dataset(k, shape=(0, *shape), maxshape=(None, *shape), dtype=dt,
                             chunks=(1, *shape))
        f.flush()

    @staticmethod
    def _extend(ds, values):
        values = np.asarray(values)
        k = ds.shape[0]
        ds.resize(k + values.shape[0], axis=0)
        ds[k:] = values

    def append_steps(self, time, probes: np.ndarray, info: dict) -> None:
        """Per-step records: time (T,), probes (T, P), info field → (T,)."""
        self._extend(self.f["probes/time"], time)
        for i, name in enumerate(self.probe_names):
            self._extend(self.f[f"probes/{name}"], probes[:, i])
        for k, v in info.items():
            self._extend(self.f[f"diagnostics/{k}"], np.asarray(v, dtype=np.float64))
        self.f.flush()

    def snapshot(self, t: float, step: int, particles) -> None:
        s = self.f["snapshots"]
        self._extend(s["time"], [t])
        self._extend(s["step"], [step])
        for k in _SNAP_FIELDS:
            self._extend(s[k], np.asarray(getattr(particles, k))[None])
        self.f.flush()

    def set_attr(self, key: str, value) -> None:
        self.f.attrs[key] = value if isinstance(value, str | int | float) else _json(value)
        self.f.flush()

    def close(self, status: str = "complete") -> None:
        if self.f.id.valid:
            self.f.attrs["status"] = status
            self.f.close()


def load(path) -> dict:
    """Read a run file into a dict of NumPy arrays and attributes.

    Raises ValueError for a file that is not a jisph run file (or is corrupt).
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such run file: {path}")
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise ValueError(f"{path} is not a readable HDF5 file: {exc}") from exc
    with f:
        if f.attrs.get("format") != FORMAT:
            raise ValueError(f"{path} is not a jisph run file (format {f.attrs.get('format')!r})")
        out: dict = {"attrs": {k: f.attrs[k] for k in f.attrs}}
        for key in ("probes", "diagnostics", "snapshots", "particles"):
            out[key] = {k: f[key][k][()] for k in f[key]}
        cfg = out["attrs"].get("config")
        if isinstance(cfg, str):
            out["config"] = json.loads(cfg)
    return out
