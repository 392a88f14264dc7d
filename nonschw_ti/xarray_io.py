"""Results and stored scans as ``xarray.Dataset`` objects, and netCDF / Zarr files of them.

This module sits in the ``api`` layer: it converts ``api.OrbitResult`` (same layer) and
``scan.Dataset`` (the layer above, which calls it) by their attributes, and imports neither.
xarray is an optional extra (``errors.install_hint("xarray")``), imported on first use.

Layout of the converted datasets:

- **FLI scans** (``kind = "fli"``): one dimension per scan axis, named after it (``Q``, ``k0``,
  ``r0``, ...), with the axis values as coordinates; every per-orbit column of the journal is a
  data variable on that grid (C order, as ``Dataset.grid``); the scanned columns are the
  coordinates and are not repeated.
- **Section and orbit scans**, and ``OrbitResult``: an ``orbit`` dimension; the scanned columns,
  ``panel`` and ``member`` are coordinates along it.
- **Ragged data** (section points, samples): an orbit x point layout padded with NaN. Section
  points are ``section_r``, ``section_p_r``, ... on (orbit, ``section_point``) and samples
  ``sample_w``, ``sample_fli``, ... on (orbit, ``sample``) (FLI scans: the grid dimensions, then
  ``sample``). ``section_count`` / ``sample_count`` say how many entries of each row are data;
  the rest is padding. The padded layout was chosen over a CF contiguous ragged array because
  plain xarray indexing and plotting work on it directly (``x.section_r.sel(orbit=1)``), the
  runs are small (thousands of points per orbit at most) and the kernels' own buffers are
  padded the same way.

Every float is float64 exactly as computed or journalled; ``status`` holds the integer codes
of ``system.Status`` with CF ``flag_values`` / ``flag_meanings`` (-1: the orbit's tile is not
in the journal). Units follow G = c = M = 1 (lengths and times in units of M).
"""
from __future__ import annotations

import importlib
import json
import math
import os
import pathlib
import shutil

import numpy as np

from ._version import __version__
from .errors import NonschwError, install_hint
from .files import naming_errors, replaced_atomically
from .indicators import declared_outputs
from .system import NOT_RUN, Status
from .system.contract import get_system

#: The ``producer`` global attribute of every file written here (how our files are recognised).
PRODUCER = "nonschw-ti"

#: {variable: (long_name, units or None)} for the run's own columns (the indicator outputs
#: describe themselves: ``indicators.contract.Output``; the parameters, starts and state columns
#: are described by their system: ``System.quantities``).
VARIABLES = {
    "status": ("orbit status", None),
    "steps": ("steps taken", None),
    "w": ("final w (evolution parameter)", "M"),
    "tau": ("final proper time", "M"),
    "sigma": ("step in w", "M"),
    "max_dj": ("largest |H + 1/2|", "1"),
    "final_dj": ("final |H + 1/2|", "1"),
    "crossings": ("section crossings found", None),
    "dJ": ("|H + 1/2|", "1"),
    "panel": ("panel (flat index into the axes grid, C order)", None),
    "member": ("member of the panel (section orbit or integrator variant)", None),
    "present": ("the orbit's tile is in the journal (a refined map: the cell shows an orbit)", None),
    "computed": ("the cell's own orbit was computed (else it shows its finest computed ancestor's)", None),
    "level": ("refinement level at which the orbit the cell shows was computed (-1: none)", None),
    "step": ("step in w of the integrator variant", "M"),
    "scheme": ("composition scheme", None),
}
#: {column: (long_name, units)} of a section point or a sample (a point along the orbit).
POINT_VARIABLES = {
    "w": ("w (evolution parameter)", "M"),
    "tau": ("proper time", "M"),
    "fli": ("fast Lyapunov indicator", "1"),
    "megno": ("MEGNO", "1"),
}
def section_columns(system) -> tuple[str, ...]:
    """A section point's columns as ``system`` names them (``System.section_names``; the metric:
    r, p_r, w, tau, dJ, theta, p_theta)."""
    return get_system(system).section_names


