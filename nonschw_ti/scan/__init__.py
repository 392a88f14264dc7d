"""Scans: TOML specs (``spec``), tiles of orbits (``tile``), the run with resume, lock and Ctrl-C
(``run``), the crash-safe MCAP journal (``journal``), stored datasets read back (``dataset``),
Dask (``distributed``) and what every dataset records of how it was made (``metadata``)."""
from .dataset import Dataset, read_dataset
from .journal import JournalError
from .run import ScanError, ScanOutcome, run_scan
from .spec import ScanSpec, SpecError, find_spec, load_spec, parse_spec, shipped_specs_dir, spec_from_meta
from .tile import compute_tile

__all__ = ["Dataset", "JournalError", "ScanError", "ScanOutcome", "ScanSpec", "SpecError", "compute_tile",
           "find_spec", "load_spec", "parse_spec", "read_dataset", "run_scan", "shipped_specs_dir", "spec_from_meta"]
