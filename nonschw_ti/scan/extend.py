"""Carrying a finished map to a longer time (``nonschw-ti extend``).

A map's journal keeps, per orbit, where its run stopped (/scan/end: the state, the indicator's
companion — neighbour orbit or deviation vectors — its accumulators and the step and |H + 1/2|
counters). ``extend_scan`` runs the same map to a later time T2 as a new scan whose orbits go on
from there instead of from their starts (``api.Carry``): the S4 steps after the stop are the
steps a run to T2 takes after the same step count, so the new journal equals a direct run to T2
bit for bit (tests/scan/test_extend.py), at the cost of the extra steps only.

The new run is an ordinary scan (resumable, on Dask too) of the spec derived from the old one with
the new end time; a refined map chooses its levels again from the T2 data, and the orbits it
chooses that the old map did not compute start from their starts. What cannot be carried is
refused in one line before anything is written, and the old journal is only read.
"""
from __future__ import annotations

import dataclasses
import math
import os
import pathlib

import numpy as np

from ..api import whole_steps
from ..indicators import carrier
from . import journal
from .run import ScanError, complete_journal_of, run_scan
from .spec import ScanSpec
from .spec_toml import derive, spec_from_meta

#: The EndStates fields per orbit (row-major blocks for state, aux and acc).
_PER_ORBIT = ("steps", "status", "max_dj", "final_dj")


@dataclasses.dataclass(frozen=True)
class Seeds:
    """The end states of a finished map, for the orbits ``orbit`` (sorted flat indices): what
    ``tile.compute_tile(seeds=)`` starts them from. ``source`` names the journal they came from."""

    source: str
    orbit: np.ndarray
    state: np.ndarray
    aux: np.ndarray
    acc: np.ndarray
    steps: np.ndarray
    status: np.ndarray
    max_dj: np.ndarray
    final_dj: np.ndarray
    times: np.ndarray | None = None  # the old map's checkpoint times ([convergence]), with
    readings: np.ndarray | None = None  # its readings there per orbit (len(orbit), len(times))

    def for_orbits(self, orbits) -> dict | None:
        """The seeds of those of ``orbits`` that have one (sorted by orbit), or None if none has."""
        orbits = np.asarray(orbits, dtype=np.int64)
        if self.orbit.size == 0:
            return None
        k = np.minimum(np.searchsorted(self.orbit, orbits), self.orbit.size - 1)
        have = self.orbit[k] == orbits
        if not have.any():
            return None
        rows = np.sort(k[have])
        out = {"orbit": self.orbit[rows], **{name: getattr(self, name)[rows]
                                            for name in ("state", "aux", "acc", *_PER_ORBIT)}}
        if self.readings is not None:
            out.update(times=self.times, readings=self.readings[rows])
        return out


def end_states(path, contents: journal.JournalContents) -> Seeds:
    """Every /scan/end message of a journal as one ``Seeds`` (widths checked to agree)."""
    blocks, widths = [], None
    for topic, msg, _ in contents.messages:
        if topic != "/scan/end":
            continue
        d = journal.message_arrays(msg)
        n = d["orbit"].size
        w = (int(d["state_width"] or 0), int(d["aux_width"] or 0), int(d["acc_width"] or 0))
        if widths is None:
            widths = w
        sizes = {"state": n * w[0], "aux": n * w[1], "acc": n * w[2], **{k: n for k in _PER_ORBIT}}
        if w != widths or any(d[k].size != size for k, size in sizes.items()):
            raise journal.JournalError(f"{path}: corrupted journal: end states of tile {int(d['tile'])} do not "
                                       f"fit together")
        blocks.append({"orbit": d["orbit"], "state": d["state"].reshape(n, w[0]), "aux": d["aux"].reshape(n, w[1]),
                       "acc": d["acc"].reshape(n, w[2]), **{k: d[k] for k in _PER_ORBIT}})
    if not blocks:
        return Seeds(str(path), np.zeros(0, np.int64), *(np.zeros((0, 0)),) * 3, np.zeros(0, np.int64),
                     np.zeros(0, np.int32), np.zeros(0), np.zeros(0))
    orbit = np.concatenate([b["orbit"] for b in blocks])
    order = np.argsort(orbit, kind="stable")
    if np.unique(orbit).size != orbit.size:
        raise journal.JournalError(f"{path}: corrupted journal: an orbit has two end states")
    cat = {k: np.concatenate([b[k] for b in blocks])[order] for k in ("state", "aux", "acc", *_PER_ORBIT)}
    cat["status"] = cat["status"].astype(np.int32)
    return Seeds(source=str(path), orbit=orbit[order], **cat, **_readings(path, contents, orbit[order]))


def _readings(path, contents: journal.JournalContents, orbits: np.ndarray) -> dict:
    """{"times", "readings" (len(orbits), K)} of a journal's /scan/readings, for ``orbits``; {} without."""
    times, rows = None, {}
    for topic, msg, _ in contents.messages:
        if topic == "/scan/readings":
            d = journal.message_arrays(msg)
            times = d["times"] if times is None else times
            if not np.array_equal(times, d["times"]) or d["values"].size != d["orbit"].size * times.size:
                raise journal.JournalError(f"{path}: corrupted journal: readings that do not fit its checkpoints")
            rows.update(zip(d["orbit"].tolist(), d["values"].reshape(d["orbit"].size, times.size)))
    if times is None:
        return {}
    missing = [int(o) for o in orbits if int(o) not in rows]
    if missing:
        raise journal.JournalError(f"{path}: corrupted journal: orbit {missing[0]} has an end state but no readings")
    return {"times": times, "readings": np.array([rows[int(o)] for o in orbits]).reshape(orbits.size, times.size)}