def sample_columns(rows, system=None) -> tuple[str, ...]:
    """The sample columns of ``rows`` (one dict or None per orbit): those every history has (w,
    the clock, dJ, the phase coordinates, fli, megno: ``engine.history.HISTORY_COLS`` in the
    system's names), then the newer indicator outputs with a history column that some row holds
    (their values so far)."""
    names = get_system(system).state_names
    base = ("w", names[-1], "dJ", *names[:-1], "fli", "megno")
    held = {key for r in rows if r is not None for key in r}
    return base + tuple(name for name, out in declared_outputs().items()
                        if out.history and name not in base and name in held)


#: Per-orbit journal columns that are bookkeeping, not data, on an FLI grid.
_GRID_BOOKKEEPING = ("panel", "member")


def _require(module: str):
    """The optional package ``module`` (xarray, h5netcdf, zarr), or a one-line NonschwError."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise NonschwError(f"{module} is not installed: {install_hint('xarray')}") from None


def _xr():
    return _require("xarray")


def _attrs(name: str, prefix: str = "", table: dict = VARIABLES, own: dict | None = None) -> dict:
    """long_name and units: a quantity in geometric units (G = c = 1, lengths and times in units of
    the hole's mass M: ``M``, ``1/M``, ``M2``, ...) is dimensionless to UDUNITS, so its ``units``
    are ``1`` and its scale is in ``geometric_units`` and the long_name (CF checkers accept it).
    ``own``: the system's descriptions of its parameters, starts and state (``System.quantities``;
    default: none)."""
    output = declared_outputs().get(name)
    described = (output.long_name, output.units) if output is not None else None
    own = {} if own is None else own
    long_name, units = (own.get(name) or table.get(name) or described
                        or VARIABLES.get(name, (name, None)))
    out = {"long_name": f"{prefix}{long_name}"}
    if units is not None and "M" in units:
        # (xarray's plots label a variable "long_name [units]": the scale is said in words, once)
        out.update(long_name=f"{prefix}{long_name} in {units} (G = c = 1)", units="1", geometric_units=units)
    elif units is not None:
        out["units"] = units
    return out


def status_attrs() -> dict:
    """CF flag attributes of the status codes (``system.Status``; -1: not run)."""
    codes = [NOT_RUN] + [int(s) for s in Status]
    meanings = ["not_run"] + [s.label for s in Status]
    return {**_attrs("status"), "flag_values": np.asarray(codes, dtype=np.int64), "flag_meanings": " ".join(meanings)}


def _variable(xr, dims, values, name: str, prefix: str = "", table: dict = VARIABLES, own: dict | None = None):
    values = np.asarray(values)
    if name == "status":
        values = values.astype(np.int64)
        return xr.Variable(dims, values, attrs={**status_attrs(), "long_name": prefix + "orbit status"})
    return xr.Variable(dims, values, attrs=_attrs(name, prefix, table, own))


def _padded(rows: list, keys: tuple, n: int) -> tuple[dict, np.ndarray]:
    """{key: (n, width) NaN-padded float64} and the counts (n,) of ``rows`` (one dict or None per orbit)."""
    counts = np.array([0 if r is None else int(np.asarray(r[keys[0]]).size) for r in rows], dtype=np.int64)
    width = int(counts.max()) if counts.size else 0
    out = {}
    for key in keys:
        a = np.full((n, width), np.nan)
        for i, r in enumerate(rows):
            if r is not None and counts[i]:
                a[i, :counts[i]] = np.asarray(r[key], dtype=np.float64)
        out[key] = a
    return out, counts


def _ragged_variables(xr, rows: list, keys: tuple, kind: str, lead_dims: tuple, lead_shape: tuple,
                      own: dict | None = None) -> dict:
    """The padded variables ``{kind}_{key}`` on lead_dims + (point dim,), and ``{kind}_count``."""
    n = len(rows)
    padded, counts = _padded(rows, keys, n)
    point_dim = "section_point" if kind == "section" else "sample"
    out = {}
    for key in keys:
        data = padded[key].reshape(lead_shape + padded[key].shape[1:])
        out[f"{kind}_{key}"] = _variable(xr, lead_dims + (point_dim,), data, key, prefix=f"{kind}: ",
                                         table=POINT_VARIABLES, own=own)
    noun = "section points stored" if kind == "section" else "samples stored"
    out[f"{kind}_count"] = xr.Variable(lead_dims, counts.reshape(lead_shape),
                                       attrs={"long_name": f"{noun} (entries of the row that are data; the rest is NaN padding)"})
    return out


def _meta_attrs(meta: dict) -> dict:
    """The global attributes from a journal's /scan/meta (netCDF-safe types only)."""
    out = {}
    for key in ("name", "kind", "description", "preset", "spec_toml", "spec_digest", "spec_json", "package_version",
                "taichi_version", "numpy_version", "python_version", "platform", "git_commit", "arch", "threads",
                "tile_size", "n_tiles", "n_orbits", "started", "finished", "state", "resumed"):
        if key in meta:
            value = meta[key]
            out[key] = value if isinstance(value, str) else int(value)
    out["complete"] = int(bool(meta.get("complete")))
    out["axis_names"] = " ".join(str(a) for a in meta.get("axis_names", []))
    return out


