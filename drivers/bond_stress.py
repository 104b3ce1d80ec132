"""Why the §3.3 cover breaks as it does: the strength its bonds would need.

The ``shear`` case with unbreakable bonds, for each bond damping ratio given:
the fraction of bonds whose need exceeds each of the paper's strengths; writes
``<output>.png``. One rank.

    python drivers/bond_stress.py [--t-end 1600] [--damping 0 1] [--set KEY=VALUE]
        (the same: pdem run bond_stress ...)

The experiment lives in pdem/runs/bond_stress.py (its options: --help).
"""

import sys

from pdem.runs.bond_stress import main

if __name__ == "__main__":
    sys.exit(main())
