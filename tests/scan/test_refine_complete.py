"""A refined map is complete only when every level's orbits are in its journal, however the run
ended: stopped by Ctrl-C (once or twice), a failing tile, a stop of the Dask tasks, SIGINT,
SIGTERM or SIGHUP at any level, its resume gives the uninterrupted map's bits; and a finished
journal is reused only once its tiles replay as the levels choose them (``run.complete_journal_of``).

Each stop is placed on a chosen tile by a wrapped ``compute_tile`` (in this process, or in a
command-line run started by a small script), so the matrix is deterministic.
"""
import contextlib
import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from nonschw_ti.scan import journal, parse_spec, read_dataset, run_scan
from nonschw_ti.scan import run as scan_run
from nonschw_ti.scan.run import ScanError

from conftest import SMALL_MAP_SPEC as SPEC  # (the 16 x 16 map of these tests, shared)

REFINE = "[refine]\nstart = [4, 4]\n"
TILE = 8
NAME = "stopped"
#: Where a run is stopped: in the first tile of each level, and in the last tile of the last.
WHERE = ("level0", "level1", "level2", "last")


def _spec(refine=REFINE):
    return parse_spec(SPEC.format(name=NAME, refine=refine))


def _levels(path) -> dict:
    """{tile: level} of a journal."""
    return {int(m.tile): int(m.level) for t, m, _ in journal.read_journal(path).messages if t == "/scan/tile"}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = run_scan(_spec(), tmp_path_factory.mktemp("reference"), tile_size=TILE, show_progress=False)
    assert out.complete and not out.interrupted
    levels = _levels(out.mcap)
    per_level = [sum(1 for v in levels.values() if v == lv) for lv in range(3)]
    assert min(per_level) >= 2, per_level  # several tiles in each level
    return read_dataset(out.mcap)


def _tile_index(reference, where: str) -> int:
    """The tile (in the order they run, from 0) at which a run is stopped."""
    levels = list(_levels(reference.path).values())
    return len(levels) - 1 if where == "last" else levels.index(int(where[-1]))


def _same_map(path, reference) -> None:
    """The journal at ``path`` is complete and holds the uninterrupted map's data, bit for bit."""
    ds = read_dataset(path, tolerate_truncation=False)
    assert ds.complete and ds.meta["state"] == "complete"
    assert ds.digest == reference.digest and ds.tiles == reference.tiles
    for key in ("fli", "sup_fli", "status", "steps", "w", "tau"):
        assert np.array_equal(ds.arrays[key], reference.arrays[key], equal_nan=True), key
    assert np.array_equal(ds.computed, reference.computed) and np.array_equal(ds.level, reference.level)


def _stop_at(monkeypatch, k: int, stop) -> None:
    """Call ``stop()`` when the run starts its tile number ``k`` (counted from 0)."""
    real, calls = scan_run.compute_tile, []

    def wrapped(*args, **kwargs):
        calls.append(1)
        if len(calls) == k + 1:
            stop()
        return real(*args, **kwargs)
    monkeypatch.setattr(scan_run, "compute_tile", wrapped)


def _ctrl_c():
    signal.raise_signal(signal.SIGINT)


def _ctrl_c_twice():
    signal.raise_signal(signal.SIGINT)
    signal.raise_signal(signal.SIGINT)


def _fail():
    raise RuntimeError("the machine failed in this tile")


@pytest.mark.parametrize("where", WHERE)
@pytest.mark.parametrize("how", ["ctrl-c", "ctrl-c twice", "error"])
def test_a_run_stopped_anywhere_is_complete_only_with_every_orbit(tmp_path, monkeypatch, reference, how, where):
    k = _tile_index(reference, where)
    path = tmp_path / f"{NAME}.mcap"
    _stop_at(monkeypatch, k, {"ctrl-c": _ctrl_c, "ctrl-c twice": _ctrl_c_twice, "error": _fail}[how])
    if how == "ctrl-c":  # the tile is finished, the file finalised
        out = run_scan(_spec(), tmp_path, tile_size=TILE, show_progress=False)
        ds = read_dataset(path, tolerate_truncation=False)
        assert len(ds.tiles) == k + 1
        if where == "last":  # nothing was left to stop: complete, and not said to be interrupted
            assert out.complete and not out.interrupted
            _same_map(path, reference)
            return
        assert out.interrupted and not out.complete and not ds.complete and ds.meta["state"] == "interrupted"
    else:  # aborted in the tile: the journal keeps the tiles before it, cut
        with pytest.raises(KeyboardInterrupt if how == "ctrl-c twice" else RuntimeError):
            run_scan(_spec(), tmp_path, tile_size=TILE, show_progress=False)
        if k:
            ds = read_dataset(path)
            assert ds.truncated and len(ds.tiles) == k and not ds.complete
    monkeypatch.undo()
    told = []
    if path.exists():  # (a first run that fails in its first tile leaves none)
        with pytest.raises(ScanError, match="use --resume"):  # not taken for the finished scan
            run_scan(_spec(), tmp_path, tile_size=TILE, show_progress=False, log=told.append)
    out = run_scan(_spec(), tmp_path, resume=True, tile_size=TILE, show_progress=False, log=told.append)
    assert out.complete and out.tiles_run == len(reference.tiles) - out.tiles_recovered >= 1
    assert not any("already holds" in line for line in told), told
    _same_map(path, reference)


