"""Still water swells where ECS is silent: the held floating cylinder's force and the water
level over 1 s, and the surface row of a still tank without a body (docs/method.md §5.2, §9.3).

Held cylinder (no free dof) at its equilibrium, dx = a/4, the scene's 1.5 m × 0.4 m tank: the
mean vertical force per 0.1 s and the water level far from the body (mean of the 20 highest
fluid particles more than 0.3 m from the axis) at the end, for MODEL4 with the presets and with
``density_relaxation=0.01``. Still tank 0.6 m × 0.4 m at the same dx: the surface row (mean of
the 20 highest particles with 0.1 < x < 0.5 m) against its start at 0.25, 0.5, 0.75 and 1 s.
Writes <out>/held_force.csv and <out>/surface_row.csv; about 6 min on a 2-core CPU.

    python experiments/still_water_swelling.py --out docs/results/floating_cylinder/swelling_a4
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import jisph  # noqa: E402
from jisph.scenes import floating_cylinder as fc  # noqa: E402
from jisph.scenes import hydrostatic  # noqa: E402
from jisph.state import Kind  # noqa: E402

DX = fc.RADIUS / 4


def _top(r: np.ndarray, sel: np.ndarray) -> float:
    return float(np.sort(r[sel, 1])[-20:].mean())


def held(variant: str, **overrides) -> dict:
    model = jisph.get_model("MODEL4", **overrides)
    scene = fc.build(h_over_dx=model.h_over_dx, dx=DX, y0=0.0, dof=(False, False, False))
    res = jisph.Simulation(scene, model).run(1.0, progress=False, chunk_steps=100)
    t, f = res.time, res.probes["force_y"]
    fluid = scene.kind == Kind.FLUID
    c = np.asarray(scene.body.centre)
    far0 = np.abs(scene.r[fluid, 0] - c[0]) > 0.3
    r = np.asarray(res.state.particles.r)[fluid]
    row = {"variant": variant, "weight": scene.body.mass * 9.81,
           "level_rise_mm": 1e3 * (_top(r, np.abs(r[:, 0] - c[0]) > 0.3)
                                   - _top(scene.r[fluid], far0))}
    for a in np.arange(0.0, 1.0, 0.1):
        row[f"F_{a:.1f}"] = float(np.mean(f[(t >= a) & (t < a + 0.1)]))
    return row


def surface_row(name: str) -> dict:
    model = jisph.get_model(name)
    scene = hydrostatic.build(h_over_dx=model.h_over_dx, dx=DX, width=0.6, depth=0.4)
    sim = jisph.Simulation(scene, model)
    fluid = scene.kind == Kind.FLUID
    top0 = scene.r[fluid, 1].max()
    row, state = {"model": name, "outcome": "ok"}, None
    for t_end in (0.25, 0.5, 0.75, 1.0):
        try:
            state = sim.run(t_end, progress=False, chunk_steps=100, state=state).state
        except (jisph.SimulationError, RuntimeError) as exc:
            row["outcome"] = type(exc).__name__
            break
        r = np.asarray(state.particles.r)[fluid]
        row[f"dy_mm_{t_end}"] = 1e3 * (_top(r, (r[:, 0] > 0.1) & (r[:, 0] < 0.5)) - top0)
    return row


def _write(path: Path, rows: list[dict]) -> None:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="experiments/out/still_water_swelling")
    args = p.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = [held("presets"), held("density_relaxation=0.01", density_relaxation=0.01)]
    for r in rows:
        print(r, flush=True)
    _write(out / "held_force.csv", rows)
    rows = [surface_row(n) for n in ("MODEL4", "MODEL3", "MODEL1")]
    for r in rows:
        print(r, flush=True)
    _write(out / "surface_row.csv", rows)


if __name__ == "__main__":
    main()
