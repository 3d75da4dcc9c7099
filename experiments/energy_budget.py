"""The energy the scheme makes, per scene (docs/method.md §4.1).

Runs each case of the §4.1 table (coarse: 0.3 m tank at dx = 1 cm, dam break a/20, square
patch L/dx = 25, floating cylinder a/4) and prints, and writes as CSV, the largest rise of the
excess E_k − E_k⁰ − ΣW_b as a fraction of the run's energy scale (RunResult.extra
["energy_created"]), the final kinetic energy, the body force's total work [J/m] and the max
fluid speed. A few minutes per case on a 2-core CPU.

    python experiments/energy_budget.py --out experiments/out/energy_budget
    python experiments/energy_budget.py --cases m4still3 dam20
"""

from __future__ import annotations

import argparse
import csv
import time
import warnings
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jisph  # noqa: E402
from jisph.scenes import build_scene, hydrostatic  # noqa: E402
from jisph.scenes import dam_break as db  # noqa: E402

M1, M4 = jisph.MODEL1, jisph.MODEL4
QUIET = M1.replace(nu_num=5e-3, density_relaxation=0.01)


def _tank(model):
    return hydrostatic.build(h_over_dx=model.h_over_dx, dx=0.01, width=0.3)


CASES = {  # name: (scene factory, model, t_end [s])
    "quiet2": (lambda: _tank(QUIET), QUIET, 2.0),
    "paper05": (lambda: _tank(M1), M1, 0.5),
    "paper2": (lambda: _tank(M1), M1, 2.0),
    "m4still": (lambda: _tank(M4), M4, 1.0),
    "m4still3": (lambda: _tank(M4), M4, 3.0),
    "og4": (lambda: build_scene("oscillating-gravity", M4, case="CASE4", dx=0.01, width=0.3),
            M4, 0.5),
    "dam20": (lambda: db.build(h_over_dx=M1.h_over_dx, dx=0.146 / 20), M1,
              3.0 * db.time_scale(0.146)),
    "patch25": (lambda: build_scene("square-patch", M4, l_over_dx=25), M4, 2.0),
    "cyl4": (lambda: build_scene("floating-cylinder", M4, dx=0.0762 / 4, width=0.6, depth=0.25),
             M4, 0.4),
}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    p.add_argument("--out", default="experiments/out/energy_budget")
    a = p.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in a.cases:
        build, model, t_end = CASES[name]
        sim = jisph.Simulation(build(), model)
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = sim.run(t_end, progress=False, chunk_steps=200)
        info = res.info
        row = {"case": name, "model": model.name, "t_end_s": t_end,
               "n_particles": sim.scene.n, "created": res.extra["energy_created"],
               "kinetic_end": float(info["kinetic_energy"][-1]),
               "work_total": float(np.sum(info["body_force_work"])),
               "max_speed": float(info["max_speed"].max()),
               "wall_s": time.perf_counter() - t0}
        rows.append(row)
        print(", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                        for k, v in row.items()), flush=True)
    with open(out / "energy_budget.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {out / 'energy_budget.csv'}")


if __name__ == "__main__":
    main()