def test_a_stop_of_the_dask_tasks_in_the_last_level_is_not_complete(tmp_path, monkeypatch, reference):
    """The Dask path: results come back out of order and the run stops on ``stop()``."""
    seen = []

    @contextlib.contextmanager
    def client(scheduler, workers):
        yield type("Client", (), {"scatter": lambda self, spec, broadcast, hash=True: spec})()

    def run_tiles(client, spec, tiles, *, arch, threads, stop, lanes=None, scattered=None):
        results = [(t, scan_run.compute_tile(spec, orbits, arch=arch, lanes=lanes)) for t, orbits in tiles]
        for t, result in reversed(results):
            if stop():
                break
            seen.append(t)
            if len(seen) == len(reference.tiles) - 2:  # two tiles of the last level left
                signal.raise_signal(signal.SIGINT)
            yield t, result
    monkeypatch.setattr(scan_run, "dask_client", client)
    monkeypatch.setattr(scan_run, "run_tiles", run_tiles)
    out = run_scan(_spec(), tmp_path, tile_size=TILE, show_progress=False, workers=2)
    assert out.interrupted and not out.complete and len(read_dataset(out.mcap).tiles) == len(reference.tiles) - 2
    out = run_scan(_spec(), tmp_path, resume=True, tile_size=TILE, show_progress=False, workers=2)
    assert out.complete and out.tiles_run == 2
    _same_map(out.mcap, reference)


#: A command-line scan whose ``compute_tile`` sends the process ``signal`` as tile ``k`` starts.
SCRIPT = textwrap.dedent("""
    import os, sys
    from nonschw_ti import cli
    from nonschw_ti.scan import run
    sig, k, calls, real = int(sys.argv[1]), int(sys.argv[2]), [], run.compute_tile
    def wrapped(*args, **kwargs):
        calls.append(1)
        if len(calls) == k + 1:
            os.kill(os.getpid(), sig)
        return real(*args, **kwargs)
    run.compute_tile = wrapped
    sys.exit(cli.main(sys.argv[3:]))
""")


def _cli(tmp_path, *args, sig=0, k=-1):
    spec = tmp_path / "stopped.toml"
    spec.write_text(SPEC.format(name=NAME, refine=REFINE))
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    return subprocess.run([sys.executable, "-c", SCRIPT, str(int(sig)), str(k), "scan", str(spec), "--out",
                           str(tmp_path / "out"), "--no-plots", *args], capture_output=True, text=True, env=env,
                          timeout=300)


@pytest.mark.parametrize("sig, where", [(s, w) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
                                        for w in ("level0", "level1", "level2", "last")],
                         ids=lambda v: v.name if isinstance(v, signal.Signals) else v)
def test_signals_to_the_command_line_scan_then_resume(tmp_path, reference, sig, where):
    k = _tile_index(reference, where)
    run = _cli(tmp_path, "--tile-size", str(TILE), sig=sig, k=k)
    path = tmp_path / "out" / f"{NAME}.mcap"
    ds = read_dataset(path) if k or sig == signal.SIGINT else None  # (killed in its first tile: no journal yet)
    if sig == signal.SIGINT and where == "last":  # the last tile finished: the map is complete, not interrupted
        assert run.returncode == 0, run.stderr
        assert "finishing the current tile" in run.stderr and "continue with --resume" not in run.stderr
    elif sig == signal.SIGINT:  # the tile finished, the file finalised, said to be resumable
        assert run.returncode == 130, run.stderr
        assert "continue with --resume" in run.stderr and "Traceback" not in run.stderr
        assert not ds.complete and not ds.truncated and len(ds.tiles) == k + 1 and ds.meta["state"] == "interrupted"
        done = _cli(tmp_path, "--resume")  # (through the command line, as the user would)
        assert done.returncode == 0, done.stderr
        assert "already holds" not in done.stderr and f"{len(reference.tiles) - k - 1} run" in done.stdout
    else:  # killed at once (no handler): the tiles before this one are kept
        assert run.returncode == -sig, run.stderr
        assert (not ds.complete and ds.truncated and len(ds.tiles) == k) if k else not path.exists()
        out = run_scan(_spec(), tmp_path / "out", resume=True, tile_size=TILE,  # (the journal's own, if any)
                       show_progress=False)
        assert out.complete and out.tiles_run == len(reference.tiles) - k
    _same_map(path, reference)


# --- reuse of a finished journal ---------------------------------------------------------------

