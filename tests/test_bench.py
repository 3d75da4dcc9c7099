"""jisph reproduce bench: the speed–accuracy grid writes its CSV and plot.

Also the regression test for a float32 hang: t_end = 0.005 s is not reachable by float32 sums of
Δt, and the driver used to loop forever one ulp short of it.
"""

import csv
import math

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
