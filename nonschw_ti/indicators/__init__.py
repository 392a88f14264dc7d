"""Chaos indicators: the contract (``contract``), one module per indicator and their registry.

Carriers (choose one with ``indicator=``): ``two_particle`` (the paper's FLI), ``tangent_map``
(FLI, lambda and MEGNO from the exact tangent map). Observers (run with any carrier that gives
what they read): ``sup_fli``. Also the Poincare ``section`` (an event in the kernel) and
``reading`` (threshold classification, transitions along a scan).

A new indicator is one module with an ``INDICATOR`` row and one entry in ``REGISTRY``.
"""
from __future__ import annotations

from ..errors import NonschwError, did_you_mean
from . import sup_fli, tangent_map, two_particle
from .contract import PLAIN, HookContext, Hooks, Indicator
from .reading import FLI_THRESHOLD, classify, reading, transitions
from .section import POINT_COLS, Section, SectionPoints

#: Every indicator by name, carriers and observers.
REGISTRY: dict[str, Indicator] = {ind.name: ind for ind in (two_particle.INDICATOR, tangent_map.INDICATOR,
                                                              sup_fli.INDICATOR)}
#: The FLI methods (carriers) a run can choose.
METHODS: tuple[str, ...] = tuple(name for name, ind in REGISTRY.items() if ind.role == "carrier")


def carrier(name: str | None) -> Indicator:
    """The carrier called ``name`` (None: plain stepping); unknown names get the nearest one."""
    if name is None:
        return PLAIN
    ind = REGISTRY.get(name)
    if ind is None or ind.role != "carrier":
        raise NonschwError(f"unknown FLI method {name!r}{did_you_mean(name, METHODS)}; allowed: {', '.join(METHODS)}")
    return ind


def observers_for(carrier_row: Indicator) -> tuple[Indicator, ...]:
    """Every registered observer that ``carrier_row`` provides the inputs of, in registry order."""
    return tuple(ind for ind in REGISTRY.values()
                 if ind.role == "observer" and set(ind.requires) <= set(carrier_row.outputs))


def outputs_of(name: str | None) -> tuple[str, ...]:
    """The per-orbit outputs a run with carrier ``name`` produces (its own and its observers')."""
    row = carrier(name)
    return row.outputs + tuple(o for ob in observers_for(row) for o in ob.outputs)


__all__ = ["FLI_THRESHOLD", "HookContext", "Hooks", "Indicator", "METHODS", "PLAIN", "POINT_COLS", "REGISTRY",
           "Section", "SectionPoints", "carrier", "classify", "observers_for", "outputs_of", "reading", "transitions"]
