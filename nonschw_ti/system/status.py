"""Per-orbit status codes written by the kernels (and by the initial-state solver).

An orbit whose status is not ``OK`` is no longer advanced: its state is the last good one,
and every indicator computed for it is reported as NaN with the status beside it.
"""
from __future__ import annotations

import enum

import numpy as np


class Status(enum.IntEnum):
    OK = 0
    #: p_theta^2 < 0 at the requested start: outside the allowed region (never started).
    FORBIDDEN = 1
    #: plunged: the bracket of flow C went <= 0, or r <= 2 (horizon).
    CAPTURED = 2
    #: r grew beyond the escape radius.
    ESCAPED = 3
    #: theta left (0, pi): the orbit reached the symmetry axis, where the coordinates fail.
    AXIS = 4
    #: a non-finite number appeared in the state or in |H + 1/2|.
    NONFINITE = 5
    #: 1 + h(r) vanishes or is negative somewhere in r >= 2 (invalid deformation, never started).
    INVALID = 6

    @property
    def label(self) -> str:
        return self.name.lower().replace("nonfinite", "non-finite")


#: The status stored for an orbit that was not run (its tile is missing, or a refined map did not
#: compute it); no kernel writes it.
NOT_RUN = -1


def status_counts(codes: np.ndarray) -> dict[str, int]:
    """Count the status codes of a batch: ``{"ok": n0, "captured": n2, ...}`` (non-zero only)."""
    codes = np.asarray(codes).ravel()
    out: dict[str, int] = {}
    for s in Status:
        n = int(np.count_nonzero(codes == int(s)))
        if n:
            out[s.label] = n
    return out