def _common_attrs(title: str) -> dict:
    return {"producer": PRODUCER, "producer_version": __version__, "Conventions": "CF-1.10", "title": title,
            "comment": "geometric units G = c = 1: a variable's geometric_units attribute (M, 1/M, M2, ...) gives "
                       "its scale in powers of the black hole's mass M; its units are 1 (dimensionless)"}


def dataset_to_xarray(ds):
    """A stored scan (``scan.Dataset``) as an ``xarray.Dataset`` (layout: the module docstring)."""
    xr = _xr()
    from_journal = {"source": ds.path.name, "journal_digest": ds.digest, "threshold": float(ds.threshold),
                    "truncated": int(bool(ds.truncated))}
    attrs = {**_common_attrs(f"nonschw-ti {ds.kind} scan {ds.name}"), **_meta_attrs(ds.meta), **from_journal}
    if ds.kind == "fli":
        variables, coords = _fli_variables(xr, ds)
        attrs["fli_reading"] = ds.reading_name
        if ds.refine is not None:
            attrs.update(refine_start=np.asarray(ds.refine.start, dtype=np.int64), refine_levels=ds.refine.levels,
                         refine_near=ds.refine.near, refine_guard=ds.refine.guard,
                         cells_computed=int(ds.computed.sum()))
    else:
        variables, coords = _orbit_variables(xr, ds)
    integ = ds.spec["integrator"]
    attrs.update(alpha=float(integ.get("alpha") or 0.0), sigma=float(integ["step"]),
                 w_end=math.nan if integ.get("until") is None else float(integ["until"]),
                 tau_end=math.nan if integ.get("until_tau") is None else float(integ["until_tau"]))
    if ds.readings is not None:
        unsettled = ds.unsettled_fraction()
        attrs.update({f"unsettled_fraction{suffix}": math.nan if unsettled[key] is None else unsettled[key]
                      for key, suffix in (("fraction", ""), ("low", "_low"), ("high", "_high"))},
                     unsettled_between=np.asarray(unsettled["between"]))
    if ds.twin is not None:
        agreement = ds.step_agreement()
        attrs.update({f"step_agreement{suffix}": math.nan if agreement[key] is None else agreement[key]
                      for key, suffix in (("fraction", ""), ("low", "_low"), ("high", "_high"))},
                     half_step=float(ds.twin_step))
    out = xr.Dataset(variables, coords=coords, attrs=attrs)
    if ds.kind == "fli" and len(ds.axes) == 2:  # (the second axis first: plot() draws the first on x, as our figures)
        out = out.transpose(ds.axes[1]["name"], ds.axes[0]["name"], ...)
    return out


