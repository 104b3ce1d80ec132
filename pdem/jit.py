"""Numba's one-time compilation of the kernels, said before it happens.

The kernels (pdem/kernels/) are compiled on their first call and cached on disk
(``cache=True``: ``__pycache__`` beside them, or NUMBA_CACHE_DIR), so the first run
after an install or a change of the kernels pauses for about 10 s. :func:`notice`
says so once per process, at INFO on the ``pdem.jit`` logger, when the cache of the
kernels is not on disk yet.
"""

from __future__ import annotations

import logging
import os

__all__ = ["cached", "notice"]

_said = False


def cached() -> bool:
    """Whether Numba's cache of the step's kernels is on disk (the index file of
    pdem.kernels.integrate.leapfrog, which every run calls; Numba's own locator).
    True when that cannot be told."""
    try:
        from pdem.kernels.integrate import leapfrog

        return os.path.exists(leapfrog._cache._cache_file._index_path)
    except Exception:  # a Numba without these internals: say nothing
        return True


def notice() -> None:
    """Once per process: an INFO line (logger pdem.jit) that the kernels are being
    compiled, when their cache is not on disk."""
    global _said
    if _said:
        return
    _said = True
    if not cached():
        logging.getLogger(__name__).info(
            "compiling pdem's Numba kernels: the first run after an install (or a change "
            "of pdem/kernels/) takes about 10 s longer; later runs load them from the cache")
