"""Period-2 modes of the projection: the velocity map's smallest eigenvalue on irregular layouts.

For each model variant and layout the one-step map of the fluid velocities is linearised at
t = 0 (jisph.spectrum.step_spectrum: forward differences, ARPACK) and its smallest real
eigenvalue λ_min recorded; λ_min < −1 is a mode that flips sign and grows every step
(docs/method.md §5.7). Layouts: the still tank (0.3 m × 0.1 m) with uniform jitter ε dx, and the
irregular (CASE2) layouts of the oscillating-gravity tank, relaxed and jittered. ``--along``
also follows λ_min through a run of one Table-1 case; ``--depths`` follows it over the still
tank's depth at one jitter (the CISPH overshoot grows with the depth in dx, docs/method.md §5.7).

Writes projection_spectrum.csv and projection_spectrum.png (along.csv with --along, depth.csv
and depth.png with --depths).
Default sweep: dx = 5 mm (1 519 particles), float64, about 8 min on the 2-core CPU:
    python experiments/projection_spectrum.py --out experiments/out/projection_spectrum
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
from jisph.scenes import hydrostatic, oscillating_gravity  # noqa: E402
from jisph.spectrum import step_spectrum  # noqa: E402

VARIANTS = {  # label: (preset, overrides)
    "MODEL1": ("MODEL1", {}),
    "MODEL1 kappa=0.75": ("MODEL1", {"kappa": 0.75}),
    "MODEL1 kappa=1": ("MODEL1", {"kappa": 1.0}),
    "MODEL2": ("MODEL2", {}),
    "MODEL1 self term": ("MODEL1", {"ppe_self_term": "lumped"}),
    "MODEL1 self term diagonal": ("MODEL1", {"ppe_self_term": "diagonal"}),
    "MODEL3": ("MODEL3", {}),
    "MODEL3 self term": ("MODEL3", {"ppe_self_term": "lumped"}),
    "MODEL4": ("MODEL4", {}),
}
JITTERS = (0.0, 0.05, 0.1, 0.15, 0.2, 0.3)


def min_eig(sim, state=None) -> tuple[float, float, list]:
    """(λ_min, ARPACK seconds, the three particles carrying most of its mode)."""
    t0 = time.perf_counter()
    spec = step_spectrum(sim, state, k=3, which="SR")
    lam, _ = spec.extreme("SR")
    i = int(np.argmin(spec.values.real))
    return lam.real, time.perf_counter() - t0, spec.participation(i, top=3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dx", type=float, default=0.005)
    ap.add_argument("--width", type=float, default=0.3)
    ap.add_argument("--only", default=None, help="comma-separated variant labels")
    ap.add_argument("--along", default=None, help="a Table-1 case (CASE1..4) to follow in time")
    ap.add_argument("--along-models", default="MODEL1,MODEL4")
    ap.add_argument("--times", default="0,0.1,0.25,0.5,1.0", help="for --along [s]")
    ap.add_argument("--depths", default=None, help="still-tank depths [m], e.g. 0.05,0.1,0.2")
    ap.add_argument("--jitter", type=float, default=0.05, help="for --depths (fraction of dx)")
    ap.add_argument("--out", default="experiments/out/projection_spectrum")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    labels = list(VARIANTS) if a.only is None else a.only.split(",")
    start = time.perf_counter()

    if a.along:
        times = [float(t) for t in a.times.split(",")]
        rows = []
        for name in a.along_models.split(","):
            model = jisph.get_model(name)
            scene = oscillating_gravity.build(h_over_dx=model.h_over_dx, case=a.along, dx=a.dx,
                                              width=a.width)
            sim = jisph.Simulation(scene, model)
            state = sim.initial_state()
            for t in times:
                if t > 0:
                    state = sim.run(t, progress=False, chunk_steps=200).state
                lam, secs, top = min_eig(sim, state)
                rows.append({"model": name, "case": a.along, "t": t, "lambda_min": lam,
                             "top_particles": top})
                print(f"{name} {a.along} t = {t:5.2f} s: λ_min = {lam:+.3f} ({secs:.0f} s) "
                      f"{top}", flush=True)
        _write_csv(out / "along.csv", rows)
        print(f"wrote {out / 'along.csv'} in {time.perf_counter() - start:.0f} s")
        return

    if a.depths:
        _depth_sweep(a, labels, out, start)
        return

    rows = []
    for label in labels:
        preset, over = VARIANTS[label]
        model = jisph.get_model(preset, **over)
        layouts = [(f"still tank, jitter {e}", e,
                    hydrostatic.build(h_over_dx=model.h_over_dx, dx=a.dx, width=a.width,
                                      depth=0.1, jitter=e, seed=0)) for e in JITTERS]
        for layout in ("relaxed", "jittered"):
            layouts.append((f"CASE2 {layout}", 0.1, oscillating_gravity.build(
                h_over_dx=model.h_over_dx, case="CASE2", dx=a.dx, width=a.width, layout=layout)))
        for name, eps, scene in layouts:
            lam, secs, top = min_eig(jisph.Simulation(scene, model))
            rows.append({"variant": label, "layout": name, "jitter": eps, "n": scene.n,
                         "lambda_min": lam, "top_particles": top})
            print(f"{label:18s} {name:26s} λ_min = {lam:+.3f} ({secs:.0f} s)", flush=True)
    _write_csv(out / "projection_spectrum.csv", rows)
    series = {lb: [(r["jitter"], r["lambda_min"]) for r in rows
                   if r["variant"] == lb and r["layout"].startswith("still")] for lb in labels}
    _lambda_figure(out / "projection_spectrum.png", series, "jitter ε (fraction of dx)",
                   f"still tank {a.width} m × 0.1 m, dx = {a.dx * 1e3:g} mm, float64")
    print(f"wrote {out} in {time.perf_counter() - start:.0f} s")


def _depth_sweep(a, labels, out, start) -> None:
    rows = []
    for label in labels:
        preset, over = VARIANTS[label]
        model = jisph.get_model(preset, **over)
        for depth in (float(d) for d in a.depths.split(",")):
            scene = hydrostatic.build(h_over_dx=model.h_over_dx, dx=a.dx, width=a.width,
                                      depth=depth, jitter=a.jitter, seed=0)
            lam, secs, top = min_eig(jisph.Simulation(scene, model))
            rows.append({"variant": label, "depth_m": depth, "depth_dx": depth / a.dx,
                         "jitter": a.jitter, "n": scene.n, "lambda_min": lam,
                         "top_particles": top})
            print(f"{label:18s} depth {depth / a.dx:4.0f} dx  λ_min = {lam:+.3f} ({secs:.0f} s)",
                  flush=True)
    _write_csv(out / "depth.csv", rows)
    series = {lb: [(r["depth_dx"], r["lambda_min"]) for r in rows if r["variant"] == lb]
              for lb in labels}
    _lambda_figure(out / "depth.png", series, "still-tank depth / dx",
                   f"still tank {a.width} m wide, dx = {a.dx * 1e3:g} mm, jitter {a.jitter} dx")
    print(f"wrote {out} in {time.perf_counter() - start:.0f} s")


def _write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _lambda_figure(path: Path, series: dict, xlabel: str, title: str) -> None:
    """λ_min against ``xlabel`` for each variant's (x, λ) points, with the period-2 line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, pts in series.items():
        ax.plot([x for x, _ in pts], [y for _, y in pts], "o-", label=label)
    ax.axhline(-1.0, color="k", lw=0.8, ls="--")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("smallest eigenvalue of the velocity map")
    ax.set_title(title)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
