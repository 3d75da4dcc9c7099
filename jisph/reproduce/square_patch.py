"""Rotating square patch (docs/method.md §9.2, §11): all four models against the reference p_c(t).

For every model and resolution L/dx the patch runs to tω = 2 (accuracy window) and on to
tω = 4 (stability). Outputs in ``out`` (``--out``, default out/square_patch):

- ``square_patch.csv``: model, l_over_dx, max_abs_err_pa, rel_err (max |p_c − p_ref| over
  tω ≤ 2, and that over |p_c(0)| = 0.147343 ρω²L²; NaN where the run died before tω = 2);
- ``square_patch_details.csv``: particle count, steps, runtime, how far the run got, first-step
  p_c, RMSE, tip radius vs the reference, minimum pair distance, CG iterations, DS activity;
- ``square_patch_pc.png``: p_c(t) against the reference, one panel per resolution;
- ``square_patch_snapshots_L<n>.png``: particles coloured by pressure at tω = 0, 1, 2 and at
  the end of the run (tω = 4);
- ``runs/<model>_L<n>_seg<k>.h5``: the run files, one per time segment.

Usage::

    jisph reproduce square-patch --quick     # L/dx = 20, tω = 0.5, MODEL1 + MODEL4: ~30 s
    jisph reproduce square-patch             # L/dx = 50 and 100, tω = 4, all models

(``python experiments/square_patch.py`` takes the same options; in Python: :func:`reproduce`.)

Runtime on a 2-core CPU, float64: L/dx = 50 (2 601 particles) about 130 s for the four models
(MODEL4 about 2 000 steps to tω = 4 in about 60 s, the others stop at their blow-up within
20–30 s each); L/dx = 100 (10 201 particles) some 30–40 min. A blow-up shrinks
Δt = C_u dx/max|u| without bound, so a segment that needs more than COLLAPSE_FACTOR × its
nominal steps is stopped and reported as "time step collapsed" instead of grinding on.
"""

from __future__ import annotations

import csv
import math
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import jax
import numpy as np

from jisph.plotting.reproductions import patch_pressure_figure, patch_snapshots_figure

#: tω at which the runs are cut into segments (snapshots and tip-radius checks land there)
CHECKPOINTS = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.5, 3.0, 3.5, 4.0)
#: a segment that needs more than this many times its nominal step count (Δt = dt_max) is a
#: blow-up in progress (Δt = C_u dx/max|u| collapses as one particle runs away): stop there
COLLAPSE_FACTOR = 10.0
SNAPSHOT_T_OMEGA = (0.0, 1.0, 2.0)


def min_pair_distance(r: np.ndarray, chunk: int = 256) -> float:
    """Smallest distance [m] between two distinct particles (brute force in chunks)."""
    best = math.inf
    n = len(r)
    for s in range(0, n, chunk):
        d2 = np.sum((r[s : s + chunk, None, :] - r[None, :, :]) ** 2, axis=-1)
        rows = np.arange(s, min(s + chunk, n))
        d2[rows - s, rows] = np.inf
        best = min(best, float(np.sqrt(d2.min())))
    return best


class StepBudgetExceeded(RuntimeError):
    """A segment ran past its step budget: the time step collapsed (a blow-up in progress)."""


