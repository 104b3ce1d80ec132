"""Work arrays reused from step to step, so that a step does not allocate."""

import numpy as np

#: A grown array gets n // GROWTH_DIVISOR spare rows.
GROWTH_DIVISOR = 8


class Workspace:
    """Named arrays that grow (never shrink) to the size asked for, plus an eighth."""

    def __init__(self) -> None:
        self._a: dict[str, np.ndarray] = {}

    def get(self, name: str, n: int, dtype=np.float64, cols: int | None = None) -> np.ndarray:
        """Array `name` with at least n rows (and `cols` columns), grown to n + n // 8
        when short (room for the step-to-step drift of the pair counts, little memory
        idle); its contents are whatever the last user left."""
        a = self._a.get(name)
        if a is None or a.shape[0] < n:
            rows = max(n + n // GROWTH_DIVISOR, 16)
            a = np.zeros((rows, cols) if cols else rows, dtype=dtype)
            self._a[name] = a
        return a
