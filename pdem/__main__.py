"""``python -m pdem``: the pdem command (pdem.command)."""

import sys

from pdem.command import main

if __name__ == "__main__":
    sys.exit(main())
