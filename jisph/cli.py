"""Command line: ``jisph run SCENE``, ``jisph plot RUN.h5`` (see ``jisph --help``)."""

from __future__ import annotations

import argparse
import inspect
import sys
from pathlib import Path

from jisph.model import PRESETS
from jisph.scenes import SCENES


def _epilog() -> str:
    lines = ["scenes:"]
    for name, fn in SCENES.items():
        doc = (inspect.getdoc(inspect.getmodule(fn)) or "").splitlines()[0]
        lines.append(f"  {name:22s} {doc}")
    lines.append("models:")
    for name, m in PRESETS.items():
        lines.append(f"  {name:22s} {m.describe()}")
    return "\n".join(lines)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="jisph", description="Differentiable incompressible SPH (CISPH-HS-HL-ECS + GC/DS).",
        epilog=_epilog(), formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run a scene, write run.h5 and a probe plot",
                       epilog=_epilog(), formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("scene", nargs="?", default=None,
                   help="scene name: " + ", ".join(SCENES) + " (or 'scene' in --config)")
    r.add_argument("--config", default=None, metavar="FILE",
                   help="JSON run configuration {\"scene\": ..., \"model\": ..., \"dx\": ..., "
                        "\"t_end\": ...}; options given on the command line override it")
    r.add_argument("--model", default=None, help="MODEL1..MODEL4 (default MODEL1)")
    r.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="override a model field (repeatable), e.g. --set nu_num=2e-3 --set "
                        "density_relaxation=0.01 (docs/validation.md: quiet still water)")
    r.add_argument("--dx", type=float, default=None, help="particle spacing [m]")
    r.add_argument("--t-end", type=float, default=None, help="simulated end time [s] (default 2.0)")
    r.add_argument("--dtype", default=None, choices=["float32", "float64"],
                   help="default float64")
    r.add_argument("--out", default=None, help="output directory (default ./out)")
    r.add_argument("--case", default=None, help="oscillating-gravity case, CASE1..CASE4")
    r.add_argument("--width", type=float, default=None, help="tank width [m]")
    r.add_argument("--depth", type=float, default=None, help="water depth [m]")
    r.add_argument("--snapshot-every", type=float, default=None, help="snapshot interval [s]")
    r.add_argument("--checkpoint-every", type=float, default=None, metavar="SECONDS",
                   help="write OUT/checkpoint.h5 every SECONDS of wall-clock time (0: every "
                        "chunk) and at the end")
    r.add_argument("--restart", default=None, metavar="CHECKPOINT",
                   help="continue from a checkpoint (give the same scene options; --t-end "
                        "defaults to the checkpointed run's)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    pl = sub.add_parser("plot", help="plot the probe histories and snapshot frames of a run file")
    pl.add_argument("path", help="run.h5")
    pl.add_argument("--out", default=None, help="probe PNG path (default beside the run file)")
    pl.add_argument("--frames", type=int, default=10, metavar="N",
                    help="PNG frames of N snapshots spread evenly, particles coloured by "
                         "pressure (default 10; 0: none)")
    pl.add_argument("--frames-dir", default=None,
                    help="directory of the frames (default <run>_frames beside the run file)")
    pl.add_argument("--gif", action="store_true",
                    help="also write <run>.gif, an animation of the same frames")
    rp = sub.add_parser("reproduce", help="reproduce a paper result: table1 (docs/method.md §9.1)")
    rp.add_argument("what", choices=["table1"])
    rp.add_argument("--dx", type=float, default=0.005, help="spacing [m] (default 0.005)")
    rp.add_argument("--t-end", type=float, default=1.0, help="end time [s] (default 1.0)")
    rp.add_argument("--models", default="MODEL1,MODEL2,MODEL3,MODEL4")
    rp.add_argument("--cases", default="CASE1,CASE2,CASE3,CASE4")
    rp.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    rp.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="override a field of every model (repeatable), as for run")
    rp.add_argument("--layout", default="relaxed", choices=["relaxed", "jittered"],
                    help="irregular layout of CASE2/CASE4 (default relaxed, see docs/method.md)")
    rp.add_argument("--width", type=float, default=1.0, help="tank width [m] (default 1.0)")
    rp.add_argument("--out", default="out/table1", help="output directory")
    bp = sub.add_parser("bench", help="speed against accuracy: models × resolutions × dtypes")
    bp.add_argument("--resolutions", default="10,20,40",
                    help="H/dx of the tank and L/dx of the patch (default 10,20,40)")
    bp.add_argument("--models", default="MODEL1,MODEL2,MODEL3,MODEL4")
    bp.add_argument("--dtypes", default="float32,float64")
    bp.add_argument("--scenes", default="oscillating-gravity,square-patch")
    bp.add_argument("--t-og", type=float, default=0.2, help="tank window [s] (default 0.2)")
    bp.add_argument("--t-omega", type=float, default=1.0, help="patch window in tω (default 1)")
    bp.add_argument("--width", type=float, default=1.0, help="tank width [m] (default 1.0)")
    bp.add_argument("--out", default="out/bench", help="output directory")
    from jisph.calibrate import add_parser as _add_calibrate

    _add_calibrate(sub)
    return p


