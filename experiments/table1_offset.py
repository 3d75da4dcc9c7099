"""Split a Table 1 pressure history's error into gain, offset and noise.

Reads the series CSVs that ``jisph reproduce table1`` writes (``DIR/series/MODEL_CASE.csv``:
t_s, p_wall_Pa, p_probe_Pa, p_theory_Pa) and fits, over the whole run,

    p_wall − p_theory = (gain − 1)(p_theory − mean p_theory) + offset + residual,

then splits the residual into its slow part (5 ms moving average, 21 steps of 0.25 ms) and the
step noise around it. Prints one row per file and writes them to ``--out`` (CSV).

    python experiments/table1_offset.py DIR/series/*.csv --out offsets.csv
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np


def decompose(path: Path, window: int = 21) -> dict:
    """Gain, offset [Pa], slow and fast residual rms [Pa] and the RMSE [Pa] of one series."""
    d = np.genfromtxt(path, delimiter=",", names=True)
    p, theory = d["p_wall_Pa"], d["p_theory_Pa"]
    centred = theory - theory.mean()
    a = np.stack([centred, np.ones_like(theory)], axis=1)
    (slope, offset), *_ = np.linalg.lstsq(a, p - theory, rcond=None)
    residual = p - theory - a @ np.array([slope, offset])
    slow = np.convolve(residual, np.ones(window) / window, mode="same")
    return {
        "series": path.stem,
        "rmse_wall": float(np.sqrt(np.mean((p - theory) ** 2))),
        "gain": float(1.0 + slope),
        "offset_pa": float(offset),
        "slow_pa": float(np.sqrt(np.mean(slow**2))),
        "fast_pa": float(np.sqrt(np.mean((residual - slow) ** 2))),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("series", nargs="+", type=Path, help="series CSVs of jisph reproduce table1")
    ap.add_argument("--out", type=Path, default=None, help="CSV to write (optional)")
    args = ap.parse_args(argv)
    rows = [dict(file=str(p), **decompose(p)) for p in args.series]
    for r in rows:
        print(f"{r['file']}: RMSE {r['rmse_wall']:.2f} Pa, gain {r['gain']:.4f}, offset "
              f"{r['offset_pa']:+.2f} Pa, slow {r['slow_pa']:.2f} Pa, "
              f"step noise {r['fast_pa']:.2f} Pa")
    if args.out is not None:
        with open(args.out, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
