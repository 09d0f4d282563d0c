"""``python -m mjcbf``: the command line."""

import sys

from mjcbf.app.cli import main

if __name__ == "__main__":  # not when a spawned worker re-imports the main module
    sys.exit(main())
