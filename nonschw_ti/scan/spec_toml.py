"""Scan specifications: TOML files that describe a parameter scan or a figure reproduction.

    name = "fig06a"                  description = "..."
    system = "deformed-schwarzschild" (the default; a registered system's name: ``system.contract``)
    [params]      E L Q k0 k1 k2 k3 r0 pr0     (the base point in the system's names; every key may be scanned)
    [integrator]  scheme step until | until_tau, alpha, fused, variants=[{scheme, step}, ...] (kind "orbit")
    [indicator]   kind = "fli" | "section" | "orbit" (or an indicator's name: a map of it), method,
                  d0, threshold, samples
    [[axes]]      name (one of [params]' names), start stop num | values
    [section]     r0 = [...] (the orbits of every panel) or [[...], ...] (one list per panel), capacity
                  (the system's first start name: Henon-Heiles' y0)
    [refine]      start = [per axis] (FLI maps computed level by level; scan.refine), near, guard, unsettled
    [presets.N]   overrides: until step scheme samples capacity r0 (y0, ...) num = [per axis], stop_at_threshold,
                  refine = {start, near, guard, unsettled}

Unknown keys are rejected with the nearest valid one; every error is one line that names the
file and the key. ``load_spec(path, preset)`` returns a frozen, fully resolved ``ScanSpec`` (``spec``); ``derive``
writes a changed spec as TOML and reads it back.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import pathlib
import stat
import sys

import numpy as np

from ..engine.batch import MAX_STEPS, whole_steps
from ..errors import NonschwError, did_you_mean
from ..files import MCAP_MAGIC
from ..indicators import METHODS, carrier
from ..indicators.two_particle import PULL_BACK
from ..integrators.schemes import SCHEMES, get_scheme
from ..system.contract import System, get_system
from .refine import Refine
from .spec import (KINDS, MAX_ORBITS, NAME_PATTERN, SIDES, STATES, TRENDS, Axis, Claim, ScanSpec,
                   SpecError, Statement, Variant, system_name)

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

#: The longest spec text, in characters.
MAX_SPEC_CHARS = 1_000_000
TOP_KEYS = ("name", "description", "system", "params", "integrator", "indicator", "axes", "section", "refine", "presets",
            "claims", "statements", "convergence")
CONVERGENCE_KEYS = ("checkpoints", "half_step")
#: The stride of the sigma/2 twin's cells on a dense map with half_step = true (every 4th cell per axis).
HALF_STEP_STRIDE = 4
#: The most checkpoints a map keeps (checkpoints = K: T/2^K ... T/2).
MAX_CHECKPOINTS = 16
CLAIM_KEYS = ("figure", "text", "axis", "value", "side", "state")
STATEMENT_KEYS = ("figure", "text", "trend")
INTEGRATOR_KEYS = ("scheme", "step", "until", "until_tau", "alpha", "fused", "variants")
INDICATOR_KEYS = ("kind", "method", "d0", "threshold", "samples", "stop_at_threshold")
AXIS_KEYS = ("name", "start", "stop", "num", "values")
SECTION_KEYS = ("r0", "capacity")  # (r0: the system's first start name)
PRESET_KEYS = ("until", "until_tau", "step", "scheme", "samples", "capacity", "r0", "num", "stop_at_threshold",
               "refine")


def _start_key(keys: tuple, system: System) -> tuple:
    """``keys`` with "r0" as the system's first start name (Henon-Heiles: y0)."""
    return tuple(system.start_names[0] if k == "r0" else k for k in keys)


def _system(path, raw: dict) -> System:
    """system = "...": a registered system (default: the paper's metric)."""
    name = _string(path, "system", system_name(raw))  # (a spec without one is of the paper's metric)
    try:
        return get_system(name)
    except NonschwError as exc:
        _fail(path, f"system: {exc}")
REFINE_KEYS = ("start", "near", "guard", "unsettled")
VARIANT_KEYS = ("scheme", "step")


def _fail(path, message: str):
    raise SpecError(f"{path}: {message}")


def _check_keys(path, where: str, table: dict, allowed: tuple) -> None:
    if not isinstance(table, dict):
        _fail(path, f"{where} must be a table")
    for key in table:
        if key not in allowed:
            full = f"{where}.{key}" if where else key
            _fail(path, f"unknown key {full!r}{did_you_mean(key, allowed)}")


def _number(path, where: str, value, *, positive=False, nonzero=False, allow_none=False):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(path, f"{where} = {value!r} must be a number")
    value = float(value)
    if not math.isfinite(value):
        _fail(path, f"{where} = {value!r} must be finite")
    if positive and value <= 0:
        _fail(path, f"{where} = {value!r} must be > 0")
    if nonzero and value == 0:
        _fail(path, f"{where} = {value!r} must be non-zero")
    return value


def _integer(path, where: str, value, minimum: int):
    if isinstance(value, bool) or not isinstance(value, int):
        _fail(path, f"{where} = {value!r} must be an integer")
    if value < minimum:
        _fail(path, f"{where} = {value!r} must be >= {minimum}")
    return int(value)


