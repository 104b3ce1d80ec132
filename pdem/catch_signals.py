"""Importing this module catches SIGTERM, SIGINT and SIGUSR1 from then on (pdem.stop).

Every driver imports it first, so that a stop signal that arrives while a run is
still importing, compiling or setting up is held until the run can act on it
(status 75) instead of killing the process (status 143)::

    import pdem.catch_signals  # noqa: F401  (first: hold a stop signal from the start)
"""

from pdem import stop

stop.install()
