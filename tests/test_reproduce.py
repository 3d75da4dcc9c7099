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
