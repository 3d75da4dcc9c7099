"""Soak test: many steps of the still tank and the dam break with a preset, in float32 and
float64, checked for what must never go wrong (docs/validation.md, *Soak*).

For every (scene, dtype) the run goes on until it has taken ``--steps`` steps and reports:
the steps and simulated time reached; the fluid particle count and total mass at the end
against the start; non-finite values (the run would stop with SimulationError); a wall crossing
(WallCrossingError); PCG solves that missed their tolerance; and for the still tank the
pressure drift, the change of the bottom probe's mean from the first to the last tenth of the
run, over ρ0 g H. Writes ``<out>/soak.csv`` and ``<out>/soak.png`` (bottom pressure over the
steps) and prints one line per run.

    python experiments/soak.py                       # 1e5 steps still tank, 1e4 dam break
    python experiments/soak.py --hydro-steps 2000 --dam-steps 2000 --coarse   # CI-sized
"""

from __future__ import annotations

import argparse
import csv
import math
import time
import warnings
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import jisph  # noqa: E402
from jisph.model import parse_overrides  # noqa: E402
from jisph.neighbours import DomainError  # noqa: E402
from jisph.observers import Observer  # noqa: E402
from jisph.scenes import dam_break, hydrostatic  # noqa: E402
from jisph.state import Kind  # noqa: E402

COLUMNS = ("scene", "dtype", "model", "n_particles", "steps", "t_reached", "outcome",
           "fluid_start", "fluid_end", "mass_rel_change", "finite", "cg_failures",
           "pressure_drift_of_rho_g_h", "max_speed", "max_fluid_pieces", "max_isolated",
           "wall_s")


class _Enough(Exception):
    """The soak has taken its steps."""


def fluid_pieces(r: np.ndarray, reach: float) -> int:
    """How many separate pieces the fluid at r is in: connected sets of particles closer than
    ``reach`` [m] (the kernel support) to one another."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pairs = cKDTree(r).query_pairs(reach, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(r),) * 2)
    return int(connected_components(graph, directed=False)[0])


class SoakWatch(Observer):
    """Keeps the last state, the largest speed, the PCG misses, the most fluid volumes with no
    free surface (any step) and the most separate pieces of fluid (at chunk ends, particles
    within ``reach`` [m] joined); stops the run after ``steps`` steps (at the end of that
    chunk)."""

    def __init__(self, steps: int, fluid: np.ndarray | None = None, reach: float = 0.0) -> None:
        self.budget = int(steps)
        self.cg_failures = 0
        self.speed = 0.0
        self.state = None
        self.taken = 0
        self.fluid, self.reach = fluid, reach
        self.pieces = 0
        self.isolated = 0

    def chunk(self, state, nbrs, info, counters):
        self.state = state
        self.taken = counters.steps
        self.cg_failures = counters.cg_failures
        if len(info["max_speed"]):
            self.speed = max(self.speed, float(np.max(info["max_speed"])))
            self.isolated = max(self.isolated, int(np.max(info["n_isolated"])))
        if self.fluid is not None:
            r = np.asarray(state.particles.r)[self.fluid]
            self.pieces = max(self.pieces, fluid_pieces(r, self.reach))
        if counters.steps >= self.budget:
            raise _Enough


class _Series(Observer):
    """The probe ``index``'s values over the accepted steps."""

    def __init__(self, index: int | None) -> None:
        self.index = index
        self.values: list[np.ndarray] = []

    def steps(self, t, probes, info):
        if self.index is not None and len(t):
            self.values.append(np.asarray(probes)[:, self.index])


