"""The scanner: a spec's orbits cut into tiles, run through the kernels, journalled to MCAP.

``run_scan(spec, out_dir)`` writes ``out_dir/NAME.mcap``. Every finished tile is appended to
the journal as one fsynced chunk; ``resume=True`` reads what a journal holds (a truncated tail
from a crash is tolerated), copies it to a fresh file and runs only the missing tiles, so a
resumed run's data is bit-identical to an uninterrupted one (each orbit is computed by itself,
independently of tiling and threads). A lock file keeps two runs off the same output; Ctrl-C
finishes the current tile, writes it, finalises the file and stops.

The steps of a run: ``_existing_tiles`` (what an existing journal holds), ``_open_journal`` (a
fresh journal with the recovered tiles) and ``_Placement`` (it replaces the old one atomically,
once it holds a tile or the recovered ones), ``_SigintGuard``
(Ctrl-C finishes the tile), ``_tile_source`` (local tiles or Dask tasks), ``_write_tile``.
"""
from __future__ import annotations

import contextlib
import dataclasses
import os
import pathlib
import signal
import stat
import time

import numpy as np
from tqdm import tqdm

from ..engine import runtime
from ..errors import NonschwError
from ..files import check_folder, open_regular
from ..indicators import transitions
from ..system import status_counts
from . import journal, metadata
from .dataset import read_dataset
from .distributed import dask_client, run_tiles
from .lock import OutputLock
from .refine import Refiner
from .spec import MAX_ORBITS, ScanSpec, differing_keys
from .spec_toml import spec_from_meta
from .tile import compute_tile, default_tile_size, preflight, prepare_kernels, scan_lanes, tile_messages, tile_orbits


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
    build_s: float = 0.0
    orbits_computed: int = 0  # the orbits the journal holds (a refined map computes fewer than its cells)
    levels: int | None = None  # a refined map's levels after the start grid
    unsettled: dict | None = None  # with [convergence] checkpoints: ``Dataset.unsettled_fraction``
    step_agreement: dict | None = None  # with [convergence] half_step: ``Dataset.step_agreement``

    def as_json(self) -> dict:
        refined = {} if self.levels is None else {"levels": self.levels}
        if self.unsettled is not None:
            refined["unsettled"] = self.unsettled
        if self.step_agreement is not None:
            refined["step_agreement"] = self.step_agreement
        return {"mcap": str(self.mcap), "orbits": self.orbits, "orbits_computed": self.orbits_computed, **refined,
                "status_counts": self.status_counts,
                "transitions": self.transitions, "wall_s": round(self.wall_s, 3),
                "tiles_run": self.tiles_run, "tiles_recovered": self.tiles_recovered,
                "interrupted": self.interrupted, "complete": self.complete, "kernel_s": round(self.kernel_s, 3),
                "build_s": round(self.build_s, 3)}


def scan_transitions(spec: ScanSpec, arrays: dict, computed: np.ndarray | None = None) -> list:
    """The transitions of a 1-D map (``indicators.transitions`` on the map's reading, ``ScanSpec.
    scores``; an FLI map's borderline points set apart) between its ``computed`` points (default
    all) of per-orbit ``arrays``; [] for other scans and for methods without a reading."""
    if spec.kind != "fli" or len(spec.axes) != 1 or spec.reads is None:
        return []
    score, threshold = spec.scores(arrays)
    keep = np.ones(len(score), dtype=bool) if computed is None else np.asarray(computed)
    values = np.asarray(spec.axes[0].values)[keep]
    sup_fli = arrays["sup_fli"] if spec.reads.name == "fli" else None
    return transitions(spec.axes[0].name, values, score[keep], np.asarray(arrays["status"])[keep], threshold,
                       None if sup_fli is None else np.asarray(sup_fli)[keep])


def _foreign_spec_message(path, meta: dict, spec: ScanSpec) -> str:
    try:
        keys = differing_keys(spec_from_meta(meta), spec)
    except NonschwError:
        keys = []
    what = f"differs in {', '.join(keys)}" if keys else f"is {meta['name']!r} (preset {meta['preset'] or 'none'})"
    return (f"{path}: was written by another spec (the stored spec {what}); refusing to resume it with "
            f"{spec.name!r} (preset {spec.preset or 'none'})")


