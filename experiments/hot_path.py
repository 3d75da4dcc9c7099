"""Measured gains of the hot-path choices, each against its alternative.

Scene: hydrostatic tank 0.4 m × 0.1 m at dx = 5 mm (~1 700 particles), MODEL1, float32, 0.05 s
(200 steps), best of 3 timed runs after a compile run. Variants:
- neighbour reuse with a skin (default 0.5h) against skin → 0 (the list is rebuilt every step);
- warm-started PCG (x0 = p^n) against a cold start (x0 = 0);
- Jacobi preconditioner against none;
- per-scene specialisation: the same tank without viscosity (ν = 0 builds no viscous term);
- per-step precomputed pair coefficients: the PPE's Laplacian weights a_ij are built once per
  step, against a matrix-free operator that rebuilds them from the pair distances inside every
  CG iteration (what a naive matrix-free matvec does);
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
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jisph
from jisph import kernel, ppe
from jisph import operators as ops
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
        return hydrostatic.build(model=m, dx=0.005, width=a.width, **kw)

    rows = []

    def record(name, sim):
        sps, cg = _timed(sim, a.t_end)
        rows.append({"variant": name, "steps_per_s": sps, "cg_mean": cg})
        print(f"{name:34s} {sps:7.1f} steps/s  CG {cg:6.1f}/step", flush=True)

    record("default (skin 0.5h, warm, Jacobi, packing by N)",
           jisph.Simulation(scene(), m, dtype="float32"))
    record("skin 1e-6 h (rebuild every step)",
           jisph.Simulation(scene(), m, dtype="float32", skin=1e-6 * 0.0065))
    solve, pcg = ppe.solve, ppe.pcg
    try:
        def cold_solve(sys_, source, offset, x0, **kw):
            return solve(sys_, source, offset, jnp.zeros_like(x0), **kw)

        ppe.solve = cold_solve
        record("cold-started PCG (x0 = 0)", jisph.Simulation(scene(), m, dtype="float32"))
    finally:
        ppe.solve = solve
    try:
        def plain_cg(matvec, b, x0, diag, **kw):
            return pcg(matvec, b, x0, jnp.ones_like(diag), **kw)

        ppe.pcg = plain_cg
        record("CG without preconditioner", jisph.Simulation(scene(), m, dtype="float32"))
    finally:
        ppe.pcg = pcg
    lap_w, make_op = ops.laplacian_weights, ppe.make_operator
    try:
        held = {}

        def keep_inputs(pr, variant, **kw):
            held["args"] = (pr, variant, kw)  # trace-time: the pairs of this step
            return lap_w(pr, variant, **kw)

        def recomputing_operator(sys_):
            _, diag = make_op(sys_)
            pr, variant, kw = held["args"]

            def matvec(x):
                # the weights from the distances again, as a matrix-free matvec without a cache
                r = pr.r + 0.0 * x[0]  # depend on the iterate so XLA cannot hoist the rebuild
                pr_x = pr._replace(r=r, f=kernel.f(r, kw["h"]) * pr.valid,
                                   d2w=kernel.d2w(r, kw["h"]) * pr.valid)
                a_x = lap_w(pr_x, variant, **kw)
                a_x = jnp.where(sys_.a == 0, 0.0, a_x)  # the same masks as the cached weights
                return make_op(sys_._replace(a=a_x))[0](x)

            return matvec, diag

        ops.laplacian_weights = keep_inputs
        ppe.make_operator = recomputing_operator
        record("pair weights rebuilt every CG iteration",
               jisph.Simulation(scene(), m, dtype="float32"))
    finally:
        ops.laplacian_weights, ppe.make_operator = lap_w, make_op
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
