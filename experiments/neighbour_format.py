"""Dense vs Sparse jax-md neighbour lists for jisph's pair sums.

Times the summation density (one kernel sum) and a list update without rebuild, per format,
on a jittered lattice at h = 1.3 dx, float64, this machine's CPU. Writes CSV.
    python experiments/neighbour_format.py [--n 10000]
"""

import argparse
import csv
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from jax_md import partition, space  # noqa: E402

from jisph import kernel, operators  # noqa: E402


def bench(fn, *args, reps=20):
    jax.block_until_ready(fn(*args))
    t0 = time.perf_counter()
    for _ in range(reps):
        out = fn(*args)
    jax.block_until_ready(out)
    return (time.perf_counter() - t0) / reps


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=10000)
    p.add_argument("--out", default="experiments/out/neighbour_format.csv")
    a = p.parse_args()
    side = int(np.sqrt(a.n))
    dx, h = 0.01, 0.013
    g = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2) * dx
    r = g + np.random.default_rng(0).uniform(-0.1, 0.1, g.shape) * dx + 0.05
    r = jnp.asarray(r)
    box = float(r.max()) + 0.05
    disp, _ = space.free()
    m = jnp.full(len(r), 1000 * dx * dx)
    rows = []
    for fmt in ("Dense", "Sparse"):
        fns = partition.neighbor_list(disp, jnp.asarray([box, box]), 2 * h, dr_threshold=0.5 * h,
                                      format=getattr(partition.NeighborListFormat, fmt))
        nbrs = fns.allocate(r)
        if fmt == "Dense":
            dens = jax.jit(lambda r, idx: operators.summation_density(
                operators.make_pairs(r, idx, h), m, h))
            t_sum = bench(dens, r, nbrs.idx)
        else:
            def sparse_density(r, idx):
                i, j = idx
                d = jnp.linalg.norm(r[i] - jnp.concatenate([r, r[:1]])[jnp.minimum(j, len(r))],
                                    axis=1)
                w = jnp.where(j < len(r), kernel.w(d, h), 0.0)
                return m * kernel.w0(h) + jax.ops.segment_sum(m[0] * w, i, len(r))
            t_sum = bench(jax.jit(sparse_density), r, nbrs.idx)
        upd = jax.jit(lambda r, nb: nb.update(r))
        t_upd = bench(upd, r, nbrs)
        rows.append({"format": fmt, "n": len(r), "density_ms": 1e3 * t_sum,
                     "update_ms": 1e3 * t_upd, "index_mb": nbrs.idx.nbytes / 1e6})
        print(rows[-1])
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


if __name__ == "__main__":
    main()
