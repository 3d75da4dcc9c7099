"""Dam break (docs/method.md §9.4): every model's surge front Z(T) against the experiments.

A column a × 2a (a = 0.146 m) against the left wall of a dry 4a × 3a tank, run to T = 3
(T = t sqrt(2g/a)). Writes into --out: dam_break.csv (per model: status, how far it got, the
front's error against Martin & Moyce 1952 and Koshizuka & Oka 1996 at their points T ≤ the
end, steps, runtime), front_<MODEL>.csv (T, Z), dam_break.png (Z(T) with the data), a
particle snapshot per model at the end, and a manifest.

    jisph reproduce dam-break --lod 40 --out docs/results/dam_break/a40   (~25 min)
    jisph reproduce dam-break --lod 20 --out out/dam_break                (~4 min)

(``python experiments/dam_break.py`` takes the same options; in Python: :func:`reproduce`.)
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from jisph.driver import Simulation, SimulationError
from jisph.manifest import write_manifest
from jisph.model import PRESETS, get_model
from jisph.neighbours import DomainError
from jisph.plotting.reproductions import dam_break_figure
from jisph.scenes import dam_break as db
from jisph.scenes.edit import with_preconditioner
from jisph.step import resolve_preconditioner

COLUMNS = ("model", "status", "reached_T", "front_err_martin_moyce", "front_err_koshizuka_oka",
           "Z_at_T2", "Z_at_T3", "steps", "wall_s", "n", "preconditioner", "error")


def front_error(t_dimless, z, source_t, source_z):
    """Mean |Z − Z_exp|/Z_exp over the experimental points inside the run (NaN if none)."""
    ok = (source_t <= t_dimless[-1]) & (source_t >= t_dimless[0])
    if not np.any(ok):
        return math.nan
    zi = np.interp(source_t[ok], t_dimless, z)
    return float(np.mean(np.abs(zi - source_z[ok]) / source_z[ok]))


def run_model(name: str, lod: float, t_end: float, a: float, overrides: dict, out: Path,
              preconditioner: str | None = None) -> dict:
    model = get_model(name, **overrides)
    scene = db.build(h_over_dx=model.h_over_dx, a=a, dx=a / lod)
    scene = with_preconditioner(scene, preconditioner)
    sim = Simulation(scene, model)
    ts = db.time_scale(a)
    row = {"model": name, "n": scene.n, "status": "ok", "error": "",
           "preconditioner": resolve_preconditioner(scene.physics.cg_preconditioner, scene.n)}
    t0 = time.perf_counter()
    path = out / f"run_{name}.h5"
    try:
        res = sim.run(t_end * ts, out=path, progress=False, chunk_steps=100,
                      snapshot_every=0.5 * ts)
        t, front, r_end = res.time, res.probes["front"], np.asarray(res.state.particles.r)
        row["steps"] = res.steps
    except (SimulationError, DomainError) as exc:
        from jisph.io import load

        run = load(path)
        t, front = run["probes"]["time"], run["probes"]["front"]
        r_end = None
        row.update(status="stopped", error=str(exc).splitlines()[0], steps=len(t))
    row["wall_s"] = time.perf_counter() - t0
    T = np.concatenate([[0.0], np.asarray(t) / ts])
    Z = np.concatenate([[1.0], np.asarray(front) / a])
    row["reached_T"] = float(T[-1])
    data = db.front_data()
    for src in ("martin_moyce", "koshizuka_oka"):
        row[f"front_err_{src}"] = front_error(T, Z, *data[src])
    for tt in (2.0, 3.0):
        row[f"Z_at_T{tt:g}"] = float(np.interp(tt, T, Z)) if T[-1] >= tt - 0.01 else math.nan
    with open(out / f"front_{name}.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["T", "Z"])
        w.writerows(zip(T[::5].round(5), Z[::5].round(5), strict=True))
    row["_series"] = (T, Z, r_end, scene.kind)
    return row


def reproduce(out: str | Path, *, models: Sequence[str] = tuple(PRESETS), lod: float = 40,
              T: float = 3.0, a: float = 0.146, overrides: dict | None = None,
              preconditioner: str | None = None) -> list[dict]:
    """Run ``models`` (float64) at dx = a/lod to T, write the CSVs, the figure and the manifest
    into ``out``; returns the rows of dam_break.csv. preconditioner: the PPE solve's
    (``Physics.cg_preconditioner``; None keeps the scene's ``"auto"``)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    if lod < 4:
        raise ValueError(f"lod = {lod} must be >= 4 (a/dx)")
    if not T > 0:
        raise ValueError(f"T = {T} must be > 0")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    overrides = dict(overrides or {})
    t0 = time.perf_counter()
    rows = []
    for name in models:
        r = run_model(name, lod, T, a, overrides, out, preconditioner)
        print(f"{name}: {r['status']} to T = {r['reached_T']:.2f}, front error "
              f"{100 * r['front_err_martin_moyce']:.1f} % (Martin & Moyce), "
              f"{100 * r['front_err_koshizuka_oka']:.1f} % (Koshizuka & Oka), "
              f"{r['wall_s']:.0f} s {r['error']}", flush=True)
        rows.append(r)
    with open(out / "dam_break.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in COLUMNS})
    dam_break_figure(rows, out / "dam_break.png")
    for r in rows:
        (out / f"run_{r['model']}.h5").unlink(missing_ok=True)
        (out / f"run_{r['model']}.xdmf").unlink(missing_ok=True)
    write_manifest(out, lod=lod, T_end=T, a=a, overrides=overrides,
                   preconditioner=sorted({r["preconditioner"] for r in rows}),
                   runtime_s=round(time.perf_counter() - t0, 1), dtype="float64")
    return [{k: r.get(k, "") for k in COLUMNS} for r in rows]

