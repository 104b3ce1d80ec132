"""A winter Fram Strait run with breakable floes and refreezing (issue 19).

The ``fram_winter`` preset: fram_strait's floes, coasts and forcing in a 300 km box
along the Greenland coast, every floe a cluster of bonded 2 km grains, refreezing at
-20 degC, 8 h; prints the bonds broken and welded and the floe-size exponent, and
writes ``<output>.h5``, ``<output>_fsd.png`` and ``<output>_split.png``.

    mpirun -n 2 python -m mpi4py drivers/fram_winter.py [--t-end 28800] [--set ...]
        (the same: mpirun -n 2 pdem run fram_winter ...)

The experiment lives in pdem/runs/fram_winter.py (its options: --help).
"""

import sys

import pdem.catch_signals  # noqa: F401  (first: hold a stop signal from the start)
from pdem.runs.fram_winter import main

if __name__ == "__main__":
    sys.exit(main())
