"""A tile: a run of consecutive orbits of a scan, computed by itself and journalled as one chunk.

``compute_tile`` is the pure function (spec, orbit indices) -> arrays that a local run and a
distributed worker both call; ``tile_messages`` turns its result into journal messages. Each
orbit is computed independently of tiling and threads, so any tiling gives the same data.
"""
from __future__ import annotations

import math

import numpy as np

from ..api import MAX_STEPS, Carry, check_buffers, propagate, whole_steps
from ..engine import runtime
from ..errors import NonschwError
from ..indicators import Section, carrier, declared_outputs, legacy_outputs, outputs_of
from . import journal
from .spec import ScanSpec

#: Default orbit-steps of work per tile and thread (about ten seconds). Each tile ends as its
#: slowest thread does, and orbits that start nowhere or end early leave lanes idle, so short
#: tiles waste cores: a 32 x 32 phase-space map (half its cells forbidden) at w = 2e6 took 31 s
#: in tiles of 40 orbits, 25 s in tiles of 160 and 22.5 s in one tile, on 2 threads.
TILE_WORK = 1e8


def stored_outputs(spec: ScanSpec) -> tuple[str, ...]:
    """The per-orbit indicator outputs a tile of ``spec`` stores: those of 0.1 and 0.2 (fli,
    lyapunov, megno, sup_fli; NaN where the run has none, as journals have always held them)
    and every other output its indicator produces; one that cannot be stored is an error
    (``indicators.declared_outputs``), never dropped."""
    kept = set(legacy_outputs()) | (set(outputs_of(spec.method)) if spec.kind == "fli" else set())
    return tuple(name for name in declared_outputs() if name in kept)


def tile_orbits(tile: int, tile_size: int, n_orbits: int) -> np.ndarray:
    """The flat orbit indices of ``tile``: tile * tile_size up to (tile + 1) * tile_size, within n_orbits."""
    return np.arange(tile * tile_size, min(n_orbits, (tile + 1) * tile_size))


def steps_for(spec: ScanSpec, step: float, params=None) -> int | np.ndarray:
    """Steps per orbit: until/step, or with until_tau the cap until_tau / (step min g_alpha)
    (an upper bound, ``System.time_factor``; each orbit stops when its proper time reaches until_tau)."""
    if spec.until is not None:
        return whole_steps(spec.until, step)  # (as orbit and fli count them; until > 0: at least one step)
    if params is None:
        return math.ceil(spec.until_tau / abs(step))  # a size estimate for tiling
    g_min = spec.model.time_factor(params, spec.alpha)
    cap = np.ceil(spec.until_tau / (abs(step) * np.maximum(g_min, 1e-300))) + 2
    if np.any(cap > MAX_STEPS):
        raise NonschwError(f"until_tau = {spec.until_tau:g} at step {step:g} can take more than 2^62 steps "
                           f"(d tau/dw reaches {float(np.min(g_min)):.3g}); use a larger step")
    return cap.astype(np.int64)


def preflight(spec: ScanSpec, tile_size: int) -> None:
    """Refuse, before any journal is written, a tile whose buffers cannot fit in memory."""
    for v in spec.variants or (None,):
        step = spec.step if v is None else v.step
        steps = np.array([steps_for(spec, step)], dtype=np.int64)
        check_buffers(tile_size, spec.samples, steps, Section(capacity=spec.capacity) if spec.kind == "section" else None,
                      spec.until_tau)


def typical_steps(spec: ScanSpec, step: float) -> int:
    """Steps an orbit takes: until/step, or for until_tau the steps at the base point's start,
    until_tau / (step g_alpha(r0)) (the metric: g = (1 + h(r0)) r0^alpha; the cap of ``steps_for``
    is the worst case over all radii, far too pessimistic for sizing tiles)."""
    if spec.until is not None:
        return steps_for(spec, step)
    model = spec.model
    first = spec.params[model.start_names[0]]
    params = model.params_array([spec.params[k] for k in model.param_names])
    g0 = float(model.time_factor(params, spec.alpha, np.array([first if np.isfinite(first) else 10.0]))[0])
    return math.ceil(spec.until_tau / (abs(step) * max(g0, 1e-300)))


