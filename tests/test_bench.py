"""jisph reproduce: the speed–accuracy grid and Table 1 write their CSV, plots and manifest.

Also the regression test for a float32 hang: t_end = 0.005 s is not reachable by float32 sums of
Δt, and the driver used to loop forever one ulp short of it.
"""

import csv
import json
import math

import numpy as np
import pytest

from jisph.cli import main


def test_bench_cli_writes_csv_and_plot(tmp_path):
    rc = main(["reproduce", "bench", "--resolutions", "10", "--models", "MODEL1", "--dtypes",
               "float32",
               "--t-og", "0.005", "--t-omega", "0.02", "--width", "0.2", "--out", str(tmp_path)])
    assert rc == 0
    rows = list(csv.DictReader(open(tmp_path / "speed_accuracy.csv")))
    assert {r["scene"] for r in rows} == {"oscillating-gravity", "square-patch"}
    for r in rows:
        assert r["status"] == "ok"
        assert float(r["steps_per_s"]) > 0 and float(r["particle_steps_per_s"]) > 0
        assert float(r["cg_mean"]) >= 1
        assert math.isfinite(float(r["error"]))
    og = next(r for r in rows if r["scene"] == "oscillating-gravity")
    assert float(og["error"]) < 0.1 * 1000 * 9.81 * 0.1  # RMSE of the first 20 steps, Pa
    assert (tmp_path / "speed_accuracy.png").stat().st_size > 0


def test_bench_rejects_bad_resolution(capsys):
    assert main(["reproduce", "bench", "--resolutions", "2"]) == 2
    assert "resolutions" in capsys.readouterr().err


def test_reproduce_table1_writes_its_table_series_and_manifest(tmp_path):
    rc = main(["reproduce", "table1", "--dx", "0.02", "--t-end", "0.01", "--width", "0.2",
               "--models", "MODEL1", "--cases", "CASE3", "--seed", "3", "--preconditioner",
               "jacobi", "--out", str(tmp_path)])
    assert rc == 0
    rows = list(csv.DictReader(open(tmp_path / "table1.csv")))
    assert [(r["model"], r["case"]) for r in rows] == [("MODEL1", "CASE3")]
    diagnostics = list(csv.DictReader(open(tmp_path / "table1_diagnostics.csv")))
    assert diagnostics[0]["preconditioner"] == "jacobi"
    assert 0 < float(rows[0]["rmse_wall"]) < 0.1 * 1000 * 9.81 * 0.1
    series = np.loadtxt(tmp_path / "series" / "MODEL1_CASE3.csv", delimiter=",", skiprows=1)
    assert series.shape[1] == 4 and series[-1, 0] == pytest.approx(0.01)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["command"].startswith("jisph reproduce table1") and manifest["dx"] == 0.02
    assert manifest["seed"] == 3 and manifest["preconditioner"] == ["jacobi"]


def test_reproduce_table1_refuses_a_preconditioner_for_layouts(tmp_path):
    with pytest.raises(SystemExit, match="--preconditioner does not apply with --layouts"):
        main(["reproduce", "table1", "--layouts", "2", "--preconditioner", "two-level",
              "--out", str(tmp_path)])


def test_reproduce_table1_rejects_a_negative_seed(tmp_path, capsys):
    assert main(["reproduce", "table1", "--seed", "-1", "--out", str(tmp_path)]) == 2
    assert "seed = -1 must be an integer >= 0" in capsys.readouterr().err
