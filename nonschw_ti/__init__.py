"""nonschw-ti: charged-particle orbits around a deformed (non-Schwarzschild) black hole in a
uniform magnetic field, integrated with the explicit symplectic time-transformed splitting
schemes of Zhang, Zhou, Liu & Wu (Universe 7, 488, 2021) in Taichi kernels.

Importing the package is cheap: the public names are imported on first use, Taichi (quietly,
not initialised) with the first that needs it; the first integration initialises it
(``engine.runtime.ensure``).

Layout, following the data: ``system`` (the system contract, the registry, status codes) ->
``integrators`` (the one composer, the scheme table, lane math) -> ``systems`` (one folder per
system: the paper's metric with its exact sub-flows, tangent maps, alpha-flows and NumPy
reference; Henon-Heiles; Reissner-Nordstrom) -> ``indicators`` (the contract and one module per indicator)
-> ``engine`` (Taichi runtime, kernel assembly, history, launches) -> ``api`` ->
``scan`` (specs, tiles, journals, datasets, Dask) -> ``products`` (plots, recordings, compare,
exports) -> ``paper`` (the paper's claims, statements, report, reproduce) -> ``cli``, ``bench``.
"""
from typing import TYPE_CHECKING

from ._lazy import lazy_names
from ._version import __version__

if TYPE_CHECKING:  # the same names for static tools (type checkers, the API reference)
    from .api import Carry, OrbitResult, fast_lyapunov_indicator, integrate, poincare_section, propagate
    from .errors import DeformationError, ForbiddenOrbitError, NonschwError
    from .indicators import FLI_THRESHOLD, Section, SectionPoints, classify
    from .integrators.schemes import SCHEMES, Scheme, get_scheme
    from .scan.maps import fli_map, scan_map
    from .systems.deformed_schwarzschild import PARAM_NAMES, STATE_NAMES, Params, hamiltonian, initial_states
    from .system import Status

#: The names above, imported on first use (PEP 562): importing one submodule (e.g.
#: ``nonschw_ti.bench.heyoka`` in a worker process) does not import Taichi.
__getattr__, __dir__, _names = lazy_names(__name__, __file__)
__all__ = ["__version__", *_names]  # noqa: PLE0604 (the names of the TYPE_CHECKING block, as strings)