def run_one(model, l_over_dx: int, t_omega_end: float, t_omega_acc: float, out: Path, *,
            dtype: str, omega: float = 1.0, side: float = 1.0,
            collapse_factor: float = COLLAPSE_FACTOR) -> dict:
    """Run one model at one resolution in segments; returns histories, snapshots and metrics.

    A run stops at the first SimulationError (non-finite state), DomainError (a particle
    thrown out of the neighbour box) or time-step collapse (see COLLAPSE_FACTOR).
    """
    from jisph import Simulation, SimulationError
    from jisph.driver import CGWarning
    from jisph.io import load
    from jisph.neighbours import DomainError
    from jisph.observers import StepBudget
    from jisph.scenes import square_patch as sp

    scene = sp.build(h_over_dx=model.h_over_dx, courant=model.courant, l_over_dx=l_over_dx,
                     side=side, omega=omega, t_omega_max=max(t_omega_end, 2.0))
    sim = Simulation(scene, model, dtype=dtype)
    rho0 = scene.physics.rho0
    scale = rho0 * omega**2 * side**2
    stops = sorted({c for c in CHECKPOINTS if c < t_omega_end - 1e-12} | {t_omega_end})
    state = sim.initial_state()
    times = [np.zeros(1)]
    pcs = [np.asarray([sp.P_CENTER_0 * scale if scene.config["initial_pressure"] == "series"
                       else 0.0])]
    infos: dict[str, list[np.ndarray]] = {}
    snaps = {0.0: (np.asarray(scene.r), np.asarray(scene.p))}
    radius = {0.0: float(np.max(np.linalg.norm(scene.r, axis=1)))}
    failure = None
    last_clean = (0.0, np.asarray(scene.r), np.asarray(scene.p))
    reached = 0.0
    steps = 0
    cg_failures = 0
    t0 = time.perf_counter()
    dt_cap = scene.physics.dt if scene.physics.dt is not None else scene.physics.dt_max
    for k, tw in enumerate(stops):
        path = out / "runs" / f"{model.name}_L{l_over_dx}_seg{k}.h5"
        nominal = (tw - reached) / omega / dt_cap
        budget = int(collapse_factor * nominal + 50)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", CGWarning)  # counted in res.cg_failures
                res = sim.run(tw / omega, state=state, out=path, progress=False, chunk_steps=50,
                              observers=[StepBudget(budget, StepBudgetExceeded)])
        except (SimulationError, DomainError, StepBudgetExceeded) as exc:
            # the chunk that failed is not in the run file; what came before it is
            failure = f"{type(exc).__name__}: {exc}"
            run = load(path)
            if isinstance(exc, StepBudgetExceeded):
                vmax = float(np.max(run["diagnostics"]["max_speed"], initial=0.0))
                failure = (f"time step collapsed: more than {budget} steps for tω "
                           f"{reached:g}–{tw:g} (nominal {nominal:.0f}), max speed "
                           f"{vmax:.3g} m/s")
            times.append(run["probes"]["time"])
            pcs.append(run["probes"]["center"])
            for f_, v in run["diagnostics"].items():
                infos.setdefault(f_, []).append(v)
            if len(run["probes"]["time"]):
                reached = float(run["probes"]["time"][-1]) * omega
            steps += len(run["probes"]["time"])
            break
        times.append(res.time)
        pcs.append(res.probes["center"])
        for f_, v in res.info.items():
            infos.setdefault(f_, []).append(np.asarray(v, float))
        steps += res.steps
        cg_failures += res.cg_failures
        state = res.state
        reached = tw
        last_clean = (tw, np.asarray(state.particles.r), np.asarray(state.particles.p))
        r = np.asarray(state.particles.r)
        radius[tw] = float(np.max(np.linalg.norm(r, axis=1)))
        if any(abs(tw - s) < 1e-9 for s in SNAPSHOT_T_OMEGA) or k == len(stops) - 1:
            snaps[tw] = (r, np.asarray(state.particles.p))
    wall = time.perf_counter() - t0
    t = np.concatenate(times)
    pc = np.concatenate(pcs)
    info = {k: np.concatenate(v) for k, v in infos.items()}
    ref = scene.theory["center"](t)
    acc = (t * omega <= t_omega_acc + 1e-9) & (t > 0)
    err = np.abs(pc[acc] - ref[acc])
    err_upto = float(np.max(err)) if len(err) else math.nan
    if reached >= t_omega_acc - 1e-9 and np.all(np.isfinite(err)):
        max_err = err_upto
        rmse = float(np.sqrt(np.mean(err**2)))
    else:
        max_err = rmse = math.nan  # not measurable: the run died inside the window
    r_end = np.asarray(state.particles.r)
    tips = {tw: (radius[tw], float(sp.reference_tip_radius(tw / omega, side=side, omega=omega)))
            for tw in radius if 0 < tw <= 2.0 + 1e-9}
    return {
        "model": model.name, "l_over_dx": l_over_dx, "n": scene.n, "steps": steps,
        "wall_s": wall, "reached_t_omega": reached, "failure": failure,
        "t": t, "pc": pc, "ref": ref, "info": info, "snaps": snaps, "last_clean": last_clean,
        "radius": radius,
        "tips": tips, "max_abs_err_pa": max_err, "rel_err": max_err / abs(sp.P_CENTER_0 * scale),
        "rmse_pa": rmse, "max_err_until_failure_pa": err_upto, "cg_failures": cg_failures,
        "first_pc_pa": float(pc[1]) if len(pc) > 1 else math.nan,
        "min_pair_over_dx": min_pair_distance(r_end) / scene.physics.dx,
        "scale": scale, "side": side,
    }


