"""Journal integrity: a damaged journal is never read as fewer tiles without an error.

Exhaustive sweeps over a small journal (8 orbits in 4 tiles): every single-byte change of a
finished journal, every cut, and every single-byte change of a killed (cut) journal gives
identical data, an exact prefix of complete tiles, or ``JournalError`` (exit 2 in the CLI, the
file untouched) - never silent loss.
"""
import hashlib
import json
import os
import pathlib
import struct
import subprocess
import sys

import numpy as np
import pytest

from nonschw_ti.scan import journal, parse_spec, read_dataset, records, run_scan
from nonschw_ti.scan.journal import JournalError
from nonschw_ti.scan.lock import OutputLock

from conftest import fig6a_spec


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    spec = parse_spec(fig6a_spec(2e3, num=8))
    out = run_scan(spec, tmp_path_factory.mktemp("integrity"), tile_size=2, show_progress=False)
    data = out.mcap.read_bytes()
    contents = journal.read_journal(out.mcap)
    return {"path": out.mcap, "data": data, "digest": journal.data_digest(contents.messages),
            "walk": records.walk(data)}


def _read(data: bytes, path):
    """(tiles read, truncated, digest) of ``data``, or None where the journal is refused."""
    path.write_bytes(data)
    try:
        c = journal.read_journal(path)
    except JournalError:
        return None
    tiles = sorted({int(m.tile) for t, m, _ in c.messages if t == "/scan/tile"})
    return tiles, c.truncated, journal.data_digest(c.messages)


def _tile_chunks(found: records.Walk) -> list:
    chunks = [(s, e) for op, s, e in found.records if op == records.CHUNK]
    return chunks[1:-1]  # the first chunk holds the start meta, the last the final meta


def test_a_new_journal_carries_its_data_crc(finished):
    data, found = finished["data"], finished["walk"]
    (op, start, _end), = [r for r in found.records if r[0] == records.DATA_END]
    (crc,) = struct.unpack_from("<I", data, start + 9)
    assert found.finished and crc != 0
    assert len(_tile_chunks(found)) == 4


def test_every_single_byte_change_of_a_finished_journal_is_caught(finished, tmp_path):
    data, path = finished["data"], tmp_path / "flip.mcap"
    outcomes = {"refused": 0, "identical": 0, "complete-cut": 0}
    for pos in range(len(data)):
        flipped = bytearray(data)
        flipped[pos] ^= 0xFF if pos % 2 else 0x01
        got = _read(bytes(flipped), path)
        if got is None:
            outcomes["refused"] += 1
            continue
        tiles, truncated, digest = got
        if not truncated:
            assert digest == finished["digest"], f"byte {pos}: read as finished with other data"
            outcomes["identical"] += 1
        else:  # a damaged footer or closing magic after an intact, CRC-checked data section
            assert tiles == [0, 1, 2, 3] and pos >= finished["walk"].footer_at, f"byte {pos}: tiles {tiles}"
            outcomes["complete-cut"] += 1
    assert outcomes["refused"] > 0.99 * len(data), outcomes


def test_every_cut_keeps_exactly_the_complete_tiles(finished, tmp_path):
    data, path = finished["data"], tmp_path / "cut.mcap"
    chunks = _tile_chunks(finished["walk"])
    for cut in range(len(records.MAGIC) + 1, finished["walk"].data_end):
        got = _read(data[:cut], path)
        assert got is not None, f"cut at {cut} refused"
        expected = [t for t, (_s, e) in enumerate(chunks) if e <= cut]
        assert got[0] == expected and got[1], (cut, got[:2], expected)


def test_every_single_byte_change_of_a_killed_journal_is_caught(finished, tmp_path):
    chunks = _tile_chunks(finished["walk"])
    cut = (chunks[2][0] + chunks[2][1]) // 2  # killed while writing the third tile
    killed, path = finished["data"][:cut], tmp_path / "killed.mcap"
    base = _read(killed, path)
    assert base[0] == [0, 1] and base[1]
    for pos in range(cut):
        flipped = bytearray(killed)
        flipped[pos] ^= 0xFF if pos % 2 else 0x10
        got = _read(bytes(flipped), path)
        assert got is None or got[:2] == base[:2], f"byte {pos}: read as {got[:2]}, not refused"


