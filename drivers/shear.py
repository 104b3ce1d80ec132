"""Paper §3.3, the main job: leads and ridges in a frozen cover under a shear wind.

A 100 km cover of 1,000 Voronoi floes frozen together, walls left and right, a
shear wind of +-10 m/s, bond strength 50 kPa, 10,000 s (the ``shear`` preset);
``--sweep`` runs the paper's five strengths, ``--seeds N`` ensembles of N fields.
Writes ``<output>.h5`` and Figs 12-14 and prints the summary.

    mpirun -n 2 python -m mpi4py drivers/shear.py [--sweep] [--seeds 5] [--t-end 10000]
        [--set bond.sigma_n=70e3]        (the same: mpirun -n 2 pdem run shear ...)

The experiment lives in pdem/runs/shear.py (its options: --help).
"""

import sys

import pdem.catch_signals  # noqa: F401  (first: hold a stop signal from the start)
from pdem.runs.shear import main

if __name__ == "__main__":
    sys.exit(main())
