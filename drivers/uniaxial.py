"""Paper §3.2: ridging of a packed field driven by a uniform wind against the lower wall.

1,000 Voronoi floes in a 100 km basin with four walls under a 5 m/s wind toward the
lower wall for 14,000 s (the ``ridging`` preset); writes ``<output>.h5`` and Figs
9-10 and prints the ridge counts; ``--seeds N`` runs an ensemble.

    mpirun -n 2 python -m mpi4py drivers/uniaxial.py [--t-end 14000] [--seeds 5] [--set ...]
        (the same: mpirun -n 2 pdem run ridging ...)

The experiment lives in pdem/runs/uniaxial.py (its options: --help).
"""

import sys

import pdem.catch_signals  # noqa: F401  (first: hold a stop signal from the start)
from pdem.runs.uniaxial import main, nearest_snapshots, wanted_times  # noqa: F401  (tests use them)

if __name__ == "__main__":
    sys.exit(main())
