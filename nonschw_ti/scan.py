"""The scanner: a spec's orbits cut into tiles, run through the kernels, journalled to MCAP.

``run_scan(spec, out_dir)`` writes ``out_dir/NAME.mcap``. Every finished tile is appended to
the journal as one fsynced chunk; ``resume=True`` reads what a journal holds (a truncated tail
from a crash is tolerated), copies it to a fresh file and runs only the missing tiles, so a
resumed run's data is bit-identical to an uninterrupted one (each orbit is computed by itself,
independently of tiling and threads). A lock file keeps two runs off the same output; Ctrl-C
finishes the current tile, writes it, finalises the file and stops.

``compute_tile`` is the pure function (spec, orbit indices) -> arrays that a local run and a
distributed worker both call; only the process that owns the journal writes it.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import pathlib
import signal
import time

import numpy as np

from . import metadata, physics, runtime, storage
from .errors import NonschwError
from .section import Section
from .spec import ScanSpec, parse_spec
from .status import Status, status_counts

#: Default orbit-steps of work per tile (a few seconds on one core).
TILE_WORK = 2e7


class ScanError(NonschwError):
    """A scan that cannot start or continue (output locked, foreign journal, ...)."""


@dataclasses.dataclass
class ScanOutcome:
    mcap: pathlib.Path
    orbits: int
    status_counts: dict
    transitions: list
    wall_s: float
    tiles_run: int
    tiles_recovered: int
    interrupted: bool
    complete: bool
    kernel_s: float = 0.0

    def as_json(self) -> dict:
        return {"mcap": str(self.mcap), "orbits": self.orbits, "status_counts": self.status_counts,
                "transitions": self.transitions, "wall_s": round(self.wall_s, 3),
                "tiles_run": self.tiles_run, "tiles_recovered": self.tiles_recovered,
                "interrupted": self.interrupted, "complete": self.complete, "kernel_s": round(self.kernel_s, 3)}


def steps_for(spec: ScanSpec, step: float, params=None) -> int | np.ndarray:
    """Steps per orbit: until/step, or with until_tau the cap until_tau / (step min g_alpha)
    (an upper bound; each orbit stops when its proper time reaches until_tau)."""
    if spec.until is not None:
        return math.ceil(spec.until / abs(step) - 1e-9)
    if params is None:
        return math.ceil(spec.until_tau / abs(step))  # a size estimate for tiling
    g_min = physics.min_time_factor(params, spec.alpha, 1e5)
    return (np.ceil(spec.until_tau / (abs(step) * np.maximum(g_min, 1e-300))) + 2).astype(np.int64)


def default_tile_size(spec: ScanSpec, threads: int) -> int:
    """Orbits per tile: about TILE_WORK orbit-steps, at least 4 per thread, at most 4096."""
    steps = max(steps_for(spec, v.step) for v in spec.variants) if spec.variants else steps_for(spec, spec.step)
    cost = 2 if spec.kind == "fli" else 1
    size = int(TILE_WORK * threads / max(1, steps * cost))
    return int(min(4096, max(4 * threads, size), spec.n_orbits)) or 1


def compute_tile(spec: ScanSpec, orbits: np.ndarray, *, arch: str = "cpu", threads: int | None = None,
                 progress=None) -> dict:
    """Run the orbits ``orbits`` (flat indices) of ``spec``; returns plain arrays:

    {"orbit", "panel", "member", "params" (n, 7), "r0", "pr0", "fli", "lyapunov", "megno", "status",
     "steps", "w", "tau", "max_dj", "final_dj", "crossings", "sections": [dict per orbit] | None,
     "samples": [dict per orbit] | None}
    """
    from .api import propagate

    table = spec.orbit_table()
    orbits = np.asarray(orbits, dtype=np.int64)
    params, r0, pr0, panel, member = (a[orbits] for a in table)
    n = orbits.size
    state, status = physics.initial_states(params, r0, pr0=pr0)
    out = {"orbit": orbits, "panel": panel, "member": member, "params": params, "r0": r0, "pr0": pr0,
           "fli": np.full(n, np.nan), "lyapunov": np.full(n, np.nan), "megno": np.full(n, np.nan),
           "status": status.astype(np.int32), "steps": np.zeros(n, np.int64), "w": np.zeros(n),
           "tau": np.full(n, np.nan), "max_dj": np.full(n, np.nan), "final_dj": np.full(n, np.nan),
           "crossings": np.zeros(n, np.int64), "sections": None, "samples": None, "kernel_s": 0.0}
    groups = [(np.arange(n), spec.scheme, spec.step)]
    if spec.kind == "orbit":
        groups = [(np.flatnonzero(member == j), v.scheme, v.step) for j, v in enumerate(spec.variants)]
    samples_out = [None] * n if (spec.samples is not None) else None
    sections_out = [None] * n if spec.kind == "section" else None
    for idx, scheme, step in groups:
        if idx.size == 0:
            continue
        res = propagate(state[idx], params[idx], step, steps_for(spec, step, params[idx]), scheme=scheme,
                        fused=spec.fused, indicator=spec.method if spec.kind == "fli" else None, d0=spec.d0,
                        section=Section(capacity=spec.capacity) if spec.kind == "section" else None,
                        samples=spec.samples, status=status[idx], arch=arch, threads=threads, progress=progress,
                        alpha=spec.alpha, until_tau=spec.until_tau)
        out["kernel_s"] += res.wall_s
        out["status"][idx] = res.status
        out["steps"][idx] = res.steps
        out["w"][idx] = res.w
        out["tau"][idx] = np.where(np.isfinite(res.max_dJ), res.state[:, 4], np.nan)
        out["max_dj"][idx] = res.max_dJ
        out["final_dj"][idx] = res.final_dJ
        if res.fli is not None:
            out["fli"][idx] = res.fli
            out["lyapunov"][idx] = res.lyapunov
        if res.megno is not None:
            out["megno"][idx] = res.megno
        if res.section is not None:
            out["crossings"][idx] = res.section.crossings
            for k, i in enumerate(idx):
                sections_out[i] = res.section.points(k)
        if res.history is not None:
            for k, i in enumerate(idx):
                m = int(res.history_count[k])
                samples_out[i] = {name: res.history[name][k, :m].copy() for name in res.history}
                samples_out[i]["scheme"], samples_out[i]["step"] = scheme, float(step)
    out["sections"], out["samples"] = sections_out, samples_out
    return out


def tile_messages(spec: ScanSpec, tile: int, result: dict) -> list:
    """The journal messages (topic, message) of a computed tile."""
    p = result["params"]
    axis_vals = {}
    names = [a.name for a in spec.axes]
    cols = {"E": p[:, 0], "L": p[:, 1], "Q": p[:, 2], "k0": p[:, 3], "k1": p[:, 4], "k2": p[:, 5],
            "k3": p[:, 6], "r0": result["r0"], "pr0": result["pr0"]}
    for j in range(2):
        axis_vals[f"axis{j}"] = cols[names[j]] if j < len(names) else []
    msgs = [("/scan/tile", storage.new_message(
        "ScanTile", tile=tile, orbit=result["orbit"], panel=result["panel"], member=result["member"],
        E=p[:, 0], L=p[:, 1], Q=p[:, 2], k0=p[:, 3], k1=p[:, 4], k2=p[:, 5], k3=p[:, 6], r0=result["r0"],
        pr0=result["pr0"], **axis_vals, fli=result["fli"], lyapunov=result["lyapunov"], megno=result["megno"],
        status=result["status"], steps=result["steps"], w=result["w"], tau=result["tau"],
        max_dj=result["max_dj"], final_dj=result["final_dj"], crossings=result["crossings"]))]
    common = lambda k: dict(tile=tile, orbit=int(result["orbit"][k]), panel=int(result["panel"][k]),  # noqa: E731
                            member=int(result["member"][k]), r0=float(result["r0"][k]),
                            status=int(result["status"][k]))
    if result["sections"] is not None:
        for k, pts in enumerate(result["sections"]):
            pts = pts or {c: np.zeros(0) for c in ("r", "p_r", "w", "tau", "dJ", "theta", "p_theta")}
            msgs.append(("/section/points", storage.new_message(
                "SectionPoints", **common(k), crossings=int(result["crossings"][k]), r=pts["r"], p_r=pts["p_r"],
                w=pts["w"], tau=pts["tau"], dj=pts["dJ"], theta=pts["theta"], p_theta=pts["p_theta"])))
    if result["samples"] is not None:
        for k, smp in enumerate(result["samples"]):
            if smp is None:
                continue
            msgs.append(("/orbit/samples", storage.new_message(
                "OrbitSamples", **common(k), scheme=smp["scheme"], step=smp["step"], w=smp["w"], tau=smp["tau"],
                dj=smp["dJ"], r=smp["r"], theta=smp["theta"], p_r=smp["p_r"], p_theta=smp["p_theta"],
                fli=smp["fli"], megno=smp["megno"])))
    return msgs


def meta_message(spec: ScanSpec, *, tile_size: int, arch: str, threads: int, started: str,
                 finished: str = "", complete: bool = False, state: str = "running", resumed: int = 0):
    n_tiles = -(-spec.n_orbits // tile_size)
    return storage.new_message(
        "ScanMeta", name=spec.name, kind=spec.kind, description=spec.description,
        spec_json=json.dumps(spec.resolved(), sort_keys=True), spec_toml=spec.source, spec_digest=spec.digest(),
        preset=spec.preset or "", axis_names=[a.name for a in spec.axes], grid_shape=list(spec.grid_shape),
        n_orbits=spec.n_orbits, tile_size=tile_size, n_tiles=n_tiles, git_commit=metadata.git_commit(),
        arch=arch, threads=threads, started=started, finished=finished, complete=complete, state=state,
        resumed=resumed, **metadata.versions())


class _Lock:
    """An exclusive lock on ``path.lock`` (released by the OS if the process dies)."""

    def __init__(self, path: pathlib.Path):
        import fcntl

        self.path = path.with_name(path.name + ".lock")
        self._fh = open(self.path, "a+")
        try:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._fh.seek(0)
            holder = self._fh.read().strip() or "another process"
            self._fh.close()
            raise ScanError(f"{path} is being written by another scan ({holder}); wait for it or stop it") from None
        self._fh.seek(0)
        self._fh.truncate()
        self._fh.write(f"pid {os.getpid()}")
        self._fh.flush()

    def release(self):
        import fcntl

        fcntl.flock(self._fh.fileno(), fcntl.LOCK_UN)
        self._fh.close()
        try:
            os.unlink(self.path)
        except OSError:
            pass


def recover(path: pathlib.Path, spec: ScanSpec) -> tuple[list, dict]:
    """Messages of the complete tiles in an existing journal, checked against ``spec``.

    Returns (messages grouped per tile in tile order: [(tile, [(topic, msg, log_time), ...])],
    the journal's first meta as a dict)."""
    contents = storage.read_journal(path, tolerate_truncation=True)
    metas = [m for t, m, _ in contents.messages if t == "/scan/meta"]
    if not metas and contents.truncated and not contents.messages:
        return [], None  # cut before its first commit: nothing to keep, start again
    if not metas:
        raise ScanError(f"{path}: holds no scan metadata; not a journal of this scan")
    meta = storage.message_arrays(metas[0])
    if meta["spec_digest"] != spec.digest():
        raise ScanError(f"{path}: was written by another spec ({meta['name']!r}, preset {meta['preset'] or 'none'}); "
                        f"refusing to resume it with {spec.name!r} (preset {spec.preset or 'none'})")
    tiles: dict[int, list] = {}
    for topic, msg, log_time in contents.messages:
        if topic in storage.DATA_TOPICS or topic == "/scan/timing":
            tiles.setdefault(int(msg.tile), []).append((topic, msg, log_time))
    complete = {t: msgs for t, msgs in tiles.items() if any(tp == "/scan/tile" for tp, _, _ in msgs)}
    return sorted(complete.items()), meta


def _complete_journal_of(path: pathlib.Path, spec: ScanSpec) -> bool:
    """True if ``path`` is a finished journal of exactly this spec (so a rerun can reuse it)."""
    try:
        contents = storage.read_journal(path, tolerate_truncation=False)
    except storage.JournalError:
        return False
    metas = [storage.message_arrays(m) for t, m, _ in contents.messages if t == "/scan/meta"]
    return bool(metas) and metas[-1]["spec_digest"] == spec.digest() and bool(metas[-1]["complete"])


def transitions(spec: ScanSpec, fli: np.ndarray, status: np.ndarray) -> list:
    """For a 1-D FLI scan: where the classification (FLI >= threshold) changes between
    neighbouring classified grid points."""
    if spec.kind != "fli" or len(spec.axes) != 1:
        return []
    axis = spec.axes[0]
    good = np.flatnonzero((status == Status.OK) & np.isfinite(fli))
    out = []
    for a, b in zip(good[:-1], good[1:]):
        ca, cb = fli[a] >= spec.threshold, fli[b] >= spec.threshold
        if ca != cb:
            out.append({"axis": axis.name, "between": [axis.values[a], axis.values[b]],
                        "to": "chaotic" if cb else "regular"})
    return out


def run_scan(spec: ScanSpec, out_dir, *, resume: bool = False, overwrite: bool = False, arch: str = "cpu",
             threads: int | None = None, tile_size: int | None = None, show_progress: bool = True,
             log=None, scheduler: str | None = None, workers: int | None = None) -> ScanOutcome:
    """Run (or resume) ``spec`` into ``out_dir/NAME.mcap``; see the module docstring.

    With ``scheduler`` (a Dask scheduler address) or ``workers`` (start a local Dask cluster
    of that many single-threaded workers), tiles run as Dask tasks; ``threads`` is then the
    Taichi thread count inside each task (default 1). The journal is written here only."""
    distributed = bool(scheduler or workers)
    if distributed and threads is None:
        threads = 1
    from tqdm import tqdm

    out_dir = pathlib.Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ScanError(f"--out {out_dir} exists and is not a folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{spec.name}.mcap"
    threads = runtime.default_threads() if threads is None else int(threads)
    lock = _Lock(path)
    t_start = time.perf_counter()
    interrupted = {"flag": False}
    try:
        recovered, old_meta = [], None
        if path.exists():
            if resume:
                recovered, old_meta = recover(path, spec)
            elif not overwrite:
                if not _complete_journal_of(path, spec):
                    raise ScanError(f"{path} exists; use --resume to continue it or --overwrite to replace it")
                if log:
                    log(f"{path} already holds this complete scan; reusing it (--overwrite recomputes)")
                recovered, old_meta = recover(path, spec)
        if old_meta is not None:
            tile_size = int(old_meta["tile_size"])
            started = old_meta["started"]
        else:
            tile_size = int(tile_size or default_tile_size(spec, threads))
            started = metadata.utc_now()
        if tile_size < 1:
            raise ScanError(f"tile size = {tile_size} must be >= 1")
        if not distributed:
            runtime.ensure(arch, threads)
        n = spec.n_orbits
        n_tiles = -(-n // tile_size)
        done_tiles = {t for t, _ in recovered}
        tmp = path.with_name(path.name + ".tmp")
        fh = open(tmp, "wb")
        journal = storage.Journal(fh)
        journal.write("/scan/meta", meta_message(spec, tile_size=tile_size, arch=arch, threads=threads,
                                                 started=started, resumed=int(bool(recovered))), 0)
        for t, msgs in recovered:
            for topic, msg, log_time in msgs:
                journal.write(topic, msg, log_time)
            journal.commit()
        journal.commit()
        os.replace(tmp, path)  # the recovered journal replaces the old one atomically

        previous = signal.getsignal(signal.SIGINT)

        def on_sigint(signum, frame):
            if interrupted["flag"]:
                signal.signal(signal.SIGINT, previous)
                raise KeyboardInterrupt
            interrupted["flag"] = True
            if log:
                log("interrupt: finishing the current tile (Ctrl-C again to abort now)")

        signal.signal(signal.SIGINT, on_sigint)
        todo = [t for t in range(n_tiles) if t not in done_tiles]
        done_orbits = sum(min(tile_size, n - t * tile_size) for t in done_tiles)
        bar = tqdm(total=n, initial=done_orbits, unit="orbit", desc=spec.name, disable=not show_progress or None,
                   dynamic_ncols=True, smoothing=0.1)
        tiles_run = 0
        kernel_s = 0.0
        finished_orbits = done_orbits

        def local_tiles():
            for t in todo:
                if interrupted["flag"]:
                    return
                orbits = np.arange(t * tile_size, min(n, (t + 1) * tile_size))

                def tile_progress(done, total, m=orbits.size):
                    if total:
                        bar.n = finished_orbits + m * min(1.0, done / total)
                        bar.refresh()
                yield t, compute_tile(spec, orbits, arch=arch, threads=threads, progress=tile_progress)

        try:
            with contextlib.ExitStack() as stack:
                if distributed:
                    from .distributed import dask_client, run_tiles

                    client = stack.enter_context(dask_client(scheduler, workers))
                    source = run_tiles(client, spec, todo, tile_size, arch=arch, threads=threads,
                                       stop=lambda: interrupted["flag"])
                else:
                    source = local_tiles()
                t0 = time.perf_counter()
                for t, result in source:
                    size = result["orbit"].size
                    for topic, msg in tile_messages(spec, t, result):
                        journal.write(topic, msg, t + 1)
                    journal.write("/scan/timing", storage.new_message(
                        "TileTiming", tile=t, orbits=size, wall_s=time.perf_counter() - t0,
                        finished=metadata.utc_now(), kernel_s=result["kernel_s"],
                        worker=result.get("worker", "local")), t + 1)
                    journal.commit()
                    t0 = time.perf_counter()
                    kernel_s += result["kernel_s"]
                    tiles_run += 1
                    finished_orbits += size
                    bar.n = finished_orbits
                    bar.refresh()
                    if interrupted["flag"]:
                        break
        finally:
            bar.close()
            signal.signal(signal.SIGINT, previous)
        complete = len(done_tiles) + tiles_run == n_tiles
        journal.write("/scan/meta", meta_message(
            spec, tile_size=tile_size, arch=arch, threads=threads, started=started, finished=metadata.utc_now(),
            complete=complete, state="complete" if complete else "interrupted", resumed=int(bool(recovered))),
            n_tiles + 1)
        journal.finish()
        fh.close()
    finally:
        lock.release()
    from .dataset import read_dataset

    ds = read_dataset(path)
    return ScanOutcome(mcap=path, orbits=n, status_counts=status_counts(ds.status[ds.present]),
                       transitions=transitions(spec, ds.fli, ds.status), wall_s=time.perf_counter() - t_start,
                       tiles_run=tiles_run, tiles_recovered=len(done_tiles), interrupted=interrupted["flag"],
                       complete=complete, kernel_s=kernel_s)


def spec_from_meta(meta: dict) -> ScanSpec:
    """The ScanSpec a journal was made with (from its stored TOML and preset)."""
    return parse_spec(meta["spec_toml"], f"<{meta['name']} journal>", meta["preset"] or None)
