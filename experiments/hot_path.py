"""Measured gains of the hot-path choices (issue 6 item 4), each against its alternative.

Scene: hydrostatic tank 0.4 m × 0.1 m at dx = 5 mm (~1 700 particles), MODEL1, float32, 0.05 s
(200 steps) after a compile run. Variants:
- neighbour reuse with a skin (default 0.5h) against skin → 0 (the list is rebuilt every step);
- warm-started PCG (x0 = p^n) against a cold start (x0 = 0);
- Jacobi preconditioner against none;
- per-scene specialisation: the same tank without viscosity (ν = 0 builds no viscous term).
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
from jisph import ppe
from jisph.scenes import hydrostatic


def _timed(sim, t_end):
    sim.run(t_end, progress=False, chunk_steps=100)  # compile
    t0 = time.perf_counter()
    res = sim.run(t_end, progress=False, chunk_steps=100)
    wall = time.perf_counter() - t0
    return res.steps / wall, float(np.mean(res.info["cg_iters"]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="experiments/out/hot_path")
    ap.add_argument("--t-end", type=float, default=0.05)
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    m = jisph.MODEL1

    def scene(**kw):
        return hydrostatic.build(model=m, dx=0.005, width=0.4, **kw)

    rows = []

    def record(name, sim):
        sps, cg = _timed(sim, a.t_end)
        rows.append({"variant": name, "steps_per_s": sps, "cg_mean": cg})
        print(f"{name:34s} {sps:7.1f} steps/s  CG {cg:6.1f}/step", flush=True)

    record("default (skin 0.5h, warm, Jacobi)", jisph.Simulation(scene(), m, dtype="float32"))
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