def _string(path, where: str, value, choices=None):
    if not isinstance(value, str):
        _fail(path, f"{where} = {value!r} must be a string")
    if choices is not None and value not in choices:
        _fail(path, f"{where} = {value!r} is not one of {', '.join(choices)}{did_you_mean(value, choices)}")
    return value


def _scheme(path, where: str, value):
    value = _string(path, where, value)
    if value not in SCHEMES:
        try:
            get_scheme(value)
        except NonschwError as exc:
            _fail(path, f"{where}: {exc}")
    return value


def _axis(path, i: int, table: dict, names: tuple, num_override=None) -> Axis:
    where = f"axes[{i}]"
    _check_keys(path, where, table, AXIS_KEYS)
    if "name" not in table:
        _fail(path, f"{where}.name is missing")
    name = _string(path, f"{where}.name", table["name"], names)
    has_values = "values" in table
    has_range = any(k in table for k in ("start", "stop", "num"))
    if has_values and has_range:
        _fail(path, f"{where} ({name}): give either values or start/stop/num, not both")
    if has_values:
        vals = table["values"]
        if not isinstance(vals, list):
            _fail(path, f"{where}.values must be a list of numbers")
        if not vals:
            _fail(path, f"{where} ({name}): values is empty")
        values = tuple(_number(path, f"{where}.values[{j}]", v) for j, v in enumerate(vals))
        if num_override is not None:
            _fail(path, f"preset num cannot resize axis {name!r}, which lists its values")
    else:
        for key in ("start", "stop", "num"):
            if key not in table:
                _fail(path, f"{where} ({name}): {key} is missing (or give values = [...])")
        start = _number(path, f"{where}.start", table["start"])
        stop = _number(path, f"{where}.stop", table["stop"])
        num = _integer(path, f"{where}.num", table["num"], 0)
        if num_override is not None:
            num = _integer(path, f"preset num for axis {name!r}", num_override, 0)
        if num > MAX_AXIS_POINTS:
            _fail(path, f"{where} ({name}): num = {num}; an axis has at most {MAX_AXIS_POINTS} points (2^24)")
        if num < 1:
            _fail(path, f"{where} ({name}): num = {num} leaves the axis empty")
        values = tuple(float(v) for v in np.linspace(start, stop, num))
    return Axis(name, values)


def _read_toml(path, text: str) -> dict:
    if len(text) > MAX_SPEC_CHARS:
        _fail(path, f"{len(text)} characters; a spec file holds at most {MAX_SPEC_CHARS}")
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        _fail(path, f"not valid TOML: {str(exc).splitlines()[0]}")
    except RecursionError:
        _fail(path, "not valid TOML here: arrays or tables nested too deeply")
    _check_keys(path, "", raw, TOP_KEYS)
    for key in ("name", "params", "integrator", "indicator"):
        if key not in raw:
            _fail(path, f"missing [{key}]" if key != "name" else "missing name")
    return raw


def _header(path, raw: dict) -> tuple[str, str]:
    """name (a plain file name) and description."""
    name = _string(path, "name", raw["name"])
    if not NAME_PATTERN.fullmatch(name) or name.startswith("."):
        _fail(path, f"name = {name!r} must be a plain file name (letters, digits, '.', '_', '-'; at most 100)")
    description = _string(path, "description", raw.get("description", ""))
    if "\x00" in description:  # (netCDF attributes and many readers cannot hold one)
        _fail(path, "description holds a NUL character")
    return name, description


def _preset_table(path, raw: dict, preset: str | None, system: System) -> tuple[dict, tuple]:
    """[presets.NAME]: the overrides of the chosen preset (a section's orbits under "r0"), and
    the names of all presets."""
    presets = raw.get("presets", {})
    keys = _start_key(PRESET_KEYS, system)
    if not isinstance(presets, dict):
        _fail(path, "presets must be a table of [presets.NAME] tables")
    for name, table in presets.items():
        _check_keys(path, f"presets.{name}", table, keys)
    if preset is None:
        return {}, tuple(presets)
    if preset not in presets:
        choices = tuple(presets) or ("(none defined)",)
        _fail(path, f"unknown preset {preset!r}{did_you_mean(preset, presets)}; defined: {', '.join(choices)}")
    over = dict(presets[preset])
    if system.start_names[0] in over:
        over["r0"] = over.pop(system.start_names[0])
    return over, tuple(presets)


def _params_table(path, params: dict, system: System) -> dict:
    """[params]: the base point (every key may be scanned): every parameter of the system, and
    its start numbers (the first may be left to the axes or sections, the second is 0 if absent)."""
    if isinstance(params, dict):
        for key in params:
            if key not in system.axis_names:
                _fail(path, f"unknown key 'params.{key}'{did_you_mean(key, system.axis_names)}: {system.name}'s "
                            f"are {', '.join(system.axis_names)}")
    _check_keys(path, "params", params, system.axis_names)
    first, second = system.start_names
    resolved = {}
    for key in system.axis_names:
        if key in params:
            resolved[key] = _number(path, f"params.{key}", params[key])
        elif key in system.param_names:
            _fail(path, f"params.{key} is missing")
        else:
            resolved[key] = None if key == first else 0.0
    problem = system.problem({k: resolved[k] for k in system.param_names}) if system.problem else None
    if problem:
        _fail(path, f"params: {problem}")
    return resolved


