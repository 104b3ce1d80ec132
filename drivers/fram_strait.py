"""Sea ice in Fram Strait between the real coasts of NE Greenland and Svalbard.

Floes seeded in the ocean at 85 % between the GSHHS coasts, the wide sample forcing,
one day (the ``fram_strait`` preset); prints the ice area flux through the 79 N gate
and writes ``<output>.h5`` and three figures.

    mpirun -n 2 python -m mpi4py drivers/fram_strait.py [--t-end 86400] [--set ...]
        (the same: mpirun -n 2 pdem run fram_strait ...)

The experiment lives in pdem/runs/fram_strait.py (its options: --help).
"""

import sys

import pdem.catch_signals  # noqa: F401  (first: hold a stop signal from the start)
from pdem.runs.fram_strait import main

if __name__ == "__main__":
    sys.exit(main())
