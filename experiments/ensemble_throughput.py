"""Ensemble throughput: one vmapped step over B layouts vs a Python loop over the members.

Scene: oscillating gravity CASE4 (irregular, ε = 0.1), MODEL3, fixed dt = 0.5 ms, float64,
seeds 0..B−1. Three ways to advance B members by ``--steps`` steps, all with the same shared
neighbour-list capacity and all timed after their compile (best of ``--repeat``):

- ``loop``: one jitted single-member chunk (lax.scan over the step), called B times from Python;
- ``vmap``: jisph.ensemble — the batch-level rebuild decision (lax.pmax over the member axis,
  so the lax.cond stays a branch);
- ``vmap_naive``: the same vmap with jax-md's own update inside, whose skip-rebuild lax.cond
  becomes a select under vmap (a full rebuild on every call, twice per step).

Outputs in ``--out`` (default experiments/out/ensemble_throughput):
``ensemble_throughput.csv`` (B, method, seconds, member-steps/s, speed-up over loop) and
``ensemble_throughput.png``.

Usage::

    python experiments/ensemble_throughput.py --quick   # 224 particles, B = 1, 2, 4, 8, 20 steps
    python experiments/ensemble_throughput.py           # 1.0 m × 0.1 m tank at dx = 1 cm
                                                        # (~1 400 particles), B up to 16, 50 steps
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from jisph.ensemble import MEMBER, Ensemble  # noqa: E402
from jisph.grad import build_step, rollout  # noqa: E402
from jisph.model import MODEL3  # noqa: E402
from jisph.scenes import oscillating_gravity as og  # noqa: E402


def best_of(fn, repeat):
    fn()  # compile / warm up
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        ts.append(time.perf_counter() - t0)
    return min(ts)


def measure(b, geo, steps, repeat):
    ens = Ensemble.from_seeds(og.build, list(range(b)), MODEL3, devices=jax.devices()[:1],
                              **geo)
    params = jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64), MODEL3)
    state = ens.initial_state()
    nbrs = ens._place_lists(ens.template, state.particles.r)
    cap = (ens.template.max_occupancy, ens.template.cell_list_capacity)
    vm = ens._chunk_fn(steps, cap, land=False)
    t_end = jnp.asarray(0.0, ens.dtype)  # not used without landing
    out = {"vmap": best_of(lambda: vm(state, nbrs, params, t_end)[3], repeat)}

    naive_step = build_step(ens.sim)

    def naive(st, nb, p):
        return rollout(naive_step, st, nb, p, steps, checkpoint_every=0)[3]

    vn = jax.jit(jax.vmap(naive, in_axes=(0, 0, None), axis_name=MEMBER))
    out["vmap_naive"] = best_of(lambda: vn(state, nbrs, params), repeat)

    single = jax.jit(naive)
    members = [jax.tree_util.tree_map(lambda x, i=i: x[i], (state, nbrs)) for i in range(b)]

    def loop():
        return [single(st, nb, params) for st, nb in members]

    out["loop"] = best_of(loop, repeat)
    return ens.sim.scene.n, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", default="experiments/out/ensemble_throughput")
    args = ap.parse_args(argv)
    if args.quick:
        geo = dict(case="CASE4", dx=0.01, width=0.2, depth=0.05, dt=5e-4)
        batches, steps = [1, 2, 4, 8], args.steps or 20
    else:
        geo = dict(case="CASE4", dx=0.01, width=1.0, depth=0.1, dt=5e-4)
        batches, steps = [1, 2, 4, 8, 16], args.steps or 50
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for b in batches:
        n, t = measure(b, geo, steps, args.repeat)
        for method, sec in t.items():
            rows.append({"batch": b, "method": method, "particles": n, "steps": steps,
                         "seconds": sec, "member_steps_per_s": b * steps / sec,
                         "speedup_vs_loop": t["loop"] / sec})
        print(f"B = {b:3d} ({n} particles, {steps} steps): " + ", ".join(
            f"{m} {s:.3f} s ({b * steps / s:.0f} member-steps/s, x{t['loop'] / s:.2f})"
            for m, s in t.items()), flush=True)
    with open(out / "ensemble_throughput.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for m in ("loop", "vmap", "vmap_naive"):
        rr = [r for r in rows if r["method"] == m]
        ax.plot([r["batch"] for r in rr], [r["member_steps_per_s"] for r in rr], "o-", label=m)
    ax.set(xscale="log", xlabel="members B", ylabel="member-steps / s",
           title=f"{rows[0]['particles']} particles, {jax.devices()[0].platform}, float64")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "ensemble_throughput.png", dpi=110)
    plt.close(fig)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
