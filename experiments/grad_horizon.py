"""How far AD gradients through the solver agree with central differences, vs the horizon.

Scene: oscillating gravity CASE4 (irregular, ε = 0.1), small tank (0.2 m × 0.05 m at dx = 1 cm,
224 particles), MODEL3 (``--model``; ``--ds-width`` w > 0 and ``--det-blend`` for the gradient
mode, docs/method.md §8), fixed
dt = 0.5 ms, float64, PCG tolerance 1e-12. Loss over a
horizon of n steps: the mean squared error [Pa²] of the bottom-centre wall pressure against
the hydrostatic theory over those n steps.
For each n, dL/dα_ds and dL/dκ by AD (one reverse pass through the scan with per-step
jax.checkpoint and the implicit PPE adjoint) and by central differences with
ε ∈ {1e-4, 1e-5, 1e-6, 1e-7}.

All horizons share one compiled function: the rollout always runs ``max(horizons)`` steps and
the horizon enters as the loss weights (zero after step n), so a horizon costs one
evaluation, not one compile.

Outputs in ``--out`` (default experiments/out/grad_horizon):

- ``grad_horizon.csv``: horizon, field, AD value, FD value and relative difference per ε,
  the DS active fraction (mean over the horizon), and ``smooth`` (FD(1e-6) ≈ FD(1e-7) to 1e-4);
- ``grad_memory.csv``: compiled temporary memory [bytes] of the value-and-grad for
  checkpoint_every = 0 (no remat), 1 (each step) and ≈√n (blocks), per rollout length;
- ``loss_landscape.csv``: L(α) on a fine grid around the preset's α_ds at the longest
  horizon (kinks);
- ``grad_horizon.png``: |AD − FD|/|FD| vs horizon for each ε, and the landscape.

Usage::

    python experiments/grad_horizon.py --quick   # horizons 5..50, memory at 25 and 50 steps
    python experiments/grad_horizon.py           # horizons 5..400 (0.2 s = 5 periods), memory
                                                 # at 25..200 steps (~30 min on 2 CPU cores)
    python experiments/grad_horizon.py --model MODEL4 --ds-width 0.01 --horizons 100,250,500,1000
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from jisph.driver import Simulation  # noqa: E402
from jisph.grad import build_step, rollout, step_times  # noqa: E402
from jisph.model import get_model  # noqa: E402
from jisph.scenes import oscillating_gravity as og  # noqa: E402

EPS = (1e-4, 1e-5, 1e-6, 1e-7)
FIELDS = ("alpha_ds", "kappa")


def make_sim(dt: float, model_name: str = "MODEL3", ds_width: float = 0.0,
             det_blend: float | None = None) -> Simulation:
    model = dataclasses.replace(get_model(model_name), ds_width=ds_width)
    if det_blend is not None:
        model = dataclasses.replace(model, gc_safeguard="blend", det_blend=det_blend)
    sc = og.build(h_over_dx=model.h_over_dx, case="CASE4", dx=0.01, width=0.2, depth=0.05, dt=dt)
    sc = dataclasses.replace(sc, physics=dataclasses.replace(sc.physics, cg_tol=1e-12))
    return Simulation(sc, model)


def weighted_loss(sim: Simulation, n_max: int, checkpoint_every: int = 1):
    """loss(params, w) = Σ_k w_k (p_k − theory(t_k))² over an n_max-step rollout."""
    step = build_step(sim, probes=("wall",))
    tgt = jnp.asarray(sim.scene.theory["wall"](step_times(sim.scene.physics.dt, n_max)))
    s0, nb0 = sim.initial_state(), sim.nbrs

    def loss(params, w):
        _, nb, infos, pv = rollout(step, s0, nb0, params, n_max,
                                   checkpoint_every=checkpoint_every)
        return jnp.sum(w * (pv[:, 0] - tgt) ** 2), (infos.ds_active_fraction,
                                                    nb.did_buffer_overflow)

    return loss


def params_at(sim, **kw):
    p = sim.model.with_values(**kw)
    return jax.tree_util.tree_map(lambda v: jnp.asarray(v, jnp.float64), p)


def horizon_study(sim, horizons, out: Path):
    n_max = max(horizons)
    loss = weighted_loss(sim, n_max)
    vg = jax.jit(jax.value_and_grad(loss, has_aux=True))
    fwd = jax.jit(loss)
    p0 = params_at(sim)
    rows = []
    t0 = time.perf_counter()
    for n in horizons:
        w = jnp.asarray((np.arange(n_max) < n) / n, jnp.float64)
        (val, (frac, overflow)), g = vg(p0, w)
        if bool(overflow):
            raise RuntimeError("neighbour list overflowed: raise capacity_multiplier")
        for f in FIELDS:
            ad = float(getattr(g, f))
            row = {"horizon": n, "t_end_s": n * sim.scene.physics.dt, "field": f, "ad": ad,
                   "loss": float(val), "ds_active_fraction": float(np.mean(frac[:n]))}
            base = float(getattr(p0, f))
            fds = {}
            for e in EPS:
                lp = float(fwd(p0.with_values(**{f: base + e}), w)[0])
                lm = float(fwd(p0.with_values(**{f: base - e}), w)[0])
                fds[e] = (lp - lm) / (2 * e)
                row[f"fd_{e:g}"] = fds[e]
                row[f"rel_{e:g}"] = abs(ad - fds[e]) / max(abs(fds[e]), 1e-300)
            row["smooth"] = abs(fds[1e-6] - fds[1e-7]) <= 1e-4 * abs(fds[1e-7])
            rows.append(row)
            print(f"n = {n:4d} {f:8s} AD {ad: .8e}  " + "  ".join(
                f"ε={e:g}: {row[f'rel_{e:g}']:.1e}" for e in EPS) +
                f"  smooth={row['smooth']}  ({time.perf_counter() - t0:.0f} s)", flush=True)
    with open(out / "grad_horizon.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    # landscape at the longest horizon: kinks where DS pairs switch
    w = jnp.full((n_max,), 1.0 / n_max, jnp.float64)
    a0 = float(p0.alpha_ds)
    alphas = a0 + np.linspace(-5e-5, 5e-5, 51)
    land = [float(fwd(p0.with_values(alpha_ds=jnp.asarray(a)), w)[0]) for a in alphas]
    np.savetxt(out / "loss_landscape.csv", np.column_stack([alphas, land]), delimiter=",",
               header="alpha_ds,loss_pa2", comments="")
    return rows, (alphas, np.asarray(land))


def memory_study(sim, lengths, out: Path):
    rows = []
    p0 = params_at(sim)
    for n in lengths:
        w = jnp.full((n,), 1.0 / n, jnp.float64)
        for k in (0, 1, max(2, int(round(math.sqrt(n))))):
            loss = weighted_loss(sim, n, checkpoint_every=k)
            t0 = time.perf_counter()
            comp = jax.jit(jax.value_and_grad(loss, has_aux=True)).lower(p0, w).compile()
            mem = comp.memory_analysis()
            temp = int(getattr(mem, "temp_size_in_bytes", -1)) if mem is not None else -1
            rows.append({"n_steps": n, "checkpoint_every": k, "temp_bytes": temp,
                         "compile_s": round(time.perf_counter() - t0, 1)})
            print(f"memory: n = {n:4d} checkpoint_every = {k:3d}: temp {temp / 2**20:8.2f} MiB",
                  flush=True)
    with open(out / "grad_memory.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    return rows


def plot(rows, landscape, mem_rows, out: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4))
    for i, f in enumerate(FIELDS):
        rr = [r for r in rows if r["field"] == f]
        hs = [r["horizon"] for r in rr]
        for e in EPS:
            ax[0].loglog(hs, [max(r[f"rel_{e:g}"], 1e-16) for r in rr],
                         ["o-", "s--"][i], label=f"{f}, ε={e:g}", ms=4)
    ax[0].axhline(1e-3, color="k", lw=0.8, ls=":")
    ax[0].set(xlabel="horizon [steps of 0.5 ms]", ylabel="|AD − FD| / |FD|",
              title="AD vs central differences")
    ax[0].legend(fontsize=7, ncol=2)
    a, l_ = landscape
    a0 = a[len(a) // 2]
    ax[1].plot((a - a0) * 1e6, l_, ".-")
    ax[1].set(xlabel=f"α_ds − {a0:.3g}  [1e-6]", ylabel="loss [Pa²]",
              title=f"loss near α = {a0:.3g}, {max(r['horizon'] for r in rows)} steps")
    groups = {"no remat": 0, "each step": 1, "blocks of ≈√n": 2}
    for label, g in groups.items():
        rr = [r for r in mem_rows if min(r["checkpoint_every"], 2) == g]
        ax[2].plot([r["n_steps"] for r in rr], [r["temp_bytes"] / 2**20 for r in rr], "o-",
                   label=label)
    ax[2].set_yscale("log")
    ax[2].set(xlabel="rollout length [steps]", ylabel="compiled temp memory [MiB]",
              title="value_and_grad memory")
    ax[2].legend()
    fig.tight_layout()
    fig.savefig(out / "grad_horizon.png", dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="horizons up to 50 steps")
    ap.add_argument("--out", default="experiments/out/grad_horizon")
    ap.add_argument("--dt", type=float, default=5e-4, help="fixed time step [s]")
    ap.add_argument("--model", default="MODEL3", help="preset with DS (default MODEL3)")
    ap.add_argument("--ds-width", type=float, default=0.0,
                    help="DS's gradient-mode width w (docs/method.md §8); 0: the hard switch")
    ap.add_argument("--det-blend", type=float, default=None,
                    help="GC's safeguard 'blend' of this width (docs/method.md §8); default: "
                         "the preset's 'identity' switch")
    ap.add_argument("--horizons", default=None,
                    help="comma-separated horizons in steps (default 5..400, quick 5..50)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    horizons = [5, 10, 20, 50] if args.quick else [5, 10, 20, 50, 100, 200, 400]
    if args.horizons:
        horizons = sorted(int(v) for v in args.horizons.split(","))
        if horizons[0] < 1:
            raise SystemExit(f"--horizons must be >= 1 step (got {horizons[0]})")
    lengths = [25, 50] if args.quick else sorted({25, 50, 100, 200, max(horizons)})
    sim = make_sim(args.dt, args.model, args.ds_width, args.det_blend)
    if not sim.model.ds:
        raise SystemExit(f"--model {args.model} has no DS: α_ds has no effect")
    print(sim.scene.summary(), f"dt = {args.dt} s, float64, {args.model}, "
          f"ds_width = {args.ds_width}, det_blend = {args.det_blend}")
    t0 = time.perf_counter()
    rows, landscape = horizon_study(sim, horizons, out)
    mem_rows = memory_study(sim, lengths, out)
    plot(rows, landscape, mem_rows, out)
    print(f"wrote {out}/grad_horizon.csv, grad_memory.csv, loss_landscape.csv, grad_horizon.png "
          f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
