"""Reproductions of the paper's results and the speed–accuracy grid, behind
``jisph reproduce NAME``: :mod:`jisph.reproduce.table1` (docs/method.md §9.1),
:mod:`jisph.reproduce.square_patch` (§9.2), :mod:`jisph.reproduce.floating_cylinder` (§9.3),
:mod:`jisph.reproduce.dam_break` (§9.4) and :mod:`jisph.reproduce.bench`."""
