"""A stored scan exported for other tools: netCDF-4 and Zarr (through ``xarray_io``, opened by
plain ``xarray.open_dataset`` / ``xarray.open_zarr``) and the rerun recording (``recording``).

Where a product may go follows ``files.check_output``: never onto the journal (or any input),
never over a file this package did not write unless ``overwrite``, never into a missing or
read-only folder. A Zarr store is a folder: an existing one is replaced only if it is one of
ours (its ``producer`` attribute), or, with ``overwrite``, another Zarr store; a folder that
is not a Zarr store, a store holding anything that is not part of one (a user's notes) or
holding an input, is never replaced.
"""
from __future__ import annotations

import os
import pathlib

from .. import files, xarray_io

#: {format: the suffix of its default output, beside the journal}.
FORMATS = {"netcdf": ".nc", "zarr": ".zarr", "rrd": ".rrd"}


def format_for(fmt: str | None, out) -> str:
    """The format asked for, or the one ``out``'s suffix names (``OutputError`` if neither)."""
    if fmt is not None:
        if fmt not in FORMATS:
            raise files.OutputError(f"--format {fmt!r} is not one of {', '.join(FORMATS)}")
        return fmt
    suffix = pathlib.Path(out).suffix.lower() if out is not None else ""
    for name, known in FORMATS.items():
        if suffix == known:
            return name
    raise files.OutputError("give --format netcdf, zarr or rrd (or an --out ending in .nc, .zarr or .rrd)")


def default_out(journal, fmt: str) -> pathlib.Path:
    """Beside the journal, with the format's suffix."""
    return pathlib.Path(journal).with_suffix(FORMATS[fmt])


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
    if fmt == "zarr":
        return check_store(path, inputs=[journal], overwrite=overwrite)
    ours = xarray_io.is_our_netcdf if fmt == "netcdf" else files.is_our_recording
    return files.check_output(path, inputs=[journal], overwrite=overwrite, ours=ours)


def export_journal(journal, fmt: str | None = None, out=None, *, overwrite: bool = False) -> pathlib.Path:
    """Write ``journal`` (a finished scan's MCAP) as netCDF, Zarr or a rerun recording; returns
    the path written. Refusals and unreadable journals raise one-line ``NonschwError`` s."""
    from ..scan.dataset import read_dataset  # (here: the command line reads FORMATS without the readers)
    from . import recording

    fmt = format_for(fmt, out)
    path = check_destination(journal, fmt, out, overwrite)
    ds = read_dataset(journal, tolerate_truncation=False)
    if fmt == "rrd":
        return recording.build_recording(ds, path)
    data = ds.to_xarray()
    return xarray_io.write_netcdf(data, path) if fmt == "netcdf" else xarray_io.write_zarr(data, path)
