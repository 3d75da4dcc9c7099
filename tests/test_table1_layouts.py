"""Table 1 over layouts (jisph reproduce table1 --layouts): one ensemble per (model, case).

Tiny: 0.2 m × 0.1 m tank at dx = 2 cm, 2 layouts, 0.02 s (80 steps), float64. Checks the
bookkeeping against the members (mean, ddof-1 standard deviation), member 0 against the same
seed run alone, and the argument checks.
"""

import csv
import math

import numpy as np
import pytest
from notebook_runner import execute

from jisph.reproduce.table1 import run_case
from jisph.reproduce.table1_layouts import reproduce_layouts

KW = dict(dx=0.02, t_end=0.02, width=0.2)


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("layouts")
    summary = reproduce_layouts(out, n_layouts=2, models=("MODEL3",), cases=("CASE4",), **KW)
    with open(out / "layouts.csv") as f:
        members = list(csv.DictReader(f))
    return out, summary, members


def test_summary_is_the_members_statistics(result):
    out, summary, members = result
    assert [(r["model"], r["case"], r["status"]) for r in summary] == [("MODEL3", "CASE4", "ok")]
    wall = np.array([float(m["rmse_wall"]) for m in members])
    assert [int(m["seed"]) for m in members] == [0, 1]
    assert wall[0] != wall[1]  # the layouts differ
    assert math.isclose(summary[0]["mean_wall"], wall.mean(), rel_tol=1e-12)
    assert math.isclose(summary[0]["std_wall"], wall.std(ddof=1), rel_tol=1e-12)
    assert summary[0]["paper"] == 9.84
    for name in ("layouts_summary.csv", "layouts.md", "layouts.png", "manifest.json"):
        assert (out / name).exists()


def test_member_equals_its_single_run(result):
    _, _, members = result
    single = run_case("MODEL3", "CASE4", seed=0, **KW)
    assert abs(float(members[0]["rmse_wall"]) - single["rmse_wall"]) < 1e-8 * single["rmse_wall"]


def test_bad_arguments_are_named(tmp_path):
    with pytest.raises(ValueError, match="n_layouts"):
        reproduce_layouts(tmp_path, n_layouts=1, **KW)
    with pytest.raises(ValueError, match="regular"):
        reproduce_layouts(tmp_path, n_layouts=2, cases=("CASE1",), **KW)
    with pytest.raises(ValueError, match="MODEL9"):
        reproduce_layouts(tmp_path, n_layouts=2, models=("MODEL9",), **KW)


def test_a_failing_member_is_dropped_and_named(tmp_path, monkeypatch):
    """The ensemble is run again without the member that failed; the cell says which."""
    from jisph.ensemble import Ensemble
    from jisph.neighbours import DomainError

    real = Ensemble.run

    def run(self, t_end, **kw):
        if 1 in self.seeds:
            raise DomainError(f"member {self.seeds.index(1)}: particle 7 left the box")
        return real(self, t_end, **kw)

    monkeypatch.setattr(Ensemble, "run", run)
    summary = reproduce_layouts(tmp_path, n_layouts=3, models=("MODEL3",), cases=("CASE4",),
                                max_dropped=1, **KW)
    assert summary[0]["status"] == "ok" and summary[0]["n_ok"] == 2
    assert summary[0]["dropped"] == "seed 1: particle 7 left the box"
    with open(tmp_path / "layouts.csv") as f:
        assert [int(m["seed"]) for m in csv.DictReader(f)] == [0, 2]
    summary = reproduce_layouts(tmp_path, n_layouts=3, models=("MODEL3",), cases=("CASE4",),
                                max_dropped=0, **KW)
    assert summary[0]["status"] == "unstable" and "member 1" in summary[0]["error"]


def test_ensembles_notebook_runs():
    """notebooks/03_ensembles.ipynb ends with this file's Table 1 over two layouts."""
    execute("03_ensembles")
