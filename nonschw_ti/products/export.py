"""A stored scan exported for other tools: netCDF-4 and Zarr (through ``xarray_io``, opened by
plain ``xarray.open_dataset`` / ``xarray.open_zarr``) and the rerun recording (``recording``).

Where a product may go follows ``files.check_output``: never onto the journal (or any input),
never over a file this package did not write unless ``overwrite``, never into a missing or
read-only folder. A Zarr store is a folder: an existing one is replaced only if it is one of
ours (its ``producer`` attribute), or, with ``overwrite``, another Zarr store; a folder that
is not a Zarr store, a store holding anything that is not part of one (a user's notes) or
holding an input, is never replaced.

Each format is one row, ``Exporter`` (``register_exporter``): its name (``--format``), the suffix
of its default output, where it may go and how a dataset is written there. ``FORMATS`` maps the
registered names to their suffixes.
"""
from __future__ import annotations

import dataclasses
import os
import pathlib
from typing import Callable

from .. import files, xarray_io
from ..errors import NonschwError


@dataclasses.dataclass(frozen=True)
class Exporter:
    """One export format (module doc)."""

    name: str
    suffix: str  # of its default output, beside the journal
    summary: str
    #: ``check(path, inputs, overwrite) -> path`` where it may be written, else ``files.OutputError``
    check: Callable
    #: ``write(dataset, path) -> path`` (``scan.dataset.Dataset``)
    write: Callable


#: The registered formats by name, in the order ``--format`` lists them.
EXPORTERS: dict[str, Exporter] = {}
#: {format: the suffix of its default output}, kept in step with ``EXPORTERS``.
FORMATS: dict[str, str] = {}


def register_exporter(row: Exporter) -> Exporter:
    """Make a format known by its name (a second row of one name is refused)."""
    if row.name in EXPORTERS and EXPORTERS[row.name] != row:
        raise NonschwError(f"an export format named {row.name!r} is registered already")
    EXPORTERS[row.name] = row
    FORMATS[row.name] = row.suffix
    return row


def format_for(fmt: str | None, out) -> str:
    """The format asked for, or the one ``out``'s suffix names (``OutputError`` if neither)."""
    if fmt is not None:
        if fmt not in EXPORTERS:
            raise files.OutputError(f"--format {fmt!r} is not one of {', '.join(EXPORTERS)}")
        return fmt
    suffix = pathlib.Path(out).suffix.lower() if out is not None else ""
    for name, row in EXPORTERS.items():
        if suffix == row.suffix:
            return name
    raise files.OutputError(f"give --format {_either(EXPORTERS)} (or an --out ending in "
                            f"{_either(row.suffix for row in EXPORTERS.values())})")


def _either(names) -> str:
    """"a, b or c"."""
    names = list(names)
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} or {names[-1]}"


def default_out(journal, fmt: str) -> pathlib.Path:
    """Beside the journal, with the format's suffix."""
    return pathlib.Path(journal).with_suffix(EXPORTERS[fmt].suffix)


def check_store(path, *, inputs=(), overwrite: bool = False) -> pathlib.Path:
    """``path`` if a Zarr store may be written there, else ``files.OutputError`` (one line)."""
    path = pathlib.Path(path)
    if not path.is_dir() or path.is_symlink():
        return files.check_output(path, inputs=inputs, overwrite=overwrite, ours=lambda p: False)
    parent = path.resolve().parent
    if not os.access(parent, os.W_OK | os.X_OK):
        raise files.OutputError(f"--out {path}: the folder {parent} is not writable")
    for source in inputs:  # replacing the store deletes everything in it
        if pathlib.Path(source).resolve().is_relative_to(path.resolve()):
            raise files.OutputError(f"--out {path} holds the input {source}; choose another store")
    if not xarray_io.is_zarr_store(path):
        raise files.OutputError(f"--out {path} is a folder that is not a Zarr store; a product never replaces one")
    extra = xarray_io.foreign_entries(path)
    if extra:
        raise files.OutputError(f"--out {path} holds {', '.join(extra[:3])}{' ...' if len(extra) > 3 else ''}, "
                                f"which are not part of a Zarr store; a product never replaces it")
    if xarray_io.is_our_zarr(path):
        return path
    if not overwrite:
        raise files.OutputError(f"--out {path} is a Zarr store not written by nonschw-ti; "
                                "pass --overwrite to replace it")
    return path


def check_destination(journal, fmt: str, out, overwrite: bool) -> pathlib.Path:
    """Where ``fmt`` of ``journal`` goes (``out`` or the default), checked before anything is written."""
    path = pathlib.Path(out) if out is not None else default_out(journal, fmt)
    return EXPORTERS[fmt].check(path, [journal], overwrite)


def export_journal(journal, fmt: str | None = None, out=None, *, overwrite: bool = False) -> pathlib.Path:
    """Write ``journal`` (a finished scan's MCAP) in a registered format (netCDF, Zarr, a rerun
    recording); returns the path written. Refusals and unreadable journals raise one-line
    ``NonschwError`` s."""
    from ..scan.dataset import read_dataset  # (here: the command line reads FORMATS without the readers)

    fmt = format_for(fmt, out)
    path = check_destination(journal, fmt, out, overwrite)
    return EXPORTERS[fmt].write(read_dataset(journal, tolerate_truncation=False), path)


def export_rrd(mcap_path, rrd_path=None, *, overwrite: bool = False) -> pathlib.Path:
    """The rerun recording of a stored run (default: beside it, same name): ``export_journal``
    with the format rrd, the one route to a recording of a journal."""
    return export_journal(mcap_path, "rrd", rrd_path, overwrite=overwrite)


def _recording(ds, path):
    from .recording import build_recording  # (rerun is imported only for a recording)
    return build_recording(ds, path)


register_exporter(Exporter(
    "netcdf", ".nc", "netCDF-4, for xarray.open_dataset",
    check=lambda path, inputs, overwrite: files.check_output(path, inputs=inputs, overwrite=overwrite,
                                                             ours=xarray_io.is_our_netcdf),
    write=lambda ds, path: xarray_io.write_netcdf(ds.to_xarray(), path)))
register_exporter(Exporter(
    "zarr", ".zarr", "a Zarr store, for xarray.open_zarr",
    check=lambda path, inputs, overwrite: check_store(path, inputs=inputs, overwrite=overwrite),
    write=lambda ds, path: xarray_io.write_zarr(ds.to_xarray(), path)))
register_exporter(Exporter(
    "rrd", ".rrd", "a rerun recording, for the viewer",
    check=lambda path, inputs, overwrite: files.check_output(path, inputs=inputs, overwrite=overwrite,
                                                             ours=files.is_our_recording),
    write=_recording))