def _clock(spec: ScanSpec) -> tuple[str, float]:
    return ("until", spec.until) if spec.until is not None else ("until_tau", spec.until_tau)


def _option(name: str) -> str:
    return "--" + name.replace("_", "-")


def extended_spec(spec: ScanSpec, until: float | None = None, until_tau: float | None = None) -> ScanSpec:
    """``spec`` run to the later time (``until`` in w or ``until_tau`` in proper time, the clock
    the spec runs by), refused in one line (``ScanError``) where a run cannot be carried there."""
    if (until is None) == (until_tau is None):
        raise ScanError("give the later end time: --until W (in w) or --until-tau TAU (proper time)")
    key, value = ("until", until) if until is not None else ("until_tau", until_tau)
    own, old = _clock(spec)
    if spec.kind != "fli":
        raise ScanError(f"extend carries maps (indicator.kind = \"fli\"); {spec.name} is a {spec.kind} scan")
    if spec.stop_at_threshold:
        raise ScanError(f"extend cannot carry {spec.name}: its orbits stop at the threshold (stop_at_threshold), "
                        f"so an orbit's end is not where a longer run would go on from")
    if carrier(spec.method).driver is not None:
        raise ScanError(f"extend cannot carry {spec.name}: its method {spec.method!r} reads at the end of a run and "
                        f"its return, which a longer run makes from its own end")
    if spec.samples is not None:
        raise ScanError(f"extend cannot carry {spec.name}: it keeps per-orbit samples (indicator.samples), "
                        f"which a carried run would hold only from its restart")
    if key != own:
        raise ScanError(f"{spec.name} ran to {own} = {old:g}; give the later time in the same clock: "
                        f"{_option(own)}")
    if not (math.isfinite(value) and value > 0):
        raise ScanError(f"{_option(key)} {value!r} must be a finite time > 0")
    if key == "until" and whole_steps(value, spec.step) <= whole_steps(old, spec.step) or value <= old:
        raise ScanError(f"{_option(key)} {value:g} is not later than the journal's {own} = {old:g} "
                        f"(at step {spec.step:g}); extend goes on to a later time")
    changes = {"integrator": {key: float(value)}}
    if spec.refine is not None:
        changes["refine"] = {k: v for k, v in spec.refine.as_dict().items() if k != "levels"}
    if spec.checkpoints:  # the old checkpoints and the old end: readings the old journal holds, and the new end
        changes["convergence"] = {"checkpoints": list(spec.checkpoint_times)}
    if spec.half_step:  # (the sigma/2 twins run again from their starts: they keep no end states)
        changes.setdefault("convergence", {})["half_step"] = True if spec.refine is not None else spec.half_step
    return derive(spec, spec.name, spec.description, **changes)


def extend_scan(path, out_dir, *, until: float | None = None, until_tau: float | None = None, resume: bool = False,
                overwrite: bool = False, arch: str = "cpu", threads: int | None = None, tile_size: int | None = None,
                show_progress: bool = True, log=None, scheduler: str | None = None, workers: int | None = None):
    """Carry the complete map journal ``path`` to ``until`` (or ``until_tau``) into
    ``out_dir/NAME.mcap`` (``run.run_scan`` with the journal's end states as seeds); returns the
    run's ``ScanOutcome``. The old journal is read, never written: an incomplete one, one
    written before journals kept end states, or an output path equal to it is refused."""
    path = pathlib.Path(path)
    contents = journal.read_journal(path, tolerate_truncation=True)
    metas = [journal.message_arrays(m) for t, m, _ in contents.messages if t == "/scan/meta"]
    if not metas:
        raise journal.JournalError(f"{path}: holds no /scan/meta; not a scan journal")
    spec = spec_from_meta(metas[0])
    new = extended_spec(spec, until, until_tau)
    if contents.truncated or not complete_journal_of(path, spec):
        raise ScanError(f"{path}: is not a complete journal (finish it first: nonschw-ti scan ... --resume); "
                        f"extend goes on from every orbit's end")
    seeds = end_states(path, contents)
    computed = np.unique(np.concatenate([np.asarray(m.orbit, dtype=np.int64) for t, m, _ in contents.messages
                                         if t == "/scan/tile"] or [np.zeros(0, np.int64)]))
    missing = np.setdiff1d(computed, seeds.orbit)
    if missing.size:
        raise ScanError(f"{path}: holds no end states for {missing.size} of its {computed.size} orbits (a journal "
                        f"written before 0.4 keeps none); run the scan to the later time instead")
    target = pathlib.Path(out_dir) / f"{new.name}.mcap"
    if target.resolve() == path.resolve() or (target.exists() and os.path.samefile(target, path)):
        raise ScanError(f"--out {out_dir}: the extended journal would be {path} itself; give another folder")
    if log:
        own, old = _clock(spec)
        log(f"carrying {seeds.orbit.size} orbits of {path} from {own} = {old:g} to "
            f"{_clock(new)[1]:g}")
    return run_scan(new, out_dir, resume=resume, overwrite=overwrite, arch=arch, threads=threads,
                    tile_size=tile_size, show_progress=show_progress, log=log, scheduler=scheduler,
                    workers=workers, seeds=seeds)
