"""The notebooks are stored executed, and each executes top to bottom without an error.

Each is sized to run in under a minute on a 2-core CPU (compile included). Each is executed by
the test file that compiles what it uses (tests/notebook_runner.py): 01_quickstart here.
"""

from pathlib import Path

import nbformat
import pytest
from notebook_runner import NOTEBOOKS, execute

pytest.importorskip("nbclient")

PATHS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def test_notebooks_exist_and_each_is_executed_by_a_test_file():
    names = {p.stem for p in PATHS}
    assert {"01_quickstart", "02_calibrate_alpha", "03_ensembles"} <= names
    assert set(NOTEBOOKS) == names  # every notebook is executed somewhere
    tests = Path(__file__).parent
    for stem, where in NOTEBOOKS.items():
        assert f'execute("{stem}")' in (tests / where).read_text(), (stem, where)


@pytest.mark.parametrize("path", PATHS, ids=[p.stem for p in PATHS])
def test_notebooks_are_stored_executed(path):
    """Readers see the results without running them (experiments/execute_notebooks.py): every
    code cell was run, none failed, and the figures are there."""
    nb = nbformat.read(path, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(c.get("execution_count") for c in code)
    outputs = [o for c in code for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    assert any("image/png" in o.get("data", {}) for o in outputs)


def test_quickstart_notebook_runs():
    execute("01_quickstart")