def write_tables(results: list[dict], out: Path) -> None:
    with open(out / "square_patch.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["model", "l_over_dx", "max_abs_err_pa", "rel_err"])
        for r in results:
            w.writerow([r["model"], r["l_over_dx"], f"{r['max_abs_err_pa']:.4f}",
                        f"{r['rel_err']:.5f}"])
    tip_cols = sorted({tw for r in results for tw in r["tips"]})
    with open(out / "square_patch_details.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["model", "l_over_dx", "n_particles", "steps", "runtime_s", "reached_t_omega",
                    "first_step_pc_pa", "rmse_pa", "max_err_until_end_or_failure_pa",
                    "min_pair_over_dx_end", "mean_cg_iters", "cg_failures",
                    "max_ds_active_fraction"]
                   + [f"tip_over_ref_{tw:g}" for tw in tip_cols] + ["failure"])
        for r in results:
            info = r["info"]
            cg = float(np.mean(info["cg_iters"])) if len(info.get("cg_iters", [])) else math.nan
            ds = (float(np.max(info["ds_active_fraction"]))
                  if len(info.get("ds_active_fraction", [])) else math.nan)
            tips = [f"{r['tips'][tw][0] / r['tips'][tw][1]:.4f}" if tw in r["tips"] else ""
                    for tw in tip_cols]
            w.writerow([r["model"], r["l_over_dx"], r["n"], r["steps"], f"{r['wall_s']:.1f}",
                        f"{r['reached_t_omega']:.3f}", f"{r['first_pc_pa']:.3f}",
                        f"{r['rmse_pa']:.3f}", f"{r['max_err_until_failure_pa']:.3f}",
                        f"{r['min_pair_over_dx']:.3f}", f"{cg:.1f}", r["cg_failures"],
                        f"{ds:.4f}"] + tips + [r["failure"] or ""])


def reproduce(out: str | Path, *, models: Sequence[str] | None = None,
              resolutions: Sequence[int] | None = None, quick: bool = False,
              t_omega: float = 2.0, t_omega_end: float = 4.0, dtype: str = "float64",
              overrides: dict | None = None) -> list[dict]:
    """Run every model at every L/dx (default all four at 50 and 100; quick: MODEL1 and MODEL4
    at 20 to tω = 0.5) to t_omega_end, scored over tω ≤ t_omega; writes the tables and figures
    into ``out`` and returns the results."""
    if dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    from jisph.model import PRESETS, get_model

    if quick:
        models = list(models or ("MODEL1", "MODEL4"))
        lods = [int(v) for v in (resolutions or (20,))]
        t_acc = t_end = 0.5
    else:
        models = list(models or PRESETS)
        lods = [int(v) for v in (resolutions or (50, 100))]
        t_acc, t_end = t_omega, max(t_omega_end, t_omega)
    overrides = dict(overrides or {})
    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    results = []
    for lod in lods:
        for name in models:
            model = get_model(name.strip(), **overrides)
            r = run_one(model, lod, t_end, t_acc, out, dtype=dtype)
            results.append(r)
            tips = ", ".join(f"{tw:g}: {a:.3f}/{b:.3f}" for tw, (a, b) in r["tips"].items())
            status = "ok" if r["failure"] is None else f"FAILED: {r['failure']}"
            print(f"{r['model']} L/dx={lod} N={r['n']}: {r['steps']} steps in {r['wall_s']:.1f} s, "
                  f"reached tω={r['reached_t_omega']:.2f} ({status}); first-step p_c "
                  f"{r['first_pc_pa']:.2f} Pa; max|err| (tω≤{t_acc:g}) "
                  f"{r['max_abs_err_pa']:.2f} Pa = {100 * r['rel_err']:.2f} % of |p_c(0)|; "
                  f"tip radius/L sim/ref {{{tips}}}; min pair {r['min_pair_over_dx']:.2f} dx; "
                  f"{r['cg_failures']} PCG misses",
                  flush=True)
            write_tables(results, out)
    patch_pressure_figure(results, out / "square_patch_pc.png", t_acc)
    for lod in lods:
        patch_snapshots_figure(results, lod, out / f"square_patch_snapshots_L{lod}.png")
    total = time.perf_counter() - t_start
    print(f"wrote {out / 'square_patch.csv'}, {out / 'square_patch_details.csv'} and plots; "
          f"total runtime {total:.1f} s ({dtype}, {jax.devices()[0].platform})")
    return results

