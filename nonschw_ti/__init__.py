"""nonschw-ti: charged-particle orbits around a deformed (non-Schwarzschild) black hole in a
uniform magnetic field, integrated with the explicit symplectic time-transformed splitting
schemes of Zhang, Zhou, Liu & Wu (Universe 8, 2022) in Taichi kernels.

Importing the package does not initialise Taichi; the first integration does.
"""
from ._version import __version__
from .api import OrbitResult, integrate, propagate
from .errors import DeformationError, ForbiddenOrbitError, NonschwError
from .physics import PARAM_NAMES, STATE_NAMES, Params, hamiltonian, initial_states
from .schemes import SCHEMES, Scheme, get_scheme
from .status import Status

__all__ = [
    "__version__", "OrbitResult", "integrate", "propagate", "DeformationError",
    "ForbiddenOrbitError", "NonschwError", "PARAM_NAMES", "STATE_NAMES", "Params",
    "hamiltonian", "initial_states", "SCHEMES", "Scheme", "get_scheme", "Status",
]
