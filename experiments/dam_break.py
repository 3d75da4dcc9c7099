"""``jisph reproduce dam-break`` as a script, with the same options (``--help``); the
reproduction itself is :func:`jisph.reproduce.dam_break.reproduce`."""

import sys

from jisph.cli.reproduce import main

if __name__ == "__main__":
    sys.exit(main("dam-break"))
