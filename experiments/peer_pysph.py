"""A peer side by side: PySPH's SISPH and jisph on one hydrostatic tank.

Both codes get the same particles: jisph's hydrostatic scene (0.4 m × 0.1 m water, dx = 5 mm,
walls on three sides: the wall line plus 2 dummy layers) is built once and its fluid and wall
+ dummy positions are handed to PySPH as its 'fluid' and 'boundary' arrays, so n is equal by
construction. PySPH uses SISPHScheme with the settings of its own 2-D dam-break example
(alpha = 0.05, gtvf, symmetric, hg_correction, dt = 0.125 h / sqrt(2 g H)), but with the
WendlandQuintic kernel (support 2h = 2.6 dx, covered by the 3 wall rows) instead of the
QuinticSpline (3h, which would need a 4th row). jisph runs MODEL1 at its own dt_max.

The bottom-centre pressure is read, for both codes, at the wall particle at (W/2, 0): jisph's
``bottom`` probe, and PySPH's boundary-particle ``p`` (set by SISPH's wall-pressure BC) at the
same position. Error is against ρ0 g H. A second reading (columns bottom_alt_*) comes from the
fluid: jisph's ``bottom_interp`` probe (kernel-interpolated at (W/2, 0)); for PySPH the mean of
p + ρ0 g y over the fluid particles with |x − W/2| < 1.5 dx and y < 1.5 dx (the bottom row
near the centre, extrapolated hydrostatically to y = 0). Wall time per simulated second
excludes compile time: jisph runs the same window twice on one Simulation and times the
second run (the warm-up compiles the chunk, which any end time then shares); PySPH's time
is counted over solve() only (setup(), where its Cython is generated and compiled, is
reported apart).

``--case dam-break`` runs PySPH's own ``dam_break_2d`` example (``--scheme sisph``, its
settings: QuinticSpline, 4 wall layers, ν = 0, a column 1 m × 2 m in a 4 m tank; the example
prints dt = 0.125 h / sqrt(2 g 2a) = 0.78 ms, but its last ``configure_solver`` call leaves the
solver's default 1 ms, which is the step that runs) beside jisph's ``dam-break`` scene at
a = 1 m and the same dx. Both put the wall line at x = 0 and y = 0 and the first fluid row one dx
in; PySPH's block holds one more column and row of particles in the same nominal column (2 278
fluid particles against jisph's 2 178 at dx = 0.03 m). Both record the front the same way, the
largest x of the fluid within 2 dx of the floor, after every step, and both are scored against
the same experiments (Martin & Moyce 1952, Koshizuka & Oka 1996) with the same function.
``--cores 1`` pins the whole process to one core, with XLA
single-threaded and PySPH serial; ``--cores 2`` gives both codes both cores (PySPH with
``--openmp``, XLA's default threads).

PySPH is an optional extra (``pip install -e .[peer]``; it builds from the sdist with Cython, a
C compiler and cyarray/compyle; see the report). Run, e.g.:
    python experiments/peer_pysph.py --t-end 0.5 --t-min 0.25 --out experiments/out/peer
    python experiments/peer_pysph.py --case dam-break --cores 1 --out experiments/out/peer_db
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import tempfile
import time
from pathlib import Path


def _cores_from_argv(argv: list[str]) -> int:
    """--cores, read before jax is imported (XLA takes its thread count at import)."""
    for i, arg in enumerate(argv):
        if arg == "--cores" and i + 1 < len(argv):
            return int(argv[i + 1])
        if arg.startswith("--cores="):
            return int(arg.split("=", 1)[1])
    return 2


if _cores_from_argv(sys.argv) == 1:
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen"
                               "=false intra_op_parallelism_threads=1").strip()
    os.environ["OMP_NUM_THREADS"] = "1"

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import jisph  # noqa: E402
from jisph.driver import SimulationError  # noqa: E402
from jisph.neighbours import DomainError  # noqa: E402
from jisph.scenes import hydrostatic  # noqa: E402

G = 9.81
COLUMNS = ["code", "n", "dt_mean", "steps", "wall_s", "wall_per_sim_s", "bottom_mean_pa",
           "bottom_rmse_pa", "max_speed", "bottom_alt_mean_pa", "bottom_alt_rmse_pa"]


def build_scene(dx: float, width: float, depth: float):
    return hydrostatic.build(h_over_dx=jisph.MODEL1.h_over_dx, dx=dx, width=width, depth=depth)


def run_jisph(sc, t_end: float, dtype: str) -> dict:
    sim = jisph.Simulation(sc, jisph.MODEL1, dtype=dtype)
    cold = sim.run(t_end, progress=False, chunk_steps=200)
    res = sim.run(t_end, progress=False, chunk_steps=200)
    p_th = sc.theory["bottom"](0.0)
    pb = np.asarray(res.probes["bottom"])
    pi = np.asarray(res.probes["bottom_interp"])
    t = np.asarray(res.time)
    return {"code": "jisph", "n": int(sc.n), "dt_mean": float(t[-1] / res.steps),
            "steps": int(res.steps), "wall_s": float(res.wall_seconds),
            "wall_per_sim_s": float(res.wall_seconds / t[-1]),
            "bottom_mean_pa": float(pb.mean()),
            "bottom_rmse_pa": float(np.sqrt(np.mean((pb - p_th) ** 2))),
            "max_speed": float(np.max(res.info["max_speed"])),
            "bottom_alt_mean_pa": float(pi.mean()),
            "bottom_alt_rmse_pa": float(np.sqrt(np.mean((pi - p_th) ** 2))),
            "_t": t, "_p": pb, "_palt": pi, "_cold_wall_s": float(cold.wall_seconds),
            "_cold_sim_s": float(np.asarray(cold.time)[-1]),
            "_mid_mean_pa": float(np.mean(res.probes["mid"]))}


def run_pysph(sc, t_end: float, dx: float, width: float, depth: float, openmp: bool,
              tol: float = 0.05, dt: float | None = None) -> dict:
    try:
        from pysph.base.kernels import WendlandQuintic
        from pysph.base.utils import get_particle_array
        from pysph.solver.application import Application
        from pysph.sph.isph.sisph import SISPHScheme
    except ImportError as e:
        raise SystemExit(
            f"PySPH is not importable ({e}). It is an optional extra: pip install cython numpy "
            "mako cyarray compyle && pip install --no-build-isolation pysph (or .[peer])"
        ) from e

    rho0 = float(sc.physics.rho0)
    nu = float(sc.physics.nu)
    hdx = float(sc.h_over_dx)
    h = hdx * dx
    vref = math.sqrt(2 * G * depth)
    c0 = 10 * vref
    dt = 0.125 * h / vref if dt is None else dt
    r = np.asarray(sc.r)
    fl = np.asarray(sc.kind) == 0
    xc = 0.5 * width
    ib = int(np.argmin(np.where(fl, np.inf, (r[:, 0] - xc) ** 2 + r[:, 1] ** 2)))
    probe_xy = r[ib]
    rec = {"t": [], "p": [], "pf": [], "vmax": []}

    class Tank(Application):
        def create_scheme(self):
            return SISPHScheme(
                fluids=["fluid"], solids=["boundary"], dim=2, nu=nu, c0=c0, rho0=rho0,
                alpha=0.05, gy=-G, pref=rho0 * c0**2, internal_flow=False, tolerance=tol,
                hg_correction=True, gtvf=True, symmetric=True)

        def configure_scheme(self):
            self.scheme.configure_solver(kernel=WendlandQuintic(dim=2), dt=dt, tf=t_end,
                                         adaptive_timestep=False, pfreq=10**9)

        def create_particles(self):
            m = rho0 * dx * dx
            fluid = get_particle_array(name="fluid", x=r[fl, 0], y=r[fl, 1], h=h, m=m, rho=rho0)
            bnd = get_particle_array(name="boundary", x=r[~fl, 0], y=r[~fl, 1], h=h, m=m,
                                     rho=rho0)
            self.scheme.setup_properties([fluid, bnd])
            return [fluid, bnd]

        def post_step(self, solver):
            b = self.particles[1]
            f = self.particles[0]
            k = int(np.argmin((b.x - probe_xy[0]) ** 2 + (b.y - probe_xy[1]) ** 2))
            rec["t"].append(solver.t)
            rec["p"].append(float(b.p[k]))
            near = (np.abs(f.x - xc) < 1.5 * dx) & (f.y < 1.5 * dx)
            pf = f.p[near] + rho0 * G * f.y[near] if near.any() else np.array([np.nan])
            rec["pf"].append(float(np.mean(pf)))
            rec["vmax"].append(float(np.sqrt(f.u**2 + f.v**2).max()))

    with tempfile.TemporaryDirectory() as tmp:
        app = Tank(fname="peer_tank", output_dir=tmp)
        argv = ["--disable-output", "-q", "-d", tmp] + (["--openmp"] if openmp else [])
        t0 = time.perf_counter()
        app.setup(argv)
        t1 = time.perf_counter()
        app.solve()
        t2 = time.perf_counter()
    t = np.asarray(rec["t"])
    pb = np.asarray(rec["p"])
    n = int(r.shape[0])
    p_th = rho0 * G * depth
    pf = np.asarray(rec["pf"])
    return {"code": "pysph-sisph", "n": n, "dt_mean": float(t[-1] / len(t)),
            "steps": len(t), "wall_s": t2 - t1, "wall_per_sim_s": (t2 - t1) / t[-1],
            "bottom_mean_pa": float(pb.mean()),
            "bottom_rmse_pa": float(np.sqrt(np.mean((pb - p_th) ** 2))),
            "max_speed": float(np.max(rec["vmax"])),
            "bottom_alt_mean_pa": float(np.nanmean(pf)),
            "bottom_alt_rmse_pa": float(np.sqrt(np.nanmean((pf - p_th) ** 2))),
            "_t": t, "_p": pb, "_pf": pf, "_palt": pf,
            "_setup_s": t1 - t0}

DB_COLUMNS = ["code", "model", "status", "cores", "n_fluid", "n", "dx", "dt_mean", "steps",
              "reached_T", "wall_s", "wall_per_sim_s", "front_err_martin_moyce",
              "front_err_koshizuka_oka", "Z_at_T2", "Z_at_T3", "error"]


def _front_scores(row: dict, t: np.ndarray, front: np.ndarray, a: float) -> dict:
    """Z(T) and its errors against the experiments, exactly as ``jisph reproduce dam-break``."""
    from jisph.reproduce.dam_break import front_error
    from jisph.scenes import dam_break as db

    ts = db.time_scale(a, G)
    T = np.concatenate([[0.0], np.asarray(t) / ts])
    Z = np.concatenate([[1.0], np.asarray(front) / a])
    row["reached_T"] = float(T[-1])
    for src, (te, ze) in db.front_data().items():
        row[f"front_err_{src}"] = front_error(T, Z, te, ze)
    for tt in (2.0, 3.0):
        row[f"Z_at_T{tt:g}"] = float(np.interp(tt, T, Z)) if T[-1] >= tt - 0.01 else math.nan
    row["_T"], row["_Z"] = T, Z
    return row


def run_jisph_dam_break(model_name: str, a: float, dx: float, T_end: float, dtype: str,
                        cores: int, cap_factor: float = 1.0) -> dict:
    """jisph's dam-break scene; cap_factor multiplies the scene's default Δt cap (0 lifts it,
    leaving C_u = 0.1 and the viscous and force limits)."""
    from jisph.model import get_model
    from jisph.scenes import dam_break as db
    from jisph.scenes.builder import DT_MAX_FACTOR

    model = get_model(model_name)
    cap = DT_MAX_FACTOR * dx / math.sqrt(2 * G * a)
    sc = db.build(h_over_dx=model.h_over_dx, a=a, dx=dx,
                  dt_max=cap * cap_factor if cap_factor > 0 else 1.0)
    sim = jisph.Simulation(sc, model, dtype=dtype)
    t_end = T_end * db.time_scale(a, G)
    label = model_name if cap_factor == 1 else f"{model_name} cap x{cap_factor:g}"
    row = {"code": "jisph", "model": label, "cores": cores, "status": "ok", "error": "",
           "n_fluid": int(np.sum(np.asarray(sc.kind) == 0)), "n": int(sc.n), "dx": dx}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.h5"
        t0 = time.perf_counter()
        try:
            res = sim.run(t_end, out=path, progress=False, chunk_steps=100)
            t, front = np.asarray(res.time), np.asarray(res.probes["front"])
            row.update(wall_s=float(res.wall_seconds), _compile_s=float(res.compile_seconds))
        except (SimulationError, DomainError) as exc:
            # a run that stops is timed by the clock (its compile included) up to the stop
            from jisph.io import load

            run = load(path)
            t, front = np.asarray(run["probes"]["time"]), np.asarray(run["probes"]["front"])
            row.update(status="stopped", error=str(exc).splitlines()[0],
                       wall_s=time.perf_counter() - t0)
    row.update(dt_mean=float(t[-1] / len(t)), steps=len(t),
               wall_per_sim_s=row["wall_s"] / float(t[-1]))
    return _front_scores(row, t, front, a)


def run_pysph_dam_break(dx: float, T_end: float, cores: int) -> dict:
    """PySPH's own dam_break_2d example with its SISPH settings, to T_end; the front is read
    after every step from the fluid within 2 dx of the floor (y = 0 is its wall line)."""
    try:
        from pysph.examples.dam_break_2d import DamBreak2D, fluid_column_width
    except ImportError as e:
        raise SystemExit(
            f"PySPH is not importable ({e}). It is an optional extra: pip install cython numpy "
            "mako cyarray compyle wheel && pip install --no-build-isolation pysph (or .[peer])"
        ) from e
    from jisph.scenes import dam_break as db

    a = float(fluid_column_width)
    t_end = T_end * db.time_scale(a, G)
    rec: dict[str, list] = {"t": [], "front": []}

    class Recorded(DamBreak2D):
        def post_step(self, solver):
            f = self.particles[0]
            low = f.y <= 2 * dx
            rec["t"].append(solver.t + solver.dt)  # called before the solver advances t
            rec["front"].append(float(f.x[low].max()) if low.any() else math.nan)

    with tempfile.TemporaryDirectory() as tmp:
        app = Recorded(fname="peer_dam_break", output_dir=tmp)
        argv = ["--scheme", "sisph", "--dx", repr(dx), "--tf", repr(t_end), "--disable-output",
                "-q", "-d", tmp] + (["--openmp"] if cores > 1 else [])
        t0 = time.perf_counter()
        app.setup(argv)
        t1 = time.perf_counter()
        app.solve()
        t2 = time.perf_counter()
        n_fluid = int(app.particles[0].get_number_of_particles())
        n = n_fluid + int(app.particles[1].get_number_of_particles())
    t = np.asarray(rec["t"])
    row = {"code": "pysph-sisph", "model": "SISPH", "status": "ok", "error": "", "cores": cores,
           "n_fluid": n_fluid, "n": n,
           "dx": dx, "dt_mean": float(t[-1] / len(t)), "steps": len(t), "wall_s": t2 - t1,
           "wall_per_sim_s": (t2 - t1) / t[-1], "_setup_s": t1 - t0}
    return _front_scores(row, t, np.asarray(rec["front"]), a)


def dam_break_main(a) -> None:
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    if not a.skip_pysph:
        rows.append(run_pysph_dam_break(a.db_dx, a.T_end, a.cores))
    if not a.skip_jisph:
        for spec in a.models.split(","):
            name, _, factor = spec.partition("@")
            rows.append(run_jisph_dam_break(name, 1.0, a.db_dx, a.T_end, a.dtype, a.cores,
                                            float(factor) if factor else 1.0))
    print(f"dam break, column 1 m x 2 m, dx = {a.db_dx} m, to T = {a.T_end}, {a.cores} core(s), "
          f"jisph dtype {a.dtype}; compile and PySPH's code generation excluded")
    print(" ".join(f"{c:>13s}" for c in DB_COLUMNS))
    for r in rows:
        print(" ".join(f"{r[c]:>13}" if isinstance(r[c], str | int) else f"{r[c]:>13.5g}"
                       for c in DB_COLUMNS))
    peer = next((r for r in rows if r["code"] == "pysph-sisph"), None)
    for r in rows:
        if peer is not None and r is not peer:
            print(f"wall per simulated second, PySPH / jisph {r['model']} = "
                  f"{peer['wall_per_sim_s'] / r['wall_per_sim_s']:.3g}")
        if "_setup_s" in r:
            print(f"PySPH setup (code generation + compile) {r['_setup_s']:.1f} s")
        if "_compile_s" in r:
            print(f"jisph {r['model']} compile {r['_compile_s']:.1f} s")
        if r.get("error"):
            print(f"{r['code']} {r['model']} stopped at T = {r['reached_T']:.3f}: {r['error']}")
    with open(out / "peer_dam_break.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=DB_COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    for r in rows:  # the fronts, every 5th step
        name = f"front_{r['code']}_{r['model']}".replace(" ", "_")
        with open(out / f"{name}.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["T", "Z"])
            w.writerows(zip(r["_T"][::5].round(5), r["_Z"][::5].round(5), strict=True))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jisph.scenes import dam_break as db

    fig, ax = plt.subplots(figsize=(6, 4))
    for r in rows:
        ax.plot(r["_T"], r["_Z"], lw=1.0,
                label=f"{r['code']} {r['model']} ({r['wall_per_sim_s']:.0f} s per simulated s)")
    marks = {"martin_moyce": "s", "koshizuka_oka": "o"}
    for src, (te, ze) in db.front_data().items():
        inside = te <= a.T_end
        ax.plot(te[inside], ze[inside], marks.get(src, "^"), mfc="none", color="k",
                label=src.replace("_", " & "))
    ax.set_xlim(0, a.T_end)
    ax.set_ylim(0.8, max(float(np.nanmax(r["_Z"])) for r in rows) + 0.2)
    ax.set_xlabel(r"$T = t\sqrt{2g/a}$")
    ax.set_ylabel(r"$Z = x_{front}/a$")
    ax.set_title(f"dam break, dx = a/{1 / a.db_dx:.3g}, {a.cores} core(s)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "peer_dam_break.png", dpi=120)
    import pysph

    from jisph.manifest import write_manifest

    write_manifest(out, cores=a.cores, dx=a.db_dx, T_end=a.T_end, dtype=a.dtype,
                   pysph=getattr(pysph, "__version__", "?"),
                   note="wall_s excludes jisph's compile and PySPH's code generation")
    print(f"wrote {out / 'peer_dam_break.csv'}, {out / 'peer_dam_break.png'} and the manifest")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dx", type=float, default=0.005)
    ap.add_argument("--width", type=float, default=0.4)
    ap.add_argument("--depth", type=float, default=0.1)
    ap.add_argument("--t-end", type=float, default=0.4)
    ap.add_argument("--t-min", type=float, default=0.0, help="error window starts here [s]")
    ap.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    ap.add_argument("--openmp", action="store_true", help="PySPH with OpenMP")
    ap.add_argument("--pysph-tol", type=float, default=0.05, help="SISPH tolerance (its default)")
    ap.add_argument("--pysph-dt", type=float, default=None, help="default 0.125 h / sqrt(2 g H)")
    ap.add_argument("--skip-pysph", action="store_true")
    ap.add_argument("--skip-jisph", action="store_true")
    ap.add_argument("--out", default="experiments/out/peer")
    ap.add_argument("--case", default="hydrostatic", choices=["hydrostatic", "dam-break"])
    ap.add_argument("--cores", type=int, default=2, choices=[1, 2],
                    help="1: the process pinned to one core, both codes serial; 2: both cores")
    ap.add_argument("--db-dx", type=float, default=0.03,
                    help="dam break: particle spacing [m] (PySPH's default 0.03 = a/33.3)")
    ap.add_argument("--T-end", type=float, default=3.0, help="dam break: end, T = t sqrt(2g/a)")
    ap.add_argument("--models", default="MODEL1,MODEL4",
                    help="dam break: jisph's models; MODEL1@4 multiplies the scene's Δt cap by 4 "
                    "(@0 lifts it)")
    a = ap.parse_args()
    if a.case == "dam-break":
        if not a.db_dx > 0:
            raise SystemExit(f"--db-dx = {a.db_dx} must be > 0 (metres)")
        if not 0 < a.T_end <= 3.0:
            raise SystemExit(f"--T-end = {a.T_end} must be in (0, 3]: past T = 3 the surge "
                             "climbs the far wall")
        dam_break_main(a)
        return
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    sc = build_scene(a.dx, a.width, a.depth)
    rows = []
    if not a.skip_pysph:
        rows.append(run_pysph(sc, a.t_end, a.dx, a.width, a.depth, a.openmp, a.pysph_tol,
                              a.pysph_dt))
    if not a.skip_jisph:
        rows.append(run_jisph(sc, a.t_end, a.dtype))
    p_th = sc.physics.rho0 * G * a.depth
    for r in rows:  # errors over t >= t_min
        sel = r["_t"] >= a.t_min
        for key, v in (("bottom", r["_p"][sel]), ("bottom_alt", r["_palt"][sel])):
            r[f"{key}_mean_pa"] = float(np.nanmean(v))
            r[f"{key}_rmse_pa"] = float(np.sqrt(np.nanmean((v - p_th) ** 2)))
    print(f"hydrostatic tank {a.width} x {a.depth} m, dx = {a.dx}, t_end = {a.t_end} s, "
          f"rho0 g H = {p_th:.1f} Pa, jisph dtype {a.dtype}, PySPH tol {a.pysph_tol}; "
          f"errors over t >= {a.t_min} s")
    print(" ".join(f"{c:>14s}" for c in COLUMNS))
    for r in rows:
        print(" ".join(f"{r[c]:>14}" if isinstance(r[c], str | int) else f"{r[c]:>14.5g}"
                       for c in COLUMNS))
    by = {r["code"]: r for r in rows}
    if "pysph-sisph" in by and "jisph" in by:
        ratio = by["pysph-sisph"]["wall_per_sim_s"] / by["jisph"]["wall_per_sim_s"]
        print(f"wall per simulated second, PySPH / jisph = {ratio:.3g}")
    if "pysph-sisph" in by:
        print(f"PySPH setup (code generation + compile) {by['pysph-sisph']['_setup_s']:.1f} s")
    if "jisph" in by:
        j = by["jisph"]
        print(f"jisph cold (first) run: {j['_cold_wall_s']:.1f} s wall for {j['_cold_sim_s']:.3g}"
              f" s simulated (includes jit); mid probe mean {j['_mid_mean_pa']:.1f} Pa "
              f"(theory {p_th / 2:.1f})")
    with open(out / "peer_pysph.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for r in rows:
        ax.plot(r["_t"], r["_p"], lw=0.8, label=f"{r['code']} wall particle (n = {r['n']})")
        if "_pf" in r:
            ax.plot(r["_t"], r["_pf"], lw=0.8, label=f"{r['code']} bottom fluid row + ρ0 g y")
    ax.axhline(p_th, color="k", ls="--", lw=0.8, label=r"$\rho_0 g H$")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("bottom-centre pressure [Pa]")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "peer_pysph.png", dpi=120)
    print(f"wrote {out / 'peer_pysph.csv'} and {out / 'peer_pysph.png'}")


if __name__ == "__main__":
    main()
