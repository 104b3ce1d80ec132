"""ContactTable: persistent per-contact state keyed by sorted global-id pairs.

State columns (``STATE``): the ridged volume V_p (m^3) of the ridging branch
that the floes still hold as overlap, the accumulated tangential displacement
(δ_x, δ_y) (m) of the Mindlin spring, the closing speed at the contact's first
step (m/s) that the approach bound holds while the contact lasts
(pdem.kernels.forces._held_speed), and the ridged volume already moved into the
floes' thickness (m^3; contact.ridged_ice = thickness, pdem.ridging), which still
hardens the contact.
A contact exists while its floes overlap; its state is carried from step to
step by key, and dropped when the overlap ends.
"""

import numpy as np

from pdem.kernels.pairtable import carry_state
from pdem.workspace import GROWTH_DIVISOR

#: State columns of a contact.
STATE = ("ridged_volume", "slip_x", "slip_y", "onset_speed", "consolidated_volume")
VP, DSX, DSY, ONSET, VRC = range(len(STATE))


class ContactTable:
    """Keys (gid_a < gid_b, or floe gid and wall index) and state, sorted by key.
    ncol: state columns (STATE's; land contacts keep more, pdem.landcontact)."""

    def __init__(self, capacity: int = 256, ncol: int = len(STATE)) -> None:
        self.n = 0
        self.key_a = np.zeros(capacity, dtype=np.int64)
        self.key_b = np.zeros(capacity, dtype=np.int64)
        self.state = np.zeros((capacity, ncol))
        self._spare_state = np.zeros((capacity, ncol))

    def _reserve(self, n: int) -> None:
        if n > self.key_a.shape[0]:
            cap = max(n + n // GROWTH_DIVISOR, 16)
            for name in ("key_a", "key_b"):
                new = np.zeros(cap, dtype=np.int64)
                new[: self.n] = getattr(self, name)[: self.n]
                setattr(self, name, new)
            ncol = self.state.shape[1]
            st = np.zeros((cap, ncol))
            st[: self.n] = self.state[: self.n]
            self.state = st
            self._spare_state = np.zeros((cap, ncol))

    def update(self, key_a: np.ndarray, key_b: np.ndarray, n: int) -> int:
        """Make the first n (sorted) keys the table; state carried by key, zero for new
        contacts. Returns the number of contacts that continue from the last step."""
        self._reserve(n)
        kept = carry_state(self.key_a, self.key_b, self.state, self.n, key_a, key_b, n,
                           self._spare_state)
        self.state, self._spare_state = self._spare_state, self.state
        self.key_a[:n] = key_a[:n]
        self.key_b[:n] = key_b[:n]
        self.n = n
        return kept

    def load(self, key_a: np.ndarray, key_b: np.ndarray, state: np.ndarray) -> None:
        """Replace the table by these rows (sorted by key; e.g. from a checkpoint)."""
        n = len(key_a)
        self.n = 0
        self._reserve(n)
        self.key_a[:n] = key_a
        self.key_b[:n] = key_b
        self.state[:n] = state
        self.n = n

    def column(self, k: int) -> np.ndarray:
        """A contiguous copy of state column k of the current contacts."""
        return np.ascontiguousarray(self.state[: self.n, k])