def _integrator_table(path, integ: dict, over: dict, system: System) -> dict:
    """[integrator]: scheme, step, until | until_tau, alpha, fused (variants are read apart)."""
    _check_keys(path, "integrator", integ, INTEGRATOR_KEYS)
    has_w = "until" in integ or "until" in over
    has_tau = "until_tau" in integ or "until_tau" in over
    if has_w == has_tau:
        _fail(path, "integrator needs exactly one of until (in w) and until_tau (in proper time)")
    alpha = _number(path, "integrator.alpha", integ.get("alpha", 0.0))
    if not system.has_alpha and (alpha != 0.0 or has_tau):
        key = "until_tau" if has_tau else "alpha"
        _fail(path, f"integrator.{key}: {system.name} has no time transformation (its clock is w: give until)")
    problem = system.alpha_problem(alpha) if system.alpha_problem else None
    if problem:
        _fail(path, f"integrator.alpha = {problem}")
    fused = integ.get("fused", False)
    if not isinstance(fused, bool):
        _fail(path, f"integrator.fused = {fused!r} must be true or false")
    span = {key: (_number(path, f"integrator.{key}", over.get(key, integ.get(key)), positive=True) if has else None)
            for key, has in (("until", has_w), ("until_tau", has_tau))}
    step = _number(path, "integrator.step", over.get("step", integ.get("step", system.default_step)), nonzero=True)
    _check_steps(path, span["until"] or span["until_tau"], step, "integrator")
    return {"scheme": _scheme(path, "integrator.scheme", over.get("scheme", integ.get("scheme", "S4"))),
            "step": step, **span, "alpha": alpha, "fused": fused}


def _check_steps(path, span: float, step: float, where: str) -> None:
    """until (or until_tau) / |step| must be a number of steps the kernels can count."""
    if span / abs(step) > MAX_STEPS:
        _fail(path, f"{where}: {span:g} / step {step:g} = {span / abs(step):.3g} steps; at most {MAX_STEPS:.3g} (2^62)")


def _map_kind(path, ind: dict) -> tuple[str, str]:
    """(kind, method) of [indicator]: kind = "<indicator>" (a registered carrier or an alias of
    one: "sali", "gali", "lyapunov_spectrum", ...) is a map of it, kind "fli" with that method."""
    kind, method = ind.get("kind", "fli"), ind.get("method")
    if isinstance(kind, str) and kind not in KINDS:
        try:
            row = carrier(kind)
        except NonschwError:
            _string(path, "indicator.kind", kind, KINDS + METHODS)  # (fails: the nearest kind or method)
        if method is not None and _carrier_name(path, method) != row.name:
            _fail(path, f"indicator.kind = {kind!r} maps method {row.name!r}, but indicator.method = {method!r}")
        return "fli", row.name
    kind = _string(path, "indicator.kind", kind, KINDS)
    return kind, _carrier_name(path, "two-particle" if method is None else method)


def _carrier_name(path, method) -> str:
    """The registry name of indicator.method (a carrier's name or alias)."""
    if not isinstance(method, str):
        _fail(path, f"indicator.method = {method!r} must be a string")
    try:
        return carrier(method).name
    except NonschwError:
        return _string(path, "indicator.method", method, METHODS)  # (fails, naming the nearest)


def _indicator_table(path, ind: dict, over: dict) -> dict:
    """[indicator]: kind, method, d0, threshold (default: the method's reading's; none for a
    method without one), samples, stop_at_threshold."""
    _check_keys(path, "indicator", ind, INDICATOR_KEYS)
    kind, method = _map_kind(path, ind)
    reads = carrier(method).reads
    d0 = _number(path, "indicator.d0", ind.get("d0", 1e-8), positive=True)
    if d0 >= PULL_BACK:
        _fail(path, f"indicator.d0 = {d0!r} must be < {PULL_BACK:g} (the pull-back distance)")
    samples = over.get("samples", ind.get("samples"))
    samples = None if samples is None else _integer(path, "indicator.samples", samples, 1)
    stop = over.get("stop_at_threshold", ind.get("stop_at_threshold", False))
    if not isinstance(stop, bool):
        _fail(path, f"indicator.stop_at_threshold = {stop!r} must be true or false")
    if stop and kind != "fli":
        _fail(path, "indicator.stop_at_threshold is for indicator.kind = \"fli\" (it ends an orbit at the threshold)")
    if reads is None and kind == "fli":
        if ind.get("threshold") is not None or stop:
            _fail(path, f"indicator.method = {method!r} has no reading (no output read against a threshold): "
                        "leave out indicator.threshold and stop_at_threshold")
        threshold = None
    else:
        default = reads.threshold if kind == "fli" else 6.0  # (sections and orbits keep 0.2's digests)
        threshold = _number(path, "indicator.threshold", ind.get("threshold", default))
        if kind == "fli" and reads.chaotic == "below" and not threshold > 0.0:
            _fail(path, f"indicator.threshold = {threshold!r} must be > 0 ({reads.name} reads chaotic below it)")
    return {"kind": kind, "method": method, "d0": d0, "threshold": threshold,
            "samples": 1000 if kind == "orbit" and samples is None else samples, "stop_at_threshold": stop}


