"""Products of stored runs: paper-style figures (``plots``), rerun recordings (``recording``),
comparisons of two datasets (``compare``) and a run's products written, checked first
(``writing``). The paper's own products (its claims, statements, report and figure
reproductions) are built on these in ``nonschw_ti.paper``."""
from typing import TYPE_CHECKING

from .._lazy import lazy_names

if TYPE_CHECKING:  # imported on first use (``_lazy``): a helper writing one product imports only its writers
    from .compare import Comparison, compare_datasets, compare_files
    from .export import export_rrd
    from .recording import build_recording, read_recording
    from .writing import write_products

__getattr__, __dir__, __all__ = lazy_names(__name__, __file__)
