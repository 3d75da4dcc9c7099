"""Reproductions of the paper's results and the speed–accuracy grid, behind
``jisph reproduce NAME``: :mod:`jisph.reproduce.table1` (docs/method.md §9.1) and
:mod:`jisph.reproduce.bench`."""
