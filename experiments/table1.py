"""Reproduce the paper's Table 1 (docs/method.md §9.1): 4 models × 4 cases of oscillating gravity.

Full run (the paper's setting): dx = 5 mm, t ≤ 1.0 s — 16 runs of 4 000 steps, 4 739 particles.
    python experiments/table1.py --out experiments/out/table1
Quick check of the script (dx = 1 cm, 0.2 s):
    python experiments/table1.py --quick
Writes table1.csv (model, case, rmse_wall, rmse_probe in N/m²), table1.md (beside the paper's
values), table1_diagnostics.csv, table1_pressure.png and table1_diagnostics.png.
"""

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

from jisph.reproduce.table1 import reproduce  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--dx", type=float, default=0.005)
    p.add_argument("--t-end", type=float, default=1.0)
    p.add_argument("--width", type=float, default=1.0)
    p.add_argument("--models", default="MODEL1,MODEL2,MODEL3,MODEL4")
    p.add_argument("--cases", default="CASE1,CASE2,CASE3,CASE4")
    p.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    p.add_argument("--out", default="experiments/out/table1")
    p.add_argument("--quick", action="store_true", help="dx = 1 cm, t ≤ 0.2 s, 0.5 m tank")
    a = p.parse_args()
    if a.quick:
        a.dx, a.t_end, a.width = 0.01, 0.2, 0.5
    t0 = time.perf_counter()
    reproduce(
        a.out,
        dx=a.dx,
        t_end=a.t_end,
        width=a.width,
        models=a.models.split(","),
        cases=a.cases.split(","),
        dtype=a.dtype,
    )
    print(f"runtime {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
