"""``jisph reproduce floating-cylinder`` as a script, with the same options (``--help``); the
reproduction itself is :func:`jisph.reproduce.floating_cylinder.reproduce`."""

import sys

from jisph.cli.reproduce import main

if __name__ == "__main__":
    sys.exit(main("floating-cylinder"))