def soak(scene_name: str, *, steps: int, dtype: str, model_name: str, coarse: bool,
         chunk_steps: int = 200, hydro_width: float = 1.0, dam_lod: int = 40,
         overrides: dict | None = None) -> dict:
    """One soak run; returns its row of soak.csv (plus the probe series under "_series").
    coarse: the CI-sized scenes; otherwise the still tank is ``hydro_width`` [m] wide, 0.1 m
    deep at dx = 5 mm and the dam break's dx is a/``dam_lod``; overrides: model fields changed
    from the preset."""
    model = jisph.get_model(model_name, **(overrides or {}))
    if scene_name == "hydrostatic":
        kw = dict(dx=0.02, width=0.2, depth=0.1) if coarse else dict(dx=0.005, width=hydro_width,
                                                                    depth=0.1)
        scene = hydrostatic.build(h_over_dx=model.h_over_dx, **kw)
        depth, probe = kw["depth"], "bottom"
    else:
        # past T ≈ 7 the run-ups throw spray over the walls at up to 7 m/s (a/20): the long
        # soak closes the tank; the CI-sized one stops before and keeps it open
        scene = dam_break.build(h_over_dx=model.h_over_dx, dx=0.146 / (10 if coarse else dam_lod),
                                headroom=3 * 0.146, closed=not coarse)
        depth, probe = None, None
    sim = jisph.Simulation(scene, model, dtype=dtype)
    names = [p.name for p in scene.probes]
    fluid = scene.kind == Kind.FLUID
    watch = SoakWatch(steps, fluid, 2.0 * model.h_over_dx * scene.physics.dx)
    series = _Series(names.index(probe) if probe in names else None)
    m0 = float(np.sum(np.asarray(sim.particles.m)[fluid], dtype=np.float64))
    t0 = time.perf_counter()
    outcome = "ok"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            sim.run(1e6, progress=False, chunk_steps=chunk_steps, observers=[watch, series])
        except _Enough:
            pass
        except (jisph.SimulationError, jisph.WallCrossingError, DomainError) as exc:
            outcome = f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - t0
    st = watch.state
    r_end = np.asarray(st.particles.r) if st is not None else np.asarray(scene.r)
    finite = bool(np.all(np.isfinite(r_end))) and (
        st is None or bool(np.all(np.isfinite(np.asarray(st.particles.p)))))
    m_end = float(np.sum(np.asarray(st.particles.m)[fluid], dtype=np.float64)) if st else m0
    vals = np.concatenate(series.values) if series.values else np.zeros(0)
    drift = math.nan
    if depth is not None and len(vals) >= 20:
        k = len(vals) // 10
        drift = float((vals[-k:].mean() - vals[:k].mean()) / (scene.physics.rho0 * 9.81 * depth))
    return {
        "scene": scene_name, "dtype": dtype, "model": model_name, "n_particles": scene.n,
        "steps": watch.taken, "t_reached": float(st.t) if st is not None else 0.0,
        "outcome": outcome, "fluid_start": int(fluid.sum()),
        "fluid_end": int(np.sum(np.all(np.isfinite(r_end[fluid]), axis=1))),
        "mass_rel_change": (m_end - m0) / m0, "finite": finite,
        "cg_failures": watch.cg_failures, "pressure_drift_of_rho_g_h": drift,
        "max_speed": watch.speed, "max_fluid_pieces": watch.pieces,
        "max_isolated": watch.isolated, "wall_s": round(wall, 1), "_series": vals,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hydro-steps", type=int, default=100_000, help="still-tank steps (1e5)")
    p.add_argument("--dam-steps", type=int, default=10_000, help="dam-break steps (1e4)")
    p.add_argument("--dtypes", default="float32,float64")
    p.add_argument("--model", default="MODEL4", help="preset (default MODEL4)")
    p.add_argument("--coarse", action="store_true",
                   help="dx = 2 cm still tank 0.2 m wide, dam break at a/10 (CI-sized)")
    p.add_argument("--hydro-width", type=float, default=1.0,
                   help="still tank's width [m] at dx = 5 mm, 0.1 m deep (default 1.0)")
    p.add_argument("--dam-lod", type=int, default=40, help="dam break's a/dx (default 40)")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="override a model field (repeatable), as for jisph run")
    p.add_argument("--out", default="experiments/out/soak")
    args = p.parse_args()
    overrides = parse_overrides(args.set)
    for name, n in (("hydro-steps", args.hydro_steps), ("dam-steps", args.dam_steps)):
        if n < 0:
            raise SystemExit(f"--{name} = {n} must be >= 0")
    if not 0.05 <= args.hydro_width <= 10:
        raise SystemExit(f"--hydro-width = {args.hydro_width} must be in [0.05, 10] (metres)")
    if not 10 <= args.dam_lod <= 400:
        raise SystemExit(f"--dam-lod = {args.dam_lod} must be in [10, 400]")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for scene_name, steps in (("hydrostatic", args.hydro_steps), ("dam-break", args.dam_steps)):
        if steps == 0:
            continue
        for dtype in args.dtypes.split(","):
            row = soak(scene_name, steps=steps, dtype=dtype, model_name=args.model,
                       coarse=args.coarse, hydro_width=args.hydro_width, dam_lod=args.dam_lod,
                       overrides=overrides)
            rows.append(row)
            print(f"{scene_name} {dtype} ({row['n_particles']} particles): {row['steps']} steps "
                  f"to t = {row['t_reached']:.4g} s, {row['outcome']}; fluid "
                  f"{row['fluid_start']} -> {row['fluid_end']}, mass change "
                  f"{row['mass_rel_change']:.1e}, CG failures {row['cg_failures']}, pressure "
                  f"drift {row['pressure_drift_of_rho_g_h']:.2e} ρgH, max speed "
                  f"{row['max_speed']:.3g} m/s, up to {row['max_fluid_pieces']} fluid pieces and "
                  f"{row['max_isolated']} with no surface ({row['wall_s']:.0f} s)", flush=True)
            with open(out / "soak.csv", "w", newline="") as f:  # after every run: long soaks
                w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
                w.writeheader()
                w.writerows(rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    for row in rows:
        if len(row["_series"]):
            ax.plot(row["_series"], lw=0.7, label=f"{row['scene']} {row['dtype']}")
    ax.set_xlabel("step")
    ax.set_ylabel("bottom pressure [Pa]")
    if any(len(row["_series"]) for row in rows):
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "soak.png", dpi=110)
    print(f"wrote {out / 'soak.csv'} and {out / 'soak.png'}")


if __name__ == "__main__":
    main()