def recover(path: pathlib.Path, spec: ScanSpec, contents: journal.JournalContents | None = None) -> tuple[list, dict]:
    """Messages of the complete tiles in an existing journal (``contents``: it as already read),
    checked against ``spec``.

    Returns (messages grouped per tile in tile order: [(tile, [(topic, msg, log_time), ...])],
    the journal's first meta as a dict)."""
    contents = journal.read_journal(path, tolerate_truncation=True) if contents is None else contents
    metas = [m for t, m, _ in contents.messages if t == "/scan/meta"]
    if not metas and contents.truncated and not contents.messages:
        return [], None  # cut before its first commit: nothing to keep, start again
    if not metas:
        raise ScanError(f"{path}: holds no scan metadata; not a journal of this scan")
    meta = journal.message_arrays(metas[0])
    if meta["spec_digest"] != spec.digest():
        raise ScanError(_foreign_spec_message(path, meta, spec))
    tiles: dict[int, list] = {}
    for topic, msg, log_time in contents.messages:
        if topic in journal.TILE_TOPICS:
            tiles.setdefault(int(msg.tile), []).append((topic, msg, log_time))
    complete = {t: msgs for t, msgs in tiles.items() if any(tp == "/scan/tile" for tp, _, _ in msgs)}
    return sorted(complete.items()), meta


def complete_journal_of(path: pathlib.Path, spec: ScanSpec) -> bool:
    """True if ``path`` is a finished, complete journal of exactly this spec (so a rerun reuses it
    as it is). Its final meta's word is not taken for it: the tiles are replayed as a resume
    replays them (``_stages``: a refined map's levels chosen again from them), so a journal that
    lacks orbits is not complete and one whose tiles are not those the spec gives them is refused
    (``ScanError``). Raises ``JournalError`` for a file that is damaged or not a journal."""
    contents = journal.read_journal(path, tolerate_truncation=True)
    metas = [journal.message_arrays(m) for t, m, _ in contents.messages if t == "/scan/meta"]
    if (contents.truncated or not metas or metas[-1]["spec_digest"] != spec.digest()
            or not metas[-1]["complete"]):
        return False
    recovered, first = recover(path, spec, contents)
    stages = _stages(spec, int(first["tile_size"]), recovered, path)
    for _todo in stages:  # (replayed only: nothing runs)
        pass
    return stages.complete and int(metas[-1]["n_tiles"] or 0) == stages.n_tiles


def _reusable(path: pathlib.Path, spec: ScanSpec, resume: bool, overwrite: bool) -> bool:
    """True when ``path`` already holds this complete scan: it is reused and its bytes stay as they
    are. A file that is not such a journal is refused unless ``resume`` or ``overwrite``."""
    if overwrite or not path.exists():
        return False
    try:
        reusable = complete_journal_of(path, spec)
    except journal.JournalError:
        if resume:
            return False  # recover() reads what can be kept, or refuses a damaged file
        raise
    if not reusable and not resume:
        raise ScanError(_in_the_way(path, spec))
    return reusable


def _in_the_way(path: pathlib.Path, spec: ScanSpec) -> str:
    """Why a journal already at ``path`` stops this run, and what to do: another preset of the
    same spec (two presets share a name) is told as such, with --out."""
    try:
        metas = [journal.message_arrays(m) for t, m, _ in journal.read_journal(path).messages if t == "/scan/meta"]
    except journal.JournalError:
        metas = []
    meta = metas[-1] if metas else None
    if meta is not None and meta["name"] == spec.name and (meta["preset"] or None) != spec.preset:
        other = path.parent / (spec.preset or "default")
        return (f"{path} holds {spec.name} with preset {meta['preset'] or 'none'} (this run: preset "
                f"{spec.preset or 'none'}; both are named {path.name}); write this one elsewhere with "
                f"--out {other}, or replace the other with --overwrite")
    return f"{path} exists; use --resume to continue it or --overwrite to replace it"