def _apply_config(args) -> None:
    """Fill the options not given on the command line from ``--config`` (jisph.io.load_config)."""
    if args.config is not None:
        from jisph.io import load_config

        for k, v in load_config(args.config).items():
            if getattr(args, k, None) in (None, False):
                setattr(args, k, v)
    if args.scene is None:
        raise ValueError("no scene: give a scene name or a --config file with a 'scene' key")
    args.model = "MODEL1" if args.model is None else args.model
    args.dtype = "float64" if args.dtype is None else args.dtype
    args.out = "out" if args.out is None else args.out
    if args.dtype not in ("float32", "float64"):
        raise ValueError(f"dtype = {args.dtype!r} is not one of float32, float64")


def _run(args) -> int:
    import jax

    _apply_config(args)
    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    from jisph.driver import Simulation
    from jisph.model import get_model, parse_overrides
    from jisph.plotting import plot_probes
    from jisph.scenes import build_scene

    overrides = parse_overrides(args.set)
    if isinstance(args.model, dict):
        opts = {**args.model, **overrides}
        model = get_model(opts.pop("name", "MODEL1"), **opts)
    else:
        model = get_model(args.model, **overrides)
    scene = build_scene(
        args.scene, model, **{k: getattr(args, k) for k in ("dx", "case", "width", "depth")}
    )
    out = Path(args.out)
    sim = Simulation(scene, model, dtype=args.dtype)
    print(scene.summary())
    ckpt = out / "checkpoint.h5" if args.checkpoint_every is not None or args.restart else None
    kw = dict(out=out / "run.h5", progress=not args.quiet, checkpoint=ckpt,
              checkpoint_every=args.checkpoint_every)
    if args.snapshot_every is not None:
        kw["snapshot_every"] = args.snapshot_every
    if args.restart:
        print(f"model {model.name} ({model.describe()}), dtype {args.dtype}, "
              f"restarting from {args.restart} -> {out}")
        res = sim.restart(args.restart, t_end=args.t_end, **kw)
    else:
        t_end = 2.0 if args.t_end is None else args.t_end
        print(f"model {model.name} ({model.describe()}), dtype {args.dtype}, t_end {t_end} s "
              f"-> {out}")
        res = sim.run(t_end, **kw)
    png = plot_probes(out / "run.h5", out / "probes.png")
    print(f"{res.steps} steps in {res.wall_seconds:.1f} s ({res.steps_per_second:.1f} steps/s, "
          f"{scene.n} particles), mean CG iterations {res.info['cg_iters'].mean():.1f}")
    units = {"body_y": "m", "body_x": "m", "body_theta": "rad", "body_vy": "m/s",
             "body_fx": "N/m", "body_fy": "N/m", "max_x": "m", "max_y": "m"}
    quantity = {p.name: p.quantity for p in scene.probes}
    for name, values in res.probes.items():
        unit = units.get(quantity.get(name, "pressure"), "Pa")
        fmt = ".2f" if unit == "Pa" else ".4g"
        line = f"  probe {name}: final {values[-1]:{fmt}} {unit}"
        if name in scene.theory:
            line += f", RMSE vs theory {res.rmse(name, scene.theory[name]):.2f} Pa"
        print(line)
    print(f"wrote {out / 'run.h5'} and {png}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "run":
            return _run(args)
        if args.command == "reproduce":
            import jax

            if args.dtype == "float64":
                jax.config.update("jax_enable_x64", True)
            from jisph.model import parse_overrides
            from jisph.table1 import reproduce

            reproduce(Path(args.out), dx=args.dx, t_end=args.t_end, width=args.width,
                      models=args.models.split(","), cases=args.cases.split(","),
                      dtype=args.dtype, overrides=parse_overrides(args.set) or None,
                      layout=args.layout,
                      command="jisph " + " ".join(argv if argv is not None else sys.argv[1:]))
            return 0
        if args.command == "bench":
            import jax

            jax.config.update("jax_enable_x64", True)
            from jisph.bench import speed_accuracy

            res = tuple(int(v) for v in args.resolutions.split(","))
            if any(r < 4 for r in res):
                raise ValueError(f"resolutions = {args.resolutions} must all be >= 4")
            speed_accuracy(Path(args.out), models=tuple(args.models.split(",")),
                           resolutions=res, dtypes=tuple(args.dtypes.split(",")),
                           scenes=tuple(args.scenes.split(",")), t_og=args.t_og,
                           t_omega=args.t_omega, width=args.width)
            return 0
        if args.command == "calibrate":
            from jisph.calibrate import cli_main

            return cli_main(args)
        if args.command == "plot":
            from jisph.plotting import animate, plot_frames, plot_probes

            path = Path(args.path)
            png = plot_probes(path, Path(args.out) if args.out else path.with_suffix(".png"))
            print(f"wrote {png}")
            frames = plot_frames(path, args.frames_dir, frames=args.frames)
            if frames:
                print(f"wrote {len(frames)} frame(s) to {frames[0].parent}")
            if args.gif:
                print(f"wrote {animate(path, frames=args.frames or None)}")
            return 0
    except (ValueError, OSError, RuntimeError) as exc:
        print(f"jisph: error: {exc}", file=sys.stderr)
        return 2
    return 1


if __name__ == "__main__":
    sys.exit(main())
