"""Paper §3.1: two 20 km square floes collide head-on; ridging force and kinetic energy.

Both of the paper's plastic stiffnesses, k_np = 10 and 5e5 N/m^3 (the ``collision``
preset); writes one HDF5 file per case and Figs 5-7.

    python drivers/collision.py [--t-end 40] [--set contact.k_np=10] [--quiet]
        (the same: pdem run collision ...)

The experiment lives in pdem/runs/collision.py (its options: --help).
"""

import sys

import pdem.catch_signals  # noqa: F401  (first: hold a stop signal from the start)
from pdem.runs.collision import main

if __name__ == "__main__":
    sys.exit(main())
