"""The PPE preconditioners side by side: Jacobi against the two-level cycle (docs/method.md
§5.5), on still water, by particle count.

Scenes: the 1.0 m × 0.1 m hydrostatic tank at dx = 5 mm (4 739 particles, the main job's and
Table 1's tank) and a fixed 0.4 m × 0.1 m tank refined from about 1.2k to 42k particles; MODEL1
(the paper's scheme: the PPE is the same in every preset). For each (size, preconditioner) the
step is compiled and run ``--steps`` steps, then timed over another ``--steps`` from there,
``--rounds`` times, the settings of one size interleaved (so that a slow spell of a shared machine
hits them alike). Reports the mean PCG iterations per step, the median and the least wall time
per step over the rounds, and the largest difference of
the pressure from the Jacobi run's after the timed steps over ρ0 g H (the solver tolerance is
the same for both). Writes ``<out>/preconditioner.csv`` and ``preconditioner.png``.

    python experiments/preconditioner.py                       # float64, 1.2k … 42k
    python experiments/preconditioner.py --sizes 1.2e3,1.1e4 --steps 10   # quick
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
from pathlib import Path

import jax

FIELDS = ["tank", "n", "dx", "dtype", "preconditioner", "coarse_cell", "steps", "cg_mean",
          "wall_per_step_s", "wall_min_per_step_s", "compile_s", "dp_max_of_rho_g_h", "capacity"]


def build_one(scene, model, dtype, steps, preconditioner, cell):
    """The compiled simulation and its state after ``steps`` steps from rest."""
    import jisph

    phys = dataclasses.replace(scene.physics, cg_preconditioner=preconditioner,
                               cg_coarse_cell=cell)
    sc = dataclasses.replace(scene, physics=phys)
    sim = jisph.Simulation(sc, model, dtype=dtype)
    first = sim.run(steps * sc.physics.dt_max, progress=False, chunk_steps=steps)
    return sim, first


def time_one(sim, first, steps):
    """Mean PCG iterations and wall time per step over the next ``steps`` steps, the
    pressure after them, and the steps run."""
    import numpy as np

    dt = sim.scene.physics.dt_max
    res = sim.run(2 * steps * dt, progress=False, chunk_steps=steps, state=first.state)
    return (float(np.mean(res.info["cg_iters"])), res.wall_seconds / res.steps,
            np.asarray(res.state.particles.p), res.steps)


def plot(rows: list[dict], out: Path, dtype: str) -> None:
    """preconditioner.png: iterations and wall time per step against N (the 0.4 m tank)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axs = plt.subplots(1, 2, figsize=(9, 3.5))
    for key in sorted({(r["preconditioner"], str(r["coarse_cell"])) for r in rows}):
        sel = [r for r in rows if r["tank"] == "0.4 m" and
               (r["preconditioner"], str(r["coarse_cell"])) == key]
        n = [int(r["n"]) for r in sel]
        name = key[0] + (f" {float(key[1]):g} dx" if key[1] != "" else "")
        label = name
        its = [float(r["cg_mean"]) for r in sel]
        if len(n) >= 2:
            label += f" (N^{np.polyfit(np.log(n), np.log(its), 1)[0]:.2f})"
        axs[0].loglog(n, its, "o-", label=label)
        axs[1].loglog(n, [1e3 * float(r["wall_per_step_s"]) for r in sel], "o-", label=name)
    for ax, ylabel in zip(axs, ("PCG iterations per step", "wall per step [ms]"), strict=True):
        ax.set_xlabel("particles")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7)
    fig.suptitle(f"still water 0.4 m × 0.1 m, MODEL1, {dtype}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "preconditioner.png", dpi=110)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1.2e3,4.7e3,1.1e4,4.2e4",
                    help="particle counts of the refined 0.4 m tank (comma-separated)")
    ap.add_argument("--cells", default="4", help="two-level cell sides in dx (comma-separated)")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=3,
                    help="timed runs per setting, interleaved across settings (median kept)")
    ap.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    ap.add_argument("--out", default="experiments/out/preconditioner")
    ap.add_argument("--replot", action="store_true",
                    help="only redraw preconditioner.png from <out>/preconditioner.csv")
    args = ap.parse_args(argv)
    if args.replot:
        with open(Path(args.out) / "preconditioner.csv") as f:
            rows = list(csv.DictReader(f))
        plot(rows, Path(args.out), rows[0]["dtype"] if rows else args.dtype)
        return
    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    import numpy as np

    import jisph
    from jisph.coarse import coarse_grid
    from jisph.scenes import hydrostatic
    from jisph.state import Kind

    model = jisph.MODEL1
    depth = 0.1
    tanks = [("1.0 m, dx = 5 mm", 1.0, 0.005)]
    for s in args.sizes.split(","):
        dx = 0.4 / round(0.4 / math.sqrt(0.4 * depth / float(s)))  # walls on the lattice
        tanks.append(("0.4 m", 0.4, dx))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    settings = [("jacobi", 4.0)] + [("two-level", float(c)) for c in args.cells.split(",")]
    for name, width, dx in tanks:
        sc = hydrostatic.build(h_over_dx=model.h_over_dx, dx=dx, width=width, depth=depth)
        built = [build_one(sc, model, args.dtype, args.steps, pc, cell) for pc, cell in settings]
        walls = [[] for _ in settings]
        timed = [None] * len(settings)
        for _ in range(args.rounds):  # interleaved, so a slow spell of the machine hits all
            for k, (sim, first) in enumerate(built):
                it, wall, p, n_steps = time_one(sim, first, args.steps)
                walls[k].append(wall)
                timed[k] = (it, p, n_steps)
        ref = timed[0][1]
        for k, (pc, cell) in enumerate(settings):
            sim, first = built[k]
            it, p, n_steps = timed[k]
            dp = float(np.max(np.abs(p - ref)) / (sc.physics.rho0 * 9.81 * depth))
            cap = ""
            if pc == "two-level":
                cap = coarse_grid(sim.search.origin, sim.search.box, cell=cell * dx,
                                  n_ppe=int(np.sum(sc.kind != Kind.DUMMY)), dx=dx).capacity
            wall = float(np.median(walls[k]))
            row = {"tank": name, "n": sc.n, "dx": dx, "dtype": args.dtype, "preconditioner": pc,
                   "coarse_cell": cell if pc == "two-level" else "", "steps": n_steps,
                   "cg_mean": it, "wall_per_step_s": wall,
                   "wall_min_per_step_s": float(np.min(walls[k])),
                   "compile_s": first.compile_seconds,
                   "dp_max_of_rho_g_h": dp, "capacity": cap}
            rows.append(row)
            print(f"{name:16s} N = {sc.n:6d} {pc:9s} {row['coarse_cell']!s:4s} "
                  f"{it:6.1f} it/step  {1e3 * wall:8.1f} ms/step (median of {args.rounds}, "
                  f"min {1e3 * row['wall_min_per_step_s']:.1f})  Δp {dp:.1e} ρgH  "
                  f"(compile {row['compile_s']:.0f} s)", flush=True)
    with open(out / "preconditioner.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    plot(rows, out, args.dtype)


if __name__ == "__main__":
    main()
