"""Command line: ``jisph run SCENE``, ``jisph plot RUN.h5``, ``jisph reproduce NAME``,
``jisph calibrate SCENE`` (see ``jisph --help``)."""

from __future__ import annotations

import argparse
import inspect
import sys
from pathlib import Path

from jisph.cli import calibrate as calibrate_cli
from jisph.cli import run as run_cli
from jisph.model import PRESETS
from jisph.reproduce import dam_break as dam_break_rp
from jisph.reproduce import floating_cylinder as floating_cylinder_rp
from jisph.reproduce import square_patch as square_patch_rp
from jisph.scenes import SCENES

#: ``jisph reproduce NAME`` for the scenes' reproductions: each module's add_arguments and run
SCENE_REPRODUCTIONS = {
    "square-patch": (square_patch_rp, "the rotating square patch against its reference "
                     "p_c(t), docs/method.md §9.2"),
    "floating-cylinder": (floating_cylinder_rp, "the floating cylinder's heave against linear "
                          "theory, docs/method.md §9.3"),
    "dam-break": (dam_break_rp, "the dam break's surge front against the experiments, "
                  "docs/method.md §9.4"),
}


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
    run_cli.add_arguments(r)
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
    rp = sub.add_parser("reproduce", help="reproduce a result: table1 (the paper's Table 1, "
                        "docs/method.md §9.1), square-patch, floating-cylinder, dam-break, "
                        "or bench (speed against accuracy)")
    what = rp.add_subparsers(dest="what", required=True)
    t1 = what.add_parser("table1", help="the paper's Table 1: MODEL1-4 x CASE1-4")
    t1.add_argument("--dx", type=float, default=0.005, help="spacing [m] (default 0.005)")
    t1.add_argument("--t-end", type=float, default=1.0, help="end time [s] (default 1.0)")
    t1.add_argument("--models", default="MODEL1,MODEL2,MODEL3,MODEL4")
    t1.add_argument("--cases", default="CASE1,CASE2,CASE3,CASE4")
    t1.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    t1.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="override a field of every model (repeatable), as for run")
    t1.add_argument("--layout", default="relaxed", choices=["relaxed", "jittered"],
                    help="irregular layout of CASE2/CASE4 (default relaxed, see docs/method.md)")
    t1.add_argument("--width", type=float, default=1.0, help="tank width [m] (default 1.0)")
    t1.add_argument("--seed", type=int, default=0,
                    help="seed of the irregular cases' jitter (default 0, >= 0)")
    t1.add_argument("--out", default="out/table1", help="output directory")
    bp = what.add_parser("bench", help="speed against accuracy: models × resolutions × dtypes")
    bp.add_argument("--resolutions", default="10,20,40",
                    help="H/dx of the tank and L/dx of the patch (default 10,20,40)")
    bp.add_argument("--models", default="MODEL1,MODEL2,MODEL3,MODEL4")
    bp.add_argument("--dtypes", default="float32,float64")
    bp.add_argument("--scenes", default="oscillating-gravity,square-patch")
    bp.add_argument("--t-og", type=float, default=0.2, help="tank window [s] (default 0.2)")
    bp.add_argument("--t-omega", type=float, default=1.0, help="patch window in tω (default 1)")
    bp.add_argument("--width", type=float, default=1.0, help="tank width [m] (default 1.0)")
    bp.add_argument("--out", default="out/bench", help="output directory")
    for name, (module, text) in SCENE_REPRODUCTIONS.items():
        module.add_arguments(what.add_parser(name, help=text))
    calibrate_cli.add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "run":
            return run_cli.run(args)
        if args.command == "reproduce" and args.what == "table1":
            import jax

            if args.dtype == "float64":
                jax.config.update("jax_enable_x64", True)
            from jisph.model import parse_overrides
            from jisph.reproduce.table1 import reproduce

            reproduce(Path(args.out), dx=args.dx, t_end=args.t_end, width=args.width,
                      models=args.models.split(","), cases=args.cases.split(","),
                      dtype=args.dtype, overrides=parse_overrides(args.set) or None,
                      layout=args.layout, seed=args.seed,
                      command="jisph " + " ".join(argv if argv is not None else sys.argv[1:]))
            return 0
        if args.command == "reproduce" and args.what == "bench":
            import jax

            jax.config.update("jax_enable_x64", True)
            from jisph.reproduce.bench import speed_accuracy

            res = tuple(int(v) for v in args.resolutions.split(","))
            if any(r < 4 for r in res):
                raise ValueError(f"resolutions = {args.resolutions} must all be >= 4")
            speed_accuracy(Path(args.out), models=tuple(args.models.split(",")),
                           resolutions=res, dtypes=tuple(args.dtypes.split(",")),
                           scenes=tuple(args.scenes.split(",")), t_og=args.t_og,
                           t_omega=args.t_omega, width=args.width)
            return 0
        if args.command == "reproduce" and args.what in SCENE_REPRODUCTIONS:
            return SCENE_REPRODUCTIONS[args.what][0].run(args)
        if args.command == "calibrate":
            return calibrate_cli.run(args)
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
