"""GPU benchmark: particle-steps/s at N = 1e5 and 1e6 in float32.

Needs a CUDA build of jaxlib (e.g. `pip install -U "jax[cuda12]==0.10.1"`) and a GPU; refuses
with a clear message otherwise. Runs experiments/scaling.py with those sizes:
    python experiments/gpu_benchmark.py --out experiments/out/gpu
Not yet run on a GPU: no GPU was lent to the sessions so far. Checked end to end on the CPU with
    python experiments/gpu_benchmark.py --allow-cpu --sizes 2e3,5e3 --steps 5 --out /tmp/gpu
"""

import argparse
import sys
from pathlib import Path

import jax


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="experiments/out/gpu")
    ap.add_argument("--sizes", default="1e5,1e6")
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--allow-cpu", action="store_true",
                    help="dry run on the CPU (with small --sizes) to check the script end to end")
    a = ap.parse_args()
    if jax.default_backend() != "gpu" and not a.allow_cpu:
        raise SystemExit(f"no GPU: jax's default backend is {jax.default_backend()!r} "
                         "(install a CUDA jaxlib on a GPU machine)")
    sys.path.insert(0, str(Path(__file__).parent))
    import scaling

    scaling.main(["--sizes", a.sizes, "--dtype", "float32", "--steps", str(a.steps),
                  "--out", a.out])


if __name__ == "__main__":
    main()
