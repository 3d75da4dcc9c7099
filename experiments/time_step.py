"""The largest time step each model takes without losing accuracy: the oscillating-gravity tank
over its fixed Δt and the dam break over its Courant number C_u and its cap Δt_max.

Tank: ``oscillating-gravity`` CASE1 and CASE4, 0.3 m × 0.1 m at dx = 1 cm, 0.5 s, float64,
fixed Δt = T/160 (the scene's default, 0.25 ms) up to T/40; the wall RMSE against theory.
Dam break: a = 0.146 m at dx = a/20 to T = 3, float64, C_u = 0.1 with the scene's cap
Δt_max = 0.05 dx/sqrt(2ga) (the reference), then the cap raised (×2, ×4, none) and, with no
cap, C_u raised (DS models only to 1 − α_ds); the front Z(T) against the reference run's (the
largest |ΔZ|/Z over T ≤ 3) and the mean front error against Koshizuka & Oka. The viscous
(0.125h²/ν) and body-force (0.25 sqrt(h/g)) limits are recorded as the share of steps they
set: at these scales they never bind.

A variant passes when it runs to the end and its error is within 2 % of the reference's
(tank: |RMSE/RMSE_ref − 1| ≤ 0.02; dam break: max |ΔZ|/Z ≤ 0.02). Writes
``<out>/time_step.csv`` and ``<out>/time_step.png`` (error against wall time per simulated
second).

    python experiments/time_step.py --out docs/results/time_step/cpu_float64   # ~40 min
    python experiments/time_step.py --quick                                    # ~3 min
"""

from __future__ import annotations

import argparse
import csv
import math
import time
import warnings
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import jisph  # noqa: E402
from jisph.neighbours import DomainError  # noqa: E402
from jisph.reproduce.dam_break import front_error  # noqa: E402
from jisph.scenes import dam_break as db  # noqa: E402
from jisph.scenes import oscillating_gravity as og  # noqa: E402
from jisph.scenes.builder import DT_MAX_FACTOR  # noqa: E402
from jisph.timecontrol import LIMITS  # noqa: E402

COLUMNS = ("scene", "model", "case", "variant", "courant", "cap_factor", "dt_fixed_ms",
           "status", "t_reached", "steps", "dt_mean_ms", "wall_s", "wall_per_sim_s", "error",
           "error_name", "error_ratio", "front_dev_max", "front_err_ko", "share_velocity",
           "share_viscosity", "share_body_force", "share_dt_max", "max_speed", "passes",
           "message")
PERIOD = 0.04  # the oscillating gravity's period [s] (the scene's default step is T/160)
A = 0.146


def _shares(info) -> dict:
    lim = np.asarray(info["dt_limit"])
    return {f"share_{name.replace(' ', '_')}": float(np.mean(lim == k)) if len(lim) else math.nan
            for k, name in enumerate(LIMITS)}


def tank(model_name: str, case: str, n_per_period: int, t_end: float) -> dict:
    model = jisph.get_model(model_name)
    dt = PERIOD / n_per_period
    scene = og.build(h_over_dx=model.h_over_dx, case=case, dx=0.01, width=0.3, dt=dt)
    row = {"scene": "oscillating-gravity", "model": model_name, "case": case,
           "variant": f"T/{n_per_period}", "courant": model.courant, "dt_fixed_ms": dt * 1e3,
           "error_name": "rmse_wall_pa"}
    t0 = time.perf_counter()
    try:
        res = jisph.Simulation(scene, model).run(t_end, progress=False, chunk_steps=200)
        row.update(status="ok", t_reached=float(res.time[-1]), steps=res.steps,
                   error=res.rmse("wall", scene.theory["wall"]),
                   max_speed=float(np.max(res.info["max_speed"])),
                   dt_mean_ms=1e3 * float(res.time[-1]) / res.steps, **_shares(res.info))
    except (jisph.SimulationError, jisph.WallCrossingError, DomainError) as exc:
        row.update(status="stopped", error=math.nan, message=str(exc).splitlines()[0])
    row["wall_s"] = time.perf_counter() - t0
    return row


