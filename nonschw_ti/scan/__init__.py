"""Scans: specs (``spec``, the resolved model; ``spec_toml``, its TOML files read, checked and
written), tiles of orbits (``tile``), the run with resume, lock and Ctrl-C (``run``), the
crash-safe MCAP journal (``journal``), a finished map carried to a later time (``extend``), stored datasets read back (``dataset``), a map from Python in one call
(``maps``: ``scan_map``, ``fli_map``), Dask (``distributed``) and what every dataset records of how it was made (``metadata``)."""
from typing import TYPE_CHECKING

from .._lazy import lazy_names

if TYPE_CHECKING:  # the public names; imported on first use (``_lazy``): reading a stored run
    # (dataset, journal, spec) imports no Taichi, running one (run, tile) does
    from .dataset import Dataset, read_dataset
    from .extend import Seeds, extend_scan
    from .journal import JournalError
    from .maps import fli_map, map_spec_text, scan_map
    from .run import ScanError, ScanOutcome, run_scan
    from .spec import ScanSpec, SpecError
    from .spec_toml import derive, find_spec, load_spec, parse_spec, shipped_specs_dir, spec_from_meta
    from .tile import compute_tile

__getattr__, __dir__, __all__ = lazy_names(__name__, __file__)
