"""nonschw-ti: charged-particle orbits around a deformed (non-Schwarzschild) black hole in a
uniform magnetic field, integrated with the explicit symplectic time-transformed splitting
schemes of Zhang, Zhou, Liu & Wu (Universe 8, 2022) in Taichi kernels.

Importing the package is cheap: the public names are imported on first use, Taichi (quietly,
not initialised) with the first that needs it; the first integration initialises it
(``engine.runtime.ensure``).

Layout, following the data: ``system`` (parameters, Hamiltonian, initial conditions, status
codes) -> ``integrators`` (exact sub-flows, tangent maps, alpha-flows, the one composer, the
scheme table, the NumPy reference) -> ``indicators`` (the contract and one module per indicator)
-> ``engine`` (Taichi runtime, kernel assembly, history, probes, launches) -> ``api`` ->
``scan`` (specs, tiles, journals, datasets, Dask) -> ``products`` (plots, recordings, compare,
reproduce) -> ``cli``, ``bench``.
"""
from typing import TYPE_CHECKING

from ._version import __version__

if TYPE_CHECKING:  # the same names for static tools (type checkers, the API reference)
    from .api import OrbitResult, fast_lyapunov_indicator, integrate, poincare_section, propagate
    from .errors import DeformationError, ForbiddenOrbitError, NonschwError
    from .indicators import FLI_THRESHOLD, Section, SectionPoints, classify
    from .integrators.schemes import SCHEMES, Scheme, get_scheme
    from .system import PARAM_NAMES, STATE_NAMES, Params, Status, hamiltonian, initial_states

#: The public names and the modules they live in, imported on first use (PEP 562): importing
#: one submodule (e.g. ``nonschw_ti.peer_heyoka`` in a worker process) does not import Taichi.
_EXPORTS = {
    "api": ("OrbitResult", "fast_lyapunov_indicator", "integrate", "poincare_section", "propagate"),
    "errors": ("DeformationError", "ForbiddenOrbitError", "NonschwError"),
    "indicators": ("FLI_THRESHOLD", "Section", "SectionPoints", "classify"),
    "integrators.schemes": ("SCHEMES", "Scheme", "get_scheme"),
    "system": ("PARAM_NAMES", "STATE_NAMES", "Params", "Status", "hamiltonian", "initial_states"),
}
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}

__all__ = ["__version__", *_WHERE]


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module 'nonschw_ti' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
