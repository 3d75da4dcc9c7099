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
    r.add_argument("scene", help="scene name: " + ", ".join(SCENES))
    r.add_argument("--model", default="MODEL1", help="MODEL1..MODEL4 (default MODEL1)")
    r.add_argument("--dx", type=float, default=None, help="particle spacing [m]")
    r.add_argument("--t-end", type=float, default=None, help="simulated end time [s] (default 2.0)")
    r.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    r.add_argument("--out", default="out", help="output directory (default ./out)")
    r.add_argument("--case", default=None, help="oscillating-gravity case, CASE1..CASE4")
    r.add_argument("--width", type=float, default=None, help="tank width [m]")
    r.add_argument("--depth", type=float, default=None, help="water depth [m]")
    r.add_argument("--snapshot-every", type=float, default=None, help="snapshot interval [s]")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    pl = sub.add_parser("plot", help="plot the probe histories of a run file")
    pl.add_argument("path", help="run.h5")
    pl.add_argument("--out", default=None, help="PNG path (default beside the run file)")
    return p


def _run(args) -> int:
    import jax

    if args.dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    from jisph.driver import Simulation
    from jisph.model import get_model
    from jisph.plotting import plot_probes
    from jisph.scenes import get_scene

    model = get_model(args.model)
    build = get_scene(args.scene)
    kwargs = {"model": model}
    for k in ("dx", "case", "width", "depth"):
        v = getattr(args, k)
        if v is not None:
            if k not in inspect.signature(build).parameters:
                raise ValueError(f"--{k} does not apply to scene {args.scene!r}")
            kwargs[k] = v
    scene = build(**kwargs)
    t_end = 2.0 if args.t_end is None else args.t_end
    out = Path(args.out)
    sim = Simulation(scene, model, dtype=args.dtype)
    print(scene.summary())
    print(f"model {model.name} ({model.describe()}), dtype {args.dtype}, t_end {t_end} s -> {out}")
    res = sim.run(t_end, out=out / "run.h5", progress=not args.quiet,
                  snapshot_every=args.snapshot_every)
    png = plot_probes(out / "run.h5", out / "probes.png")
    print(f"{res.steps} steps in {res.wall_seconds:.1f} s ({res.steps_per_second:.1f} steps/s, "
          f"{scene.n} particles), mean CG iterations {res.info['cg_iters'].mean():.1f}")
    for name, values in res.probes.items():
        line = f"  probe {name}: final {values[-1]:.2f} Pa"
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
        if args.command == "plot":
            from jisph.plotting import plot_probes

            path = Path(args.path)
            png = plot_probes(path, Path(args.out) if args.out else path.with_suffix(".png"))
            print(f"wrote {png}")
            return 0
    except (ValueError, OSError, RuntimeError) as exc:
        print(f"jisph: error: {exc}", file=sys.stderr)
        return 2
    return 1


if __name__ == "__main__":
    sys.exit(main())
