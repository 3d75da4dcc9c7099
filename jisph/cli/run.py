"""``jisph run SCENE``: its options, its JSON configuration, and the run itself."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from jisph.physics import PRECONDITIONERS
from jisph.scenes import SCENES
from jisph.scenes.edit import with_preconditioner

#: Options of ``jisph run`` that a JSON configuration cannot set.
_NOT_IN_CONFIG = ("help", "config", "set", "restart")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``jisph run`` (also the keys of its JSON configuration)."""
    p.add_argument("scene", nargs="?", default=None,
                   help="scene name: " + ", ".join(SCENES) + " (or 'scene' in --config)")
    p.add_argument("--config", default=None, metavar="FILE",
                   help="JSON run configuration {\"scene\": ..., \"model\": ..., \"dx\": ..., "
                        "\"t_end\": ...}; options given on the command line override it")
    p.add_argument("--model", default=None, help="MODEL1..MODEL4 (default MODEL1)")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="override a model field (repeatable), e.g. --set nu_num=2e-3 --set "
                        "density_relaxation=0.01 (docs/validation.md: quiet still water)")
    p.add_argument("--dx", type=float, default=None, help="particle spacing [m]")
    p.add_argument("--t-end", type=float, default=None, help="simulated end time [s] (default 2.0)")
    p.add_argument("--dtype", default=None, choices=["float32", "float64"],
                   help="default float64")
    p.add_argument("--out", default=None, help="output directory (default ./out)")
    p.add_argument("--case", default=None, help="oscillating-gravity case, CASE1..CASE4")
    p.add_argument("--width", type=float, default=None, help="tank width [m]")
    p.add_argument("--depth", type=float, default=None, help="water depth [m]")
    p.add_argument("--snapshot-every", type=float, default=None, help="snapshot interval [s]")
    p.add_argument("--checkpoint-every", type=float, default=None, metavar="SECONDS",
                   help="write OUT/checkpoint.h5 every SECONDS of wall-clock time (0: every "
                        "chunk) and at the end")
    p.add_argument("--restart", default=None, metavar="CHECKPOINT",
                   help="continue from a checkpoint (give the same scene options; --t-end "
                        "defaults to the checkpointed run's)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--preconditioner", default=None, choices=list(PRECONDITIONERS),
                   help="the PPE solve's preconditioner (default auto: two-level from 4 000 "
                        "particles, Jacobi below; docs/method.md §5.5)")


def config_keys() -> dict[str, tuple[type, ...]]:
    """Keys of a JSON run configuration and the types each takes: the options of
    ``jisph run`` except --config, --set and --restart (``model`` may also be an object)."""
    p = argparse.ArgumentParser(add_help=False)
    add_arguments(p)
    keys: dict[str, tuple[type, ...]] = {}
    for a in p._actions:
        if a.dest in _NOT_IN_CONFIG:
            continue
        if isinstance(a, argparse._StoreTrueAction):
            keys[a.dest] = (bool,)
        elif a.type in (float, int):
            keys[a.dest] = (float, int)
        else:
            keys[a.dest] = (str, dict) if a.dest == "model" else (str,)
    return keys


def load_config(path: str | os.PathLike) -> dict:
    """Read a JSON run configuration, e.g.
    ``{"scene": "hydrostatic", "model": "MODEL3", "dx": 0.01, "t_end": 1.0}``.

    Lengths in m, times in s. ``model`` is a preset name or ``{"name": "MODEL3", <Model
    field>: value, ...}``. Raises FileNotFoundError for a missing file and ValueError naming
    the file and key for invalid JSON, an unknown key (listing the allowed ones) or a value of
    the wrong type.
    """
    path = Path(path)
    keys = config_keys()
    if not path.is_file():
        raise FileNotFoundError(f"no such run configuration file: {path}")
    try:
        cfg = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path} is not valid JSON: {exc}") from exc
    if not isinstance(cfg, dict):
        raise ValueError(f"{path}: expected a JSON object {{key: value}}, got {type(cfg).__name__}")
    unknown = sorted(set(cfg) - set(keys))
    if unknown:
        raise ValueError(
            f"{path}: unknown configuration key(s) {', '.join(map(repr, unknown))}; "
            f"allowed keys: {', '.join(keys)}"
        )
    for k, v in cfg.items():
        types = keys[k]
        if v is None:
            continue
        if not isinstance(v, types) or (isinstance(v, bool) and bool not in types):
            names = " or ".join("number" if t in (float, int) else t.__name__ for t in types)
            names = names.replace("number or number", "number").replace("dict", "object")
            raise ValueError(f"{path}: key {k!r} = {v!r} should be a {names}")
    return cfg


def apply_config(args) -> None:
    """Fill the options not given on the command line from ``--config`` (:func:`load_config`)."""
    if args.config is not None:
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


def run(args) -> int:
    import jax

    apply_config(args)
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
    scene = with_preconditioner(scene, args.preconditioner)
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
          f"{scene.n} particles), compile {res.compile_seconds:.1f} s, mean CG iterations "
          f"{res.info['cg_iters'].mean():.1f}")
    if "energy_created" in res.extra:
        print(f"energy made by the scheme: at most {res.extra['energy_created']:.2e} of the run's "
              "energy scale (docs/method.md §4.1)")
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