def _rewritten(reference, path, change) -> None:
    """The reference journal rewritten at ``path`` (valid CRCs, finalised), each message through
    ``change(topic, msg)``: the message to write, or None to drop it."""
    messages = journal.read_journal(reference.path).messages  # (read first: ``path`` may be the reference's)
    with open(path, "wb") as fh:
        out = journal.Journal(fh)
        for topic, msg, t in messages:
            msg = change(topic, msg)
            if msg is not None:
                out.write(topic, msg, t)
        out.commit()
        out.finish()


def test_a_complete_journal_with_a_tile_relabelled_to_another_level_is_refused(tmp_path, reference):
    levels = _levels(reference.path)
    t = max(levels)  # a tile of the last level, said to be of the level before

    def relabel(topic, msg):
        if topic == "/scan/tile" and int(msg.tile) == t:
            msg.level = levels[t] - 1
        return msg
    path = tmp_path / f"{NAME}.mcap"
    _rewritten(reference, path, relabel)
    assert read_dataset(path).complete  # (the journal itself is well formed and says it is complete)
    before = path.read_bytes()
    for resume in (False, True):
        with pytest.raises(ScanError, match=rf"tile {t} says level {levels[t] - 1}.*use --overwrite") as err:
            run_scan(_spec(), tmp_path, resume=resume, tile_size=TILE, show_progress=False)
        assert "\n" not in str(err.value)
    assert path.read_bytes() == before
    out = run_scan(_spec(), tmp_path, overwrite=True, tile_size=TILE, show_progress=False)
    assert out.complete
    _same_map(path, reference)


def test_a_complete_journal_that_lacks_orbits_is_resumed_not_reused(tmp_path, reference):
    """A journal finalised complete without the last tiles of its last level (what a Ctrl-C there
    used to leave) is incomplete: refused as it is, continued by --resume."""
    last = sorted(reference.tiles)[-3:]
    path = tmp_path / f"{NAME}.mcap"
    _rewritten(reference, path, lambda topic, msg: None if topic != "/scan/meta" and int(msg.tile) in last else msg)
    assert journal.message_arrays([m for tp, m, _ in journal.read_journal(path).messages
                                   if tp == "/scan/meta"][-1])["complete"]
    assert not scan_run.complete_journal_of(path, _spec())
    with pytest.raises(ScanError, match="use --resume"):
        run_scan(_spec(), tmp_path, tile_size=TILE, show_progress=False)
    out = run_scan(_spec(), tmp_path, resume=True, tile_size=TILE, show_progress=False)
    assert out.complete and out.tiles_run == 3
    _same_map(path, reference)


def test_a_complete_journal_with_a_tile_beyond_the_map_is_refused(tmp_path, reference):
    n = len(reference.tiles)
    path = tmp_path / f"{NAME}.mcap"
    with open(path, "wb") as fh:  # the last tile again, as tile n
        out = journal.Journal(fh)
        messages = journal.read_journal(reference.path).messages
        for topic, msg, t in messages[:-1]:
            out.write(topic, msg, t)
        for topic, msg, t in journal.read_journal(reference.path).messages:  # (fresh messages to renumber)
            if topic != "/scan/meta" and int(msg.tile) == n - 1:
                msg.tile = n
                out.write(topic, msg, t + 1)
        out.write(*messages[-1][:2], n + 2)
        out.commit()
        out.finish()
    for resume in (False, True):
        with pytest.raises(ScanError, match=rf"holds tiles \[{n}\] beyond.*use --overwrite"):
            run_scan(_spec(), tmp_path, resume=resume, tile_size=TILE, show_progress=False)


def test_a_dense_journal_is_reused_only_with_every_tile(tmp_path):
    spec = parse_spec(SPEC.format(name="dense", refine="").replace("num = 16", "num = 4"))
    out = run_scan(spec, tmp_path, tile_size=4, show_progress=False)
    path, before = out.mcap, (out.mcap.read_bytes(), out.mcap.stat().st_mtime_ns)
    again = run_scan(spec, tmp_path, tile_size=4, show_progress=False)
    assert again.complete and again.tiles_run == 0 and (path.read_bytes(), path.stat().st_mtime_ns) == before
    reference = read_dataset(path)
    _rewritten(reference, path, lambda topic, msg: None if topic != "/scan/meta" and int(msg.tile) == 2 else msg)
    with pytest.raises(ScanError, match="use --resume"):
        run_scan(spec, tmp_path, tile_size=4, show_progress=False)
    out = run_scan(spec, tmp_path, resume=True, tile_size=4, show_progress=False)
    assert out.complete and out.tiles_run == 1 and read_dataset(path).digest == reference.digest

    def moved(topic, msg):
        if topic == "/scan/tile" and int(msg.tile) == 1:
            msg.tile = 0  # (tile 0's orbits said to be tile 1's ... and the reverse)
        elif topic == "/scan/tile" and int(msg.tile) == 0:
            msg.tile = 1
        return msg
    _rewritten(reference, path, moved)
    with pytest.raises(ScanError, match="tile 0 holds other orbits.*use --overwrite"):
        run_scan(spec, tmp_path, tile_size=4, show_progress=False)