def _variants(path, integ: dict, kind: str, scheme: str, step: float) -> tuple:
    """integrator.variants: the {scheme, step} of each orbit of a panel (kind "orbit" only)."""
    if "variants" not in integ:
        return (Variant(scheme, step),) if kind == "orbit" else ()
    if kind != "orbit":
        _fail(path, "integrator.variants is only for indicator.kind = \"orbit\"")
    if not isinstance(integ["variants"], list) or not integ["variants"]:
        _fail(path, "integrator.variants must be a non-empty list of {scheme, step} tables")
    out = []
    for j, v in enumerate(integ["variants"]):
        _check_keys(path, f"integrator.variants[{j}]", v, VARIANT_KEYS)
        out.append(Variant(_scheme(path, f"integrator.variants[{j}].scheme", v.get("scheme", scheme)),
                           _number(path, f"integrator.variants[{j}].step", v.get("step", step), nonzero=True)))
    return tuple(out)


def _axes_table(path, raw: dict, over: dict, kind: str, preset: str | None, names: tuple,
                budget: bool = True) -> tuple[Axis, ...]:
    """[[axes]]: at most two scanned names, each start/stop/num or values (preset num resizes);
    their size checked first (``_check_map_size``; the memory of a run of them with ``budget``)."""
    axes_raw = raw.get("axes", [])
    if not isinstance(axes_raw, list):
        _fail(path, "axes must be an array of tables ([[axes]])")
    if len(axes_raw) > 2:
        _fail(path, f"{len(axes_raw)} axes given; a scan has at most 2")
    if kind == "fli" and not axes_raw:
        _fail(path, "indicator.kind = \"fli\" needs one or two [[axes]]")
    nums = over.get("num")
    if nums is not None and (not isinstance(nums, list) or len(nums) != len(axes_raw)):
        _fail(path, f"presets.{preset}.num must list one count per axis ({len(axes_raw)})")
    _check_map_size(path, [_axis_count(a, None if nums is None else nums[i]) for i, a in enumerate(axes_raw)],
                    refined="refine" in raw or "refine" in over, run=budget)  # (before any axis is expanded)
    axes = tuple(_axis(path, i, a, names, None if nums is None else nums[i]) for i, a in enumerate(axes_raw))
    names = [a.name for a in axes]
    if len(set(names)) != len(names):
        _fail(path, f"axis {names[0]!r} is scanned twice")
    total = int(np.prod([a.num for a in axes], dtype=np.float64)) if axes else 1
    if total > MAX_ORBITS:
        _fail(path, f"the axes make {total} grid points; a scan has at most {MAX_ORBITS} orbits")
    return axes


#: The memory a map's run takes beyond its orbits (Python, NumPy, Taichi, rerun), and per orbit at
#: its peak (the dataset's arrays, the journal's tiles read back, the recording and the figures;
#: a refined map also holds its levels' flags): measured, the peak resident memory of a 512^2 and
#: a 1024^2 map_Q_k0 map was 0.31 and 0.73 GB, about 550 bytes an orbit over 0.18 GB for a tiny one.
MAP_BASE_BYTES = 256 << 20
ORBIT_BYTES = {False: 640, True: 768}
#: An axis' values, held as Python floats in a tuple (so an axis is never made longer than
#: MAX_AXIS_POINTS: 0.5 GB; a 2-D map reaches MAX_ORBITS with two axes of 10^4).
AXIS_VALUE_BYTES = 32
MAX_AXIS_POINTS = 1 << 24


def _axis_count(table, num_override) -> int:
    """The points an [[axes]] table asks for, read without making them (a wrong type is left to
    ``_axis`` to report)."""
    if not isinstance(table, dict):
        return 1
    if "values" in table:
        return len(table["values"]) if isinstance(table["values"], list) else 1
    num = table.get("num") if num_override is None else num_override
    return num if isinstance(num, int) and not isinstance(num, bool) and num > 0 else 1


def map_bytes(counts, refined: bool) -> int:
    """About the most memory a run of a map with axes of ``counts`` points takes (bytes)."""
    total = math.prod(counts)
    return MAP_BASE_BYTES + total * ORBIT_BYTES[bool(refined)] + AXIS_VALUE_BYTES * sum(counts)


def _check_map_size(path, counts, refined: bool, run: bool = True) -> None:
    """Refuse an axis of more than MAX_AXIS_POINTS points, a map of more than MAX_ORBITS orbits
    (a refined map: its finest level) or, with ``run``, one whose run would need more memory than
    this process may take (one line with both numbers)."""
    from ..resources import gib, memory_room

    for i, n in enumerate(counts):
        if n > MAX_AXIS_POINTS:
            _fail(path, f"axes[{i}]: num = {n}; an axis has at most {MAX_AXIS_POINTS} points (2^24)")
    total = math.prod(counts)
    if total > MAX_ORBITS:
        _fail(path, f"the axes make {total} grid points; a scan has at most {MAX_ORBITS} orbits")
    if not run:
        return
    need, (room, why) = map_bytes(counts, refined), memory_room()
    if need > room:
        size = " x ".join(map(str, counts))
        _fail(path, f"a {size} map ({total} orbits{', its finest level' if refined else ''}) needs about "
                    f"{gib(need)} of memory; {why} leaves {gib(room)} here (a coarser grid, or a bigger machine)")


