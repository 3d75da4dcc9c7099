import sys

from jisph.cli import main

sys.exit(main())
