"""Merge Table 1 reproductions run one cell per call (``jisph reproduce table1 --models M
--cases C --out DIR``) into one folder: table1.csv (16 rows in model, case order),
table1.md, table1_diagnostics.csv (with each cell's commit), table1_pressure.png, series/ and
a manifest naming every cell's command, commit and runtime.

    python experiments/table1_merge.py --out docs/results/table1/paper DIR [DIR ...]

A cell found in several DIRs is taken from the last one given. With ``--seeds`` the DIRs are
one case's cells over several layouts (``--seed S``): table1_<case>_seeds.csv (with each
history's gain and offset, experiments/table1_offset.py) and a figure of the RMSE per seed
against the paper's single value."""

from __future__ import annotations

import argparse
import csv
import json
import math
import shutil
from pathlib import Path

import numpy as np

from jisph.manifest import write_manifest
from jisph.plotting.reproductions import table1_pressure_figure
from jisph.reproduce.table1 import PAPER, write_csv, write_markdown


def _read_cells(folder: Path) -> list[dict]:
    manifest = json.loads((folder / "manifest.json").read_text())
    with open(folder / "table1.csv") as f:
        table = {(r["model"], r["case"]): r for r in csv.DictReader(f)}
    with open(folder / "table1_diagnostics.csv") as f:
        diag = {(r["model"], r["case"]): r for r in csv.DictReader(f)}
    cells = []
    for key, row in table.items():
        d = diag[key]
        series = folder / "series" / f"{key[0]}_{key[1]}.csv"
        cells.append({
            **d,
            "rmse_wall": float(row["rmse_wall"]),
            "rmse_probe": float(row["rmse_probe"]),
            "commit": manifest["commit"],
            "command": manifest["command"],
            "machine": manifest["machine"],
            "date": manifest["date"],
            "width": manifest["width"],
            "dx": manifest["dx"],
            "t_end": manifest["t_end"],
            "dtype": manifest["dtype"],
            "layout": manifest["layout"],
            "seed": int(manifest.get("seed", 0)),
            "overrides": manifest.get("overrides", {}),
            "series": series if series.exists() else None,
        })
    return cells


def merge(out: Path, folders: list[Path]) -> list[dict]:
    """Write the merged table into ``out`` and return its cells (model, case order)."""
    by = {}
    for folder in folders:
        for c in _read_cells(folder):
            by[(c["model"], c["case"])] = c
    cells = [by[k] for k in sorted(by)]
    settings = {(c["width"], c["dx"], c["t_end"], c["dtype"], c["layout"]) for c in cells}
    if len(settings) != 1:
        raise ValueError(f"the folders hold different settings (width, dx, t_end, dtype, "
                         f"layout): {sorted(settings)}")
    width, dx, t_end, dtype, layout = settings.pop()
    out.mkdir(parents=True, exist_ok=True)
    for c in cells:
        if c["series"] is not None:
            d = np.loadtxt(c["series"], delimiter=",", skiprows=1, ndmin=2)
            c["_series"] = (d[:, 0], d[:, 1], d[:, 2], d[:, 3])
    write_csv(out, cells, extra_keys=("commit",))
    write_markdown(out / "table1.md", cells, sorted({c["model"] for c in cells}),
                   sorted({c["case"] for c in cells}), dx=dx, t_end=t_end, dtype=dtype,
                   setting=f"{width} m tank, {layout} irregular layout, ")
    series = out / "series"
    series.mkdir(exist_ok=True)
    for c in cells:
        if c["series"] is not None:
            shutil.copy(c["series"], series / c["series"].name)
    table1_pressure_figure(out, cells)
    write_manifest(
        out,
        command=("jisph reproduce table1 --models M --cases C --out DIR per cell "
                 "(commands_by_cell); merged with python experiments/table1_merge.py"),
        commands_by_cell={f"{c['model']} {c['case']}": c["command"] for c in cells},
        commits_by_cell={f"{c['model']} {c['case']}": c["commit"] for c in cells},
        machines_by_cell=sorted({c["machine"] for c in cells}),
        dates=[min(c["date"] for c in cells), max(c["date"] for c in cells)],
        runtime_s={f"{c['model']} {c['case']}": round(float(c["wall_s"])) for c in cells},
        width=width, dx=dx, t_end=t_end, dtype=dtype, layout=layout,
        overrides=sorted({json.dumps(c["overrides"], sort_keys=True) for c in cells}),
        n_particles=sorted({int(c["n"]) for c in cells}),
    )
    return cells