def _refine_table(path, raw: dict, over: dict, kind: str, axes: tuple, preset: str | None) -> Refine | None:
    """[refine]: the start grid (one count per axis; every axis' num must be start * 2^K with one
    K for all), the FLI margin ``near`` (> 0) and the ``guard`` ring (cells, >= 0)."""
    table = raw.get("refine")
    if "refine" in over:
        _check_keys(path, f"presets.{preset}.refine", over["refine"], REFINE_KEYS)
        table = {**(table or {}), **over["refine"]}
    if table is None:
        return None
    _check_keys(path, "refine", table, REFINE_KEYS)
    if kind != "fli":
        _fail(path, "[refine] is for indicator.kind = \"fli\" (maps of the FLI)")
    start = table.get("start")
    if not isinstance(start, list) or len(start) != len(axes):
        _fail(path, f"refine.start must list one count per axis ({len(axes)})")
    start = tuple(_integer(path, f"refine.start[{i}]", n, 1) for i, n in enumerate(start))
    levels = set()
    for i, (axis, n) in enumerate(zip(axes, start)):
        ratio = axis.num // n
        if axis.num % n or ratio & (ratio - 1):
            _fail(path, f"axes[{i}] ({axis.name}): num = {axis.num} is not refine.start = {n} times a power of 2 "
                        f"({', '.join(str(n << k) for k in range(5))}, ...)")
        levels.add(ratio.bit_length() - 1)
    if len(levels) != 1:
        _fail(path, f"refine.start = {list(start)}: every axis needs the same number of doublings to its num "
                    f"({', '.join(str(a.num) for a in axes)})")
    near = _number(path, "refine.near", table.get("near", 0.5), positive=True)
    guard = _integer(path, "refine.guard", table.get("guard", 1), 0)
    widest = max(a.num for a in axes)
    if guard > widest:
        _fail(path, f"refine.guard = {guard} is wider than the map ({widest} cells along its longest axis); "
                    f"at most {widest}")
    unsettled = table.get("unsettled", False)
    if not isinstance(unsettled, bool):
        _fail(path, f"refine.unsettled = {unsettled!r} must be true or false")
    return Refine(start=start, levels=levels.pop(), near=near, guard=guard, unsettled=unsettled)


def _section_r0(path, r0_list, n_panels: int, key: str = "r0", positive: bool = True) -> tuple:
    """section.r0 (``key``: the system's first start name): one list of orbits for every panel,
    or one list per panel."""
    if not isinstance(r0_list, list) or not r0_list:
        _fail(path, f"indicator.kind = \"section\" needs section.{key} = [ ... ] (the orbits to draw)")
    if not all(isinstance(v, list) for v in r0_list):
        flat = tuple(_number(path, f"section.{key}[{j}]", v, positive=positive) for j, v in enumerate(r0_list))
        return tuple(flat for _ in range(n_panels))
    if len(r0_list) != n_panels:
        _fail(path, f"section.{key} gives {len(r0_list)} lists of orbits for {n_panels} panels")
    if len({len(v) for v in r0_list}) != 1 or not r0_list[0]:
        _fail(path, f"section.{key}: every panel needs the same (non-zero) number of orbits")
    return tuple(tuple(_number(path, f"section.{key}[{i}][{j}]", v, positive=positive) for j, v in enumerate(row))
                 for i, row in enumerate(r0_list))


def _section_table(path, raw: dict, over: dict, kind: str, axes: tuple, params: dict,
                   system: System) -> tuple[tuple, int]:
    """[section]: the orbits of every panel (under the system's first start name, r0 for the
    metric) and the capacity; fills that start in params where sections give it."""
    key = system.start_names[0]
    sec = raw.get("section", {})
    _check_keys(path, "section", sec, _start_key(SECTION_KEYS, system))
    r0_list = over.get("r0", sec.get(key))
    capacity = _integer(path, "section.capacity", over.get("capacity", sec.get("capacity", 4096)), 1)
    names = [a.name for a in axes]
    section_r0: tuple = ()
    if kind == "section":
        section_r0 = _section_r0(path, r0_list, int(np.prod([a.num for a in axes])) if axes else 1, key,
                                 positive=key in system.positive_starts)
        if key in names:
            _fail(path, f"a section scan cannot also scan {key} (section.{key} lists the orbits)")
    elif r0_list is not None:
        _fail(path, f"section.{key} is only for indicator.kind = \"section\"")
    if kind != "section" and params[key] is None and key not in names:
        _fail(path, f"params.{key} is missing")
    if params[key] is None:
        params[key] = float("nan")
    return section_r0, capacity


def _table_rows(path, raw: dict, name: str, keys: tuple, fits: bool, what: str) -> list:
    """[(where, row)] of the array of tables ``name``, every row with exactly ``keys``; the
    tables are refused where the scan does not ``fit`` them (they are for ``what``)."""
    rows = raw.get(name, [])
    if not isinstance(rows, list):
        _fail(path, f"{name} must be an array of tables ([[{name}]])")
    if rows and not fits:
        _fail(path, f"[[{name}]] are for {what}")
    out = []
    for i, row in enumerate(rows):
        where = f"{name}[{i}]"
        _check_keys(path, where, row, keys)
        for key in keys:
            if key not in row:
                _fail(path, f"{where}.{key} is missing")
        out.append((where, row))
    return out


