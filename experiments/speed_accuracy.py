"""``jisph reproduce bench`` as a script, with the same options (``--help``; ``--quick`` for a
short check); the reproduction itself is :mod:`jisph.reproduce.bench`."""

import sys

from jisph.cli.reproduce import main

if __name__ == "__main__":
    sys.exit(main("bench"))
