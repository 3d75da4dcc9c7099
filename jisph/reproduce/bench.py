"""Speed against accuracy: every model × resolution × dtype on two scenes.

For each run: wall time per simulated second, steps/s and particle-steps/s (compile excluded:
each configuration is run twice and the second run is timed), mean CG iterations per step, and
the scene's error metric — oscillating-gravity CASE3: bottom-wall pressure RMSE [Pa] against
ρ0 g_d(t) H; square patch: max |p_c − reference| over the window, relative to |p_c(0)|.
Used by ``experiments/speed_accuracy.py`` and ``jisph reproduce bench``.
"""

from __future__ import annotations

import csv
import math
import platform
import time
from pathlib import Path

import numpy as np

from jisph.driver import Simulation, SimulationError
from jisph.model import PRESETS
from jisph.neighbours import DomainError
from jisph.plotting.reproductions import speed_accuracy_figure
from jisph.scenes import oscillating_gravity, square_patch

FIELDS = ["scene", "model", "resolution", "dx", "n", "dtype", "t_sim", "status", "wall_s",
          "wall_per_sim_s", "steps_per_s", "particle_steps_per_s", "cg_mean", "error",
          "error_name", "machine"]


def _scene(name: str, model, res: int, *, width: float):
    if name == "oscillating-gravity":
        dx = 0.1 / res  # H / res
        return oscillating_gravity.build(h_over_dx=model.h_over_dx, case="CASE3", dx=dx,
                                         width=width), dx
    if name == "square-patch":
        return square_patch.build(h_over_dx=model.h_over_dx, courant=model.courant, l_over_dx=res,
                                  t_omega_max=2.0), 1.0 / res
    raise ValueError(f"scene = {name!r} is not one of oscillating-gravity, square-patch")


def run_one(scene_name: str, model_name: str, res: int, dtype: str, *, t_sim: float,
            width: float = 1.0) -> dict:
    """One benchmark row (see the module docstring)."""
    model = PRESETS[model_name]
    sc, dx = _scene(scene_name, model, res, width=width)
    row = {"scene": scene_name, "model": model_name, "resolution": res, "dx": dx, "n": sc.n,
           "dtype": dtype, "t_sim": t_sim, "status": "ok",
           "machine": f"{platform.machine()} {platform.processor() or ''}".strip()}
    sim = Simulation(sc, model, dtype=dtype)
    try:
        sim.run(t_sim, progress=False, chunk_steps=100)  # compiles
        t0 = time.perf_counter()
        out = sim.run(t_sim, progress=False, chunk_steps=100)
        wall = time.perf_counter() - t0
    except (SimulationError, DomainError) as exc:
        row.update(status=f"unstable: {str(exc).splitlines()[0][:80]}", wall_s=math.nan,
                   wall_per_sim_s=math.nan, steps_per_s=math.nan,
                   particle_steps_per_s=math.nan, cg_mean=math.nan, error=math.nan,
                   error_name="")
        return row
    steps = out.steps
    row.update(wall_s=wall, wall_per_sim_s=wall / t_sim, steps_per_s=steps / wall,
               particle_steps_per_s=steps * sc.n / wall,
               cg_mean=float(np.mean(out.info["cg_iters"])))
    if scene_name == "oscillating-gravity":
        row.update(error=out.rmse("wall", sc.theory["wall"]), error_name="rmse_wall_pa")
    else:
        ref = sc.theory["center"](out.time)
        p0 = abs(float(sc.theory["center"](0.0)))
        row.update(error=float(np.max(np.abs(out.probes["center"] - ref)) / p0),
                   error_name="max_abs_err_rel")
    return row


def speed_accuracy(out: Path, *, models=tuple(PRESETS), resolutions=(10, 20, 40),
                   dtypes=("float32", "float64"), scenes=("oscillating-gravity", "square-patch"),
                   t_og: float = 0.2, t_omega: float = 1.0, width: float = 1.0) -> list[dict]:
    """Run the grid and write speed_accuracy.csv and speed_accuracy.png into ``out``.

    resolutions: H/dx for the tank (H = 0.1 m), L/dx for the patch (L = 1 m); t_og: simulated
    seconds of the tank; t_omega: tω of the patch (ω = 1 rad/s); width: tank width [m].
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for scene_name in scenes:
        t_sim = t_og if scene_name == "oscillating-gravity" else t_omega
        for res in resolutions:
            for dtype in dtypes:
                for m in models:
                    row = run_one(scene_name, m, res, dtype, t_sim=t_sim, width=width)
                    rows.append(row)
                    print(f"{scene_name} {m} res {res} {dtype} n={row['n']}: {row['status']}, "
                          f"{row['wall_per_sim_s']:.1f} s/sim-s, {row['steps_per_s']:.1f} "
                          f"steps/s, CG {row['cg_mean']:.0f}, {row['error_name']} "
                          f"{row['error']:.4g}", flush=True)
    with open(out / "speed_accuracy.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    speed_accuracy_figure(rows, out / "speed_accuracy.png")
    return rows
