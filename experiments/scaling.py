"""Scaling with particle count: particle-steps/s, CG iterations per step and
memory per particle against N, with fitted power-law exponents.

Scene: the hydrostatic tank, depth 0.1 m, dx = H/20 and the width chosen (≥ 0.1 m) so that the
particle count is about N (CG iterations then stay flat: they follow the depth in cells), or with
``--refine`` a fixed 0.4 m tank with dx set by N; MODEL1. Each N runs in its own subprocess
(clean peak-memory reading): the step is compiled and run once for ``--steps`` steps, then
timed over another ``--steps``.
Memory per particle: XLA's memory analysis of the compiled chunk (arguments + outputs +
temporaries), and the process's peak RSS above its baseline after import (which includes the
compiler's own memory and dominates at small N).

    python experiments/scaling.py --out experiments/out/scaling               # 1e3 … 1e5 (CPU)
    python experiments/scaling.py --sizes 1e3,3e3,1e4 --out ...               # quick
    python experiments/gpu_benchmark.py                                       # 1e5, 1e6, float32

Writes scaling.csv (n, dtype, device, particle_steps_per_s, steps_per_s, cg_mean,
bytes_per_particle) and scaling.png (log-log, with the fitted exponents in the legend).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import subprocess
import sys
import time
from pathlib import Path

FIELDS = ["n", "n_fluid", "dx", "width", "dtype", "device", "steps", "wall_s", "steps_per_s",
          "particle_steps_per_s", "cg_mean", "bytes_per_particle", "rss_bytes_per_particle"]


def measure(n_target: int, dtype: str, steps: int, refine: bool = False) -> dict:
    """One size, in this process (called in a subprocess by main)."""
    import resource

    import jax

    if dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    import numpy as np

    import jisph
    from jisph.scenes import hydrostatic

    base_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    depth = 0.1
    dx = depth / 20
    width = max(n_target * dx * dx / depth, 0.1)
    if refine or width > 50.0:  # fixed 0.4 m tank (or past 50 m): refine dx instead
        width = 0.4 if refine else 50.0
        dx = math.sqrt(width * depth / n_target)
    model = jisph.MODEL1
    sc = hydrostatic.build(h_over_dx=model.h_over_dx, dx=dx, width=width, depth=depth)
    sim = jisph.Simulation(sc, model, dtype=dtype)
    dt = sc.physics.dt_max
    sim.run(steps * dt, progress=False, chunk_steps=steps)  # compile + first steps
    t0 = time.perf_counter()
    res = sim.run(steps * dt, progress=False, chunk_steps=steps)
    wall = time.perf_counter() - t0
    dev = jax.devices()[0]
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 - base_rss
    # XLA's own account of the compiled chunk: arguments + outputs + temporaries
    st = sim.initial_state()
    t_end = jax.numpy.asarray(steps * dt, sim.dtype)
    ma = sim.chunk_fn(steps).lower(st, sim.nbrs, model, t_end).compile()
    ma = ma.memory_analysis()
    mem = math.nan
    if ma is not None:
        mem = ma.argument_size_in_bytes + ma.output_size_in_bytes + ma.temp_size_in_bytes
    return {"n": sc.n, "n_fluid": int((sc.kind == 0).sum()), "dx": dx, "width": width,
            "dtype": dtype, "device": f"{dev.platform}:{dev.device_kind}", "steps": res.steps,
            "wall_s": wall, "steps_per_s": res.steps / wall,
            "particle_steps_per_s": res.steps * sc.n / wall,
            "cg_mean": float(np.mean(res.info["cg_iters"])), "bytes_per_particle": mem / sc.n,
            "rss_bytes_per_particle": rss / sc.n}


def fit_exponent(x, y) -> float:
    import numpy as np

    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    return float(np.polyfit(lx, ly, 1)[0]) if len(lx) >= 2 else math.nan


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1e3,3e3,1e4,3e4,1e5")
    ap.add_argument("--dtype", default="float32", choices=["float32", "float64"])
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--out", default="experiments/out/scaling")
    ap.add_argument("--refine", action="store_true",
                    help="fixed 0.4 m × 0.1 m tank, N set by dx (CG grows with depth/dx)")
    ap.add_argument("--one", type=float, default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one is not None:
        print("RESULT " + json.dumps(measure(int(a.one), a.dtype, a.steps, a.refine)), flush=True)
        return
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for s in a.sizes.split(","):
        cmd = [sys.executable, __file__, "--one", s, "--dtype", a.dtype, "--steps", str(a.steps)]
        cmd += ["--refine"] if a.refine else []
        p = subprocess.run(cmd, capture_output=True, text=True)
        line = next((ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")), None)
        if line is None:
            print(f"N ≈ {s}: failed\n{p.stderr[-2000:]}", flush=True)
            continue
        row = json.loads(line[7:])
        rows.append(row)
        print(f"N = {row['n']:>8d} ({row['device']}, {row['dtype']}): "
              f"{row['particle_steps_per_s']:.3g} particle-steps/s, {row['steps_per_s']:.3g} "
              f"steps/s, CG {row['cg_mean']:.0f}/step, {row['bytes_per_particle']:.0f} B/particle",
              flush=True)
    if not rows:
        raise SystemExit("no size completed")
    with open(out / "scaling.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    n = [r["n"] for r in rows]
    fits = {k: fit_exponent(n, [r[k] for r in rows])
            for k in ("particle_steps_per_s", "cg_mean", "bytes_per_particle", "wall_s")}
    print("fitted exponents (quantity ∝ N^k): "
          + ", ".join(f"{k} {v:+.2f}" for k, v in fits.items()))
    (out / "scaling_fit.json").write_text(json.dumps(fits, indent=1))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for ax, k, lab in zip(axes, ("particle_steps_per_s", "cg_mean", "bytes_per_particle"),
                          ("particle-steps/s", "CG iterations / step", "bytes / particle"),
                          strict=True):
        ax.loglog(n, [r[k] for r in rows], "o-", label=f"∝ N^{fits[k]:.2f}")
        ax.set_xlabel("N (particles)")
        ax.set_ylabel(lab)
        ax.legend()
    fig.suptitle(f"hydrostatic tank, MODEL1, {rows[0]['dtype']}, {rows[0]['device']}")
    fig.tight_layout()
    fig.savefig(out / "scaling.png", dpi=120)


if __name__ == "__main__":
    main()
