"""What every system's step is built from: the one composer of S2 stages (``composer``), the
scheme table (``schemes``) and the lane math (``lanemath``). A system's exact flows and its
Taichi side live in its folder (``nonschw_ti.systems``). This ``__init__`` exports the scheme
table only; the Taichi parts are imported by the engine and the systems' kernels."""
from .schemes import SCHEMES, Scheme, get_scheme

__all__ = ["SCHEMES", "Scheme", "get_scheme"]
