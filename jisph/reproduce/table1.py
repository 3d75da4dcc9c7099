"""The paper's Table 1 (docs/method.md §9.1): bottom-pressure RMSE of MODEL1–4 in CASE1–4.

Used by ``experiments/table1.py`` and ``jisph reproduce table1``.
"""

from __future__ import annotations

import csv
import math
import re
import time
from pathlib import Path

import numpy as np

from jisph.driver import Simulation, SimulationError
from jisph.model import PRESETS
from jisph.neighbours import DomainError
from jisph.plotting.reproductions import table1_figures
from jisph.scenes import oscillating_gravity
from jisph.scenes.edit import with_preconditioner
from jisph.step import resolve_preconditioner

PAPER = {  # N/m², paper Table 1; MODEL2 "not measurable"
    ("MODEL1", "CASE1"): 18.34,
    ("MODEL3", "CASE1"): 12.29,
    ("MODEL4", "CASE1"): 12.27,
    ("MODEL1", "CASE2"): 18.88,
    ("MODEL3", "CASE2"): 15.06,
    ("MODEL4", "CASE2"): 12.39,
    ("MODEL1", "CASE3"): 18.26,
    ("MODEL3", "CASE3"): 10.03,
    ("MODEL4", "CASE3"): 12.11,
    ("MODEL1", "CASE4"): 14.17,
    ("MODEL3", "CASE4"): 9.84,
    ("MODEL4", "CASE4"): 11.82,
}


def run_case(
    model_name: str,
    case: str,
    *,
    dx: float,
    t_end: float,
    width: float = 1.0,
    dtype: str = "float64",
    seed: int = 0,
    progress: bool = False,
    overrides: dict | None = None,
    layout: str = "relaxed",
    preconditioner: str | None = None,
) -> dict:
    """One cell: RMSE [Pa] at the wall particle and the interpolated probe, plus diagnostics.
    overrides: model fields changed from the preset (e.g. the quiet-water additions);
    layout: the irregular cases' layout (oscillating_gravity.build); preconditioner: the PPE
    solve's (``Physics.cg_preconditioner``; None keeps the scene's ``"auto"``)."""
    model = PRESETS[model_name]
    if overrides:
        model = model.replace(**overrides)
    scene = oscillating_gravity.build(h_over_dx=model.h_over_dx, case=case, dx=dx, width=width,
                                      seed=seed, layout=layout)
    scene = with_preconditioner(scene, preconditioner)
    sim = Simulation(scene, model, dtype=dtype)
    row = {
        "model": model_name,
        "case": case,
        "dx": dx,
        "t_end": t_end,
        "n": scene.n,
        "preconditioner": resolve_preconditioner(scene.physics.cg_preconditioner, scene.n),
        "status": "ok",
        "t_fail": math.nan,
    }
    t0 = time.perf_counter()
    try:
        res = sim.run(t_end, progress=progress, chunk_steps=200)
        row["rmse_wall"] = res.rmse("wall", scene.theory["wall"])
        row["rmse_probe"] = res.rmse("interp", scene.theory["interp"])
        row["steps"] = res.steps
        row["cg_mean"] = float(np.mean(res.info["cg_iters"]))
        row["cg_failures"] = res.cg_failures
        row["min_det_m"] = float(np.min(res.info["min_det_m"]))
        row["max_speed"] = float(np.max(res.info["max_speed"]))
        row["ds_active_mean"] = float(np.mean(res.info["ds_active_fraction"]))
        row["_series"] = (
            res.time,
            res.probes["wall"],
            res.probes["interp"],
            scene.theory["wall"](res.time),
            res.info,
        )
    except (SimulationError, DomainError) as exc:
        row.update(
            status="unstable",
            rmse_wall=math.nan,
            rmse_probe=math.nan,
            error=str(exc).splitlines()[0],
        )
    row["wall_s"] = time.perf_counter() - t0
    return row