def _claims_table(path, raw: dict, kind: str, axes: tuple) -> tuple:
    """[[claims]]: the paper's statements about a 1-D FLI scan, each strictly inside the scanned
    range (so the scan brackets it)."""
    rows = _table_rows(path, raw, "claims", CLAIM_KEYS, kind == "fli" and len(axes) == 1, "1-D FLI scans")
    out = []
    for where, row in rows:
        claim = Claim(figure=_string(path, f"{where}.figure", row["figure"]), text=_string(path, f"{where}.text", row["text"]),
                      axis=_string(path, f"{where}.axis", row["axis"], (axes[0].name,)),
                      value=_number(path, f"{where}.value", row["value"]),
                      side=_string(path, f"{where}.side", row["side"], SIDES),
                      state=_string(path, f"{where}.state", row["state"], STATES))
        lo, hi = min(axes[0].values), max(axes[0].values)
        if not lo < claim.value < hi:
            _fail(path, f"{where}.value = {claim.value!r} lies outside the scanned {claim.axis} in [{lo:g}, {hi:g}]")
        out.append(claim)
    return tuple(out)


def _statements_table(path, raw: dict, kind: str, axes: tuple) -> tuple:
    """[[statements]]: the paper's qualitative statements about the panels of a 1-D scan."""
    fits = kind in ("fli", "section") and len(axes) == 1 and axes[0].num >= 2
    out = []
    for where, row in _table_rows(path, raw, "statements", STATEMENT_KEYS, fits,
                                  "1-D FLI or section scans of at least two panels"):
        out.append(Statement(figure=_string(path, f"{where}.figure", row["figure"]),
                             text=_string(path, f"{where}.text", row["text"]),
                             trend=_string(path, f"{where}.trend", row["trend"], TRENDS)))
    return tuple(out)


def _convergence_table(path, raw: dict, integ: dict, ind: dict, refined: bool) -> tuple[tuple[float, ...], int]:
    """[convergence]: ``checkpoints`` = K (the times T/2^K, ..., T/2 before the end T) or a list of
    ascending times in (0, T), in the clock of the run (until in w, or until_tau): the times at
    which each orbit of a map keeps its reading (``ScanSpec.checkpoint_times``); ``half_step`` =
    true or N: the sigma/2 twin of every N-th cell per axis (true: ``HALF_STEP_STRIDE``; a refined
    map: its start grid, true only). Returns (checkpoints, half_step stride or 0)."""
    table = raw.get("convergence")
    if table is None:
        return (), 0
    if not isinstance(table, dict):
        _fail(path, "[convergence] must be a table")
    _check_keys(path, "convergence", table, CONVERGENCE_KEYS)
    if "checkpoints" not in table and "half_step" not in table:
        _fail(path, "[convergence] needs checkpoints = K (readings at T/2^K ... T/2 and T) or a list of times, "
                    "or half_step = true")
    if ind["kind"] != "fli" or ind["threshold"] is None:
        _fail(path, "[convergence] keeps the readings of a map (indicator.kind = \"fli\" with a threshold)")
    if ind["samples"] is not None:
        _fail(path, "[convergence] cannot be combined with indicator.samples (yet)")
    stride = _half_step(path, table.get("half_step", False), refined)
    if "checkpoints" not in table:
        return (), stride
    if carrier(ind["method"]).driver is not None:
        _fail(path, f"convergence.checkpoints: indicator.method = {ind['method']!r} reads once, at the end of its "
                    f"run (and return); it has no readings along the way")
    return _checkpoint_times(path, table["checkpoints"], integ), stride


def _half_step(path, value, refined: bool) -> int:
    """convergence.half_step: false (0), true, or a stride N >= 1 of a dense map."""
    if value is False:
        return 0
    if value is True:
        return 1 if refined else HALF_STEP_STRIDE
    if refined:
        _fail(path, f"convergence.half_step = {value!r}: a refined map's sigma/2 twin is its start grid; "
                    f"give half_step = true")
    return _integer(path, "convergence.half_step", value, 1)


def _checkpoint_times(path, value, integ: dict) -> tuple[float, ...]:
    """convergence.checkpoints as times before the end (module doc of ``_convergence_table``)."""
    end, clock = (integ["until"], "until") if integ["until"] is not None else (integ["until_tau"], "until_tau")
    if isinstance(value, list):
        times = [_number(path, f"convergence.checkpoints[{i}]", t, positive=True) for i, t in enumerate(value)]
        if not times or len(times) > MAX_CHECKPOINTS:
            _fail(path, f"convergence.checkpoints lists {len(times)} times; give 1 to {MAX_CHECKPOINTS}")
    else:
        k = _integer(path, "convergence.checkpoints", value, 1)
        if k > MAX_CHECKPOINTS:
            _fail(path, f"convergence.checkpoints = {k} must be <= {MAX_CHECKPOINTS}")
        times = [end / 2.0 ** j for j in range(k, 0, -1)]
    if any(b <= a for a, b in zip(times, times[1:])) or times[-1] >= end:
        _fail(path, f"convergence.checkpoints: the times must increase and end before {clock} = {end:g}")
    if clock == "until":
        steps = [whole_steps(t, integ["step"]) for t in (*times, end)]
        if any(b <= a for a, b in zip(steps, steps[1:])):
            _fail(path, f"convergence.checkpoints: two checkpoints fall on the same step (step {integ['step']:g}); "
                        f"give fewer or a longer run")
    return tuple(float(t) for t in times)


