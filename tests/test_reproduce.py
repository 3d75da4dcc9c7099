"""``jisph reproduce NAME`` for the scenes: each reproduction runs end to end at a toy size and
writes its table, figure and (where it keeps one) manifest; its scores are finite where the
run covered the reference and NaN where it did not."""

import csv
import json

import pytest

from jisph.cli import main


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_dam_break(tmp_path):
    out = tmp_path / "dam"
    assert main(["reproduce", "dam-break", "--lod", "8", "--T", "0.3", "--models", "MODEL1",
                 "--out", str(out)]) == 0
    (row,) = _rows(out / "dam_break.csv")
    assert row["model"] == "MODEL1" and row["status"] == "ok"
    assert row["preconditioner"] == "jacobi"  # what "auto" stands for at this size
    assert float(row["reached_T"]) == pytest.approx(0.3, abs=1e-3)
    assert float(row["front_err_koshizuka_oka"]) < 0.05  # the front has barely moved at T = 0.3
    z_end = float(_rows(out / "front_MODEL1.csv")[-1]["Z"])
    assert 1.01 < z_end < 1.2  # moving, behind the experiments' Z ≈ 1.11 at T = 0.38
    assert (out / "dam_break.png").stat().st_size > 0 and (out / "front_MODEL1.csv").exists()
    assert json.loads((out / "manifest.json").read_text())["lod"] == 8


def test_square_patch(tmp_path):
    out = tmp_path / "patch"
    assert main(["reproduce", "square-patch", "--quick", "--models", "MODEL4",
                 "--resolutions", "10", "--set", "alpha_ds=0.8", "--out", str(out)]) == 0
    (row,) = _rows(out / "square_patch.csv")
    assert row["model"] == "MODEL4" and row["l_over_dx"] == "10"
    assert 0.0 < float(row["rel_err"]) < 0.25
    assert (out / "square_patch_pc.png").exists() and (out / "square_patch_details.csv").exists()


def test_floating_cylinder(tmp_path):
    out = tmp_path / "cyl"
    assert main(["reproduce", "floating-cylinder", "--dx", "0.01905", "--t-end", "0.02",
                 "--width", "0.6", "--depth", "0.25", "--models", "MODEL1",
                 "--out", str(out)]) == 0
    (row,) = _rows(out / "floating_cylinder.csv")
    assert row["model"] == "MODEL1"
    assert row["extremum1_err_rel"] == "nan"  # 0.02 s holds no extremum of the decay
    assert (out / "heave_MODEL1.npz").exists() and (out / "floating_cylinder.png").exists()


def test_bad_options_are_named(capsys):
    assert main(["reproduce", "floating-cylinder", "--dx", "0.0381", "--depth", "0.2",
                 "--models", "MODEL1", "--t-end", "0.01"]) == 2
    assert "depth" in capsys.readouterr().err


def test_the_experiment_scripts_are_the_cli():
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).parents[1] / "experiments" / "dam_break.py"
    out = subprocess.run([sys.executable, str(script), "--help"], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0 and "jisph reproduce dam-break" in out.stdout
    assert "--lod" in out.stdout


def test_table1_cells_run_apart_merge_into_one_table(tmp_path):
    """experiments/table1_merge.py: cells reproduced one per call become one table (model,
    case order), the failed cell named with its time, every cell's commit kept."""
    import importlib.util
    from pathlib import Path

    import numpy as np

    spec = importlib.util.spec_from_file_location(
        "table1_merge", Path(__file__).parents[1] / "experiments" / "table1_merge.py")
    merge = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(merge)
    cells = [("MODEL4", "CASE3", "8.3631", "ok", "", "abc"),
             ("MODEL2", "CASE2", "nan", "unstable",
              "particle 814 is outside the box at step 2000, t = 0.5 s; enlarge", "def")]
    folders = []
    for model, case, rmse, status, error, commit in cells:
        d = tmp_path / f"{model}_{case}"
        (d / "series").mkdir(parents=True)
        (d / "table1.csv").write_text(f"model,case,rmse_wall,rmse_probe\n{model},{case},{rmse},"
                                      f"{rmse}\n")
        (d / "table1_diagnostics.csv").write_text(
            f"model,case,status,n,wall_s,error\n{model},{case},{status},4739,12.5,\"{error}\"\n")
        (d / "manifest.json").write_text(json.dumps({
            "command": f"jisph reproduce table1 --models {model}", "commit": commit,
            "machine": "test", "date": "2026-01-01T00:00:00+00:00", "width": 1.0,
            "dx": 0.005, "t_end": 1.0, "dtype": "float64", "layout": "relaxed", "seed": 0}))
        if status == "ok":
            t = np.linspace(0.0, 1.0, 11)
            np.savetxt(d / "series" / f"{model}_{case}.csv",
                       np.column_stack([t, 1000 + t, 1000 + t, 1000 + 0 * t]), delimiter=",",
                       header="t_s,p_wall_Pa,p_probe_Pa,p_theory_Pa", comments="")
        folders.append(d)
    out = tmp_path / "merged"
    merge.merge(out, folders)
    rows = _rows(out / "table1.csv")
    assert [(r["model"], r["case"]) for r in rows] == [("MODEL2", "CASE2"), ("MODEL4", "CASE3")]
    assert float(rows[1]["rmse_wall"]) == 8.3631
    md = (out / "table1.md").read_text()
    assert "unstable by t = 0.50 s (not measurable)" in md and "8.36 / 8.36 (12.11)" in md
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["commits_by_cell"] == {"MODEL2 CASE2": "def", "MODEL4 CASE3": "abc"}
    assert (out / "table1_pressure.png").exists() and (out / "series" / "MODEL4_CASE3.csv").exists()
    folders[1].joinpath("manifest.json").write_text(
        folders[1].joinpath("manifest.json").read_text().replace('"dx": 0.005', '"dx": 0.01'))
    with pytest.raises(ValueError, match="different settings"):
        merge.merge(tmp_path / "bad", folders)
