"""The contact line beside the floating cylinder: the fastest fluid particle, step by step.

Releases the floating cylinder (docs/method.md §9.3, the 1.5 m × 0.4 m tank) and records, at
every step, the fastest fluid particle: its speed, where it sits relative to the body (distance
to the hull in dx, angle from the horizontal), its free-surface flag, pressure, summation
density and ∇·r (docs/method.md §6.1), with the body's heave and heave speed. One run per
``--variant`` (a label and FIELD=VALUE overrides of the model), to the same end time.

Writes <out>/contact_line.csv (variant, step, t, ...), <out>/contact_line.png (max fluid speed
against t per variant, and the pressure of the fastest particle) and prints a summary line per
variant (max speed up to t_split and overall, and the state of the fastest particle).
    python experiments/contact_line.py --model MODEL4 --t-end 0.125 --variant preset \
        --variant surface_divr=1.7:surface_divr=1.7 --variant density_only:surface_divr=None
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import jisph  # noqa: E402
from jisph import operators as ops  # noqa: E402
from jisph.model import parse_overrides  # noqa: E402
from jisph.scenes import floating_cylinder as fc  # noqa: E402
from jisph.state import Kind  # noqa: E402

COLUMNS = ("variant", "step", "t", "max_speed", "particle", "hull_gap_dx", "angle_deg",
           "surface", "p", "rho", "divr", "heave_mm", "heave_speed")


def _variant(text: str) -> tuple[str, dict]:
    label, _, rest = text.partition(":")
    return label, parse_overrides([s for s in rest.split(",") if s])


def trace(model: jisph.Model, *, dx: float, t_end: float, label: str) -> list[tuple]:
    scene = fc.build(h_over_dx=model.h_over_dx, dx=dx)
    sim = jisph.Simulation(scene, model)
    state, nbrs = sim.initial_state(), sim.nbrs
    step = jax.jit(sim.make_step(None))
    h = model.h_over_dx * dx
    fluid = np.asarray(state.particles.kind) == Kind.FLUID

    @jax.jit
    def divr_of(r, idx, m):
        pr = ops.make_pairs(r, idx, h)
        return ops.position_divergence(pr, m, scene.physics.rho0)

    rows, k = [], 0
    while float(state.t) < t_end - 1e-12:
        state, new_nbrs, info, _ = step(state, nbrs, model)
        if bool(new_nbrs.did_buffer_overflow):
            raise RuntimeError(f"{label}: neighbour list overflow at step {k}")
        nbrs = new_nbrs
        if not bool(info.finite):
            print(f"{label}: non-finite state at step {k}, t = {float(state.t):.4f} s")
            break
        p = state.particles
        u, r = np.asarray(p.u), np.asarray(p.r)
        speed = np.where(fluid, np.linalg.norm(u, axis=1), 0.0)
        i = int(np.argmax(speed))
        c = np.asarray(state.body.centre)
        gap = (np.linalg.norm(r[i] - c) - fc.RADIUS) / dx
        ang = np.degrees(np.arctan2(r[i, 1] - c[1], r[i, 0] - c[0]))
        divr = float(divr_of(p.r, nbrs.idx, p.m)[i])
        rows.append((label, k, float(state.t), speed[i], i, gap, ang, int(bool(p.surface[i])),
                     float(p.p[i]), float(p.rho[i]), divr, 1e3 * (c[1] - scene.body.centre[1]),
                     float(state.body.velocity[1])))
        k += 1
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default="MODEL4")
    p.add_argument("--dx", type=float, default=fc.RADIUS / 10, help="spacing [m] (default a/10)")
    p.add_argument("--t-end", type=float, default=0.125, help="end [s] (default 0.125)")
    p.add_argument("--t-split", type=float, default=0.1,
                   help="the summary also gives the max speed up to this time [s]")
    p.add_argument("--variant", action="append", default=[], metavar="LABEL[:F=V,...]",
                   help="a run: label and comma-separated model overrides (repeatable)")
    p.add_argument("--out", default="experiments/out/contact_line")
    a = p.parse_args()
    variants = [_variant(v) for v in (a.variant or ["preset"])]
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for label, overrides in variants:
        model = jisph.get_model(a.model, **overrides)
        t0 = time.perf_counter()
        got = trace(model, dx=a.dx, t_end=a.t_end, label=label)
        rows += got
        sp = np.array([g[3] for g in got])
        t = np.array([g[2] for g in got])
        fastest = got[int(np.argmax(sp))]
        print(f"{label} ({model.describe()}): {len(got)} steps to t = {t[-1]:.4f} s in "
              f"{time.perf_counter() - t0:.0f} s; max fluid speed {sp[t <= a.t_split].max():.3f} "
              f"m/s to t = {a.t_split} s, {sp.max():.3f} m/s overall (t = {fastest[2]:.4f} s, "
              f"{fastest[5]:.2f} dx off the hull at {fastest[6]:.0f}°, surface {fastest[7]}, "
              f"p = {fastest[8]:.0f} Pa, ρ = {fastest[9]:.1f}, ∇·r = {fastest[10]:.3f})")
    with open(out / "contact_line.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        w.writerows(rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for label, _ in variants:
        sel = [r for r in rows if r[0] == label]
        ax[0].plot([r[2] for r in sel], [r[3] for r in sel], label=label)
        ax[1].plot([r[2] for r in sel], [r[8] for r in sel], label=label)
    ax[0].set_ylabel("max fluid speed [m/s]")
    ax[1].set_ylabel("p of the fastest particle [Pa]")
    ax[1].set_xlabel("t [s]")
    ax[0].legend()
    ax[0].set_title(f"floating cylinder, {a.model}, dx = {a.dx * 1e3:.2f} mm")
    fig.tight_layout()
    fig.savefig(out / "contact_line.png", dpi=120)
    print(f"wrote {out / 'contact_line.csv'} and .png")


if __name__ == "__main__":
    main()
