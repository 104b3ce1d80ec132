"""Paper §3.1 under each reading of contact.elastic: Figs 5-7 side by side, and a table.

The collision preset with contact.elastic = energy, linear and youngs; prints a
markdown table and writes docs/figures/collision_elastic.png. Serial, ~2 minutes.

    python drivers/collision_elastic.py [--output docs/figures/collision_elastic.png]
        (the same: pdem run collision_elastic ...)

The experiment lives in pdem/runs/collision_elastic.py (its options: --help).
"""

import sys

from pdem.runs.collision_elastic import main

if __name__ == "__main__":
    sys.exit(main())