def _fli_variables(xr, ds) -> tuple[dict, dict]:
    own = ds.system.quantities
    names = [a["name"] for a in ds.axes]
    dims, shape = tuple(names), ds.grid_shape
    coords = {a["name"]: xr.Variable((a["name"],), np.asarray(a["values"], dtype=np.float64), attrs=_attrs(a["name"], own=own))
              for a in ds.axes}
    variables = {}
    for key, values in ds.arrays.items():
        if key in names or key in _GRID_BOOKKEEPING:
            continue
        variables[key] = _variable(xr, dims, np.asarray(values).reshape(shape), key, own=own)
    variables["present"] = _variable(xr, dims, np.asarray(ds.present).reshape(shape), "present", own=own)
    if ds.level is not None:  # a refined map (scan.refine)
        variables["computed"] = _variable(xr, dims, np.asarray(ds.computed).reshape(shape), "computed", own=own)
        variables["level"] = _variable(xr, dims, np.asarray(ds.level).reshape(shape), "level", own=own)
    if ds.samples:
        rows = [ds.samples.get(o) for o in range(ds.n_orbits)]
        variables.update(_ragged_variables(xr, rows, sample_columns(rows, ds.system), "sample", dims, shape, own=own))
    if ds.readings is not None:  # [convergence]: the reading at each checkpoint
        _checkpoint_variables(xr, ds, dims, shape, coords, variables, own)
    if ds.twin is not None:  # [convergence] half_step: the sigma/2 twin's reading
        variables[f"{ds.reads.name}_half_step"] = xr.Variable(dims, ds.twin.reshape(shape), attrs=_attrs(
            ds.reads.name, f"at sigma/2 = {ds.twin_step:g} (NaN off the twin's cells): ", own=own))
    return variables, coords


def _checkpoint_variables(xr, ds, dims, shape, coords, variables, own) -> None:
    """``<reading>_at`` over (axes..., checkpoint), the checkpoint times as its coordinate (in the
    run's clock), ``settled_since`` over the axes."""
    clock = "w" if ds.spec["integrator"].get("until") is not None else "tau"
    words = "the evolution parameter w" if clock == "w" else "proper time tau"
    coords["checkpoint"] = xr.Variable(("checkpoint",), np.asarray(ds.checkpoint_times, dtype=np.float64),
                                       attrs={"long_name": f"checkpoint time, {words}, in M (G = c = 1)", "units": "1",
                                              "geometric_units": "M"})
    name = ds.reads.name
    variables[f"{name}_at"] = xr.Variable((*dims, "checkpoint"), ds.readings.reshape(*shape, -1),
                                          attrs=_attrs(name, "at each checkpoint: ", own=own))
    variables["settled_since"] = xr.Variable(dims, ds.settled_since.reshape(shape), attrs={
        "long_name": f"the earliest checkpoint time from which the class no longer changes ({clock})"})


def _orbit_variables(xr, ds) -> tuple[dict, dict]:
    own = ds.system.quantities
    names = [a["name"] for a in ds.axes]
    dims = ("orbit",)
    coords = {"orbit": xr.Variable(dims, np.arange(ds.n_orbits, dtype=np.int64), attrs={"long_name": "orbit index"})}
    variables = {}
    for key, values in ds.arrays.items():
        target = coords if key in names or key in _GRID_BOOKKEEPING else variables
        target[key] = _variable(xr, dims, values, key, own=own)
    variables["present"] = _variable(xr, dims, ds.present, "present", own=own)
    if ds.sections:
        rows = [ds.sections.get(o) for o in range(ds.n_orbits)]
        variables.update(_ragged_variables(xr, rows, section_columns(ds.system), "section", dims, (ds.n_orbits,), own=own))
    if ds.samples:
        rows = [ds.samples.get(o) for o in range(ds.n_orbits)]
        variables.update(_ragged_variables(xr, rows, sample_columns(rows, ds.system), "sample", dims, (ds.n_orbits,), own=own))
        variables["scheme"] = _variable(xr, dims, np.array([str(r["scheme"]) if r else "" for r in rows]), "scheme", own=own)
        variables["step"] = _variable(xr, dims, np.array([float(r["step"]) if r else np.nan for r in rows]), "step", own=own)
    return variables, coords