def default_tile_size(spec: ScanSpec, threads: int) -> int:
    """Orbits per tile: about TILE_WORK orbit-steps (``typical_steps``), at least 4 per thread,
    at most 4096."""
    steps = (max(typical_steps(spec, v.step) for v in spec.variants) if spec.variants
             else typical_steps(spec, spec.step))
    cost = 2 if spec.kind == "fli" else 1
    size = int(TILE_WORK * threads / max(1, steps * cost))
    return int(min(4096, max(4 * threads, size), spec.n_orbits)) or 1


def _empty_result(spec, orbits, panel, member, params, r0, pr0, status) -> dict:
    n = orbits.size
    return {"orbit": orbits, "panel": panel, "member": member, "params": params, "r0": r0, "pr0": pr0,
            **{name: np.full(n, np.nan) for name in stored_outputs(spec)},
            "status": status.astype(np.int32), "steps": np.zeros(n, np.int64), "w": np.zeros(n),
            "tau": np.full(n, np.nan), "max_dj": np.full(n, np.nan), "final_dj": np.full(n, np.nan),
            "crossings": np.zeros(n, np.int64), "sections": None, "samples": None, "kernel_s": 0.0,
            "build_s": 0.0, "end": None}


def keeps_end_states(spec: ScanSpec) -> bool:
    """Whether a tile of ``spec`` stores its orbits' end states (/scan/end): maps (kind fli), whose
    orbits ``nonschw-ti extend`` can carry to a longer time."""
    return spec.kind == "fli"


def _end_arrays(n: int, res) -> dict:
    """Empty end-state arrays for ``n`` orbits shaped as ``res`` (a propagate result) holds them."""
    width = lambda a: 0 if a is None else a.shape[1]  # noqa: E731
    return {"state": np.full((n, res.state.shape[1]), np.nan), "aux": np.full((n, width(res.aux)), np.nan),
            "acc": np.full((n, width(res.acc)), np.nan), "steps": np.zeros(n, np.int64),
            "status": np.zeros(n, np.int32), "max_dj": np.full(n, np.nan), "final_dj": np.full(n, np.nan)}


def _store_end(out: dict, idx: np.ndarray, res) -> None:
    """Keep the end state, companion, accumulators and counters of ``res`` for orbits ``idx``."""
    if out["end"] is None:
        out["end"] = _end_arrays(out["orbit"].size, res)
    end = out["end"]
    end["state"][idx] = res.state
    if res.aux is not None:
        end["aux"][idx] = res.aux
    if res.acc is not None:
        end["acc"][idx] = res.acc
    end["steps"][idx], end["status"][idx] = res.steps, res.status
    end["max_dj"][idx], end["final_dj"][idx] = res.max_dJ, res.final_dJ


def _store(out: dict, idx: np.ndarray, res, scheme: str, step: float) -> None:
    """Copy one propagate result (orbits ``idx`` of the tile) into the tile's arrays, its section
    points and samples (under the system's names)."""
    out["kernel_s"] += res.wall_s
    out["build_s"] += res.build_s
    out["status"][idx] = res.status
    out["steps"][idx] = res.steps
    out["w"][idx] = res.w
    out["tau"][idx] = np.where(np.isfinite(res.max_dJ), res.state[:, 4], np.nan)
    out["max_dj"][idx] = res.max_dJ
    out["final_dj"][idx] = res.final_dJ
    for name, values in res.outputs.items():
        out[name][idx] = values
    if res.section is not None:
        out["crossings"][idx] = res.section.crossings
        for k, i in enumerate(idx):
            out["sections"][i] = res.section.points(k)
    if res.history is not None:
        for k, i in enumerate(idx):
            m = int(res.history_count[k])
            out["samples"][i] = {name: res.history[name][k, :m].copy() for name in res.history}
            out["samples"][i]["scheme"], out["samples"][i]["step"] = scheme, float(step)


def _groups(spec: ScanSpec, member: np.ndarray) -> list:
    """(orbits of the tile, scheme, step) for each propagate call: one, or one per variant."""
    if spec.kind == "orbit":
        return [(np.flatnonzero(member == j), v.scheme, v.step) for j, v in enumerate(spec.variants)]
    return [(np.arange(member.size), spec.scheme, spec.step)]


def run_options(spec: ScanSpec, scheme: str, **run) -> dict:
    """``propagate``'s options for the spec's orbits stepped with ``scheme`` (``run``: arch,
    threads, lanes, progress)."""
    return dict(system=spec.model, scheme=scheme, fused=spec.fused, indicator=spec.method if spec.kind == "fli" else None, d0=spec.d0,
                section=Section(capacity=spec.capacity) if spec.kind == "section" else None,
                samples=spec.samples, alpha=spec.alpha, until_tau=spec.until_tau,
                stop_at=spec.threshold if spec.stop_at_threshold else None, **run)


