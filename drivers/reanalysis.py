"""A loose floe field in Fram Strait driven by gridded reanalysis-style forcing files.

200 floes under the ERA5-like wind and CMEMS-like current samples (the
``reanalysis`` preset; ``--preset reanalysis_soft`` with steps of 10 s); writes
``<output>.h5``, the drift and speed figures and prints the drift summary.

    mpirun -n 2 python -m mpi4py drivers/reanalysis.py [--preset reanalysis_soft]
        [--t-end 21600] [--set ...]        (the same: mpirun -n 2 pdem run reanalysis ...)

The experiment lives in pdem/runs/reanalysis.py (its options: --help).
"""

import sys

import pdem.catch_signals  # noqa: F401  (first: hold a stop signal from the start)
from pdem.runs.reanalysis import main

if __name__ == "__main__":
    sys.exit(main())