def result_to_xarray(res):
    """An ``api.OrbitResult`` as an ``xarray.Dataset`` on an ``orbit`` dimension: the system's
    parameters (the metric: E L Q k0..k3), the start (``System.initial_state_names``: the metric's
    r0 theta0 pr0 p_theta0 tau0), the final state (r theta p_r p_theta tau), status, steps, sigma, w, max_dj, final_dj, every indicator output, the samples
    (``sample_*``, from ``history``) and the section points (``section_*``), NaN-padded."""
    xr = _xr()
    dims = ("orbit",)
    n = res.n
    system = get_system(res.system)
    own = system.quantities
    variables = {name: _variable(xr, dims, res.params[:, j], name, own=own) for j, name in enumerate(system.param_names)}
    for j, name in enumerate(system.initial_state_names):
        variables[name] = _variable(xr, dims, res.initial[:, j], name, own=own)
    for j, name in enumerate(system.state_names):
        variables[name] = _variable(xr, dims, res.state[:, j], name, prefix="final ", table=POINT_VARIABLES, own=own)
    columns = {"status": res.status, "steps": res.steps, "sigma": res.sigma, "w": res.w, "max_dj": res.max_dJ,
               "final_dj": res.final_dJ, **res.outputs}
    for name, values in columns.items():
        variables[name] = _variable(xr, dims, values, name, own=own)
    if res.history is not None:
        counts = np.asarray(res.history_count, dtype=np.int64)
        rows = [{k: res.history[k][i, :counts[i]] for k in res.history} for i in range(n)]
        variables.update(_ragged_variables(xr, rows, sample_columns(rows, system), "sample", dims, (n,), own=own))
    if res.section is not None:
        sec = res.section
        rows = [sec.points(i) for i in range(n)]
        variables.update(_ragged_variables(xr, rows, section_columns(system), "section", dims, (n,), own=own))
        variables["crossings"] = _variable(xr, dims, np.asarray(sec.crossings, dtype=np.int64), "crossings", own=own)
    attrs = {**_common_attrs("nonschw-ti orbits"), "scheme": res.scheme, "fused": int(bool(res.fused)),
             "arch": res.arch, "threads": int(res.threads), "wall_s": float(res.wall_s),
             "indicator": res.indicator or "", **({"d0": float(res.d0)} if res.d0 is not None else {})}
    coords = {"orbit": xr.Variable(dims, np.arange(n, dtype=np.int64), attrs={"long_name": "orbit index"})}
    return xr.Dataset(variables, coords=coords, attrs=attrs)


# ---------------------------------------------------------------------------------------------
# Files: netCDF (HDF5, through h5netcdf) and Zarr stores, each written beside its final place
# and moved there at the end, so that a failed write leaves the old product untouched.


def is_our_netcdf(path) -> bool:
    """True if ``path`` is a netCDF file whose ``producer`` attribute is nonschw-ti."""
    path = pathlib.Path(path)
    try:
        with open(path, "rb") as fh:
            if fh.read(8) != b"\x89HDF\r\n\x1a\n":
                return False
        xr = _xr()
        with xr.open_dataset(path, engine="h5netcdf") as opened:
            return opened.attrs.get("producer") == PRODUCER
    except Exception:  # unreadable, not netCDF, no xarray: not ours
        return False


def _zarr_root_attrs(path: pathlib.Path) -> dict | None:
    """The root attributes of a Zarr store (format 2 or 3), read as JSON; None if not a store."""
    for name, pick in ((".zattrs", lambda d: d), ("zarr.json", lambda d: d.get("attributes", {}))):
        meta = path / name
        if meta.is_file():
            try:
                return pick(json.loads(meta.read_text()))
            except (OSError, ValueError, AttributeError):
                return {}
    return None


#: The files at the top of a Zarr store (format 2 and 3); everything else there is an array folder.
ZARR_META = (".zattrs", ".zgroup", ".zmetadata", "zarr.json")


def foreign_entries(path) -> list[str]:
    """What a Zarr store at ``path`` holds that is not part of a store: top-level files other than
    its metadata, folders that are not arrays, links anywhere at the top. Replacing a store deletes
    it whole, so a store with any of these is never replaced (a user's notes kept in it)."""
    out = []
    for entry in sorted(pathlib.Path(path).iterdir()):
        if entry.is_symlink():
            out.append(entry.name)
        elif entry.is_dir():
            if not ((entry / ".zarray").is_file() or (entry / "zarr.json").is_file()):
                out.append(entry.name + "/")
        elif entry.name not in ZARR_META:
            out.append(entry.name)
    return out


def is_zarr_store(path) -> bool:
    """A folder with a Zarr group's metadata (``.zgroup`` or ``zarr.json``) and root attributes."""
    path = pathlib.Path(path)
    return (path.is_dir() and not path.is_symlink() and _zarr_root_attrs(path) is not None
            and ((path / ".zgroup").is_file() or (path / "zarr.json").is_file()))


