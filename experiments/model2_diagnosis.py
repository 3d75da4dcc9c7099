"""Why MODEL2 (GC without DS) goes unstable, and whether a safeguard cures it.

Runs the oscillating-gravity CASE3 tank with MODEL1, MODEL2 (GC, L = I below det M = 0.3),
MODEL2 with the blended safeguard, MODEL2 with light Fickian shifting (A = 2, 10), and MODEL4,
recording per step the max speed, min det M_i over the fluid and the probe error; writes
model2_diagnosis.csv (one row per variant) and model2_diagnosis.png (time series).
    python experiments/model2_diagnosis.py [--dx 0.01] [--t-end 0.5] [--width 0.5]
"""

import argparse
import csv
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import numpy as np  # noqa: E402

import jisph  # noqa: E402
from jisph.neighbours import DomainError  # noqa: E402
from jisph.scenes import oscillating_gravity  # noqa: E402

VARIANTS = {
    "MODEL1": jisph.MODEL1,
    "MODEL2": jisph.MODEL2,
    "MODEL2-blend": jisph.MODEL2.replace(name="MODEL2-blend", gc_safeguard="blend"),
    # light Fickian shifting (Lind et al. 2012): keeps GC exact in the bulk, spreads clusters
    "MODEL2-shift2": jisph.MODEL2.replace(name="MODEL2-shift2", shifting=2.0),
    "MODEL2-shift10": jisph.MODEL2.replace(name="MODEL2-shift10", shifting=10.0),
    "MODEL4": jisph.MODEL4,
}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--dx", type=float, default=0.01)
    p.add_argument("--t-end", type=float, default=0.5)
    p.add_argument("--width", type=float, default=0.5)
    p.add_argument("--case", default="CASE3")
    p.add_argument("--out", default="experiments/out/model2")
    a = p.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, series = [], {}
    for name, model in VARIANTS.items():
        scene = oscillating_gravity.build(h_over_dx=model.h_over_dx, case=a.case, dx=a.dx,
                                          width=a.width)
        sim = jisph.Simulation(scene, model)
        t0 = time.perf_counter()
        row = {"variant": name, "dx": a.dx, "case": a.case, "t_end": a.t_end, "status": "ok"}
        h5 = out / f"{name}.h5"
        try:
            res = sim.run(a.t_end, progress=False, chunk_steps=20, out=h5)
            row["rmse_wall"] = res.rmse("wall", scene.theory["wall"])
        except (jisph.SimulationError, DomainError) as exc:
            row["status"] = str(exc).splitlines()[0][:120]
            row["rmse_wall"] = float("nan")
        run = jisph.io.load(h5)  # everything up to a failure is kept
        d = run["diagnostics"]
        series[name] = (run["probes"]["time"], d["max_speed"], d["min_det_m"])
        row["wall_s"] = round(time.perf_counter() - t0, 1)
        if name in series:
            t, sp, det = series[name]
            row["max_speed"] = float(sp.max())
            row["t_speed_over_0.1"] = float(t[np.argmax(sp > 0.1)]) if np.any(sp > 0.1) else None
            row["t_last"] = float(t[-1])
            row["min_det_m"] = float(det.min())
            row["frac_steps_det_below_0.3"] = float(np.mean(det < 0.3))
        print(row, flush=True)
        rows.append(row)
    keys = sorted({k for r in rows for k in r}, key=lambda k: list(rows[0]).index(k)
                  if k in rows[0] else 99)
    with open(out / "model2_diagnosis.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    for name, (t, sp, det) in series.items():
        ax[0].semilogy(t, sp, lw=0.8, label=name)
        ax[1].plot(t, det, lw=0.8, label=name)
    ax[0].set_ylabel("max fluid speed [m/s]")
    ax[1].set_ylabel("min det M_i over fluid")
    for x in ax:
        x.set_xlabel("t [s]")
        x.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "model2_diagnosis.png", dpi=110)


if __name__ == "__main__":
    main()
