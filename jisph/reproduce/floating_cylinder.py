"""Floating-cylinder heave decay (docs/method.md §9.3): the 4 models against linear theory.

Full mode: tank 3.0 m × 0.4 m, dx = a/10 (20 particles across the diameter), t_end = 2.5 s;
the side walls' reflections reach the body after width/sqrt(g·depth) ≈ 1.5 s (in a 1.5 m tank
from the second extremum on, docs/method.md §9.3).
--quick: the same tank at dx = a/4 (8 across), t_end = 1.2 s (three extrema), ~6 min on 2 CPU
cores in the 1.5 m tank (about twice that in the 3 m one). The tank matters: in a 0.6 m tank
the water the sinking body displaces raises the level by ~2aΔ/W ≈ 6 mm within ~0.3 s (long
waves at sqrt(g D)), and the first trough came out at −6.9 mm instead of −11.2 mm (1.5 m, same
dx, MODEL1).
Writes <out>/floating_cylinder.csv (model, period_err_rel, extremum1..3_err_rel),
<out>/floating_cylinder.png (y(t) against the reference) and <out>/heave_<MODEL>.npz; prints
the runtime. A run that stops keeps its curve up to the stop and is scored on the extrema it
reached.
    jisph reproduce floating-cylinder --quick --out out/floating
--equilibrium: instead, the body released at rest at the equilibrium (y0 = 0) to t_end
(default 2 s): max |y| overall and per 0.25 s window, and the max fluid speed per window (the
docs/method.md §9.3 drift criterion, < 1 mm over 2 s).
(``python experiments/floating_cylinder.py`` takes the same options; in Python:
:func:`reproduce`.)
"""

from __future__ import annotations

import csv
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from jisph.driver import Simulation, SimulationError
from jisph.model import PRESETS, get_model
from jisph.observers import Observer
from jisph.plotting.reproductions import heave_figure
from jisph.scenes import floating_cylinder as fc

COLUMNS = ("model", "period_err_rel", "extremum1_err_rel", "extremum2_err_rel",
           "extremum3_err_rel")


class _Heave(Observer):
    """The heave probe and the max fluid speed over the accepted steps, kept when a run stops
    (the driver hands a chunk's good steps to observers before it raises)."""

    def __init__(self, index: int) -> None:
        self.index, self.t, self.y, self.sp = index, [], [], []

    def steps(self, t, probes, info):
        if len(t):
            self.t.append(np.asarray(t))
            self.y.append(np.asarray(probes)[:, self.index])
            self.sp.append(np.asarray(info["max_speed"]))

    def series(self):
        if not self.t:
            return np.zeros(0), np.zeros(0), np.zeros(0)
        return np.concatenate(self.t), np.concatenate(self.y), np.concatenate(self.sp)


def reproduce(out: str | Path, *, models: Sequence[str] = tuple(PRESETS), quick: bool = False,
              dx: float | None = None, t_end: float | None = None, width: float = 3.0,
              depth: float = 0.4, equilibrium: bool = False, dtype: str = "float64",
              coupling: str = "force", overrides: dict | None = None) -> list[dict]:
    """Release the cylinder for every model and score its heave against linear theory (or,
    with ``equilibrium``, release it at rest and report its drift); writes into ``out``.
    dx [m] defaults to a/10 (quick: a/4), t_end [s] to 2.5 (quick 1.2, equilibrium 2); returns
    the rows of floating_cylinder.csv."""
    import jax

    if dtype == "float64":
        jax.config.update("jax_enable_x64", True)
    overrides = dict(overrides or {})
    dx = dx if dx is not None else fc.RADIUS / (4 if quick else 10)
    t_end = t_end if t_end is not None else (2.0 if equilibrium else 1.2 if quick else 2.5)
    if not 2 * fc.RADIUS / dx >= (8 if quick else 20) - 1e-9:
        print(f"note: {2 * fc.RADIUS / dx:.1f} particles across the diameter")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows, curves = [], {}
    t_all = time.perf_counter()
    for name in models:
        model = get_model(name, **overrides)
        scene = fc.build(h_over_dx=model.h_over_dx, dx=dx, width=width, depth=depth,
                         y0=0.0 if equilibrium else fc.Y0, coupling=coupling)
        sim = Simulation(scene, model, dtype=dtype)
        t0 = time.perf_counter()
        heave = _Heave([p_.name for p_ in scene.probes].index("heave"))
        stopped = None
        try:
            sim.run(t_end, progress=False, chunk_steps=200, observers=[heave])
        except (SimulationError, RuntimeError) as exc:  # a blow-up is a result too
            stopped = str(exc)
            print(f"{name}: stopped: {exc}")
        wall = time.perf_counter() - t0
        t, y, sp = heave.series()
        if not len(t):
            rows.append({"model": name, **{c: float("nan") for c in COLUMNS[1:]}})
            continue
        curves[name] = (t, y)
        if equilibrium:
            win = [(s_, (t > s_) & (t <= s_ + 0.25)) for s_ in np.arange(0.0, t_end, 0.25)]
            print(f"{name}: equilibrium drift max |y| = {np.abs(y).max() * 1e3:.2f} mm over "
                  f"{t_end} s ({wall:.0f} s wall); per 0.25 s window max |y| [mm]: "
                  + " ".join(f"{np.abs(y[m]).max() * 1e3:.2f}" for _, m in win if m.any())
                  + "; max fluid speed [m/s]: "
                  + " ".join(f"{sp[m].max():.3f}" for _, m in win if m.any()))
            continue
        np.savez(out / f"heave_{name}.npz", t=t, y=y, max_speed=sp)
        err = fc.heave_errors(t, y)  # only the extrema inside the window reached
        rows.append({"model": name, **err})
        ext = fc.extrema(t, y)
        print(f"{name}: {scene.summary()}; {len(t)} steps to t = {t[-1]:.3f} s in {wall:.0f} s"
              + (" (stopped)" if stopped else "") + "; extrema "
              + ", ".join(f"{y_ * 1e3:+.1f} mm @ {t_:.3f} s" for t_, y_ in ext)
              + "; " + ", ".join(f"{k} {v:+.3f}" for k, v in err.items())
              + f"; max fluid speed {sp.max():.3f} m/s", flush=True)
    if equilibrium:
        heave_figure(curves, out / "floating_cylinder_equilibrium.png",
                     f"y0 = 0, dx = {dx * 1e3:.2f} mm")
        print(f"runtime {time.perf_counter() - t_all:.0f} s")
        return rows
    with open(out / "floating_cylinder.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)
    heave_figure(curves, out / "floating_cylinder.png",
                 f"dx = {dx * 1e3:.2f} mm, {width} × {depth} m")
    print(f"runtime {time.perf_counter() - t_all:.0f} s; wrote {out}/floating_cylinder.csv/png")
    return rows