def merge_seeds(out: Path, folders: list[Path]) -> list[dict]:
    """Write one case's cells over several layouts into ``out`` and return them."""
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from table1_offset import decompose

    cells = sorted((c for f in folders for c in _read_cells(f)),
                   key=lambda c: (c["model"], c["seed"]))
    cases = {c["case"] for c in cells}
    if len(cases) != 1:
        raise ValueError(f"--seeds merges one case, the folders hold {sorted(cases)}")
    case = cases.pop()
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for c in cells:
        fit = decompose(c["series"]) if c["series"] is not None else {}
        rows.append({"model": c["model"], "case": case, "seed": c["seed"],
                     "rmse_wall": f"{c['rmse_wall']:.4f}", "rmse_probe": f"{c['rmse_probe']:.4f}",
                     "offset_pa": f"{fit['offset_pa']:.2f}" if fit else "",
                     "gain": f"{fit['gain']:.4f}" if fit else "",
                     "fast_noise_pa": f"{fit['fast_pa']:.2f}" if fit else "",
                     "commit": c["commit"]})
    name = f"table1_{case.lower()}_seeds"
    with open(out / f"{name}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    models = sorted({c["model"] for c in cells})
    summary = {}
    fig, ax = plt.subplots(figsize=(7.2, 3.8))
    for k, m in enumerate(models):
        mine = [c for c in cells if c["model"] == m and not math.isnan(c["rmse_wall"])]
        e = np.array([c["rmse_wall"] for c in mine])
        summary[m] = (f"{e.mean():.2f} +- {e.std(ddof=1):.2f} N/m2 ({e.min():.2f}-{e.max():.2f};"
                      f" {len(e)} layouts)") if len(e) > 1 else "fewer than two layouts"
        ax.plot([c["seed"] for c in mine], e, "o", color=f"C{k}",
                label=f"{m}: {e.mean():.2f} ± {e.std(ddof=1):.2f}" if len(e) > 1 else m)
        if (m, case) in PAPER:
            ax.axhline(PAPER[(m, case)], color=f"C{k}", ls="--", lw=1,
                       label=f"{m} paper {PAPER[(m, case)]:.2f}")
    ax.set_xlabel("layout seed")
    ax.set_ylabel("wall RMSE [N/m²]")
    ax.set_title(f"Table 1 {case}, {len({c['seed'] for c in cells})} layouts")
    ax.legend(fontsize=7, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.18))
    fig.tight_layout()
    fig.savefig(out / f"{name}.png", dpi=110)
    plt.close(fig)
    write_manifest(
        out,
        command=("jisph reproduce table1 --models M --cases C --seed S --out DIR per cell; "
                 "merged with python experiments/table1_merge.py --seeds"),
        commits=sorted({c["commit"] for c in cells}),
        machines=sorted({c["machine"] for c in cells}),
        dates=[min(c["date"] for c in cells), max(c["date"] for c in cells)],
        width=cells[0]["width"], dx=cells[0]["dx"], t_end=cells[0]["t_end"],
        dtype=cells[0]["dtype"], layout=cells[0]["layout"], summary=summary,
        offset_gain="least-squares fit p_wall - p_theory = (gain - 1)(p_theory - mean) + offset "
                    "over the run (experiments/table1_offset.py; fast_noise_pa its fast_pa)",
    )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path, help="reproduce table1 output folders")
    ap.add_argument("--out", type=Path, required=True, help="merged folder")
    ap.add_argument("--seeds", action="store_true", help="one case over several layouts")
    a = ap.parse_args()
    if a.seeds:
        for r in merge_seeds(a.out, a.folders):
            print(f"{r['model']} {r['case']} seed {r['seed']}: {r['rmse_wall']} Pa")
        return
    cells = merge(a.out, a.folders)
    for c in cells:
        rm = c["rmse_wall"]
        print(f"{c['model']} {c['case']}: "
              f"{'unstable' if math.isnan(rm) else f'{rm:.2f} Pa'} ({c['commit']})")
    print(f"merged {len(cells)} cells into {a.out}")


if __name__ == "__main__":
    main()