def parse_spec(text: str, path="<spec>", preset: str | None = None, *, check_presets: bool = True,
               budget: bool = True) -> ScanSpec:
    """Parse and validate the TOML ``text`` of a scan spec, applying ``preset`` if given; every
    other preset is validated too (``check_presets``), so a typo in an unused preset is caught.
    With ``budget`` a map whose run needs more memory than this process may take is refused
    (not for the other presets, nor for the spec of a stored journal: ``spec_from_meta``)."""
    raw = _read_toml(path, text)
    name, description = _header(path, raw)
    system = _system(path, raw)
    over, presets = _preset_table(path, raw, preset, system)
    params = _params_table(path, raw["params"], system)
    integ = _integrator_table(path, raw["integrator"], over, system)
    ind = _indicator_table(path, raw["indicator"], over)
    variants = _variants(path, raw["integrator"], ind["kind"], integ["scheme"], integ["step"])
    for j, v in enumerate(variants):
        _check_steps(path, integ["until"] or integ["until_tau"], v.step, f"integrator.variants[{j}]")
    axes = _axes_table(path, raw, over, ind["kind"], preset, system.axis_names, budget and check_presets)
    section_r0, capacity = _section_table(path, raw, over, ind["kind"], axes, params, system)
    refine = _refine_table(path, raw, over, ind["kind"], axes, preset)
    if refine is not None and ind["threshold"] is None:
        _fail(path, f"[refine] refines where the reading changes; indicator.method = {ind['method']!r} has no reading")
    claims = _claims_table(path, raw, ind["kind"], axes)
    statements = _statements_table(path, raw, ind["kind"], axes)
    checkpoints, half_step = _convergence_table(path, raw, integ, ind, refine is not None)
    if refine is not None and refine.unsettled and not checkpoints:
        _fail(path, "refine.unsettled = true refines where the class changed since the last checkpoint; add "
                    "[convergence] checkpoints = K")
    if check_presets:
        for other in presets:
            if other != preset:
                try:
                    parse_spec(text, path, other, check_presets=False)
                except SpecError as exc:
                    raise SpecError(str(exc).replace(f"{path}: ", f"{path}: with preset {other!r}: ", 1)) from None
    if ind["kind"] == "section" and len(section_r0[0]) * (int(np.prod([a.num for a in axes])) if axes else 1) > MAX_ORBITS:
        _fail(path, f"the sections make more than {MAX_ORBITS} orbits")
    return ScanSpec(name=name, description=description, params=params, variants=variants, axes=axes,
                    section_r0=section_r0, capacity=capacity, preset=preset, presets=presets, source=text,
                    refine=refine, claims=claims, statements=statements, system=system.name, checkpoints=checkpoints,
                    half_step=half_step, **integ, **ind)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))  # (NumPy 2 scalars repr as np.float64(...))
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # a JSON string is a TOML basic string
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"
    return "[" + ", ".join(_toml_value(v) for v in value) + "]"


