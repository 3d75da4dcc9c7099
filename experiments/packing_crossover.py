"""Where packing the in-support pairs starts to pay (; sets PACK_MIN_PARTICLES).

MODEL1 hydrostatic tank at dx = 5 mm, widened to reach N, float32: the same scene with
``pack_pairs=True`` and ``False``, timed in interleaved runs (best of 5 after a compile run,
0.02 s each), because run-to-run noise here is ±15 %. Prints steps/s and the packed/unpacked
ratio per width and writes packing_crossover.csv.
    python experiments/packing_crossover.py --widths 0.4,1.0,2.0,4.0 --out experiments/out/pack
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import jisph
from jisph.scenes import hydrostatic


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--widths", default="0.4,1.0,2.0,4.0", help="tank widths [m]")
    ap.add_argument("--out", default="experiments/out/pack")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    m = jisph.MODEL1
    rows = []
    for width in (float(w) for w in a.widths.split(",")):
        sc = hydrostatic.build(h_over_dx=m.h_over_dx, dx=0.005, width=width)
        sims = {p: jisph.Simulation(sc, m, dtype="float32", pack_pairs=p) for p in (True, False)}
        best = {p: float("inf") for p in sims}
        for rep in range(6):
            for p, sim in sims.items():
                t0 = time.perf_counter()
                res = sim.run(0.02, progress=False, chunk_steps=20)
                if rep > 0:  # the first run compiles
                    best[p] = min(best[p], (time.perf_counter() - t0) / res.steps)
        row = {"width_m": width, "n": sc.n, "packed_steps_per_s": 1 / best[True],
               "unpacked_steps_per_s": 1 / best[False], "gain": best[False] / best[True]}
        rows.append(row)
        print(f"n = {sc.n:6d}: packed {row['packed_steps_per_s']:.1f}, unpacked "
              f"{row['unpacked_steps_per_s']:.1f} steps/s, gain {row['gain']:.2f}×", flush=True)
    with open(out / "packing_crossover.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()
