"""Chaos indicators: the contract (``contract``), one module per indicator and their registry.

Carriers (choose one with ``indicator=``): ``two_particle`` (the paper's FLI), ``tangent_map``
(FLI, lambda and MEGNO from the exact tangent map). Observers (run with any carrier that gives
what they read): ``sup_fli``. Also the Poincare ``section`` (an event in the kernel) and
``reading`` (threshold classification, transitions along a scan).

A new indicator is one module with an ``INDICATOR`` row and one entry in ``_REGISTERED``.

Importing this package does not import Taichi (``reading`` is NumPy); the rest is imported on first use.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from .._lazy import lazy_names
from .reading import FLI_THRESHOLD, classify, reading, transitions

if TYPE_CHECKING:  # imported on first use (``_lazy``): the carriers, the contract and the section
    # event are Taichi functions, and reading a stored run (``reading``) needs none of them
    from . import contract, section, sup_fli, tangent_map, two_particle
    from .contract import PLAIN, HookContext, Hooks, Indicator
    from .section import POINT_COLS, Section, SectionPoints

_names_getattr, __dir__, _ = lazy_names(__name__, __file__)
#: The indicator modules, in the registry's order.
_REGISTERED = ("two_particle", "tangent_map", "sup_fli")

REGISTRY: dict[str, "Indicator"]
"""Every indicator by name, carriers and observers (made from ``_REGISTERED`` on first use)."""
METHODS: tuple[str, ...]
"""The FLI methods (the carriers) a run can choose."""


def __getattr__(name: str):
    if name in ("REGISTRY", "METHODS"):
        return _registry()[name]
    return _names_getattr(name)


_MADE: dict = {}


def _registry() -> dict:
    """REGISTRY (every indicator by name, carriers and observers) and METHODS (the FLI methods,
    carriers, a run can choose), made once from the modules' ``INDICATOR`` rows."""
    if not _MADE:
        rows = [importlib.import_module(f".{m}", __name__).INDICATOR for m in _REGISTERED]
        _MADE["REGISTRY"] = {row.name: row for row in rows}
        _MADE["METHODS"] = tuple(row.name for row in rows if row.role == "carrier")
    return _MADE


def carrier(name: str | None) -> Indicator:
    """The carrier called ``name`` (None: plain stepping); unknown names get the nearest one."""
    from ..errors import NonschwError, did_you_mean
    from .contract import PLAIN

    if name is None:
        return PLAIN
    methods = _registry()["METHODS"]
    ind = _registry()["REGISTRY"].get(name)
    if ind is None or ind.role != "carrier":
        raise NonschwError(f"unknown FLI method {name!r}{did_you_mean(name, methods)}; allowed: {', '.join(methods)}")
    return ind


def observers_for(carrier_row: Indicator) -> tuple[Indicator, ...]:
    """Every registered observer that ``carrier_row`` provides the inputs of, in registry order."""
    return tuple(ind for ind in _registry()["REGISTRY"].values()
                 if ind.role == "observer" and set(ind.requires) <= set(carrier_row.outputs))


def outputs_of(name: str | None) -> tuple[str, ...]:
    """The per-orbit outputs a run with carrier ``name`` produces (its own and its observers')."""
    row = carrier(name)
    return row.outputs + tuple(o for ob in observers_for(row) for o in ob.outputs)


__all__ = ["FLI_THRESHOLD", "HookContext", "Hooks", "Indicator", "METHODS", "PLAIN", "POINT_COLS", "REGISTRY",
           "Section", "SectionPoints", "carrier", "classify", "observers_for", "outputs_of", "reading", "transitions"]