def dam(model_name: str, courant: float, cap_factor: float | None, t_dimless: float) -> dict:
    model = jisph.get_model(model_name, courant=courant)
    dx = A / 20
    dt_max = 1.0 if cap_factor is None else cap_factor * dx / math.sqrt(2 * 9.81 * A)
    scene = db.build(h_over_dx=model.h_over_dx, dx=dx, dt_max=dt_max)
    ts = db.time_scale(A)
    cap = "none" if cap_factor is None else f"{cap_factor:g}"
    row = {"scene": "dam-break", "model": model_name, "case": "a/20",
           "variant": f"C_u {courant:g}, cap {cap}", "courant": courant,
           "cap_factor": math.inf if cap_factor is None else cap_factor,
           "error_name": "front_err_koshizuka_oka"}
    t0 = time.perf_counter()
    try:
        res = jisph.Simulation(scene, model).run(t_dimless * ts, progress=False,
                                                 chunk_steps=100)
        T = np.concatenate([[0.0], np.asarray(res.time) / ts])
        Z = np.concatenate([[1.0], np.asarray(res.probes["front"]) / A])
        ko = front_error(T, Z, *db.front_data()["koshizuka_oka"])
        row.update(status="ok", t_reached=float(res.time[-1]), steps=res.steps,
                   error=ko, front_err_ko=ko,
                   max_speed=float(np.max(res.info["max_speed"])),
                   dt_mean_ms=1e3 * float(res.time[-1]) / res.steps, **_shares(res.info))
        row["_front"] = (T, Z)
    except (jisph.SimulationError, jisph.WallCrossingError, DomainError) as exc:
        row.update(status="stopped", error=math.nan, message=str(exc).splitlines()[0])
    row["wall_s"] = time.perf_counter() - t0
    return row


def judge(rows: list[dict]) -> None:
    """Fill error_ratio / front_dev_max / passes against each group's reference (first row)."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["scene"], r["model"], r["case"]), []).append(r)
    for rr in groups.values():
        ref = rr[0]
        for r in rr:
            if r["status"] != "ok" or ref["status"] != "ok":
                r["passes"] = False
                continue
            r["error_ratio"] = r["error"] / ref["error"]
            if r["scene"] == "dam-break":
                (T0, Z0), (T1, Z1) = ref["_front"], r["_front"]
                grid = np.linspace(0.5, min(T0[-1], T1[-1]), 200)
                dev = np.abs(np.interp(grid, T1, Z1) / np.interp(grid, T0, Z0) - 1.0)
                r["front_dev_max"] = float(np.max(dev))
                r["passes"] = r["front_dev_max"] <= 0.02
            else:
                r["passes"] = abs(r["error_ratio"] - 1.0) <= 0.02
        for r in rr:
            if r["status"] == "ok" and r.get("t_reached"):
                r["wall_per_sim_s"] = r["wall_s"] / r["t_reached"]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--models", default="MODEL1,MODEL3,MODEL4")
    p.add_argument("--quick", action="store_true", help="MODEL1 only, short windows")
    p.add_argument("--out", default="experiments/out/time_step")
    args = p.parse_args()
    models = ["MODEL1"] if args.quick else args.models.split(",")
    t_tank, t_dam = (0.1, 1.0) if args.quick else (0.5, 3.0)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []

    def record(row):
        rows.append(row)
        print(f"{row['scene']:19s} {row['model']} {row['case']:5s} {row['variant']:18s} "
              f"{row['status']:7s} err {row.get('error', math.nan):.4g} steps "
              f"{row.get('steps', 0)} dt {row.get('dt_mean_ms', math.nan):.3g} ms "
              f"({row['wall_s']:.0f} s) {row.get('message', '')}", flush=True)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for m in models:
            ds = jisph.get_model(m).ds
            for case in ("CASE1", "CASE4"):
                for n in (160, 120, 80, 60, 40):
                    record(tank(m, case, n, t_tank))
            grid = [(0.1, DT_MAX_FACTOR), (0.1, 2 * DT_MAX_FACTOR), (0.1, 4 * DT_MAX_FACTOR),
                    (0.1, None)]
            alpha = jisph.get_model(m).alpha_ds
            for c in (0.125, 0.15, 0.2, 0.3):
                if not ds or c <= 1 - alpha + 1e-12:
                    grid.append((c, None))
            for c, cap in grid:
                record(dam(m, c, cap, t_dam))
    judge(rows)
    with open(out / "time_step.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    for r in rows:
        if r.get("passes") is not None:
            print(f"{r['scene']:19s} {r['model']} {r['case']:5s} {r['variant']:18s} "
                  f"ratio {r.get('error_ratio', math.nan):.4f} front dev "
                  f"{r.get('front_dev_max', math.nan):.4f} passes {r['passes']}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for k, scene in enumerate(("oscillating-gravity", "dam-break")):
        for m in models:
            for case in sorted({r["case"] for r in rows if r["scene"] == scene}):
                rr = [r for r in rows if r["scene"] == scene and r["model"] == m
                      and r["case"] == case and r["status"] == "ok"]
                if rr:
                    ax[k].plot([r["wall_per_sim_s"] for r in rr], [r["error"] for r in rr],
                               "o-", label=f"{m} {case}")
        ax[k].set(xlabel="wall time per simulated second [s]", title=scene,
                  ylabel="wall RMSE [Pa]" if k == 0 else "mean front error vs K&O")
        ax[k].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "time_step.png", dpi=110)
    print(f"wrote {out / 'time_step.csv'} and {out / 'time_step.png'}")


if __name__ == "__main__":
    main()