def _cli(*args, timeout=180):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    return subprocess.run([sys.executable, "-m", "nonschw_ti", *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=timeout)


def test_a_flipped_chunk_opcode_is_refused_by_every_command(finished, tmp_path):
    # the case of the report: one tile's chunk opcode changed; every reader refuses, nothing is rewritten
    spec = tmp_path / "resume_test.toml"
    spec.write_text(fig6a_spec(2e3, num=8))
    runs = tmp_path / "runs"
    runs.mkdir()
    target = runs / "resume_test.mcap"
    damaged = bytearray(finished["data"])
    damaged[_tile_chunks(finished["walk"])[1][0]] ^= 0x01
    target.write_bytes(bytes(damaged))
    for args in (["compare", target, finished["path"]], ["export-rrd", target, "--out", tmp_path / "x.rrd"],
                 ["view", target, "--print-only"], ["scan", spec, "--out", runs],
                 ["scan", spec, "--out", runs, "--resume"]):
        proc = _cli(*args)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1 and "corrupted" in lines[0], (args, proc.stderr)
        assert target.read_bytes() == bytes(damaged)
    assert not (tmp_path / "x.rrd").exists()


def test_a_rerun_of_a_finished_scan_keeps_its_bytes(tmp_path):
    spec = tmp_path / "resume_test.toml"
    spec.write_text(fig6a_spec(2e3, num=4))
    first = _cli("scan", spec, "--out", tmp_path / "runs", "--no-plots", "--json")
    assert first.returncode == 0, first.stderr
    target = tmp_path / "runs" / "resume_test.mcap"
    before = target.read_bytes()
    for extra in ([], ["--resume"]):
        again = _cli("scan", spec, "--out", tmp_path / "runs", "--no-plots", *extra)
        assert again.returncode == 0 and "reusing it" in again.stderr, again.stderr
        assert target.read_bytes() == before


def test_foreign_mcap_and_a_journal_being_written_are_named_as_such(finished, tmp_path):
    from mcap.writer import Writer

    other = tmp_path / "other.mcap"
    with open(other, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="some-robot-logger 2.0")
        ch = w.register_channel(topic="/imu", message_encoding="json", schema_id=0)
        w.add_message(ch, log_time=1, data=b"{}", publish_time=1)
        w.finish()
    with pytest.raises(JournalError, match="written by 'some-robot-logger 2.0', not a nonschw-ti scan journal"):
        journal.read_journal(other)
    growing = tmp_path / "growing.mcap"
    growing.write_bytes(finished["data"][:_tile_chunks(finished["walk"])[1][1]])
    proc_lock = subprocess.Popen([sys.executable, "-c", (
        "import fcntl, sys, time; fh = open(sys.argv[1], 'a+'); fcntl.flock(fh.fileno(), fcntl.LOCK_EX); "
        "print('locked', flush=True); time.sleep(60)"), str(growing) + ".lock"], stdout=subprocess.PIPE, text=True)
    try:
        assert proc_lock.stdout.readline().strip() == "locked"
        with pytest.raises(JournalError, match="is being written by a running scan"):
            journal.read_journal(growing, tolerate_truncation=False)
    finally:
        proc_lock.kill()
        proc_lock.wait()
    with pytest.raises(JournalError, match="truncated"):
        journal.read_journal(growing, tolerate_truncation=False)
    # our own lock is not "another scan"
    with OutputLock(growing):
        with pytest.raises(JournalError, match="truncated"):
            journal.read_journal(growing, tolerate_truncation=False)


def test_a_first_run_that_fails_leaves_no_journal(tmp_path, monkeypatch):
    from nonschw_ti.scan import run as run_module

    def boom(*args, **kwargs):
        raise MemoryError("simulated")

    monkeypatch.setattr(run_module, "compute_tile", boom)
    spec = parse_spec(fig6a_spec(2e3, num=4))
    with pytest.raises(MemoryError):
        run_scan(spec, tmp_path, tile_size=2, show_progress=False)
    assert not (tmp_path / "resume_test.mcap").exists()


def test_journals_of_version_0_1_still_read(tmp_path):
    # their DataEnd CRC is 0 ("not computed"); the summary check still applies
    # (tests/data/v0.1/fig06a.mcap: the fig06a quick journal as version 0.1 wrote it)
    path = __import__("pathlib").Path(__file__).resolve().parents[1] / "data" / "v0.1" / "fig06a.mcap"
    data = path.read_bytes()
    assert records.walk(data).finished
    ds = read_dataset(path, tolerate_truncation=False)
    assert ds.complete and np.all(ds.present) and np.isnan(ds.sup_fli).all() and np.isfinite(ds.fli).all()
    flipped = bytearray(data)
    flipped[len(data) // 3] ^= 0xFF  # without a data CRC, the chunk CRCs and the summary still catch damage
    p = tmp_path / "old.mcap"
    p.write_bytes(bytes(flipped))
    with pytest.raises(JournalError):
        journal.read_journal(p)


def _forged(finished, tmp_path, change) -> pathlib.Path:
    """A journal with valid CRCs whose content was changed by ``change(topic, msg)`` (returns the
    message to write, or None to drop it): a lie told through a well-formed file."""
    path = tmp_path / "forged.mcap"
    with open(path, "wb") as fh:
        out = journal.Journal(fh)
        for topic, msg, t in journal.read_journal(finished["path"]).messages:
            msg = change(topic, msg)
            if msg is not None:
                out.write(topic, msg, t)
        out.commit()
        out.finish()
    return path


def _first_tile(change):
    seen = []

    def wrapped(topic, msg):
        if topic == "/scan/tile" and not seen:
            seen.append(1)
            change(msg)
        return msg
    return wrapped


def _meta(change):
    def wrapped(topic, msg):
        if topic == "/scan/meta":
            change(msg)
        return msg
    return wrapped


def _dup(msg):
    msg.orbit[1] = msg.orbit[0]


def _short(msg):
    del msg.fli[-1]


def _status(msg):
    msg.status[0] = 99


def _kind(msg):
    msg.kind = "bogus"


def _system(msg):
    msg.system = "henon-heiles"


def _width(msg):
    msg.param_width = 6


def _orbits(msg):
    msg.n_orbits = 10**9


def _shape(msg):
    msg.grid_shape[0] = 7


def _nul_name(msg):
    msg.name = "a\x00b"


def _nul_description(msg):
    msg.description = "x\x00y"


def _spec_json(change):
    def wrapped(msg):
        spec = json.loads(msg.spec_json)
        change(spec)
        msg.spec_json = json.dumps(spec, sort_keys=True)
        if change is not _undigested:  # a forger who also recomputes the digest
            msg.spec_digest = hashlib.sha256(json.dumps(spec, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    return wrapped


def _undigested(spec):
    spec["params"]["E"] = 0.5


def _text_values(spec):
    spec["axes"][0]["values"] = ["1e-3"] * len(spec["axes"][0]["values"])


def _moved_axis(spec):  # a consistent spec (its digest recomputed) for orbits computed elsewhere
    spec["axes"][0]["values"] = [v * 1.01 for v in spec["axes"][0]["values"]]


def _moved_param(spec):
    spec["params"]["E"] = 0.99


def _nan_threshold(spec):
    spec["indicator"]["threshold"] = float("nan")


@pytest.mark.parametrize("change, words", [
    (_first_tile(_dup), "names an orbit twice"),
    (_first_tile(_short), "values of fli for 2 orbits"),
    (_first_tile(_status), "unknown status code"),
    (_first_tile(_width), "14 values of params \\(6 per orbit\\) for 2 orbits of 7"),
    (_meta(_system), "made for the system 'henon-heiles', but its spec is of 'deformed-schwarzschild'"),
    (_meta(_kind), "kind 'bogus'"),
    (_meta(_orbits), "1000000000 orbits, but its spec makes 8"),
    (_meta(_shape), "grid shape [7] but its spec's axes hold [8]"),
    (_meta(_spec_json(_undigested)), "its stored spec does not match its digest"),
    (_meta(_nul_name), "its name holds a NUL character"),
    (_meta(_nul_description), "its description holds a NUL character"),
    (_meta(_spec_json(_text_values)), "axes, parameters or a threshold that are not numbers"),
    (_meta(_spec_json(_nan_threshold)), "axes, parameters or a threshold that are not numbers"),
    (_meta(_spec_json(_moved_axis)), "its orbits' Q differ from the spec's axis values"),
    (_meta(_spec_json(_moved_param)), "its orbits' E differ from the spec's E"),
])
def test_crc_valid_journals_that_lie_are_corrupt(finished, tmp_path, capsys, change, words):
    path = _forged(finished, tmp_path, change)
    with pytest.raises(JournalError, match=r"corrupted journal: .*" + words.replace("[", r"\[").replace("]", r"\]")):
        read_dataset(path)
    run = _cli("export", str(path), "--format", "netcdf", "--out", str(tmp_path / "x.nc"))
    assert run.returncode == 2 and "corrupted journal" in run.stderr and not (tmp_path / "x.nc").exists()
    _viewed_as_corrupt(path, capsys)


def _viewed_as_corrupt(path, capsys) -> None:
    """``view`` refuses the journal in one line and makes no recording of it."""
    from nonschw_ti.cli import main

    assert main(["view", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "corrupted journal" in err[0], err
    assert not path.with_suffix(".rrd").exists()


def test_section_points_of_an_orbit_that_is_not_there_are_corrupt(tmp_path, capsys):
    spec = parse_spec("""name = "sec"
[params]
E = 0.9965
L = 4.0
Q = 6e-4
k0 = 1e-3
k1 = 1e-2
k2 = 0.1
k3 = 1.0
[integrator]
until = 2e3
[indicator]
kind = "section"
[section]
r0 = [15.0]
""")
    out = run_scan(spec, tmp_path, show_progress=False)

    def far(topic, msg):
        if topic == "/section/points":
            msg.orbit = 10**9
        return msg
    path = _forged({"path": out.mcap}, tmp_path, far)
    with pytest.raises(JournalError, match="section points of orbit 1000000000"):
        read_dataset(path)
    run = _cli("export", str(path), "--format", "rrd", "--out", str(tmp_path / "x.rrd"))
    assert run.returncode == 2 and "corrupted journal" in run.stderr and not (tmp_path / "x.rrd").exists()
    _viewed_as_corrupt(path, capsys)
