"""``jisph calibrate SCENE``: fit alpha_ds or kappa through the solver (docs/method.md §10)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import jax

from jisph.scenes import oscillating_gravity


def add_parser(sub) -> None:
    """Register the ``calibrate`` subcommand on an argparse subparsers object."""
    c = sub.add_parser(
        "calibrate",
        help="fit alpha_ds or kappa (Adam through the solver) to a probe's theory or a twin run",
        description="Fit alpha_ds (or kappa, --fit kappa) so that a probe's pressure history "
                    "matches the scene's theory (default) or a twin run at --twin ALPHA "
                    "(docs/method.md §10). Writes loss.csv, result.json and calibration.png to "
                    "--out.",
    )
    c.add_argument("scene", help="scene name, e.g. oscillating-gravity")
    c.add_argument("--model", default="MODEL3", help="MODEL1..MODEL4 (default MODEL3; DS on)")
    c.add_argument("--fit", default="alpha_ds", choices=["alpha_ds", "kappa"],
                   help="the parameter fitted: alpha_ds (DS radius, needs a model with DS) or "
                        "kappa (the HL Laplacian's factor, docs/method.md §5.3)")
    c.add_argument("--case", default=None, help="oscillating-gravity case, CASE1..CASE4")
    c.add_argument("--dx", type=float, default=None, help="particle spacing [m]")
    c.add_argument("--width", type=float, default=None, help="tank width [m]")
    c.add_argument("--depth", type=float, default=None, help="water depth [m]")
    c.add_argument("--jitter", type=float, default=None, help="irregular-layout jitter ε")
    c.add_argument("--seed", type=int, default=None, help="layout seed")
    c.add_argument("--layout", default=None, choices=list(oscillating_gravity.LAYOUTS),
                   help="irregular layout (see docs/method.md §9.1)")
    c.add_argument("--dt", type=float, default=None, help="fixed time step [s]")
    c.add_argument("--probe", default=None, help="probe name (default: the scene's first)")
    c.add_argument("--steps", type=int, default=50, help="horizon in steps (default 50)")
    c.add_argument("--t-min", type=float, default=0.0, help="loss window start [s]")
    c.add_argument("--alpha0", type=float, default=0.6,
                   help="alpha_ds start value (default 0.6)")
    c.add_argument("--kappa0", type=float, default=None,
                   help="kappa start value (default: the model's, the lattice-consistent value)")
    c.add_argument("--twin", type=float, default=None, metavar="ALPHA",
                   help="target = the same run at alpha_ds = ALPHA (twin experiment)")
    c.add_argument("--iters", type=int, default=40, help="Adam iterations (default 40)")
    c.add_argument("--lr", type=float, default=0.15, help="initial learning rate (logit units)")
    c.add_argument("--final-lr", type=float, default=0.005, help="final learning rate")
    c.add_argument("--offset", default="0,0", metavar="DX,DY",
                   help="rigid translation of the scene [m] (jisph.scenes.edit.translate_scene; "
                        "default 0,0)")
    c.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    c.add_argument("--out", default="out/calibrate", help="output directory")


def run(args, argv: list[str] | None = None) -> int:
    """Run ``jisph calibrate`` from parsed arguments (argv: the command line, for the
    manifest)."""
    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    from jisph.calibrate import calibrate, twin_target
    from jisph.driver import Simulation
    from jisph.manifest import write_manifest
    from jisph.model import PARAMETERS, get_model
    from jisph.plotting import plot_calibration
    from jisph.scenes import build_scene
    from jisph.scenes.edit import translate_scene

    model = get_model(args.model)
    name = args.fit
    if name == "alpha_ds" and not model.ds:
        raise ValueError(f"model {model.name} has no DS: alpha_ds does nothing to calibrate "
                         "(--fit kappa applies to every model)")
    if name == "kappa" and model.laplacian != "hl":
        raise ValueError(f"model {model.name} has laplacian = {model.laplacian!r}: kappa is the "
                         "factor of the 'hl' Laplacian only")
    if name == "kappa" and args.twin is not None:
        raise ValueError("--twin ALPHA makes a twin at another alpha_ds: use it with "
                         "--fit alpha_ds")
    start = args.alpha0 if name == "alpha_ds" else args.kappa0
    if start is None:  # the model's own kappa
        start = float(dict(zip(PARAMETERS, jax.tree_util.tree_leaves(model.validated()),
                               strict=True))["kappa"])
    opts = ("case", "dx", "width", "depth", "jitter", "seed", "layout", "dt")
    scene = build_scene(args.scene, model, **{k: getattr(args, k) for k in opts})
    off = tuple(float(v) for v in str(args.offset).split(","))
    if len(off) != 2:
        raise ValueError(f"--offset {args.offset!r}: give two numbers DX,DY")
    if any(off):
        scene = translate_scene(scene, off)
    probe = args.probe or scene.probes[0].name
    sim = Simulation(scene, model, dtype=args.dtype)
    print(scene.summary())
    if args.twin is not None:
        target = twin_target(sim, args.twin, n_steps=args.steps, probe=probe)
        what = f"twin run at alpha_ds = {args.twin}"
    else:
        if probe not in scene.theory:
            raise ValueError(f"probe {probe!r} has no theory in scene {args.scene!r}: "
                             "give --twin ALPHA")
        target = scene.theory[probe]
        what = "theory"
    print(f"model {model.name}, probe {probe!r} vs {what}, {args.steps} steps of "
          f"{scene.physics.dt} s, {name} from {start}")

    def report(i, row):
        print(f"  iter {i:3d}  {name} {row[name]:.5f}  loss {row['loss']:.6g} Pa²  "
              f"dL/d{name} {row['grad_' + name]:.4g}", flush=True)

    res = calibrate(sim, target, n_steps=args.steps, probe=probe, fit=(name,),
                    init={name: start},
                    learning_rate=args.lr, final_learning_rate=args.final_lr,
                    max_iters=args.iters, t_min=args.t_min, callback=report)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    res.to_csv(out / "loss.csv")
    before, after = res.rmse()
    summary = {
        "scene": scene.name, "config": scene.config, "model": model.name, "probe": probe,
        "target": what, "n_steps": args.steps, "dt": scene.physics.dt, "dtype": args.dtype,
        "fit": name, "start": start, "fitted": res.value(name),
        **({"alpha_start": start, "alpha_fitted": res.value()} if name == "alpha_ds" else {}),
        "loss_start": res.initial_loss,
        "loss_fitted": res.loss, "rmse_start": before, "rmse_fitted": after,
        "iterations": res.iterations, "wall_seconds": res.wall_seconds,
    }
    (out / "result.json").write_text(json.dumps(summary, indent=2, default=repr))
    png = plot_calibration(res, out / "calibration.png")
    write_manifest(out, command="jisph " + " ".join(argv if argv is not None else sys.argv[1:]),
                   **{k: summary[k] for k in ("fit", "start", "fitted", "n_steps", "dtype")})
    print(f"{name} {start:g} -> {res.value(name):.5f}; loss {res.initial_loss:.6g} -> "
          f"{res.loss:.6g} Pa²; RMSE {before:.3f} -> {after:.3f} Pa "
          f"({res.iterations} iterations, {res.wall_seconds:.1f} s)")
    print(f"wrote {out / 'loss.csv'}, {out / 'result.json'} and {png}")
    return 0
