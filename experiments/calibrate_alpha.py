"""Calibrate α_ds on one oscillating-gravity case against theory; evaluate on all four.

docs/method.md §10 /: fit α_ds with Adam (jisph.calibrate) so that the bottom-centre wall
pressure of the training case matches the hydrostatic theory p = ρ0 g_d(t) H over the training
window, then run every case (CASE1–4) forward at the start and at the fitted α_ds and report
the RMSE against theory of both. MODEL3 (DS, standard gradient) by default.

What to expect (see the issue report): on a regular lattice at rest (CASE1, CASE3) no pair ever
comes closer than α_ds·dx, DS never acts, the loss is exactly flat in α_ds and its gradient is
exactly 0: α_ds cannot be identified from CASE1, and the fit stays where it started (the script
says so). On an irregular layout (CASE2, CASE4) DS acts and the gradient is informative.

Outputs in ``--out`` (default experiments/out/calibrate_alpha):

- ``loss_<CASE>.csv``: the loss curve of each training case (iteration, loss [Pa²], α_ds,
  dL/dα_ds);
- ``rmse.csv``: train case, evaluated case, α_ds start/fitted, RMSE [Pa] start/fitted;
- ``calibrate_alpha.png``: loss curves, α_ds paths and the RMSE before/after per case.

Usage::

    python experiments/calibrate_alpha.py --quick
        # 0.2 m × 0.05 m tank at dx = 1 cm (224 particles), train on CASE1 and on CASE2 over
        # 100 steps (25 ms), 20 Adam iterations, evaluate to 50 ms: ~3–5 min on 2 CPU cores
    python experiments/calibrate_alpha.py --medium --train CASE2 --gradient-mode
        # 0.3 m × 0.1 m at dx = 1 cm (479 particles), the fit through the smooth DS
        # (Model.gradient_mode) over 0.25 s, every case evaluated with the hard DS to 0.5 s
    python experiments/calibrate_alpha.py
        # the paper's tank (1.0 m × 0.1 m) at dx = 5 mm, train on CASE1 over 0.1 s, 40
        # iterations, evaluate to 1.0 s: hours on a CPU (use a GPU)
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from jisph.calibrate import calibrate  # noqa: E402
from jisph.driver import Simulation  # noqa: E402
from jisph.model import get_model  # noqa: E402
from jisph.scenes import oscillating_gravity as og  # noqa: E402

CASES = ("CASE1", "CASE2", "CASE3", "CASE4")


def scene(model, case, geo):
    return og.build(h_over_dx=model.h_over_dx, case=case, **geo)


def evaluate(model, alpha, case, geo, t_end, dtype):
    sim = Simulation(scene(model, case, geo), model, dtype=dtype)
    res = sim.run(t_end, model=model.replace(alpha_ds=alpha), progress=False)
    return res.rmse("wall", sim.scene.theory["wall"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--model", default="MODEL3")
    ap.add_argument("--train", nargs="+", default=None,
                    help="training case(s) (default CASE1; --quick: CASE1 CASE2)")
    ap.add_argument("--alpha0", type=float, default=None,
                    help="start value (default: the model's alpha_ds)")
    ap.add_argument("--iters", type=int, default=None)
    ap.add_argument("--lr", type=float, default=0.03,
                    help="initial Adam learning rate in logit units (default 0.03, i.e. steps "
                         "of ~0.004 in alpha_ds near 0.85: the CASE2 loss has a cliff at the "
                         "edge of the DS-inactive range that larger steps jump over)")
    ap.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    ap.add_argument("--medium", action="store_true",
                    help="0.3 m × 0.1 m tank at dx = 1 cm, train over 0.25 s, evaluate to 0.5 s")
    ap.add_argument("--train-t", type=float, default=None, help="training window [s]")
    ap.add_argument("--eval-t", type=float, default=None, help="evaluation end time [s]")
    ap.add_argument("--gradient-mode", action="store_true",
                    help="fit through Model.gradient_mode() (DS's switch smoothed; "
                         "docs/method.md §8), evaluate with the model itself")
    ap.add_argument("--ds-width", type=float, default=0.01,
                    help="with --gradient-mode: the smoothing width of DS's switch (MODEL3 "
                         "wants 0.004, docs/usage.md)")
    ap.add_argument("--out", default="experiments/out/calibrate_alpha")
    args = ap.parse_args(argv)
    model = get_model(args.model)
    if args.quick:
        geo = dict(dx=0.01, width=0.2, depth=0.05)
        train_t, eval_t, iters = 0.025, 0.05, 20
        train = args.train or ["CASE1", "CASE2"]
    elif args.medium:
        geo = dict(dx=0.01, width=0.3, depth=0.1)
        train_t, eval_t, iters = 0.25, 0.5, 20
        train = args.train or ["CASE2"]
    else:
        geo = dict(dx=0.005, width=1.0, depth=0.1)
        train_t, eval_t, iters = 0.1, 1.0, 40
        train = args.train or ["CASE1"]
    iters = args.iters or iters
    train_t = args.train_t or train_t
    eval_t = args.eval_t or eval_t
    if not args.ds_width > 0:
        raise SystemExit(f"--ds-width = {args.ds_width} must be > 0")
    fit_model = model.gradient_mode(ds_width=args.ds_width) if args.gradient_mode else model
    alpha0 = model.alpha_ds if args.alpha0 is None else args.alpha0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    fits = {}
    rmse_rows = []
    for case in train:
        sim = Simulation(scene(model, case, geo), fit_model, dtype=args.dtype)
        n = int(round(train_t / sim.scene.physics.dt))
        print(f"train {case}: {sim.scene.summary()}; {n} steps of {sim.scene.physics.dt} s, "
              f"alpha_ds from {alpha0}", flush=True)
        res = calibrate(sim, sim.scene.theory["wall"], n_steps=n, init={"alpha_ds": alpha0},
                        learning_rate=args.lr, final_learning_rate=args.lr / 20,
                        max_iters=iters,
                        callback=lambda i, r: print(
                            f"  {i:3d} alpha {r['alpha_ds']:.5f} loss {r['loss']:.5g} "
                            f"dL/da {r['grad_alpha_ds']:.4g}", flush=True))
        res.to_csv(out / f"loss_{case}.csv")
        if np.all(res.history["grad_alpha_ds"] == 0):
            print(f"  {case}: dL/dalpha_ds = 0 at every iterate: DS never acts (no pair closer "
                  f"than alpha_ds dx), alpha_ds is not identifiable from {case}")
        fits[case] = res
        print(f"  {case}: alpha_ds {alpha0} -> {res.value():.5f}, loss {res.initial_loss:.5g} "
              f"-> {res.loss:.5g} Pa² ({res.wall_seconds:.0f} s)", flush=True)
        for ev in CASES:
            before = evaluate(model, alpha0, ev, geo, eval_t, args.dtype)
            after = (before if res.value() == alpha0
                     else evaluate(model, res.value(), ev, geo, eval_t, args.dtype))
            rmse_rows.append({"train": case, "case": ev, "alpha_start": alpha0,
                              "alpha_fitted": res.value(), "rmse_start_pa": before,
                              "rmse_fitted_pa": after, "t_end_s": eval_t})
            print(f"    eval {ev}: RMSE {before:.3f} -> {after:.3f} Pa", flush=True)
    with open(out / "rmse.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rmse_rows[0]))
        wr.writeheader()
        wr.writerows(rmse_rows)
    plot(fits, rmse_rows, out / "calibrate_alpha.png")
    print(f"wrote {out} ({time.perf_counter() - t0:.0f} s)")
    return 0


def plot(fits, rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(14, 3.8))
    for case, res in fits.items():
        it = np.arange(res.iterations)
        ax[0].semilogy(it, res.history["loss"], label=f"train {case}")
        ax[1].plot(it, res.history["alpha_ds"], label=f"train {case}")
    ax[0].set(xlabel="iteration", ylabel="loss [Pa²]", title="loss (probe MSE vs theory)")
    ax[1].set(xlabel="iteration", ylabel="α_ds", title="α_ds")
    ax[0].legend()
    ax[1].legend()
    width = 0.8 / (2 * max(len(fits), 1))
    for k, case in enumerate(fits):
        rr = [r for r in rows if r["train"] == case]
        x = np.arange(len(rr))
        ax[2].bar(x + (2 * k) * width, [r["rmse_start_pa"] for r in rr], width,
                  label=f"start (train {case})")
        ax[2].bar(x + (2 * k + 1) * width, [r["rmse_fitted_pa"] for r in rr], width,
                  label=f"fitted on {case}")
        ax[2].set_xticks(x + width * (len(fits) - 0.5), [r["case"] for r in rr])
    ax[2].set(ylabel="RMSE vs theory [Pa]", title="evaluation")
    ax[2].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
