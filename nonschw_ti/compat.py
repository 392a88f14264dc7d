"""The older spellings the package still takes, in one place, each with the release that drops it.

``SHIMS`` is the table: a shim's name, what it takes, the version whose spelling it is, the
version that brought its replacement, the release that will remove it, and what to write
instead. The code that still takes an old spelling calls ``used(name)`` where it does, which
warns once per process (``DeprecationWarning``: Python shows it for code run as a script or in a
notebook, pytest in its summary) and then goes on as before; a result never depends on it.
"""
from __future__ import annotations

import dataclasses
import sys
import warnings


@dataclasses.dataclass(frozen=True)
class Shim:
    """One older spelling (the module doc)."""

    name: str
    what: str
    since: str  # the version whose spelling it is
    replaced: str  # the version that brought its replacement
    removal: str  # the release that will no longer take it
    instead: str


SHIMS: dict[str, Shim] = {s.name: s for s in (
    Shim("stop_at_fli", "propagate(..., stop_at_fli=X) and integrate(..., stop_at_fli=X)", "0.2", "0.3", "1.0",
         "stop_at=X (any indicator with a reading: FLI, SALI, GALI_2)"),
    Shim("wide_companions", "aux companions of more columns than the indicator's (deviation vectors as (N, 5))",
         "0.1", "0.2", "1.0", "aux of (N, aux_width) columns: (N, 4K) for K deviation vectors"),
    Shim("start_without_system", "an indicator whose start(state, params, d0) takes no system= (runs on the "
         "paper's metric only)", "0.2", "0.3", "1.0", "start(state, params, d0, system=None)"),
)}
_warned: set[str] = set()


def used(name: str) -> None:
    """Say once per process that the older spelling ``name`` (a row of ``SHIMS``) was used."""
    shim = SHIMS[name]
    if name in _warned:
        return
    _warned.add(name)
    frame, level = sys._getframe(1), 2  # (attributed to the first caller outside the package: the user's
    while frame is not None and frame.f_globals.get("__name__", "").partition(".")[0] == "nonschw_ti":  # line,
        frame, level = frame.f_back, level + 1  # which Python's default filters then show)
    warnings.warn(f"{shim.what}: the spelling of {shim.since}, replaced in {shim.replaced}, is taken until "
                  f"{shim.removal}; write {shim.instead}", DeprecationWarning, stacklevel=level)
