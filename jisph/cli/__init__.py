"""Command line: ``jisph run SCENE``, ``jisph plot RUN.h5``, ``jisph reproduce NAME``,
``jisph calibrate SCENE`` (see ``jisph --help``)."""

from __future__ import annotations

import argparse
import inspect
import sys
from pathlib import Path

from jisph.cli import calibrate as calibrate_cli
from jisph.cli import reproduce as reproduce_cli
from jisph.cli import run as run_cli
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
    reproduce_cli.add_parser(sub)
    calibrate_cli.add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "run":
            return run_cli.run(args)
        if args.command == "reproduce":
            return reproduce_cli.run(args, argv)
        if args.command == "calibrate":
            return calibrate_cli.run(args, argv)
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