def _existing_tiles(path: pathlib.Path, spec: ScanSpec, resume: bool) -> tuple[list, dict]:
    """(recovered tiles, old meta) of an existing output to continue (``resume``), else nothing."""
    if not path.exists() or not resume:
        return [], None
    return recover(path, spec)


def _open_tmp(tmp: pathlib.Path):
    """The journal's temporary file, opened for writing without following a link or blocking on a
    FIFO planted in its place (a stale regular one from a crash is truncated)."""
    return os.fdopen(open_regular(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, "the journal's temporary file"), "wb")


def _open_journal(fh, meta, recovered: list) -> journal.Journal:
    """A fresh journal in ``fh`` holding the start meta and the recovered tiles (one chunk each)."""
    out = journal.Journal(fh)
    out.write("/scan/meta", meta, 0)
    for _tile, msgs in recovered:
        for topic, msg, log_time in msgs:
            out.write(topic, msg, log_time)
        out.commit()
    out.commit()
    return out


class _Placement:
    """Moves the new journal (``tmp``) over ``path`` atomically once it holds at least what ``path``
    did: at once when it starts from recovered tiles (their copy); after its first tile when there
    is no journal at ``path`` (a crash then leaves one to resume); and only once it is complete
    when it replaces an old journal (``--overwrite``: ``keep_old``). So an old journal stays as it
    was through any failure or interruption of the run that would replace it, and a first run that
    fails before its first tile leaves none."""

    def __init__(self, fh, tmp: pathlib.Path, path: pathlib.Path, *, keep_old: bool):
        self.tmp, self.path, self.done, self.keep_old = tmp, path, False, keep_old
        info = os.fstat(fh.fileno())
        self._file = (info.st_dev, info.st_ino)

    def check(self) -> None:
        """Refuse to go on writing a journal that is no longer where it was put: replaced, moved or
        deleted under the running scan (its tiles would go to a file nobody can find)."""
        where = self.path if self.done else self.tmp
        try:
            info = os.stat(where)
            same = (info.st_dev, info.st_ino) == self._file
        except OSError:
            same = False
        if not same:
            raise ScanError(f"{where} was replaced, moved or deleted while the scan wrote it; stopping "
                            f"(the tiles written so far are in the file it was)")

    def __call__(self, *, complete: bool = False) -> None:
        if not self.done and (complete or not self.keep_old):
            os.replace(self.tmp, self.path)
            self.done = True

    def abandon(self) -> None:
        if not self.done:
            self.tmp.unlink(missing_ok=True)


class _SigintGuard:
    """Within the block, a first Ctrl-C sets ``flag`` (finish the tile, then stop); a second aborts."""

    def __init__(self, log):
        self.flag = False
        self._log = log

    def _handler(self, signum, frame):
        if self.flag:
            signal.signal(signal.SIGINT, self._previous)
            raise KeyboardInterrupt
        self.flag = True
        if self._log:
            self._log("interrupt: finishing the current tile (Ctrl-C again to abort now)")

    def __enter__(self) -> "_SigintGuard":
        self._previous = signal.getsignal(signal.SIGINT)
        signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        signal.signal(signal.SIGINT, self._previous)


def _tile_source(stack, clients: dict, spec, todo, *, arch, threads, lanes, guard, scheduler, workers, on_progress,
                 seeds=None):
    """(tile, result) pairs for the tiles ``todo`` ([(tile, orbits, level)]): computed here, or as
    tasks on a Dask cluster (one client and one scattered spec for the whole run, kept in ``clients``).
    ``seeds`` (``extend.Seeds``): the end states that a tile's orbits go on from, sent with its task."""
    seeds_of = (lambda orbits: None) if seeds is None else seeds.for_orbits
    if scheduler or workers:
        if "client" not in clients:
            clients["client"] = stack.enter_context(dask_client(scheduler, workers))
            clients["spec"] = clients["client"].scatter(spec, broadcast=True, hash=False)
        tiles = [(t, orbits) if seeds is None else (t, orbits, seeds_of(orbits)) for t, orbits, _ in todo]
        return run_tiles(clients["client"], spec, tiles,
                         arch=arch, threads=threads, lanes=lanes, stop=lambda: guard.flag, scattered=clients["spec"])

    def local():
        for t, orbits, _level in todo:
            if guard.flag:
                return
            yield t, compute_tile(spec, orbits, arch=arch, threads=threads, lanes=lanes, seeds=seeds_of(orbits),
                                  progress=lambda done, total, m=orbits.size: on_progress(m, done, total))
    return local()


