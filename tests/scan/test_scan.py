"""The scanner and its MCAP journal: resume after SIGKILL and Ctrl-C, truncation, plain-MCAP
decoding, bad files, the lock."""
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from nonschw_ti import Status
from nonschw_ti.scan import journal as storage
from nonschw_ti.scan import parse_spec, read_dataset, run_scan

from conftest import fig6a_spec

TILE = 3  # 8 tiles


def _spec_file(tmp_path, until=4e5):
    p = tmp_path / "resume_test.toml"
    p.write_text(fig6a_spec(until))
    return p


def _cli(*args, **kw):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    return subprocess.Popen([sys.executable, "-m", "nonschw_ti", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, **kw)


def _tiles_in(path):
    try:
        return sum(1 for t, _, _ in storage.read_journal(path).messages if t == "/scan/tile")
    except Exception:
        return 0


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run of the test spec (in this process)."""
    d = tmp_path_factory.mktemp("ref")
    spec = parse_spec(fig6a_spec(4e5))
    out = run_scan(spec, d, tile_size=TILE, show_progress=False)
    assert out.complete and out.orbits == 24
    return read_dataset(out.mcap)


def _wait_for_tiles(path, n, proc, timeout=600):  # a hang guard, not a speed limit
    t0 = time.time()
    while _tiles_in(path) < n:
        assert proc.poll() is None, proc.communicate()
        assert time.time() - t0 < timeout
        time.sleep(0.05)


@pytest.mark.slow
def test_sigkill_then_resume_is_bit_identical(tmp_path, reference):
    spec = _spec_file(tmp_path)
    out = tmp_path / "runs"
    proc = _cli("scan", str(spec), "--out", str(out), "--tile-size", str(TILE), "--json")
    path = out / "resume_test.mcap"
    _wait_for_tiles(path, 2, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = read_dataset(path)
    assert partial.truncated and 2 <= len(partial.tiles) < 8 and not partial.complete
    done = _cli("scan", str(spec), "--out", str(out), "--resume", "--json")
    stdout, stderr = done.communicate(timeout=300)
    assert done.returncode == 0, stderr
    result = json.loads(stdout)
    assert result["tiles_recovered"] == len(partial.tiles) and result["complete"]
    resumed = read_dataset(path)
    assert resumed.complete and not resumed.truncated
    assert resumed.digest == reference.digest
    np.testing.assert_array_equal(resumed.fli, reference.fli)
    assert not (out / "resume_test.mcap.lock").exists()


@pytest.mark.slow
def test_ctrl_c_finishes_the_tile_and_the_file(tmp_path, reference):
    spec = _spec_file(tmp_path)
    out = tmp_path / "runs"
    proc = _cli("scan", str(spec), "--out", str(out), "--tile-size", str(TILE), "--json")
    path = out / "resume_test.mcap"
    _wait_for_tiles(path, 1, proc)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "continue with --resume" in stderr and "Traceback" not in stderr
    assert json.loads(stdout)["interrupted"] is True
    stopped = read_dataset(path, tolerate_truncation=False)  # finalised: not truncated
    assert 1 <= len(stopped.tiles) < 8 and stopped.meta["state"] == "interrupted"
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        assert make_reader(fh).get_summary() is not None  # summary and index written
    run_scan(parse_spec(spec.read_text()), out, resume=True, show_progress=False)
    assert read_dataset(path).digest == reference.digest


def test_truncated_journal_recovers_every_complete_tile(tmp_path, reference):
    data = reference.path.read_bytes()
    full = {t: reference.fli[t * TILE:(t + 1) * TILE] for t in reference.tiles}
    counts, middle_cut = [], None
    for cut in list(np.linspace(8, len(data) - 1, 37).astype(int)) + [len(data) - 1]:
        p = tmp_path / "cut.mcap"
        p.write_bytes(data[:cut])
        try:
            ds = read_dataset(p)
        except storage.JournalError as exc:  # cut before the metadata was committed
            assert "holds no /scan/meta" in str(exc) or "not an MCAP file" in str(exc)
            counts.append(0)
            continue
        assert ds.truncated
        counts.append(len(ds.tiles))
        if 2 <= len(ds.tiles) <= 6:
            middle_cut = cut
        assert ds.tiles == list(range(len(ds.tiles)))  # a prefix of the tiles
        for t in ds.tiles:
            np.testing.assert_array_equal(ds.fli[t * TILE:(t + 1) * TILE], full[t])
        assert np.isnan(ds.fli[~ds.present]).all()
    assert counts == sorted(counts) and counts[0] == 0 and counts[-1] == 8
    assert len(set(counts)) >= 5  # cuts inside different tiles recover different prefixes
    # and a resume from a cut file completes to the identical dataset
    spec = parse_spec(fig6a_spec(4e5))
    p = tmp_path / "resume_test.mcap"
    p.write_bytes(data[:middle_cut])
    out = run_scan(spec, tmp_path, resume=True, show_progress=False)
    assert 0 < out.tiles_recovered < 8
    assert read_dataset(p).digest == reference.digest


def test_journal_decodes_with_mcap_and_protobuf_support_alone(tmp_path, reference):
    script = textwrap.dedent(f"""
        import json, sys
        from mcap.reader import make_reader
        from mcap_protobuf.decoder import DecoderFactory
        assert "nonschw_ti" not in sys.modules
        out = {{"fli": {{}}, "status": {{}}, "topics": []}}
        with open({str(reference.path)!r}, "rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            for schema, channel, message, msg in reader.iter_decoded_messages():
                out["topics"].append(channel.topic)
                if channel.topic == "/scan/tile":
                    for o, f, s in zip(msg.orbit, msg.fli, msg.status):
                        out["fli"][o] = f.hex()
                        out["status"][o] = s
                if channel.topic == "/scan/meta":
                    out["name"] = msg.name
                    out["taichi"] = msg.taichi_version
        print(json.dumps(out))
    """)
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    got = json.loads(res.stdout)
    assert got["name"] == "resume_test" and got["taichi"].startswith("1.7")
    assert set(got["topics"]) >= {"/scan/meta", "/scan/tile", "/scan/timing"}
    for o in range(24):
        assert float.fromhex(got["fli"][str(o)]) == reference.fli[o]  # exact float64
        assert got["status"][str(o)] == reference.status[o]


def test_dataset_holds_what_the_kernels_computed(reference):
    from nonschw_ti import integrate, Params

    base = Params(E=0.9915, L=4.0, Q=8e-4, k0=1e-4, k1=1e-2, k2=0.1, k3=1.0)
    q = np.linspace(5e-4, 1.2e-3, 24)
    direct = integrate(base, r0=70.0, vary={"Q": q[[0, 13, 23]]}, step=4.0, until=4e5, indicator="two-particle")
    np.testing.assert_array_equal(reference.fli[[0, 13, 23]], direct.fli)
    np.testing.assert_array_equal(reference.max_dj[[0, 13, 23]], direct.max_dJ)
    np.testing.assert_array_equal(reference.Q, q)
    assert reference.meta["spec_digest"] and reference.meta["numpy_version"] == np.__version__
    assert reference.meta["arch"] == "cpu" and reference.meta["threads"] >= 1 and reference.meta["complete"]
    assert (reference.status == Status.OK).all()


def _unchanged_after(cmd_args, path):
    before = path.read_bytes()
    proc = _cli(*cmd_args)
    stdout, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 2, (stdout, stderr)
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    assert path.read_bytes() == before
    return lines[0]


def test_bad_files_exit_2_and_are_never_overwritten(tmp_path, reference):
    spec = _spec_file(tmp_path)
    out = tmp_path / "runs"
    out.mkdir()
    target = out / "resume_test.mcap"
    # not MCAP
    target.write_text("just some text\n")
    msg = _unchanged_after(["scan", str(spec), "--out", str(out), "--resume"], target)
    assert "not an MCAP file" in msg
    msg = _unchanged_after(["compare", str(target), str(reference.path)], target)
    assert "not an MCAP file" in msg
    # corrupted in the middle (of the data, of the file)
    for where in (0.25, 0.5):
        data = bytearray(reference.path.read_bytes())
        mid = int(len(data) * where)
        data[mid:mid + 64] = bytes(64)
        target.write_bytes(bytes(data))
        msg = _unchanged_after(["scan", str(spec), "--out", str(out), "--resume"], target)
        assert "corrupted" in msg
        msg = _unchanged_after(["compare", str(reference.path), str(target)], target)
        assert "corrupted" in msg
    # another spec's journal
    shutil.copy(reference.path, target)
    msg = _unchanged_after(["scan", str(spec), "--preset", "quick", "--out", str(out), "--resume"], target)
    assert "written by another spec" in msg
    # an existing unfinished output is not replaced without --resume/--overwrite
    target.write_bytes(reference.path.read_bytes()[:3000])
    msg = _unchanged_after(["scan", str(spec), "--out", str(out)], target)
    assert "exists; use --resume" in msg
    # ... but a finished journal of the very same scan is reused, not recomputed
    shutil.copy(reference.path, target)
    same = _cli("scan", str(spec), "--out", str(out), "--json", "--no-plots")
    stdout, stderr = same.communicate(timeout=120)
    assert same.returncode == 0 and "reusing it" in stderr, stderr
    result = json.loads(stdout)
    assert result["tiles_run"] == 0 and result["tiles_recovered"] == 8
    assert read_dataset(target).digest == reference.digest


def test_lock_keeps_a_second_run_out(tmp_path):
    from nonschw_ti.scan.lock import OutputLock

    spec = _spec_file(tmp_path, until=2e4)
    out = tmp_path / "runs"
    out.mkdir()
    lock = OutputLock(out / "resume_test.mcap")
    try:
        proc = _cli("scan", str(spec), "--out", str(out))
        _, stderr = proc.communicate(timeout=120)
        assert proc.returncode == 2 and "being written by another scan (pid" in stderr
        assert not (out / "resume_test.mcap").exists()
    finally:
        lock.release()


def test_compare_reports_changed_classification(tmp_path, reference):
    spec = parse_spec(fig6a_spec(4e5).replace('method = "two-particle"', 'method = "tangent"'))
    other = run_scan(spec, tmp_path, tile_size=TILE, show_progress=False)
    proc = _cli("compare", str(reference.path), str(other.mcap), "--rtol", "1e-3")
    stdout, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1 and "fli" in stdout and "DIFFERENT" in stdout
    same = _cli("compare", str(reference.path), str(reference.path))
    stdout, _ = same.communicate(timeout=60)
    assert same.returncode == 0 and "identical (bit for bit)" in stdout


def test_scan_cli_json_and_transitions(tmp_path):
    spec = _spec_file(tmp_path)
    proc = _cli("scan", str(spec), "--preset", "quick", "--out", str(tmp_path / "o"), "--json")
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    data = json.loads(stdout)
    assert {"mcap", "orbits", "status_counts", "transitions", "wall_s"} <= set(data)
    assert data["orbits"] == 24 and sum(data["status_counts"].values()) == 24
    ds = read_dataset(data["mcap"])
    cls = ds.fli >= 6.0
    expected = [i for i in range(23) if cls[i] != cls[i + 1]]
    assert len(data["transitions"]) == len(expected)
    for tr, i in zip(data["transitions"], expected):
        assert tr["axis"] == "Q" and tr["between"] == [ds.Q[i], ds.Q[i + 1]]
        assert tr["to"] == ("chaotic" if cls[i + 1] else "regular")


def test_overwrite_keeps_the_old_journal_until_the_new_one_is_complete(tmp_path, reference, monkeypatch):
    """--overwrite replaces a complete journal only with a complete one: a failure in the first
    or a later tile, or a Ctrl-C, leaves the old journal as it was and no temporary file."""
    from nonschw_ti.scan import run as scan_run

    real = scan_run.compute_tile

    spec = parse_spec(fig6a_spec(4e5))
    path = tmp_path / "resume_test.mcap"
    shutil.copy(reference.path, path)
    before = path.read_bytes()

    def broken(*args, **kwargs):
        raise RuntimeError("the machine failed in the first tile")

    monkeypatch.setattr(scan_run, "compute_tile", broken)
    with pytest.raises(RuntimeError, match="first tile"):
        run_scan(spec, tmp_path, overwrite=True, tile_size=TILE, show_progress=False)
    assert path.read_bytes() == before and not (tmp_path / "resume_test.mcap.tmp").exists()
    fresh = tmp_path / "fresh"
    with pytest.raises(RuntimeError):
        run_scan(spec, fresh, tile_size=TILE, show_progress=False)
    assert not (fresh / "resume_test.mcap").exists()  # a failed first run leaves no journal
    calls = []

    def later(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("the machine failed in the third tile")
        return real(*args, **kwargs)
    monkeypatch.setattr(scan_run, "compute_tile", later)
    with pytest.raises(RuntimeError, match="third tile"):
        run_scan(spec, tmp_path, overwrite=True, tile_size=TILE, show_progress=False)
    assert path.read_bytes() == before and not (tmp_path / "resume_test.mcap.tmp").exists()

    def interrupted(*args, **kwargs):
        calls.append(1)
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C: this tile is finished, then the run stops
        return real(*args, **kwargs)
    monkeypatch.setattr(scan_run, "compute_tile", interrupted)
    told = []
    out = run_scan(spec, tmp_path, overwrite=True, tile_size=TILE, show_progress=False, log=told.append)
    assert not out.complete and path.read_bytes() == before and not (tmp_path / "resume_test.mcap.tmp").exists()
    assert any("is kept as it was" in line for line in told), told
    monkeypatch.undo()
    out = run_scan(spec, tmp_path, overwrite=True, tile_size=TILE, show_progress=False)
    assert out.complete and read_dataset(path).digest == reference.digest


def test_a_journal_replaced_under_a_running_scan_stops_it(tmp_path, monkeypatch):
    from nonschw_ti.scan import run as scan_run
    from nonschw_ti.scan.run import ScanError

    spec = parse_spec(fig6a_spec(4e5))
    path = tmp_path / "resume_test.mcap"
    real, calls = scan_run.compute_tile, []

    def swapping(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:  # two tiles are in the journal: someone puts another file in its place
            copy = tmp_path / "copy.mcap"
            shutil.copy(path, copy)
            os.replace(copy, path)
        return real(*args, **kwargs)

    monkeypatch.setattr(scan_run, "compute_tile", swapping)
    with pytest.raises(ScanError, match="was replaced, moved or deleted while the scan wrote it"):
        run_scan(spec, tmp_path, tile_size=TILE, show_progress=False)
    assert len(calls) == 3
