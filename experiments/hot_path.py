"""Measured gains of the hot-path choices, each against its alternative.

Scene: hydrostatic tank 0.4 m × 0.1 m at dx = 5 mm (~1 700 particles), MODEL1, float32, 0.05 s
(200 steps), best of 3 timed runs after a compile run. Variants:
- neighbour reuse with a skin (default 0.5h) against skin → 0 (the list is rebuilt every step);
- warm-started PCG (x0 = p^n) against a cold start (x0 = 0, Physics.cg_warm_start=False);
- Jacobi preconditioner against none (Physics.cg_preconditioner="none");
- per-scene specialisation: the same tank without viscosity (ν = 0 builds no viscous term);
- the pairs inside the support packed into fewer slots each step (operators.compact_neighbours,
  on by default from step.PACK_MIN_PARTICLES particles) against every pair sum running over all
  of the skinned list's slots (the profile,
  experiments/profile_step.py, puts 69 % of a step in the PCG solve, whose matvec costs in
  proportion to the slots, and 2.5× more slots than pairs inside 2h).
--width widens the tank (4.0 m: 18 539 particles) to see what the choices give at larger N.
Writes hot_path.csv (variant, steps_per_s, cg_mean, speedup) and prints the table.
    python experiments/hot_path.py --out experiments/out/hot_path
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import time
from pathlib import Path

import jax
import numpy as np

import jisph
from jisph.scenes import hydrostatic


def _timed(sim, t_end, repeat: int = 3):
    """Best of ``repeat`` timed runs after a compile run: timings on this machine vary by
    ±20 % from run to run, and the best is the least disturbed."""
    sim.run(t_end, progress=False, chunk_steps=100)  # compile
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = sim.run(t_end, progress=False, chunk_steps=100)
        walls.append(time.perf_counter() - t0)
    return res.steps / min(walls), float(np.mean(res.info["cg_iters"]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="experiments/out/hot_path")
    ap.add_argument("--t-end", type=float, default=0.05)
    ap.add_argument("--width", type=float, default=0.4, help="tank width [m]")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    m = jisph.MODEL1

    def scene(**kw):
        return hydrostatic.build(h_over_dx=m.h_over_dx, dx=0.005, width=a.width, **kw)

    rows = []

    def record(name, sim):
        sps, cg = _timed(sim, a.t_end)
        rows.append({"variant": name, "steps_per_s": sps, "cg_mean": cg})
        print(f"{name:34s} {sps:7.1f} steps/s  CG {cg:6.1f}/step", flush=True)

    record("default (skin 0.5h, warm, Jacobi, packing by N)",
           jisph.Simulation(scene(), m, dtype="float32"))
    record("skin 1e-6 h (rebuild every step)",
           jisph.Simulation(scene(), m, dtype="float32", skin=1e-6 * 0.0065))

    def solver(**changes):
        sc = scene()
        return dataclasses.replace(sc, physics=dataclasses.replace(sc.physics, **changes))

    record("cold-started PCG (x0 = 0)",
           jisph.Simulation(solver(cg_warm_start=False), m, dtype="float32"))
    record("CG without preconditioner",
           jisph.Simulation(solver(cg_preconditioner="none"), m, dtype="float32"))
    from jisph.step import PACK_MIN_PARTICLES

    packs = scene().n >= PACK_MIN_PARTICLES  # what the default does at this N
    record("all slots (no support packing)" if packs else "pairs inside 2h packed (forced)",
           jisph.Simulation(scene(), m, dtype="float32", pack_pairs=not packs))
    record("no viscosity (nu = 0 specialised)",
           jisph.Simulation(scene(nu=0.0), m, dtype="float32"))
    base = rows[0]["steps_per_s"]
    for r in rows:
        r["speedup_of_default"] = base / r["steps_per_s"]
    with open(out / "hot_path.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"device {jax.devices()[0].platform}, float32, n = {scene().n}")


if __name__ == "__main__":
    main()
