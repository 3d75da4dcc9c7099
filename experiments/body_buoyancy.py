"""The floating cylinder's first 0.1 s per model: the fluid's vertical force on the body against
its buoyancy and weight, the body's fall and the fastest fluid particle (docs/method.md §9.3).

Writes ``<out>/body_buoyancy.csv`` (model, t [s], body_dy [mm], body_vy [m/s], force_y [N/m],
max fluid speed [m/s] and where) and prints it. Default: dx = a/4 in the scene's 1.5 m × 0.4 m
tank, MODEL1, MODEL3 and MODEL4, about 3 min on a 2-core CPU.

    python experiments/body_buoyancy.py --out docs/results/floating_cylinder/buoyancy_a4/symmetric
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
from jisph.scenes import floating_cylinder as fc  # noqa: E402
from jisph.state import Kind  # noqa: E402

TIMES = (0.01, 0.03, 0.06, 0.1)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--lod", type=float, default=4.0, help="a/dx (default 4)")
    p.add_argument("--models", default="MODEL1,MODEL3,MODEL4")
    p.add_argument("--body-reaction", default=None, choices=["symmetric", "pairs"],
                   help="Model.body_reaction for every model (default: the presets')")
    p.add_argument("--out", default="experiments/out/body_buoyancy")
    args = p.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    a, rho0, g = fc.RADIUS, 1000.0, 9.81
    rows = []
    for name in args.models.split(","):
        model = jisph.get_model(name)
        if args.body_reaction is not None:
            model = model.replace(body_reaction=args.body_reaction)
        scene = fc.build(h_over_dx=model.h_over_dx, dx=a / args.lod)
        sim = jisph.Simulation(scene, model)
        c0 = np.asarray(sim.initial_state().body.centre)
        fluid = scene.kind == Kind.FLUID
        state = None
        for t_end in TIMES:
            state = sim.run(t_end, progress=False, chunk_steps=20, state=state).state
            r, u = np.asarray(state.particles.r), np.asarray(state.particles.u)
            speed = np.where(fluid, np.linalg.norm(u, axis=1), -1.0)
            i = int(np.argmax(speed))
            b = state.body
            rows.append({"model": name, "t": t_end,
                         "body_dy_mm": 1e3 * float(b.centre[1] - c0[1]),
                         "body_vy": float(b.velocity[1]), "force_y": float(b.force[1]),
                         "max_speed": float(speed[i]), "fastest_x": float(r[i, 0]),
                         "fastest_y": float(r[i, 1]),
                         "fastest_to_axis": float(np.linalg.norm(r[i] - np.asarray(b.centre)))})
            print(rows[-1], flush=True)
    weight = scene.body.mass * g
    with open(out / "body_buoyancy.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {out / 'body_buoyancy.csv'}; half-disc buoyancy ρ0 g π a²/2 = "
          f"{rho0 * g * math.pi * a * a / 2:.1f} N/m, weight {weight:.1f} N/m")


if __name__ == "__main__":
    main()
