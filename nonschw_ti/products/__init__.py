"""Products of stored runs: paper-style figures (``plots``), rerun recordings (``recording``),
comparisons of two datasets (``compare``) and the figure reproductions (``reproduce``; its
function ``reproduce.reproduce`` is not re-exported here, so that the name stays the module)."""
from .compare import Comparison, compare_datasets, compare_files
from .recording import build_recording, export_rrd, read_recording
from .reproduce import write_products

__all__ = ["Comparison", "build_recording", "compare_datasets", "compare_files", "export_rrd", "read_recording",
           "write_products"]
