"""``jisph reproduce square-patch`` as a script, with the same options (``--help``); the
reproduction itself is :func:`jisph.reproduce.square_patch.reproduce`."""

import sys

from jisph.cli.reproduce import main

if __name__ == "__main__":
    sys.exit(main("square-patch"))
