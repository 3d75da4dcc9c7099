"""``jisph reproduce table1`` as a script, with the same options (``--help``; ``--quick`` for a
short check); the reproduction itself is :mod:`jisph.reproduce.table1`."""

import sys

from jisph.cli.reproduce import main

if __name__ == "__main__":
    sys.exit(main("table1"))
