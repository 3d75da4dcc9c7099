"""``jisph reproduce dam-break`` as a script: the same options (``--help``); the reproduction
itself is :mod:`jisph.reproduce.dam_break`."""

import sys

from jisph.reproduce.dam_break import main

if __name__ == "__main__":
    sys.exit(main())
