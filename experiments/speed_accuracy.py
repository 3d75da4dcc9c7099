"""Speed against accuracy; also ``jisph bench``.

Full grid: 4 models × H/dx (L/dx) ∈ {10, 20, 40} × float32/float64 on oscillating-gravity CASE3
(1.0 m tank, 0.2 s) and the square patch (tω = 1). Not run on the 2-core CPU here (estimated
several hours, dominated by H/40 = 16 000 particles); the quick grid takes about 10 min:
    python experiments/speed_accuracy.py --quick --out experiments/out/speed
Writes speed_accuracy.csv and the error-against-cost plot speed_accuracy.png.
"""

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

from jisph.reproduce.bench import speed_accuracy  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="experiments/out/speed")
    p.add_argument("--quick", action="store_true",
                   help="H/dx, L/dx ∈ {10, 20}, 0.2 m tank, 0.05 s / tω = 0.25")
    p.add_argument("--models", default="MODEL1,MODEL2,MODEL3,MODEL4")
    a = p.parse_args()
    t0 = time.perf_counter()
    kw = {}
    if a.quick:
        kw = dict(resolutions=(10, 20), t_og=0.05, t_omega=0.25, width=0.2)
    speed_accuracy(a.out, models=tuple(a.models.split(",")), **kw)
    print(f"runtime {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
