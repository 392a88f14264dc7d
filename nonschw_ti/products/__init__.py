"""Products of stored runs: paper-style figures (``plots``), rerun recordings (``recording``),
comparisons of two datasets (``compare``) and the figure reproductions (``reproduce``; its
function ``reproduce.reproduce`` is not re-exported here, so that the name stays the module)."""
from typing import TYPE_CHECKING

from .._lazy import lazy_names

if TYPE_CHECKING:  # imported on first use (``_lazy``): a helper writing one product imports only its writers
    from .compare import Comparison, compare_datasets, compare_files
    from .recording import build_recording, export_rrd, read_recording
    from .reproduce import write_products

__getattr__, __dir__, __all__ = lazy_names(__name__, __file__)
