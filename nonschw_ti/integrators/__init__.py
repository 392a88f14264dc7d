"""The integrators: the exact sub-flows of the split Hamiltonian (``flows``), their tangent maps
(``tangent``), the alpha-flows of the Sundman-type transformation (``sundman``), the one
composer of S2 stages (``composer``), the scheme table (``schemes``) and the NumPy reference
(``reference``). This ``__init__`` exports the scheme table only; the Taichi parts are
imported by the engine."""
from .schemes import SCHEMES, Scheme, get_scheme

__all__ = ["SCHEMES", "Scheme", "get_scheme"]