def reproduce(
    out: Path,
    *,
    dx: float = 0.005,
    t_end: float = 1.0,
    width: float = 1.0,
    models=tuple(PRESETS),
    cases=tuple(oscillating_gravity.CASES),
    dtype: str = "float64",
    progress: bool = False,
    overrides: dict | None = None,
    layout: str = "relaxed",
    seed: int = 0,
    command: str | None = None,
    preconditioner: str | None = None,
) -> list[dict]:
    """Run every (model, case); write table1.csv, table1.md, p(t) figures and a manifest into
    ``out``. overrides: model fields changed in every preset (recorded in table1.md);
    layout: the irregular cases' layout; seed: their jitter's seed (>= 0); command: what to
    record as the command; preconditioner: as for :func:`run_case`."""
    if not (isinstance(seed, int) and seed >= 0):
        raise ValueError(f"seed = {seed!r} must be an integer >= 0")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    t0 = time.perf_counter()
    for case in cases:
        for m in models:
            row = run_case(m, case, dx=dx, t_end=t_end, width=width, dtype=dtype,
                           progress=progress, overrides=overrides, layout=layout, seed=seed,
                           preconditioner=preconditioner)
            print(
                f"{m} {case}: wall {row['rmse_wall']:.2f} Pa, probe {row['rmse_probe']:.2f} Pa "
                f"({row['status']}, {row['wall_s']:.0f} s)",
                flush=True,
            )
            rows.append(row)
            write_csv(out, rows)  # after every run: a stopped reproduction keeps its rows
            _write_series(out, row)
    total = time.perf_counter() - t0
    write_csv(out, rows)
    write_markdown(out / "table1.md", rows, models, cases, dx=dx, t_end=t_end, dtype=dtype,
                   total=total, overrides=overrides)
    table1_figures(out, rows)
    from jisph.manifest import write_manifest

    write_manifest(out, command=command, dx=dx, t_end=t_end, width=width, dtype=dtype,
                   layout=layout, seed=seed, overrides=overrides or {},
                   preconditioner=sorted({r["preconditioner"] for r in rows}),
                   runtime_s=round(total, 1))
    print(f"table1: {len(rows)} runs in {total:.0f} s (dx = {dx} m, t_end = {t_end} s, {dtype})")
    return rows


def write_csv(out: Path, rows: list[dict], extra_keys: tuple[str, ...] = ()) -> None:
    """table1.csv and table1_diagnostics.csv (with ``extra_keys`` appended, e.g. a commit)."""
    with open(out / "table1.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["model", "case", "rmse_wall", "rmse_probe"])
        for r in rows:
            w.writerow([r["model"], r["case"], f"{r['rmse_wall']:.4f}", f"{r['rmse_probe']:.4f}"])
    with open(out / "table1_diagnostics.csv", "w", newline="") as f:
        keys = [
            "model",
            "case",
            "status",
            "t_fail",
            "n",
            "steps",
            "cg_mean",
            "preconditioner",
            "min_det_m",
            "max_speed",
            "ds_active_mean",
            "wall_s",
            "error",
            *extra_keys,
        ]
        w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in keys})


def _write_series(out: Path, row: dict) -> None:
    """series/<model>_<case>.csv: t [s], the wall particle's and the probe's pressure and the
    theory [Pa], so that tables merged from separate reproductions can still be plotted."""
    if "_series" not in row:
        return
    t, pw, pi, th, _ = row["_series"]
    (out / "series").mkdir(exist_ok=True)
    np.savetxt(out / "series" / f"{row['model']}_{row['case']}.csv",
               np.column_stack([t, pw, pi, th]), delimiter=",", comments="",
               header="t_s,p_wall_Pa,p_probe_Pa,p_theory_Pa")


_T_FAIL = re.compile(r"t = ([0-9.eE+-]+) s")


def write_markdown(path, rows, models, cases, *, dx, t_end, dtype, total=None, overrides=None,
                   setting: str = ""):
    """table1.md: one cell per (model, case), a failed one with the time it was found at.
    setting: more of the run's setting for the header (e.g. the tank's width)."""
    by = {(r["model"], r["case"]): r for r in rows}
    extra = (", models with " + ", ".join(f"{k} = {v}" for k, v in overrides.items())
             if overrides else "")
    lines = [
        f"RMSE against p = ρ0 g_d(t) H [N/m²], {setting}dx = {dx} m, t ≤ {t_end} s, "
        f"{dtype}{extra}; each cell: wall particle / interpolated probe (paper)",
        "",
        "| | " + " | ".join(models) + " |",
        "|---|" + "---|" * len(models),
    ]
    for c in cases:
        cells = []
        for m in models:
            r = by.get((m, c))
            paper = PAPER.get((m, c))
            ptxt = f"{paper:.2f}" if paper is not None else "not measurable"
            if r is None:
                cells.append("–")
            elif r["status"] != "ok":
                when = _T_FAIL.search(str(r.get("error", "")))
                at = f" by t = {float(when.group(1)):.2f} s" if when else ""
                cells.append(f"unstable{at} ({ptxt})")
            else:
                cells.append(f"{r['rmse_wall']:.2f} / {r['rmse_probe']:.2f} ({ptxt})")
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    if total is not None:
        lines += ["", f"Total runtime {total:.0f} s."]
    Path(path).write_text("\n".join(lines) + "\n")
