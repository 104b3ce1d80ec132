"""A winter Fram Strait run with breakable floes and refreezing (issue 19).

The ``fram_winter`` preset: fram_strait's floes and coasts in a 300 km box along the
Greenland coast under the winter sample forcing (two lows, t2m), every floe a cluster
of bonded 2 km grains that crack in tension and shear and crush in compression,
refreezing at the forcing's air temperature, 3 days; prints the bonds broken and
welded and the floe-size exponent, and writes ``<output>.h5``, ``<output>_fsd.png``
and ``<output>_split.png``.

    mpirun -n 2 python -m mpi4py drivers/fram_winter.py [--t-end 259200] [--set ...]
        (the same: mpirun -n 2 pdem run fram_winter ...)

The experiment lives in pdem/runs/fram_winter.py (its options: --help).
"""

import sys

import pdem.catch_signals  # noqa: F401  (first: hold a stop signal from the start)
from pdem.runs.fram_winter import main

if __name__ == "__main__":
    sys.exit(main())
