"""``jisph reproduce square-patch`` as a script: the same options (``--help``); the reproduction
itself is :mod:`jisph.reproduce.square_patch`."""

import sys

from jisph.reproduce.square_patch import main

if __name__ == "__main__":
    sys.exit(main())
