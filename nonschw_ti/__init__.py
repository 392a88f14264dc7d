"""nonschw-ti: charged-particle orbits around a deformed (non-Schwarzschild) black hole in a
uniform magnetic field, integrated with the explicit symplectic time-transformed splitting
schemes of Zhang, Zhou, Liu & Wu (Universe 8, 2022) in Taichi kernels.

Importing the package imports Taichi quietly but does not initialise it; the first
integration does (``engine.runtime.ensure``).

Layout, following the data: ``system`` (parameters, Hamiltonian, initial conditions, status
codes) -> ``integrators`` (exact sub-flows, tangent maps, alpha-flows, the one composer, the
scheme table, the NumPy reference) -> ``indicators`` (the contract and one module per indicator)
-> ``engine`` (Taichi runtime, kernel assembly, history, probes, launches) -> ``api`` ->
``scan`` (specs, tiles, journals, datasets, Dask) -> ``products`` (plots, recordings, compare,
reproduce) -> ``cli``, ``bench``.
"""
from ._version import __version__
from .api import OrbitResult, fast_lyapunov_indicator, integrate, poincare_section, propagate
from .errors import DeformationError, ForbiddenOrbitError, NonschwError
from .indicators import FLI_THRESHOLD, Section, SectionPoints, classify
from .integrators.schemes import SCHEMES, Scheme, get_scheme
from .system import PARAM_NAMES, STATE_NAMES, Params, Status, hamiltonian, initial_states

__all__ = [
    "__version__", "OrbitResult", "integrate", "propagate", "fast_lyapunov_indicator", "poincare_section",
    "DeformationError", "ForbiddenOrbitError", "NonschwError", "FLI_THRESHOLD", "Section", "SectionPoints",
    "classify", "PARAM_NAMES", "STATE_NAMES", "Params", "hamiltonian", "initial_states", "SCHEMES", "Scheme",
    "get_scheme", "Status",
]
