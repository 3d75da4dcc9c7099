"""DS radius study: Table 1 cases for MODEL3/MODEL4 at several α_ds (docs/method.md §8).

For each α_ds the Courant number is min(0.1, 1 − α_ds) (the tank runs at the fixed step
T/160 = 0.25 ms, so it only matters for the validation). Records the wall and probe RMSE
against ρ0 g_d(t) H, the mean and largest fraction of neighbour pairs DS acted on, and the
largest fluid speed. Writes <out>/alpha_ds.csv and alpha_ds.png and a manifest.

    python experiments/alpha_ds_study.py --out docs/results/alpha_ds/w0.3_t0.6
      (0.3 m tank, dx = 5 mm, 0.6 s: 32 runs, ~60 min on this 2-core CPU)
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

from jisph.manifest import write_manifest  # noqa: E402
from jisph.reproduce.table1 import run_case  # noqa: E402

COLUMNS = ("model", "case", "alpha_ds", "rmse_wall", "rmse_probe", "ds_active_mean",
           "ds_active_max", "max_speed", "status", "wall_s")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="experiments/out/alpha_ds")
    p.add_argument("--alphas", default="0.8,0.85,0.9,0.95")
    p.add_argument("--models", default="MODEL3,MODEL4")
    p.add_argument("--cases", default="CASE1,CASE2,CASE3,CASE4")
    p.add_argument("--dx", type=float, default=0.005)
    p.add_argument("--width", type=float, default=0.3)
    p.add_argument("--t-end", type=float, default=0.6)
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    t0 = time.perf_counter()
    for a in (float(v) for v in args.alphas.split(",")):
        for m in args.models.split(","):
            for c in args.cases.split(","):
                r = run_case(m, c, dx=args.dx, t_end=args.t_end, width=args.width,
                             overrides={"alpha_ds": a, "courant": min(0.1, round(1 - a, 6))})
                info = r.get("_series", (None,) * 5)[4]
                r["alpha_ds"] = a
                r["ds_active_max"] = float(info["ds_active_fraction"].max()) if info else None
                rows.append(r)
                print(f"alpha {a} {m} {c}: wall {r['rmse_wall']:.2f} probe {r['rmse_probe']:.2f}"
                      f" Pa, DS on {r.get('ds_active_mean', float('nan')):.2e} of pairs "
                      f"({r['status']}, {r['wall_s']:.0f} s)", flush=True)
    with open(out / "alpha_ds.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in COLUMNS})
    _figure(out / "alpha_ds.png", rows)
    write_manifest(out, dx=args.dx, width=args.width, t_end=args.t_end,
                   runtime_s=round(time.perf_counter() - t0, 1), dtype="float64")
    print(f"wrote {out / 'alpha_ds.csv'} ({time.perf_counter() - t0:.0f} s)")
    return 0


def _figure(path: Path, rows) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for m in sorted({r["model"] for r in rows}):
        for c in sorted({r["case"] for r in rows}):
            sel = [r for r in rows if r["model"] == m and r["case"] == c]
            a = [r["alpha_ds"] for r in sel]
            ls = "-" if m == "MODEL4" else "--"
            axes[0].plot(a, [r["rmse_wall"] for r in sel], ls, marker="o", label=f"{m} {c}")
            axes[1].semilogy(a, [max(r.get("ds_active_mean", 0), 1e-7) for r in sel], ls,
                             marker="o", label=f"{m} {c}")
    axes[0].set_ylabel("bottom-pressure RMSE (wall) [Pa]")
    axes[1].set_ylabel("mean fraction of pairs DS acts on")
    for ax in axes:
        ax.set_xlabel("α_ds")
        ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