def derive(spec: ScanSpec, name: str, description: str, **changes) -> ScanSpec:
    """A new spec made from ``spec`` with some tables changed (and no claims, statements or
    presets): ``params``, ``integrator`` and ``indicator`` update those tables key by key;
    ``axes`` ([(name, values)]) and ``section_r0`` replace them, ``refine`` (a [refine] table
    as a dict) makes it a refined map and ``convergence`` (a [convergence] table) keeps readings. The result is parsed from the
    TOML text it is written as, so it passes every check of a spec file and its journal can be
    reread like any other."""
    unknown = set(changes) - {"params", "integrator", "indicator", "axes", "section_r0", "refine", "convergence"}
    if unknown:
        raise ValueError(f"derive: unknown table(s) {sorted(unknown)}")
    params = {k: v for k, v in {**spec.params, **changes.get("params", {})}.items()
              if v is not None and not (isinstance(v, float) and math.isnan(v))}
    integ = {"scheme": spec.scheme, "step": spec.step, "fused": spec.fused, "alpha": spec.alpha,
             **({"until": spec.until} if spec.until is not None else {"until_tau": spec.until_tau})}
    if spec.kind == "orbit":
        integ["variants"] = [dataclasses.asdict(v) for v in spec.variants]
    for key, value in changes.get("integrator", {}).items():
        if key in ("until", "until_tau"):
            integ.pop("until", None), integ.pop("until_tau", None)
        integ[key] = value
    ind = {"kind": spec.kind, "method": spec.method, "d0": spec.d0, "threshold": spec.threshold,
           "samples": spec.samples, **({"stop_at_threshold": True} if spec.stop_at_threshold else {}),
           **changes.get("indicator", {})}
    axes = changes.get("axes", [(a.name, a.values) for a in spec.axes])
    section_r0 = changes.get("section_r0", spec.section_r0)
    lines = [f"name = {_toml_value(name)}", f"description = {_toml_value(description)}"]
    if "system" in spec.resolved():  # (a spec of the paper's metric names none)
        lines.append(f"system = {_toml_value(spec.system)}")
    lines += ["", "[params]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in params.items()]
    lines += ["", "[integrator]"] + [f"{k} = {_toml_value(v)}" for k, v in integ.items() if v is not None]
    lines += ["", "[indicator]"] + [f"{k} = {_toml_value(v)}" for k, v in ind.items() if v is not None]
    for axis_name, values in axes:
        lines += ["", "[[axes]]", f"name = {_toml_value(axis_name)}", f"values = {_toml_value(list(values))}"]
    if ind["kind"] == "section":
        lines += ["", "[section]", f"{spec.model.start_names[0]} = {_toml_value([list(r) for r in section_r0])}",
                  f"capacity = {int(spec.capacity)}"]
    refine = changes.get("refine")  # (a derived spec is dense unless it says otherwise)
    if refine:
        lines += ["", "[refine]"] + [f"{k} = {_toml_value(v)}" for k, v in refine.items() if k in REFINE_KEYS]
    convergence = changes.get("convergence")  # (and has no checkpoints unless it says so)
    if convergence:
        lines += ["", "[convergence]"] + [f"{k} = {_toml_value(v)}" for k, v in convergence.items()
                                          if k in CONVERGENCE_KEYS]
    return parse_spec("\n".join(lines) + "\n", f"<{name}, derived from {spec.name}>")


def spec_from_meta(meta: dict) -> ScanSpec:
    """The ScanSpec a journal was made with (from its stored TOML and preset)."""
    return parse_spec(meta["spec_toml"], f"<{meta['name']} journal>", meta["preset"] or None, budget=False)


def load_spec(path, preset: str | None = None) -> ScanSpec:
    """Read and validate a scan spec file (``SpecError`` with one line on any problem)."""
    path = pathlib.Path(path)
    try:
        info = path.stat()
        if not stat.S_ISREG(info.st_mode):  # a FIFO would block open(), /dev/zero never end
            raise SpecError(f"{path}: is not a regular file")
        if info.st_size > 4 * MAX_SPEC_CHARS:  # (UTF-8: at most 4 bytes a character)
            raise SpecError(f"{path}: {info.st_size} bytes; a spec file holds at most {MAX_SPEC_CHARS} characters")
        with open(path, "rb") as fh:
            text = fh.read(4 * MAX_SPEC_CHARS + 1).decode("utf-8")
    except FileNotFoundError:
        raise SpecError(f"{path}: no such spec file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"{path}: cannot be read ({exc.__class__.__name__})") from None
    return parse_spec(text, path, preset)


def shipped_specs_dir() -> pathlib.Path:
    """The shipped figure specs: ``scans/`` of a source checkout, else the installed copy
    (``nonschw_ti.scans``)."""
    checkout = pathlib.Path(__file__).resolve().parents[2] / "scans"
    if checkout.is_dir():
        return checkout
    try:
        import nonschw_ti.scans as installed  # a namespace package holding the .toml files

        return pathlib.Path(list(installed.__path__)[0])
    except (ModuleNotFoundError, IndexError):  # pragma: no cover
        return checkout


def _starts_as_mcap(path: pathlib.Path) -> bool:
    try:
        with open(path, "rb") as fh:
            return fh.read(5) == MCAP_MAGIC[:5]
    except OSError:
        return False


def find_spec(name_or_path: str) -> pathlib.Path:
    """A spec path, or the shipped spec called ``name`` (e.g. ``fig06a``). A bare name (no folder,
    no ``.toml``) that a shipped spec has is that spec, even where a file of that name lies in
    the working folder (give ``./NAME`` for the file)."""
    p = pathlib.Path(name_or_path)
    shipped = shipped_specs_dir() / f"{name_or_path}.toml"
    bare = p.name == name_or_path and p.suffix != ".toml" and NAME_PATTERN.fullmatch(name_or_path)
    if bare and shipped.is_file():
        if os.path.lexists(p):  # (say which one is read: what lies here under that name is passed over)
            why = (f"./{name_or_path} is a folder, not a spec file" if p.is_dir()
                   else f"./{name_or_path} is passed over (give ./{name_or_path} to read that file)")
            print(f"nonschw-ti: {why}; using the shipped spec {name_or_path}", file=sys.stderr)
        return shipped
    if p.suffix == ".mcap" or (p.is_file() and _starts_as_mcap(p)):
        raise SpecError(f"{name_or_path} is a journal (a stored run), not a spec file; run or --resume it from its "
                        f"spec (nonschw-ti scan SPEC --out {p.parent} --resume), or draw it with nonschw-ti plot {name_or_path}")
    if p.exists() or p.suffix == ".toml":
        return p
    if shipped.exists():
        return shipped
    names = sorted(q.stem for q in shipped_specs_dir().glob("*.toml"))
    raise SpecError(f"no spec file or shipped spec named {name_or_path!r}{did_you_mean(name_or_path, names)}")
