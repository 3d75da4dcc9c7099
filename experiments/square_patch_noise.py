"""Split the rotating patch's centre-pressure error into a smooth part and step-to-step noise.

Reads the run files that ``experiments/square_patch.py --out DIR`` leaves in ``DIR/runs/``
(one DIR per variant) and, over tω ≤ 2, the error e = p_c − p_ref against the reference:

- smooth: the centred moving mean of e over ``--window`` steps (default 31, about tω = 0.04
  at L/dx = 100);
- noise: e minus its smooth part, its RMS and its largest value.

The max error the patch's target is set on is at most their sum. Writes
``square_patch_noise.csv`` and ``square_patch_noise.png`` (the smooth error of every variant
against tω, and the noise RMS) to ``--out``.

    python experiments/square_patch_noise.py --out OUT NAME=DIR [NAME=DIR ...]
"""

from __future__ import annotations

import argparse
import csv
import re
from pathlib import Path

import h5py
import numpy as np

from jisph.scenes import square_patch as sp


def _segments(run_dir: Path, model: str, l_over_dx: int) -> list[Path]:
    files = list(run_dir.glob(f"{model}_L{l_over_dx}_seg*.h5"))
    if not files:
        raise SystemExit(f"no {model}_L{l_over_dx}_seg*.h5 in {run_dir}")
    return sorted(files, key=lambda f: int(re.search(r"seg(\d+)", f.name).group(1)))


def decompose(run_dir: Path, *, model: str, l_over_dx: int, window: int) -> dict:
    """The smooth/noise split of one run's centre-pressure error (side 1 m, ω = 1 rad/s)."""
    t, p = [], []
    for f in _segments(run_dir, model, l_over_dx):
        with h5py.File(f) as h:
            t.append(h["probes/time"][:])
            p.append(h["probes/center"][:])
    t, p = np.concatenate(t), np.concatenate(p)
    ref = sp.reference_center_pressure(t)
    keep = np.isfinite(ref)
    t, p, err = t[keep], p[keep], (p - ref)[keep]
    smooth = np.convolve(err, np.ones(window) / window, mode="same")
    inner = np.zeros(len(t), bool)
    inner[window:len(t) - window] = True  # the moving mean is complete there
    noise = err - smooth
    scale = abs(float(sp.reference_center_pressure(np.zeros(1))[0]))  # |p_c(0)|, as the target
    return {
        "t": t, "smooth": smooth, "inner": inner, "steps": len(t),
        "max_err_pct": 100 * np.max(np.abs(err)) / scale,
        "smooth_max_pct": 100 * np.max(np.abs(smooth[inner])) / scale,
        "noise_rms_pa": float(np.std(noise[inner])),
        "noise_max_pa": float(np.max(np.abs(noise[inner]))),
        "p_c0_pa": float(p[0]),
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", metavar="NAME=DIR",
                    help="a variant's name and the --out directory of its square_patch.py run")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--model", default="MODEL4")
    ap.add_argument("--l-over-dx", type=int, default=100)
    ap.add_argument("--window", type=int, default=31, help="moving-mean width in steps (odd)")
    a = ap.parse_args(argv)
    if a.window < 3 or a.window % 2 == 0:
        ap.error(f"--window = {a.window} must be an odd number ≥ 3")
    a.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for item in a.runs:
        if "=" not in item:
            ap.error(f"{item!r}: expected NAME=DIR")
        name, d = item.rsplit("=", 1)  # a name may hold "=" (FIELD=VALUE), a path not
        res = decompose(Path(d) / "runs", model=a.model, l_over_dx=a.l_over_dx, window=a.window)
        rows.append((name, res))
        print(f"{name:40s} max {res['max_err_pct']:5.2f} %"
              f"  smooth max {res['smooth_max_pct']:5.2f} %"
              f"  noise RMS {res['noise_rms_pa']:5.2f} Pa, max {res['noise_max_pa']:5.2f} Pa"
              f"  ({res['steps']} steps)")
    with open(a.out / "square_patch_noise.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["variant", "steps", "max_err_pct", "smooth_max_pct", "noise_rms_pa",
                    "noise_max_pa", "first_step_pc_pa"])
        for name, r in rows:
            w.writerow([name, r["steps"], f"{r['max_err_pct']:.2f}", f"{r['smooth_max_pct']:.2f}",
                        f"{r['noise_rms_pa']:.3f}", f"{r['noise_max_pa']:.3f}",
                        f"{r['p_c0_pa']:.3f}"])
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [2, 1]})
    scale = abs(float(sp.reference_center_pressure(np.zeros(1))[0]))
    for i, (name, r) in enumerate(rows):
        ax.plot(r["t"][r["inner"]], 100 * r["smooth"][r["inner"]] / scale, label=name,
                color=plt.cm.tab20(i % 20), lw=1.0)
    ax.axhline(3, color="k", lw=0.6, ls=":")
    ax.axhline(-3, color="k", lw=0.6, ls=":")
    ax.set_xlabel("tω")
    ax.set_ylabel(f"smooth error of p_c, % of |p_c(0)| ({a.window}-step mean)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    bx.barh([n for n, _ in rows], [r["noise_rms_pa"] for _, r in rows])
    bx.set_xlabel("step noise RMS [Pa]")
    bx.tick_params(axis="y", labelsize=7)
    fig.suptitle(f"rotating square patch, {a.model}, L/dx = {a.l_over_dx}")
    fig.tight_layout()
    fig.savefig(a.out / "square_patch_noise.png", dpi=120)
    print(f"wrote {a.out / 'square_patch_noise.csv'} and {a.out / 'square_patch_noise.png'}")


if __name__ == "__main__":
    main()