def compute_tile(spec: ScanSpec, orbits: np.ndarray, *, arch: str = "cpu", threads: int | None = None,
                 lanes: int | None = None, progress=None, seeds: dict | None = None) -> dict:
    """Run the orbits ``orbits`` (flat indices) of ``spec``; returns plain arrays:

    {"orbit", "panel", "member", "params" (n, 7), "r0", "pr0", "fli", "lyapunov", "megno", "status",
     "steps", "w", "tau", "max_dj", "final_dj", "crossings", "sections": [dict per orbit] | None,
     "samples": [dict per orbit] | None, "kernel_s" (stepping), "build_s" (building kernels)}

    and for maps "end" (``keeps_end_states``): each orbit's end state, companion, accumulators
    and counters. ``seeds`` (the "end" arrays of a shorter run for the orbits ``seeds["orbit"]``,
    a subset of ``orbits``): those orbits go on from there (``api.Carry``), bit for bit as if run
    from their start; they run apart from the others, which never changes a result.

    ``lanes`` (default: from the tile's size) is best the run's one value (``scan_lanes``), so
    that every tile uses the same kernel; it never changes a result.
    """
    orbits = np.asarray(orbits, dtype=np.int64)
    params, r0, pr0, panel, member = (a[orbits] for a in spec.orbit_table())
    state, status = spec.model.starts(params, r0, pr0)
    out = _empty_result(spec, orbits, panel, member, params, r0, pr0, status)
    out["samples"] = [None] * orbits.size if spec.samples is not None else None
    out["sections"] = [None] * orbits.size if spec.kind == "section" else None
    seeded = np.zeros(orbits.size, dtype=bool)
    if seeds is not None:
        seeded = np.isin(orbits, seeds["orbit"])
        row = np.searchsorted(seeds["orbit"], orbits[seeded])
        if not np.array_equal(seeds["orbit"][row], orbits[seeded]) or seeded.sum() != seeds["orbit"].size:
            raise NonschwError("seeds: orbits that are not this tile's, or not in order")
    if spec.checkpoints:
        out["readings"] = np.full((orbits.size, len(spec.checkpoint_times)), np.nan)
    for group, scheme, step in _groups(spec, member):
        for idx in (group[~seeded[group]], group[seeded[group]]):
            if idx.size == 0:
                continue
            options = run_options(spec, scheme, arch=arch, threads=threads, lanes=lanes, progress=progress)
            if seeded[idx[0]]:
                k = np.searchsorted(seeds["orbit"], orbits[idx])
                options.update(aux=seeds["aux"][k] if seeds["aux"].shape[1] else None,
                               carry=Carry(acc=seeds["acc"][k] if seeds["acc"].shape[1] else None,
                                           steps=seeds["steps"][k], max_dj=seeds["max_dj"][k],
                                           final_dj=seeds["final_dj"][k]))
                start, start_status = seeds["state"][k], seeds["status"][k]
            else:
                start, start_status = state[idx], status[idx]
            res = _segments(spec, start, start_status, params[idx], step, options, out, idx,
                            seeds["times"] if seeded[idx[0]] and "times" in seeds else None,
                            seeds["readings"][k] if seeded[idx[0]] and "times" in seeds else None)
            _store(out, idx, res, scheme, step)
            if keeps_end_states(spec):
                _store_end(out, idx, res)
    if spec.half_step:
        _twin(spec, orbits, state, status, params, out, arch=arch, threads=threads, lanes=lanes)
    return out


#: The outputs a sigma/2 twin keeps beside its reading, by the reading: the FLI's sup-FLI (the
#: robust reading of ``indicators.reading``, which the paper's phase-space maps count by).
TWIN_OUTPUTS = {"fli": ("sup_fli",)}