def _stages(spec: ScanSpec, tile_size: int, recovered: list, path):
    """The stages of a run of ``spec`` that starts from the ``recovered`` tiles (checked)."""
    return (_DenseStages(spec, tile_size, recovered, path) if spec.refine is None
            else _RefinedStages(spec, tile_size, recovered, path))


class _DenseStages:
    """The tiles of a dense scan: one stage, every tile not yet in the journal. Recovered tiles
    are checked to hold exactly the orbits of their number."""

    def __init__(self, spec: ScanSpec, tile_size: int, recovered: list, path):
        self.n_tiles = -(-spec.n_orbits // tile_size)
        for t, msgs in recovered:
            orbits = next(np.asarray(m.orbit) for tp, m, _ in msgs if tp == "/scan/tile")
            if not (t < self.n_tiles and np.array_equal(orbits, tile_orbits(t, tile_size, spec.n_orbits))):
                raise ScanError(f"{path}: tile {t} holds other orbits than this scan gives it (tile size "
                                f"{tile_size}); not a journal of this run (use --overwrite to start again)")
        done = {t for t, _ in recovered}
        self._todo = [(t, tile_orbits(t, tile_size, spec.n_orbits), None)
                      for t in range(self.n_tiles) if t not in done]
        self._left = len(self._todo)

    @property
    def complete(self) -> bool:
        return self._left == 0

    def __iter__(self):
        yield self._todo

    def add(self, result: dict) -> None:
        self._left -= 1


class _RefinedStages:
    """The tiles of a refined map (``scan.refine``), one stage per level: a level's orbits are
    chosen from the data of the levels before (recovered from the journal or just computed) and
    cut into tiles numbered on from the last level's. Recovered tiles are checked to hold
    exactly the orbits and the level the spec gives them.

    A level's selection is known only once every orbit of the level before is recorded, so the
    stages end at a level left unfinished (a stop, a failed tile), and ``complete`` counts: every
    level chosen, each of its orbits recorded (recovered, or ``add``ed), no tile left over. How
    the run ended (Ctrl-C, an error, a stop of the Dask tasks) does not enter it."""

    def __init__(self, spec: ScanSpec, tile_size: int, recovered: list, path):
        self.refiner = Refiner(spec.refine, spec.reads.score_threshold(spec.threshold),
                               first_passage=spec.stop_at_threshold)
        self._spec = spec
        self._levels, self._tile_size, self._path = spec.refine.levels, tile_size, path
        self._recovered = {t: _recovered_tile(msgs, spec.refine.unsettled) for t, msgs in recovered}
        self.n_tiles, self._chosen = 0, 0  # (tiles so far; levels whose selection is known)
        self._pending = np.zeros(int(np.prod(spec.refine.fine_shape)), dtype=bool)  # chosen, not yet recorded
        self._left, self._level = 0, -1

    @property
    def complete(self) -> bool:
        return self._chosen == self._levels + 1 and self._left == 0 and not self._recovered

    def _take_recovered(self, t: int, orbits: np.ndarray, level: int) -> bool:
        d = self._recovered.pop(t, None)
        if d is None:
            return False
        if not np.array_equal(d["orbit"], orbits):
            raise ScanError(f"{self._path}: tile {t} holds other orbits than level {level} of this refined map "
                            f"gives it; not a journal of this run (use --overwrite to start again)")
        if int(d["level"] or 0) != level:
            raise ScanError(f"{self._path}: tile {t} says level {int(d['level'] or 0)}, but its orbits are those "
                            f"level {level} of this refined map gives it; not a journal of this run (use "
                            f"--overwrite to start again)")
        self._add(orbits, level, d)
        return True

    def _add(self, orbits, level: int, arrays: dict) -> None:
        """Record computed orbits by their scores (``ScanSpec.scores``: the FLI of FLI maps), with
        ``[refine] unsettled`` their scores at the last checkpoint before the end too."""
        spec = self._spec
        sup = arrays["sup_fli"] if spec.reads.name == "fli" else np.full(len(orbits), np.nan)
        before = None
        if spec.refine.unsettled:
            readings = arrays.get("readings")
            if readings is None or readings.shape != (len(orbits), len(spec.checkpoint_times)):
                raise ScanError(f"{self._path}: a tile of level {level} has no readings at the checkpoints, which "
                                f"refine.unsettled needs; not a journal of this run (use --overwrite to start again)")
            before = spec.reads.oriented(readings[:, -2], spec.threshold)[0]
        self.refiner.add(orbits, level, spec.scores(arrays)[0], sup, arrays["status"], before)

    def __iter__(self):
        for level in range(self._levels + 1):
            if self._left:
                return  # the level before is unfinished: this one's selection is not known
            orbits, todo = self.refiner.orbits_for(level), []
            self._chosen, self._level = level + 1, level
            for k in range(0, orbits.size, self._tile_size):
                chunk, t = orbits[k:k + self._tile_size], self.n_tiles
                self.n_tiles += 1
                if not self._take_recovered(t, chunk, level):
                    todo.append((t, chunk, level))
                    self._pending[chunk] = True
                    self._left += chunk.size
            yield todo
        if self._left:
            return
        if self._recovered:
            raise ScanError(f"{self._path}: holds tiles {sorted(self._recovered)[:5]} beyond those of this refined "
                            f"map; not a journal of this run (use --overwrite to start again)")

    def add(self, result: dict) -> None:
        """Record a computed tile of the current level; each orbit of its selection counts once."""
        orbits = np.asarray(result["orbit"], dtype=np.int64)
        if result["level"] != self._level or not self._pending[orbits].all() or np.unique(orbits).size != orbits.size:
            raise ScanError(f"{self._path}: a computed tile holds orbits that level {self._level} did not choose "
                            f"or already has")
        self._pending[orbits] = False
        self._left -= orbits.size
        self._add(orbits, self._level, result)


def _recovered_tile(msgs, with_readings: bool) -> dict:
    """A recovered tile's ScanTile arrays; with ``with_readings`` its readings at the checkpoints
    too (``readings``, orbits x times, in the tile's orbit order), where the tile holds them."""
    d = next(journal.message_arrays(m) for tp, m, _ in msgs if tp == "/scan/tile")
    if with_readings:
        r = next((journal.message_arrays(m) for tp, m, _ in msgs if tp == "/scan/readings"), None)
        if r is not None and np.array_equal(r["orbit"], d["orbit"]) and r["values"].size == r["orbit"].size * r["times"].size:
            d["readings"] = r["values"].reshape(r["orbit"].size, r["times"].size)
    return d


def _write_tile(out: journal.Journal, t: int, result: dict, spec: ScanSpec, wall_s: float) -> None:
    """The tile's messages and its timing, committed as one fsynced chunk."""
    for topic, msg in tile_messages(spec, t, result):
        out.write(topic, msg, t + 1)
    out.write("/scan/timing", journal.new_message(
        "TileTiming", tile=t, orbits=result["orbit"].size, wall_s=wall_s, finished=metadata.utc_now(),
        kernel_s=result["kernel_s"], worker=result.get("worker", "local")), t + 1)
    out.commit()


def _output_path(spec: ScanSpec, out_dir, tile_size: int) -> pathlib.Path:
    """out_dir/NAME.mcap, the folder checked (a file in the way, not writable) and, once the run
    is known to fit (``preflight``), created."""
    folder = check_folder(out_dir, create=False)
    if not folder.exists():
        preflight(spec, tile_size)
    path = check_folder(folder) / f"{spec.name}.mcap"
    if path.exists() and not path.is_file():
        raise ScanError(f"--out {out_dir}: {path} is not a file")
    return path


def _run_tiles(out, spec, stages, bar, guard, place, **source_args) -> tuple[int, float, float]:
    """Run and journal the tiles of each stage in turn (a stage's tiles are known once the stages
    before it are done), the journal put in place after its first tile (``place``); returns
    (tiles run, stepping seconds, kernel-building seconds)."""
    progress = {"orbits": bar.n, "tiles": 0, "kernel_s": 0.0, "build_s": 0.0}

    def on_progress(m, done, total):
        if total:
            bar.n = progress["orbits"] + m * min(1.0, done / total)
            bar.refresh()

    with contextlib.ExitStack() as stack:
        clients = {}
        for todo in stages:
            if guard.flag:
                break
            if bar.total is None or bar.total < progress["orbits"] + sum(o.size for _, o, _ in todo):
                bar.total = progress["orbits"] + sum(o.size for _, o, _ in todo)
                bar.refresh()
            levels = {t: level for t, _, level in todo}
            t0 = time.perf_counter()
            for t, result in _tile_source(stack, clients, spec, todo, guard=guard, on_progress=on_progress,
                                          **source_args):
                if levels[t] is not None:
                    result["level"] = levels[t]
                place.check()
                _write_tile(out, t, result, spec, time.perf_counter() - t0)
                place()
                stages.add(result)
                t0 = time.perf_counter()
                progress["kernel_s"] += result["kernel_s"]
                progress["build_s"] += result.get("build_s", 0.0)
                progress["tiles"] += 1
                progress["orbits"] += result["orbit"].size
                bar.n = progress["orbits"]
                bar.refresh()
                if guard.flag:
                    break
    return progress["tiles"], progress["kernel_s"], progress["build_s"]


def run_scan(spec: ScanSpec, out_dir, *, resume: bool = False, overwrite: bool = False, arch: str = "cpu",
             threads: int | None = None, tile_size: int | None = None, show_progress: bool = True,
             log=None, scheduler: str | None = None, workers: int | None = None, seeds=None) -> ScanOutcome:
    """Run (or resume) ``spec`` into ``out_dir/NAME.mcap``; see the module docstring.

    ``seeds`` (``extend.Seeds``): orbits that go on from the end states of a shorter run
    (``extend_scan``) instead of from their starts; the journal says which (``extended_from``).

    With ``scheduler`` (a Dask scheduler address) or ``workers`` (start a local Dask cluster
    of that many single-threaded workers), tiles run as Dask tasks; ``threads`` is then the
    Taichi thread count inside each task (default 1). The journal is written here only."""
    if resume and overwrite:
        raise ScanError("give either resume (continue the journal) or overwrite (replace it), not both")
    if tile_size is not None and not 1 <= int(tile_size) <= MAX_ORBITS:
        raise ScanError(f"tile size = {tile_size} must be in 1 .. {MAX_ORBITS} (a scan's most orbits)")
    distributed = bool(scheduler or workers)
    threads = (1 if distributed else runtime.default_threads()) if threads is None else int(threads)
    path = _output_path(spec, out_dir, int(tile_size or default_tile_size(spec, threads)))
    t_start = time.perf_counter()
    with OutputLock(path):
        tmp = path.with_name(path.name + ".tmp")
        if os.path.lexists(tmp) and stat.S_ISREG(os.lstat(tmp).st_mode):
            tmp.unlink()  # a crashed run's (we hold the lock: nobody writes it); other kinds are refused below
        if _reusable(path, spec, resume, overwrite):
            n_tiles = len(read_dataset(path).tiles)
            if log:
                log(f"{path} already holds this complete scan; reusing it as it is (scan --overwrite recomputes)")
            return _outcome(path, spec, t_start, tiles_run=0, tiles_recovered=n_tiles, interrupted=False,
                            complete=True, kernel_s=0.0)
        recovered, old_meta = _existing_tiles(path, spec, resume)
        tile_size = int(old_meta["tile_size"]) if old_meta else int(tile_size or default_tile_size(spec, threads))
        started = old_meta["started"] if old_meta else metadata.utc_now()
        if tile_size < 1:
            raise ScanError(f"tile size = {tile_size} must be >= 1")
        preflight(spec, tile_size)
        done_tiles = {t for t, _ in recovered}
        stages = _stages(spec, tile_size, recovered, path)
        lanes, build_s = scan_lanes(spec, tile_size, arch, threads), 0.0  # one lane count for every tile
        if not distributed:
            runtime.ensure(arch, threads)
            if not stages.complete:  # the kernels built before the progress bar starts (the build says so on stderr)
                build_s = prepare_kernels(spec, arch=arch, threads=threads, lanes=lanes)
        n_done = sum(len(next(m for tp, m, _ in msgs if tp == "/scan/tile").orbit) for _, msgs in recovered)
        meta = dict(tile_size=tile_size, arch=arch, threads=threads, started=started, resumed=int(bool(recovered)),
                    extended_from="" if seeds is None else seeds.source)
        place = None
        try:
            with _open_tmp(tmp) as fh, _SigintGuard(log) as guard, \
                    tqdm(total=spec.n_orbits if spec.refine is None else n_done, initial=n_done, unit="orbit",
                         desc=spec.name, disable=not show_progress or None, dynamic_ncols=True, smoothing=0.1) as bar:
                place = _Placement(fh, tmp, path, keep_old=path.exists() and not recovered)
                try:
                    out = _open_journal(fh, metadata.meta_message(spec, **meta, n_tiles=_planned_tiles(spec, stages)),
                                        recovered)
                    if recovered:  # (the copy holds what the old journal did)
                        place()
                    tiles_run, kernel_s, tiles_build_s = _run_tiles(out, spec, stages, bar, guard, place, arch=arch,
                                                                    threads=threads, lanes=lanes, scheduler=scheduler,
                                                                    workers=workers, seeds=seeds)
                    complete = stages.complete
                    n_tiles = stages.n_tiles
                    place.check()
                    out.write("/scan/meta", metadata.meta_message(
                        spec, **meta, finished=metadata.utc_now(), complete=complete,
                        n_tiles=n_tiles if complete else None, state="complete" if complete else "interrupted"),
                        n_tiles + 1)
                    out.finish()
                    if not place.done and (complete or not path.exists()):
                        place(complete=True)
                    elif not place.done:  # an interrupted --overwrite: the old journal stays as it was
                        place.abandon()
                        if log and tiles_run:
                            log(f"{path} is kept as it was: this interrupted run replaces it only once complete "
                                f"(its {tiles_run} new tiles are discarded)")
                except BaseException:
                    place.abandon()  # (a journal that holds a tile stays, to be resumed)
                    raise
        except OSError as exc:  # (also from closing the file: what it still held could not be written)
            if exc.errno is None or exc.filename or place is None:
                raise
            kept = ("the tiles written so far are kept: run again with --resume" if place.done
                    else "the journal there is as it was" if path.exists() else "no journal was made")
            raise ScanError(f"{path}: {exc.strerror} (errno {exc.errno}) while writing the journal; {kept}") from None
    return _outcome(path, spec, t_start, tiles_run=tiles_run, tiles_recovered=len(done_tiles),
                    interrupted=guard.flag and not complete,  # (a Ctrl-C in the last tile stopped nothing)
                    complete=complete, kernel_s=kernel_s, build_s=build_s + tiles_build_s)


def _planned_tiles(spec: ScanSpec, stages) -> int | None:
    """The tiles a run will hold, where known before it runs (dense scans); None for a refined map."""
    return stages.n_tiles if spec.refine is None else None


def _outcome(path: pathlib.Path, spec: ScanSpec, t_start: float, **counts) -> ScanOutcome:
    """What a run did, from the journal it leaves."""
    ds = read_dataset(path)
    return ScanOutcome(mcap=path, orbits=spec.n_orbits, status_counts=status_counts(ds.status[ds.present]),
                       transitions=scan_transitions(spec, ds.arrays, ds.computed), wall_s=time.perf_counter() - t_start,
                       orbits_computed=int(ds.computed.sum()),
                       levels=None if spec.refine is None else spec.refine.levels,
                       unsettled=ds.unsettled_fraction() if ds.readings is not None and ds.complete else None,
                       step_agreement=ds.step_agreement() if ds.twin is not None and ds.complete else None, **counts)
