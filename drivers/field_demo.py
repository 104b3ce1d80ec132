"""Build a Voronoi floe field and look at it: pairs, contacts, frozen faces.

The basin's floe field of a configuration (default: the ``shear`` preset), its
candidate pairs, contacts and shared edges; every rank builds it and the ranks check
that their copies agree to the last bit; prints a summary and draws the field.

    mpirun -n 2 python -m mpi4py drivers/field_demo.py [--config FILE] [--set key=value ...]
        (the same: mpirun -n 2 pdem run field_demo ...)

The experiment lives in pdem/runs/field_demo.py (its options: --help).
"""

import sys

from pdem.runs.field_demo import main

if __name__ == "__main__":
    sys.exit(main())
