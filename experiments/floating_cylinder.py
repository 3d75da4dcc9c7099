"""``jisph reproduce floating-cylinder`` as a script: the same options (``--help``); the
reproduction itself is :mod:`jisph.reproduce.floating_cylinder`."""

import sys

from jisph.reproduce.floating_cylinder import main

if __name__ == "__main__":
    sys.exit(main())