def _twin(spec: ScanSpec, orbits, state, status, params, out: dict, **run) -> None:
    """The sigma/2 twin (``[convergence] half_step``) of the tile's orbits among
    ``ScanSpec.twin_orbits``, from their starts: its reading in ``out["twin"]``, and for FLI
    maps its sup-FLI too (``twin_outputs``: the robust reading, ``Dataset.twin_reading``)."""
    pos = np.flatnonzero(np.isin(orbits, spec.twin_orbits()))
    out["twin"] = {"orbit": orbits[pos], "values": np.zeros(0), "outputs": {}}
    if pos.size:
        half = spec.step / 2.0
        res = propagate(state[pos], params[pos], half, steps_for(spec, half, params[pos]), status=status[pos],
                        **run_options(spec, spec.scheme, **run))
        out["kernel_s"] += res.wall_s
        out["build_s"] += res.build_s
        out["twin"]["values"] = res.outputs[spec.reads.name]
        out["twin"]["outputs"] = {k: res.outputs[k] for k in TWIN_OUTPUTS.get(spec.reads.name, ()) if k in res.outputs}


def _segments(spec: ScanSpec, start, status, params, step: float, options: dict, out: dict, idx,
              seed_times=None, seed_readings=None):
    """One propagate run of the orbits ``idx`` to the spec's end; with checkpoints
    (``[convergence]``) the map's reading is kept at each in ``out["readings"]`` by the same run
    (``propagate(marks=)``: each reading is, bit for bit, that of the run stopped at its time).
    Orbits seeded from a shorter run (``seed_times``: its checkpoint times, the last its end) take
    their readings up to its end from there (``seed_readings``); the run keeps the later ones.

    With ``stop_at_threshold`` an orbit whose reading has reached the threshold has stopped there
    (the first passage) and keeps that reading at the later checkpoints, as the runs to those
    times read."""
    first = 0
    if seed_times is not None:
        first = sum(1 for t in spec.checkpoint_times if t <= seed_times[-1])
        for j, t in enumerate(spec.checkpoint_times[:first]):
            out["readings"][idx, j] = seed_readings[:, int(np.flatnonzero(seed_times == t)[0])]
    later = list(spec.checkpoints)[first:] if spec.checkpoints else []
    marks = ([whole_steps(t, step) for t in later] if spec.until is not None else later) or None
    res = propagate(start, params, step, steps_for(spec, step, params), status=status, marks=marks, **options)
    if spec.checkpoints:
        name = spec.reads.name
        cols = range(first, len(spec.checkpoint_times) - 1)
        for j, c in zip(cols, range(len(later))):
            out["readings"][idx, j] = res.at_marks[name][:, c]
        out["readings"][idx, -1] = res.outputs[name]
    return res


def rerun_orbit(spec: ScanSpec, orbit: int, *, samples: int | None = None, capacity: int | None = None,
                arch: str = "cpu", threads: int | None = None):
    """Orbit ``orbit`` (a flat index) of ``spec`` run again with the scan's own settings, keeping
    about ``samples`` history rows and, with ``capacity``, its section crossings too: the
    explorer's orbit (``products.explore``). What is recorded does not change the orbit, so its
    outputs equal the journal's bit for bit. Returns the ``api.OrbitResult`` of the one orbit."""
    if not 0 <= orbit < spec.n_orbits:
        raise NonschwError(f"orbit {orbit} is not in {spec.name} (0..{spec.n_orbits - 1})")
    params, a, b, _panel, member = (x[[orbit]] for x in spec.orbit_table())
    _, scheme, step = next((idx, sc, st) for idx, sc, st in _groups(spec, member) if idx.size)
    state, status = spec.model.starts(params, a, b)
    options = run_options(spec, scheme, arch=arch, threads=threads)
    if capacity is not None:
        options["section"] = Section(capacity=capacity)
    if samples is not None:
        options["samples"] = samples
    return propagate(state, params, step, steps_for(spec, step, params), status=status, **options)


def scan_lanes(spec: ScanSpec, tile_size: int, arch: str, threads: int) -> int:
    """The lane count of every tile of a run: that of a full tile (a smaller last tile keeps it,
    so that the run builds one kernel per scheme; the results do not depend on it)."""
    most = carrier(spec.method).lanes if spec.kind == "fli" else None  # (the indicator's own most)
    return runtime.default_lanes(arch, min(tile_size, spec.n_orbits) / max(1, threads), most)


