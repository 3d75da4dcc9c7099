"""Execute the notebooks in place (nbclient, kernel python3), so that the stored copies carry
their outputs and figures; the tests re-execute them (tests/notebook_runner.py) and fail on an
error.

    python experiments/execute_notebooks.py              # all of notebooks/
    python experiments/execute_notebooks.py notebooks/01_quickstart.ipynb
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import nbclient
import nbformat

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("paths", nargs="*", type=Path, help="notebooks (default: notebooks/*.ipynb)")
    p.add_argument("--timeout", type=int, default=600, help="per-cell limit [s] (default 600)")
    args = p.parse_args()
    paths = args.paths or sorted((ROOT / "notebooks").glob("*.ipynb"))
    for path in paths:
        nb = nbformat.read(path, as_version=4)
        t0 = time.perf_counter()
        nbclient.NotebookClient(nb, kernel_name="python3", timeout=args.timeout,
                                resources={"metadata": {"path": str(path.parent)}}).execute()
        nbformat.write(nb, path)
        print(f"{path.name}: executed in {time.perf_counter() - t0:.0f} s", flush=True)


if __name__ == "__main__":
    main()
