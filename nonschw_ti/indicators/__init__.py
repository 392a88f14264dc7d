"""Chaos indicators: the contract (``contract``), one module per indicator and their registry.

Carriers (choose one with ``indicator=``): ``two_particle`` (the paper's FLI), ``tangent_map``
(FLI, lambda and MEGNO from the exact tangent map), ``sali`` (SALI), ``gali`` (GALI_2..4) and
``spectrum`` (the four Lyapunov exponents), the last three on K deviation vectors, and ``rem``
(the reversibility error: a run and its return, no companion). Observers
(run with any carrier that gives what they read): ``sup_fli``. Also the Poincare ``section`` (an event in the kernel) and
``reading`` (threshold classification, transitions along a scan).

A new indicator is one module with an ``INDICATOR`` row (its outputs declared there, ``Output``)
and one entry in ``REGISTRY`` (``register`` checks that its outputs can be stored).

Importing this package does not import Taichi: an indicator module imports it only where it
builds its hooks (``contract``), and the section event is imported on first use.
"""
from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

from .._lazy import lazy_names
from ..errors import NonschwError, did_you_mean
from . import gali, rem, sali, spectrum, sup_fli, tangent_map, two_particle
from .contract import LEGACY_FIELDS, PLAIN, HookContext, Hooks, Indicator, Output
from .reading import FLI_THRESHOLD, classify, reading, transitions

if TYPE_CHECKING:  # imported on first use (``_lazy``): the section event holds Taichi functions
    from .section import POINT_COLS, Section, SectionPoints

__getattr__, __dir__, _ = lazy_names(__name__, __file__)

#: Every indicator by name, carriers and observers.
REGISTRY: dict[str, Indicator] = {ind.name: ind for ind in (two_particle.INDICATOR, tangent_map.INDICATOR,
                                                              sali.INDICATOR, gali.INDICATOR, spectrum.INDICATOR,
                                                              rem.INDICATOR, sup_fli.INDICATOR)}
#: The FLI methods (carriers) a run can choose.
METHODS: tuple[str, ...] = tuple(name for name, ind in REGISTRY.items() if ind.role == "carrier")


def carrier(name: str | None) -> Indicator:
    """The carrier called ``name`` or one of its ``aliases`` (None: plain stepping); unknown names
    get the nearest one."""
    if name is None:
        return PLAIN
    ind = REGISTRY.get(name) or next((r for r in REGISTRY.values() if name in r.aliases), None)
    if ind is None or ind.role != "carrier":
        methods = tuple(r.name for r in REGISTRY.values() if r.role == "carrier")
        raise NonschwError(f"unknown indicator method {name!r}{did_you_mean(name, methods)}; allowed: "
                           f"{', '.join(methods)}")
    return ind


@dataclasses.dataclass(frozen=True)
class Plan:
    """A run's indicator choice, resolved once: its carrier, the observers that run with it and
    their accumulator columns (``layout``: each row with its first column)."""

    carrier: Indicator
    observers: tuple[Indicator, ...]
    layout: tuple[tuple[Indicator, int], ...]
    width: int

    @property
    def rows(self) -> tuple[Indicator, ...]:
        return (self.carrier, *self.observers)

    @property
    def outputs(self) -> tuple[str, ...]:
        """The names of the per-orbit outputs the run produces (the carrier's, then its observers')."""
        return tuple(name for row in self.rows for name in row.output_names)

    @property
    def key(self) -> tuple:
        """What a kernel built for it depends on (the rows by name)."""
        return (self.carrier.name, tuple(row.name for row in self.observers))


_PLANS: dict = {}


def plan(name: str | None) -> Plan:
    """The ``Plan`` of carrier ``name`` (None: plain stepping), made once per registry."""
    key = (name, tuple((n, id(row)) for n, row in REGISTRY.items()))
    if key not in _PLANS:
        row = carrier(name)
        observers = observers_for(row)
        layout, offset = [], 0
        for r in (row, *observers):
            layout.append((r, offset))
            offset += len(r.columns)
        _PLANS[key] = Plan(row, observers, tuple(layout), offset)
    return _PLANS[key]


def observers_for(carrier_row: Indicator) -> tuple[Indicator, ...]:
    """Every registered observer that ``carrier_row`` provides the inputs of, in registry order."""
    return tuple(ind for ind in REGISTRY.values()
                 if ind.role == "observer" and set(ind.requires) <= set(carrier_row.output_names))


def outputs_of(name: str | None) -> tuple[str, ...]:
    """The names of the per-orbit outputs a run with carrier ``name`` produces (its own and its observers')."""
    return plan(name).outputs


def declared_outputs(rows=None) -> dict[str, Output]:
    """Every output of the registered indicators (or of ``rows``) by name, in registry order;
    ``NonschwError`` for one that could not be stored: a name declared twice differently, or a
    journal field number two outputs share."""
    found: dict[str, Output] = {}
    fields: dict[int, str] = {}
    for row in REGISTRY.values() if rows is None else rows:
        for out in row.outputs:
            known = found.get(out.name)
            if known is not None and known != out:
                raise NonschwError(f"indicator {row.name}: output {out.name!r} is declared differently by another "
                                   f"indicator ({known} vs {out})")
            if known is None and out.field in fields:
                raise NonschwError(f"indicator {row.name}: output {out.name!r} takes journal field {out.field}, "
                                   f"which is {fields[out.field]!r}'s")
            found[out.name], fields[out.field] = out, out.name
    return found


def legacy_outputs() -> tuple[str, ...]:
    """The outputs that every journal and dataset holds (those of 0.1 and 0.2: fli, lyapunov,
    megno, sup_fli; NaN where a run has none); the others only where a run produced them."""
    return tuple(name for name, out in declared_outputs().items() if out.field in LEGACY_FIELDS)


def register(row: Indicator) -> Indicator:
    """Add ``row`` to REGISTRY (replacing one of the same name) once its outputs can be stored
    (``declared_outputs``); returns it."""
    declared_outputs([r for name, r in REGISTRY.items() if name != row.name] + [row])
    REGISTRY[row.name] = row
    return row


__all__ = ["FLI_THRESHOLD", "HookContext", "Hooks", "Indicator", "METHODS", "Output", "PLAIN", "POINT_COLS", "Plan",
           "REGISTRY", "Section", "SectionPoints", "carrier", "classify", "declared_outputs", "legacy_outputs", "observers_for",
           "outputs_of", "plan", "reading", "register", "transitions"]
