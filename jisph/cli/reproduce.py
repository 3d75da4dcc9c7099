"""``jisph reproduce NAME``: the options of each reproduction, parsed here and handed to
:mod:`jisph.reproduce` as keyword arguments."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from jisph.model import PRESETS, parse_overrides
from jisph.scenes import oscillating_gravity

SCENE_HELP = {
    "square-patch": "the rotating square patch against its reference p_c(t), docs/method.md §9.2",
    "floating-cylinder": "the floating cylinder's heave against linear theory, docs/method.md "
                         "§9.3",
    "dam-break": "the dam break's surge front against the experiments, docs/method.md §9.4",
}


def _names(text: str) -> tuple[str, ...]:
    return tuple(v.strip() for v in text.split(",") if v.strip())


def _set(p: argparse.ArgumentParser, *aliases: str) -> None:
    p.add_argument("--set", *aliases, dest="set", action="append", default=[],
                   metavar="FIELD=VALUE",
                   help="override a field of every model (repeatable), as for run")


def _preconditioner(p: argparse.ArgumentParser) -> None:
    from jisph.physics import PRECONDITIONERS

    p.add_argument("--preconditioner", default=None, choices=list(PRECONDITIONERS),
                   help="the PPE solve's preconditioner (default: the scene's, auto)")


def add_parser(sub) -> None:
    """The ``reproduce`` subcommand and its five reproductions."""
    rp = sub.add_parser("reproduce", help="reproduce a result: table1 (the paper's Table 1, "
                        "docs/method.md §9.1), square-patch, floating-cylinder, dam-break, "
                        "or bench (speed against accuracy)")
    what = rp.add_subparsers(dest="what", required=True)
    t1 = what.add_parser("table1", help="the paper's Table 1: MODEL1-4 x CASE1-4")
    t1.add_argument("--dx", type=float, default=0.005, help="spacing [m] (default 0.005)")
    t1.add_argument("--t-end", type=float, default=1.0, help="end time [s] (default 1.0)")
    t1.add_argument("--models", default="MODEL1,MODEL2,MODEL3,MODEL4")
    t1.add_argument("--cases", default=None,
                    help="default CASE1,CASE2,CASE3,CASE4 (CASE2,CASE4 with --layouts)")
    t1.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    t1.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                    help="override a field of every model (repeatable), as for run")
    t1.add_argument("--layout", default="relaxed", choices=list(oscillating_gravity.LAYOUTS),
                    help="irregular layout of CASE2/CASE4 (default relaxed, see docs/method.md)")
    t1.add_argument("--width", type=float, default=1.0, help="tank width [m] (default 1.0)")
    t1.add_argument("--seed", type=int, default=0,
                    help="seed of the irregular cases' jitter (default 0, >= 0)")
    t1.add_argument("--layouts", type=int, default=None, metavar="N",
                    help="run the irregular cases over N >= 2 layouts (seeds 0..N-1) as one "
                    "vmapped ensemble per model and report mean ± sd (--cases defaults to "
                    "CASE2,CASE4; --seed is ignored)")
    t1.add_argument("--loop-members", type=int, default=0, metavar="K",
                    help="with --layouts: also time K members as single runs (speed-up)")
    t1.add_argument("--quick", action="store_true",
                    help="check the reproduction: dx = 1 cm, t <= 0.2 s, 0.5 m tank")
    _preconditioner(t1)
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
    bp.add_argument("--quick", action="store_true",
                    help="H/dx, L/dx in {10, 20}, 0.2 m tank, 0.05 s / tω = 0.25")
    bp.add_argument("--out", default="out/bench", help="output directory")
    sp = what.add_parser("square-patch", help=SCENE_HELP["square-patch"])
    sp.add_argument("--quick", action="store_true",
                    help="smoke test: L/dx = 20, tω = 0.5, MODEL1 and MODEL4")
    sp.add_argument("--models", default=None, help="comma-separated presets (default all four)")
    sp.add_argument("--resolutions", default=None, help="comma-separated L/dx (default 50,100)")
    sp.add_argument("--t-omega", type=float, default=2.0, help="accuracy window tω (default 2)")
    sp.add_argument("--t-omega-end", type=float, default=4.0,
                    help="run length tω for the stability check (default 4)")
    sp.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    _set(sp, "--override")
    sp.add_argument("--out", default="out/square_patch", help="output directory")
    fc = what.add_parser("floating-cylinder", help=SCENE_HELP["floating-cylinder"])
    fc.add_argument("--quick", action="store_true", help="coarse (a/4), 1.2 s")
    fc.add_argument("--dx", type=float, default=None, help="spacing [m] (default a/10; quick a/4)")
    fc.add_argument("--t-end", type=float, default=None, help="end [s] (default 2.5; quick 1.2)")
    fc.add_argument("--width", type=float, default=3.0,
                    help="tank width [m] (default 3.0: reflections back after ~1.5 s)")
    fc.add_argument("--depth", type=float, default=0.4, help="water depth [m] (default 0.4)")
    fc.add_argument("--models", default=",".join(PRESETS))
    fc.add_argument("--equilibrium", action="store_true",
                    help="release the body at rest at the equilibrium (default 2 s) and report "
                         "its drift")
    fc.add_argument("--dtype", default="float64", choices=["float32", "float64"])
    fc.add_argument("--coupling", default="force", choices=["force", "passive"],
                    help="rigid-body coupling (jisph.rigid), default force")
    _set(fc)
    fc.add_argument("--out", default="out/floating", help="output directory")
    db = what.add_parser("dam-break", help=SCENE_HELP["dam-break"])
    db.add_argument("--models", default=",".join(PRESETS))
    db.add_argument("--lod", type=float, default=40,
                    help="a/dx, need not be whole (default 40: 3 200 fluid particles)")
    db.add_argument("--T", type=float, default=3.0, help="end, T = t sqrt(2g/a) (default 3)")
    db.add_argument("--a", type=float, default=0.146, help="column width [m] (default 0.146)")
    _set(db)
    _preconditioner(db)
    db.add_argument("--out", default="out/dam_break", help="output directory")


def run(args: argparse.Namespace, argv: list[str] | None = None) -> int:
    """Run the reproduction ``args.what`` with the parsed options."""
    import jax

    if getattr(args, "dtype", "float64") == "float64":
        jax.config.update("jax_enable_x64", True)
    overrides = parse_overrides(getattr(args, "set", []))
    out = Path(args.out)
    if args.what == "table1":
        from jisph.reproduce.table1 import reproduce

        if args.quick:
            args.dx, args.t_end, args.width = 0.01, 0.2, 0.5
        command = "jisph " + " ".join(argv if argv is not None else sys.argv[1:])
        if args.layouts is not None:
            from jisph.reproduce.table1_layouts import IRREGULAR, reproduce_layouts

            if args.preconditioner is not None:
                raise SystemExit("jisph reproduce table1: --preconditioner does not apply with "
                                 "--layouts (the ensemble keeps the scene's, auto)")
            cases = IRREGULAR if args.cases is None else tuple(args.cases.split(","))
            reproduce_layouts(out, n_layouts=args.layouts, dx=args.dx, t_end=args.t_end,
                              width=args.width, models=args.models.split(","), cases=cases,
                              dtype=args.dtype, overrides=overrides or None, layout=args.layout,
                              loop_members=args.loop_members, command=command)
            return 0
        if args.cases is None:
            args.cases = "CASE1,CASE2,CASE3,CASE4"
        reproduce(out, dx=args.dx, t_end=args.t_end, width=args.width,
                  models=args.models.split(","), cases=args.cases.split(","),
                  dtype=args.dtype, overrides=overrides or None,
                  layout=args.layout, seed=args.seed, command=command,
                  preconditioner=args.preconditioner)
    elif args.what == "bench":
        from jisph.reproduce.bench import speed_accuracy

        if args.quick:
            args.resolutions, args.t_og, args.t_omega, args.width = "10,20", 0.05, 0.25, 0.2
        res = tuple(int(v) for v in args.resolutions.split(","))
        if any(r < 4 for r in res):
            raise ValueError(f"resolutions = {args.resolutions} must all be >= 4")
        speed_accuracy(out, models=_names(args.models), resolutions=res,
                       dtypes=_names(args.dtypes), scenes=_names(args.scenes), t_og=args.t_og,
                       t_omega=args.t_omega, width=args.width)
    elif args.what == "square-patch":
        from jisph.reproduce.square_patch import reproduce

        reproduce(out, models=_names(args.models) if args.models else None,
                  resolutions=tuple(int(v) for v in _names(args.resolutions))
                  if args.resolutions else None,
                  quick=args.quick, t_omega=args.t_omega, t_omega_end=args.t_omega_end,
                  dtype=args.dtype, overrides=overrides)
    elif args.what == "floating-cylinder":
        from jisph.reproduce.floating_cylinder import reproduce

        reproduce(out, models=_names(args.models), quick=args.quick, dx=args.dx,
                  t_end=args.t_end, width=args.width, depth=args.depth,
                  equilibrium=args.equilibrium, dtype=args.dtype, coupling=args.coupling,
                  overrides=overrides)
    elif args.what == "dam-break":
        from jisph.reproduce.dam_break import reproduce

        reproduce(out, models=_names(args.models), lod=args.lod, T=args.T, a=args.a,
                  overrides=overrides, preconditioner=args.preconditioner)
    return 0


def main(name: str, argv: list[str] | None = None) -> int:
    """``jisph reproduce NAME ARGV`` (the experiments/ scripts' entry point)."""
    from jisph.cli import main as cli_main

    return cli_main(["reproduce", name, *(sys.argv[1:] if argv is None else argv)])
