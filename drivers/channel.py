"""Subzero.jl's tutorial channel: periodic in x, walls in y, two islands, a shear current.

300 floes at 50 % in a 200 km x 100 km channel around two islands for 3.5 days (the
``channel`` preset); writes ``<output>.h5`` and ``<output>_channel.png`` and prints
the drift, the island contacts and the seam crossings.

    mpirun -n 2 python -m mpi4py drivers/channel.py [--t-end 300000] [--set ...]
        (the same: mpirun -n 2 pdem run channel ...)

The experiment lives in pdem/runs/channel.py (its options: --help).
"""

import sys

import pdem.catch_signals  # noqa: F401  (first: hold a stop signal from the start)
from pdem.runs.channel import main, seam_crossings, unwrapped_x  # noqa: F401  (tests use them)

if __name__ == "__main__":
    sys.exit(main())