def prepare_kernels(spec: ScanSpec, *, arch: str = "cpu", threads: int | None = None,
                    lanes: int | None = None) -> float:
    """Build (and load) the kernels that ``compute_tile`` will use, before any tile runs: by a
    run of no steps of the spec's first orbit of each scheme. Returns the seconds spent."""
    params, r0, pr0, _panel, member = spec.orbit_table()
    seconds = 0.0
    for idx, scheme, step in _groups(spec, member):
        if idx.size == 0:
            continue
        first = idx[:1]
        state, status = spec.model.starts(params[first], r0[first], pr0[first])
        res = propagate(state, params[first], step, 0, status=status,
                        **run_options(spec, scheme, arch=arch, threads=threads, lanes=lanes))
        seconds += res.build_s
    return seconds


def _tile_record(spec: ScanSpec, tile: int, result: dict):
    """The /scan/tile message: per orbit, grid indices, the parameters, starts and axes (row-major
    blocks), indicators, status, steps, ..."""
    model = spec.model
    params = result["params"][:, :len(model.param_names)]
    starts = np.stack([result["r0"], result["pr0"]], axis=1)
    named = {**dict(zip(model.param_names, params.T)), **dict(zip(model.start_names, starts.T))}
    axes = np.stack([named[a.name] for a in spec.axes], axis=1) if spec.axes else np.zeros((params.shape[0], 0))
    per_orbit = stored_outputs(spec) + ("status", "steps", "w", "tau", "max_dj", "final_dj", "crossings")
    return journal.new_message("ScanTile", tile=tile, orbit=result["orbit"], panel=result["panel"],
                               member=result["member"], params=params.ravel(), param_width=params.shape[1],
                               starts=starts.ravel(), start_width=starts.shape[1], axes=axes.ravel(),
                               axis_width=axes.shape[1], **{k: result[k] for k in per_orbit}, level=result.get("level"))


def tile_messages(spec: ScanSpec, tile: int, result: dict) -> list:
    """The journal messages (topic, message) of a computed tile."""
    msgs = [("/scan/tile", _tile_record(spec, tile, result))]
    if result.get("readings") is not None:
        msgs.append(("/scan/readings", journal.new_message(
            "Readings", tile=tile, orbit=result["orbit"], name=spec.reads.name, times=list(spec.checkpoint_times),
            values=result["readings"].ravel())))
    if result.get("twin") is not None and result["twin"]["orbit"].size:
        msgs.append(("/scan/twin", journal.new_message(
            "HalfStep", tile=tile, orbit=result["twin"]["orbit"], name=spec.reads.name, step=spec.step / 2.0,
            values=result["twin"]["values"])))
        for name, values in result["twin"].get("outputs", {}).items():  # (after the reading: the first is it)
            msgs.append(("/scan/twin", journal.new_message(
                "HalfStep", tile=tile, orbit=result["twin"]["orbit"], name=name, step=spec.step / 2.0, values=values)))
    end = result.get("end")
    if end is not None:
        msgs.append(("/scan/end", journal.new_message(
            "EndStates", tile=tile, orbit=result["orbit"], state_width=end["state"].shape[1],
            state=end["state"].ravel(), aux_width=end["aux"].shape[1], aux=end["aux"].ravel(),
            acc_width=end["acc"].shape[1], acc=end["acc"].ravel(), steps=end["steps"], status=end["status"],
            max_dj=end["max_dj"], final_dj=end["final_dj"])))

    def common(k: int) -> dict:
        return dict(tile=tile, orbit=int(result["orbit"][k]), panel=int(result["panel"][k]),
                    member=int(result["member"][k]), start=float(result["r0"][k]), status=int(result["status"][k]))

    section_names = list(spec.model.section_names)
    for k, pts in enumerate(result["sections"] or ()):
        pts = pts or {c: np.zeros(0) for c in section_names}
        msgs.append(("/section/points", journal.new_message(
            "SectionPoints", **common(k), crossings=int(result["crossings"][k]), columns=section_names,
            values=_rows(pts, section_names))))
    for k, smp in enumerate(result["samples"] or ()):
        if smp is None:
            continue
        columns = journal.history_order([c for c in smp if c not in ("scheme", "step")])
        msgs.append(("/orbit/samples", journal.new_message(
            "OrbitSamples", **common(k), scheme=smp["scheme"], step=smp["step"], columns=columns,
            values=_rows(smp, columns))))
    return msgs


def _rows(columns: dict, names: list) -> np.ndarray:
    """Columns of equal length as one row-major (rows x len(names)) block, flattened."""
    return np.stack([np.asarray(columns[c], dtype=np.float64) for c in names], axis=1).ravel()
