"""Time-domain check of candidate cures for the still-water instability (docs/validation.md,
stability).

Hydrostatic tank 0.3 m × 0.1 m at dx = 1 cm (479 particles), float64, 0.6 s (about 15 s per
variant here). Prints the maximum fluid speed per 0.1 s window, the bottom-wall mean and RMSE, and
the surface-particle count range; writes still_water_variants.csv.
    python experiments/still_water_variants.py --out experiments/out/still_water
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import jisph  # noqa: E402
from jisph.scenes.builder import Scene, SceneBuilder, constant_gravity  # noqa: E402
from jisph.state import Kind  # noqa: E402

# label, model overrides, scene overrides (tank_extra: wall height above the water in dx;
# 0 builds no dry walls; nu: kinematic viscosity [m²/s])
VARIANTS = [
    ("MODEL1", {}, {}),
    ("no ECS", {"ecs": False}, {}),
    ("shao_lo", {"laplacian": "shao_lo"}, {}),
    ("plain wall rows", {"wall_rows": "plain"}, {}),
    ("surface ∇·r < 1.5", {"surface_divr": 1.5}, {}),
    ("beta 0.9", {"beta": 0.9}, {}),
    ("beta 0.85", {"beta": 0.85}, {}),
    ("no dry walls", {}, {"tank_extra": 0}),
    ("clamp p >= 0", {"clamp_negative": True}, {}),
    ("DS (MODEL3)", {"ds": True}, {}),
    ("shifting A = 2", {"shifting": 2.0}, {}),
    ("shifting A = 10", {"shifting": 10.0}, {}),
    ("nu = 1.5e-4", {}, {"nu": 1.5e-4}),
    ("nu = 5e-4", {}, {"nu": 5e-4}),
]


def tank(model, *, dx=0.01, width=0.3, depth=0.1, tank_extra=4, nu=1e-6, g=9.81) -> Scene:
    """hydrostatic.build's tank with the wall height above the water as a parameter."""
    b = SceneBuilder(dx=dx, h_over_dx=model.h_over_dx, name="hydrostatic")
    b.add_tank(width=width, height=depth + tank_extra * dx)
    b.add_fluid((dx, dx), (width - dx, depth + 1e-9 * dx))
    b.set_gravity(constant_gravity(g))
    b.set_viscosity(nu)
    b.set_time_step(dt_max=0.05 * dx / math.sqrt(g * depth))
    b.pad_domain(top=6 * dx)
    b.probe_particle("bottom", (width / 2, 0.0), kind=Kind.WALL)
    sc = b.build()
    return Scene(**{**sc.__dict__, "theory": {"bottom": lambda t: 1000 * g * depth + 0 * t}})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--t-end", type=float, default=0.6)
    ap.add_argument("--out", default="experiments/out/still_water")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    windows = np.arange(0.0, a.t_end - 1e-9, 0.1)
    rows = []
    for label, mkw, skw in VARIANTS:
        model = jisph.MODEL1.replace(**mkw)
        sc = tank(model, **skw)
        res = jisph.Simulation(sc, model).run(a.t_end, progress=False, chunk_steps=200)
        sp, t, ns = res.info["max_speed"], res.time, res.info["n_surface"]
        per = [float(sp[(t > s) & (t <= s + 0.1)].max()) for s in windows]
        row = {"variant": label, "bottom_mean_pa": float(res.probes["bottom"].mean()),
               "bottom_rmse_pa": res.rmse("bottom", sc.theory["bottom"]),
               "n_surface_min": int(ns.min()), "n_surface_max": int(ns.max()),
               **{f"max_speed_{s:.1f}_{s + 0.1:.1f}": v for s, v in zip(windows, per,
                                                                        strict=True)}}
        rows.append(row)
        print(f"{label:20s} max speed per 0.1 s: " + " ".join(f"{v:.4f}" for v in per)
              + f"  bottom {row['bottom_mean_pa']:.1f} Pa (RMSE {row['bottom_rmse_pa']:.1f}),"
              f" surface {row['n_surface_min']}–{row['n_surface_max']}", flush=True)
    with open(out / "still_water_variants.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()
