"""Executing a notebook top to bottom (nbclient, kernel python3), for the tests.

A notebook is executed by the test file whose compiled functions it shares: its kernel loads
them from the persistent compilation cache (tests/conftest.py) instead of compiling them again,
which it can only do once that file's tests have compiled them on the same worker. NOTEBOOKS maps
each notebook to that file (tests/test_notebooks.py checks the map covers every notebook).
"""

import time
from pathlib import Path

import nbformat

DIR = Path(__file__).resolve().parents[1] / "notebooks"

NOTEBOOKS = {
    "01_quickstart": "test_notebooks.py",
    "02_calibrate_alpha": "test_calibrate.py",  # the twin experiment of that file
    "03_ensembles": "test_table1_layouts.py",  # its Table 1 over layouts is that file's
}


def execute(stem: str) -> float:
    """Run notebooks/<stem>.ipynb; raise if a cell fails; return the wall time [s]."""
    import nbclient

    path = DIR / f"{stem}.ipynb"
    nb = nbformat.read(path, as_version=4)
    # the per-cell timeout is generous so that a loaded CI machine does not fail them spuriously
    client = nbclient.NotebookClient(nb, kernel_name="python3", timeout=240,
                                     resources={"metadata": {"path": str(path.parent)}})
    t0 = time.perf_counter()
    client.execute()
    elapsed = time.perf_counter() - t0
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors, errors
    print(f"{path.name}: {elapsed:.1f} s")
    return elapsed