def is_our_zarr(path) -> bool:
    """True if ``path`` is a Zarr store whose ``producer`` attribute is nonschw-ti."""
    path = pathlib.Path(path)
    attrs = _zarr_root_attrs(path) if path.is_dir() else None
    return bool(attrs) and attrs.get("producer") == PRODUCER


def _temporary(path: pathlib.Path) -> pathlib.Path:
    return path.with_name(f".{path.name}.part-{os.getpid()}")


def _remove(path: pathlib.Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()


def write_netcdf(data, path) -> pathlib.Path:
    """Write ``data`` (an ``xarray.Dataset``) as netCDF-4 to ``path`` (replaced at the end)."""
    _require("h5netcdf")
    path = pathlib.Path(path)
    # Made in memory, then written as plain bytes: HDF5 that meets a full disk or a file-size
    # limit while it writes a file leaves that file open and can crash the process at its exit.
    try:
        image = data.to_netcdf(None, engine="h5netcdf", format="NETCDF4")
    except ValueError as exc:  # xarray < 2025.7 (the last for Python 3.10) makes bytes with scipy only:
        if "bytes" not in str(exc):  # there HDF5 writes the file itself
            raise
        image = None
    with replaced_atomically(path) as tmp:
        if image is None:
            data.to_netcdf(tmp, engine="h5netcdf", format="NETCDF4")
        else:
            tmp.write_bytes(image)
    return path


def write_zarr(data, path) -> pathlib.Path:
    """Write ``data`` as a Zarr store (format 2, consolidated metadata: readable by zarr 2 and 3)
    at ``path``; an existing store or file there is replaced once the new one is complete (it is
    moved aside first and back if the new one cannot be moved in)."""
    zarr = _require("zarr")
    path = pathlib.Path(path)
    tmp = _temporary(path)
    options = {"zarr_format": 2} if int(zarr.__version__.split(".")[0]) >= 3 else {}
    old = path.with_name(f".{path.name}.old-{os.getpid()}")
    # Made in memory, then written file by file here: zarr's own writers meeting a full disk or a
    # file-size limit name no file and can leave files behind after the error.
    entries: dict = {}
    store = zarr.storage.MemoryStore(store_dict=entries) if options else entries
    data.to_zarr(store, mode="w", consolidated=True, **options)
    _restore_stale(path)
    try:
        for key, value in sorted(entries.items()):
            where = tmp.joinpath(*key.split("/"))
            where.parent.mkdir(parents=True, exist_ok=True)
            with naming_errors(path):
                where.write_bytes(value.to_bytes() if hasattr(value, "to_bytes") else bytes(value))
        if path.exists() or path.is_symlink():
            os.replace(path, old)  # the old store kept, by another name, until the new one is in place
        os.replace(tmp, path)
        _remove(old)
    except BaseException as exc:
        if (old.exists() or old.is_symlink()) and not (path.exists() or path.is_symlink()):
            try:
                os.replace(old, path)  # the new store never arrived: the old one back
            except OSError as back:
                why = getattr(exc, "strerror", None) or type(exc).__name__
                raise NonschwError(f"{path}: the new store could not be moved in ({why}), nor the old one back "
                                   f"({back.strerror}); the old store is kept as {old} (the next export puts "
                                   f"it back first, or: mv {old} {path})") from exc
        raise
    finally:
        _remove(tmp)
    return path


def _restore_stale(path: pathlib.Path) -> None:
    """Put back an old store that a write of ``path`` interrupted for good (killed, or neither
    rename worked) left hidden as ``.NAME.old-PID`` of a process that has ended, where nothing is
    at ``path`` now: the store that was there is then there again before it is replaced."""
    if path.exists() or path.is_symlink():
        return
    for hidden in sorted(path.parent.glob(f".{path.name}.old-*")):
        pid = hidden.name.rpartition("-")[2]
        if not pid.isdigit() or _alive(int(pid)):
            continue
        os.replace(hidden, path)
        return


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return False  # (this process: a write of before, whose rename back failed)
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # (another user's process)
        return True
    return True
