"""A map from Python in one call: ``scan_map`` (any indicator) and ``fli_map`` take the spec's keys as
keywords, an array-valued parameter or start being an axis, run the map and return it as an
``xarray.Dataset``: the one ``read_dataset(journal).to_xarray()`` gives, since the call writes the
spec's TOML text, parses it as a spec file is parsed (every check, one-line errors) and runs it
with ``run_scan`` (journalled in ``out``, or in a folder that is removed afterwards).

    >>> import numpy as np
    >>> from nonschw_ti import fli_map
    >>> x = fli_map(E=0.9915, L=4.0, Q=np.linspace(4e-4, 1.4e-3, 6), k0=np.linspace(-0.01, 0.008, 6),
    ...             k1=0.01, k2=0.1, k3=1.0, r0=70.0, step=0.04, alpha=1.5, until_tau=2e5)
    >>> x.fli.dims
    ('k0', 'Q')
"""
from __future__ import annotations

import pathlib
import tempfile
from typing import Mapping

import numpy as np

from ..errors import NonschwError
from ..system.contract import get_system
from .dataset import read_dataset
from .run import run_scan
from .spec_toml import parse_spec
from .spec_toml import _toml_value as toml_value


def _axis_or_value(name: str, value):
    """(values tuple, None) for an array-valued keyword (an axis), (None, float) for a number."""
    if isinstance(value, (str, bytes, Mapping)):
        raise NonschwError(f"{name} = {value!r} must be a number or an array of numbers")
    a = np.asarray(value, dtype=np.float64) if not np.isscalar(value) else None
    if a is None:
        return None, value
    if a.ndim == 0:
        return None, float(a)
    if a.ndim != 1 or a.size == 0:
        raise NonschwError(f"{name} has shape {a.shape}; an axis is a 1-D array of values")
    return tuple(float(v) for v in a), None


def map_spec_text(*, system: str | None = None, name: str = "map", description: str | None = None,
                  method: str = "two-particle", scheme: str = "S4", step: float | None = None,
                  until: float | None = None, until_tau: float | None = None, alpha: float = 0.0,
                  d0: float | None = None, threshold: float | None = None, stop_at_threshold: bool = False,
                  refine: Mapping | None = None, convergence: Mapping | None = None, **values) -> str:
    """The TOML text of the map ``scan_map`` runs (its keywords); the parameters and starts not
    given take the system's defaults (the second start 0)."""
    row = get_system(system)
    unknown = sorted(set(values) - set(row.axis_names))
    if unknown:
        from ..errors import did_you_mean
        raise NonschwError(f"{row.name} has no parameter or start {unknown[0]!r}"
                           f"{did_you_mean(unknown[0], row.axis_names)} (it has {', '.join(row.axis_names)})")
    params, axes = dict(zip(row.param_names, row.defaults)), []
    for key, value in values.items():
        grid, number = _axis_or_value(key, value)
        if grid is not None:
            axes.append((key, grid))
            number = grid[0]
        params[key] = number
    if not axes:
        raise NonschwError("a map needs an axis: give one or two parameters or starts as arrays of values")
    first, second = row.start_names
    if first not in params:
        raise NonschwError(f"give {first} (a number, or an array of values: an axis)")
    params.setdefault(second, 0.0)
    if until is None and until_tau is None:
        until = row.default_span
    described = description or f"a map over ({', '.join(k for k, _ in axes)}) made by scan_map"
    lines = [f"name = {toml_value(name)}", f"description = {toml_value(described)}"]
    lines += [f"system = {toml_value(row.name)}"] if system is not None else []
    lines += ["", "[params]"] + [f"{k} = {toml_value(float(v))}" for k, v in params.items()]
    integrator = {"scheme": scheme, "step": row.default_step if step is None else step, "until": until,
                  "until_tau": until_tau, "alpha": alpha or None}
    lines += ["", "[integrator]"] + [f"{k} = {toml_value(v)}" for k, v in integrator.items() if v is not None]
    indicator = {"kind": "fli", "method": method, "d0": d0, "threshold": threshold,
                 "stop_at_threshold": stop_at_threshold or None}
    lines += ["", "[indicator]"] + [f"{k} = {toml_value(v)}" for k, v in indicator.items() if v is not None]
    for key, grid in axes:
        lines += ["", "[[axes]]", f"name = {toml_value(key)}", f"values = {toml_value(list(grid))}"]
    for table, given in (("refine", refine), ("convergence", convergence)):
        if given:
            lines += ["", f"[{table}]"] + [f"{k} = {toml_value(v)}" for k, v in dict(given).items()]
    return "\n".join(lines) + "\n"


def scan_map(*, out=None, threads: int | None = None, progress: bool = True, tile_size: int | None = None,
             resume: bool = False, **keywords):
    """Run a map of any indicator (``method``: two-particle, tangent, sali, gali, ...) over one or
    two axes and return it as an ``xarray.Dataset`` (needs the ``xarray`` extra).

    Keywords as the spec's keys: the system's parameters and starts (the metric's E, L, Q,
    k0..k3, r0, pr0; an array of values makes it an axis, at most two), ``system``, ``scheme``,
    ``step``, ``until`` or ``until_tau``, ``alpha``, ``method``, ``d0``, ``threshold``,
    ``stop_at_threshold``, ``refine`` and ``convergence`` (their tables as dicts), ``name`` and
    ``description``. ``out``: the folder of the journal (``NAME.mcap``, with ``resume`` continued);
    None runs in a temporary folder, removed afterwards. Ctrl-C finishes the tile being computed,
    keeps what is done in ``out``'s journal and raises ``KeyboardInterrupt``."""
    spec = parse_spec(map_spec_text(**keywords), "<scan_map>")
    with tempfile.TemporaryDirectory(prefix="nonschw-map-") as scratch:
        folder = pathlib.Path(scratch if out is None else out)
        outcome = run_scan(spec, folder, resume=resume, threads=threads, tile_size=tile_size,
                           show_progress=progress)
        if outcome.interrupted:
            where = f"; {outcome.mcap} keeps the finished tiles (resume=True goes on)" if out is not None else ""
            raise KeyboardInterrupt(f"scan_map interrupted{where}")
        x = read_dataset(outcome.mcap).to_xarray()
        return x.load() if hasattr(x, "load") else x


def fli_map(*, method: str = "two-particle", **keywords):
    """``scan_map`` with an FLI method (default the paper's two-particle FLI; ``tangent``: the
    variational one)."""
    from ..indicators import carrier

    reads = carrier(method).reads if method else None
    if reads is None or reads.name != "fli":
        raise NonschwError(f"fli_map takes an FLI method (two-particle, tangent), not {method!r}; "
                           "scan_map takes any indicator")
    return scan_map(method=method, **keywords)


__all__ = ["fli_map", "map_spec_text", "scan_map"]
