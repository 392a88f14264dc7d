"""Faults of the machine while a scan or an export writes: each write step of the journal made to
fail (a short write, fsync, the rename that places it), a real full disk (a small tmpfs), a real
file-size limit. Every one is exit 2 with one line, leaves nothing outside the output folder and
no temporary file, keeps every complete earlier product or journal, and a resume then gives the
bits of a run that never failed."""
import errno
import io
import os
import pathlib
import resource
import shutil
import subprocess
import sys

import pytest

from nonschw_ti import cli
from nonschw_ti.scan import read_dataset
from nonschw_ti.scan import run as scan_run

from conftest import fig6a_spec, recording_fingerprint, snapshot

SPEC = fig6a_spec(2e3, num=4, name="f")
DATA = pathlib.Path(__file__).parent / "data"


def _one_line(capsys, *words) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    for w in words:
        assert w in err[0], err[0]
    return err[0]


def _scan(spec, out, *more) -> int:
    return cli.main(["scan", str(spec), "--out", str(out), "--tile-size", "1", "--no-plots", *more])


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The run that never failed: its digest and its journal's size in bytes."""
    where = tmp_path_factory.mktemp("reference")
    spec = where / "f.toml"
    spec.write_text(SPEC)
    assert _scan(spec, where / "out") == 0
    path = where / "out" / "f.mcap"
    return read_dataset(path).digest, path.stat().st_size


class _FullAfter(io.FileIO):
    """A file that takes ``budget`` bytes, then answers ENOSPC (a partial write first)."""
    budget = 0

    def write(self, data):
        room = type(self).budget
        if len(data) <= room:
            type(self).budget -= len(data)
            return super().write(data)
        if room:
            type(self).budget = 0
            return super().write(bytes(data)[:room])
        raise OSError(errno.ENOSPC, "No space left on device", self.name)


def _fail_nth(real, n: int, code: int):
    calls = []

    def call(*args, **kwargs):
        calls.append(1)
        if len(calls) == n:
            raise OSError(code, os.strerror(code))
        return real(*args, **kwargs)
    return call


def _inject(monkeypatch, fault: str, at: float, size: int):
    if fault == "write":
        _FullAfter.budget = int(at * size)

        def open_tmp(tmp):
            fd = scan_run.open_regular(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, "the journal's temporary file")
            return io.BufferedWriter(_FullAfter(fd, "wb", closefd=True))
        monkeypatch.setattr(scan_run, "_open_tmp", open_tmp)
    elif fault == "fsync":
        monkeypatch.setattr(os, "fsync", _fail_nth(os.fsync, int(at), errno.EIO))
    else:  # the rename that puts the new journal in place
        monkeypatch.setattr(os, "replace", _fail_nth(os.replace, int(at), errno.ENOSPC))


#: (fault, where, over an old complete journal): where is a byte budget as a fraction of the
#: whole journal, or the n-th call. fsync 1-3 and the first rename come before the first tile is
#: placed (the journal's start, its meta, its first tile), 5 after it, 7 the summary at its end.
FAULTS = [("write", 0.0, False), ("write", 0.3, False), ("write", 0.999, False), ("fsync", 2, False),
          ("fsync", 5, False), ("fsync", 7, False), ("replace", 1, False),
          ("write", 0.0, True), ("fsync", 3, True), ("fsync", 5, True), ("replace", 1, True)]
BEFORE_THE_FIRST_TILE = {("write", 0.0), ("fsync", 2), ("fsync", 3), ("replace", 1)}


@pytest.mark.parametrize("fault, at, old", FAULTS)
def test_a_failing_write_step_keeps_what_was_complete_and_resumes_bit_for_bit(
        tmp_path, monkeypatch, capsys, reference, fault, at, old):
    digest, size = reference
    spec = tmp_path / "f.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    (tmp_path / "beside.txt").write_text("mine")
    before = None
    if old:  # a complete journal of another run, to be replaced with --overwrite
        assert _scan(spec, out) == 0
        before = (out / "f.mcap").read_bytes()
    with monkeypatch.context() as patch:
        _inject(patch, fault, at, size)
        code = _scan(spec, out, *(["--overwrite"] if old else []))
    if code == 0:  # the fault fell where nothing is written any more (the run's end)
        capsys.readouterr()
    else:
        assert code == 2
        _one_line(capsys, "error:")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["beside.txt", "f.toml", "out"]
    assert (tmp_path / "beside.txt").read_text() == "mine"
    left = sorted(p.name for p in out.iterdir() if p.name != "f.rrd")  # (a scan also writes its recording)
    assert left in ([], ["f.mcap"]), left  # no temporary file, no lock
    if old and left == ["f.mcap"] and read_dataset(out / "f.mcap", tolerate_truncation=True).tiles == []:
        pytest.fail("the old complete journal was replaced by one without a tile")
    if old and code == 2:  # an old journal is replaced only by a complete one
        assert (out / "f.mcap").read_bytes() == before
    if (fault, at) in BEFORE_THE_FIRST_TILE:
        assert code == 2
    assert _scan(spec, out, "--resume") == 0
    capsys.readouterr()
    ds = read_dataset(out / "f.mcap")
    assert ds.complete and ds.digest == digest
    assert sorted(p.name for p in out.iterdir()) == ["f.mcap", "f.rrd"]


def _child(args, cwd, limit_bytes=None, timeout=600):
    def limit():
        if limit_bytes is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, resource.RLIM_INFINITY))
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    return subprocess.run([sys.executable, "-m", "nonschw_ti", *map(str, args)], capture_output=True, text=True,
                          env=env, cwd=cwd, timeout=timeout, preexec_fn=limit)


def _refused(proc, *words) -> str:
    """Exit 2, one error line (after the run's own lines, if any) holding one of ``words``."""
    lines = [line for line in proc.stderr.strip().splitlines() if ": error: " in line]
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert any(w in lines[0] for w in words), lines[0]
    assert proc.stderr.strip().splitlines()[-1] == lines[0], proc.stderr[-2000:]
    return lines[0]


def test_a_file_size_limit_in_scan_resume_and_export_is_one_line_and_keeps_the_old_products(tmp_path, reference):
    """``ulimit -f``: the scan stops with EFBIG, the journal keeps its complete tiles, a resume
    under the same limit fails the same way and one without it completes with the bits of the
    run that never failed; exports over existing products keep them whole."""
    digest, size = reference
    spec = tmp_path / "f.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    scan = ["scan", spec, "--out", out, "--tile-size", "1", "--no-plots"]
    line = _refused(_child(scan, tmp_path, limit_bytes=size // 2), "File too large")
    assert "f.mcap" in line and "while writing the journal" in line and "--resume" in line, line
    _refused(_child([*scan, "--resume"], tmp_path, limit_bytes=size // 2), "File too large")
    assert sorted(p.name for p in out.iterdir()) == ["f.mcap"]
    assert _child([*scan, "--resume"], tmp_path).returncode == 0
    assert read_dataset(out / "f.mcap").digest == digest
    for fmt, name in (("rrd", "f.rrd"), ("netcdf", "f.nc"), ("zarr", "f.zarr")):
        product = out / name
        made = _child(["export", out / "f.mcap", "--format", fmt, "--out", product], tmp_path)
        assert made.returncode == 0, made.stderr
        whole = snapshot(product)
        biggest = max(len(b) for _, b in whole) if fmt == "zarr" else len(whole)
        _refused(_child(["export", out / "f.mcap", "--format", fmt, "--out", product, "--overwrite"], tmp_path,
                        limit_bytes=biggest // 2), product.name)
        assert snapshot(product) == whole
    assert sorted(p.name for p in out.iterdir()) == ["f.mcap", "f.nc", "f.rrd", "f.zarr"]


def _mount_tmpfs(where: pathlib.Path, size: str) -> None:
    where.mkdir()
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)], capture_output=True,
                          text=True)
    if made.returncode != 0:  # (mounting needs root; the fault injection above covers ENOSPC everywhere)
        pytest.skip(f"cannot mount a tmpfs here: {made.stderr.strip()}")


@pytest.mark.skipif(os.geteuid() != 0 or not shutil.which("mount"), reason="mounting a tmpfs needs root")
def test_a_full_disk_in_scan_and_products_is_one_line_and_resumes(tmp_path, reference):
    """A real ENOSPC: a tmpfs too small for the journal, then one too small for the products."""
    digest, size = reference
    spec = tmp_path / "f.toml"
    spec.write_text(SPEC)
    disk = tmp_path / "disk"
    _mount_tmpfs(disk, str(4096 * max(1, size // 2 // 4096)))  # room for about half the journal
    try:
        out = disk / "out"
        scan = ["scan", spec, "--out", out, "--tile-size", "1"]
        _refused(_child(scan, tmp_path), "No space left on device")
        assert sorted(p.name for p in out.iterdir()) in ([], ["f.mcap"])
        subprocess.run(["mount", "-o", "remount,size=4m", str(disk)], check=True)
        assert _child([*scan, "--resume", "--no-plots"], tmp_path).returncode == 0
        assert read_dataset(out / "f.mcap").digest == digest
        journal, recording = (out / "f.mcap").read_bytes(), recording_fingerprint(out / "f.rrd")
        used = sum(p.stat().st_size for p in disk.rglob("*") if p.is_file())
        subprocess.run(["mount", "-o", f"remount,size={used + 40 * 1024}", str(disk)], check=True)
        _refused(_child([*scan, "--resume"], tmp_path), "No space left on device", "disk full")  # (figures, .rrd)
        assert (out / "f.mcap").read_bytes() == journal
        assert recording_fingerprint(out / "f.rrd") == recording  # (kept, or made anew whole)
        assert not [p.name for p in out.iterdir() if p.name.startswith(".") or p.suffix in (".tmp", ".lock")]
        (out / "f.png").unlink(missing_ok=True)
        (out / "f.pdf").unlink(missing_ok=True)
        free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
        (disk / "ballast").write_bytes(b"\0" * max(0, free - 20 * 1024))  # about 20 KiB left: rerun's own file
        # writer used to block for ever here
        _refused(_child(["export", out / "f.mcap", "--format", "rrd", "--out", out / "g.rrd"], tmp_path, timeout=120),
                 "No space left on device", "disk full")
        assert not [p.name for p in out.iterdir() if p.name.startswith(".") or p.name == "g.rrd"]
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def test_a_crashed_runs_temporary_journal_is_removed_by_the_next_run(tmp_path, capsys, reference):
    """A run killed before its first tile leaves NAME.mcap.tmp; the next run on the folder (it
    holds the lock, so nobody else writes it) removes it, also when it reuses the journal."""
    spec = tmp_path / "f.toml"
    spec.write_text(SPEC)
    out = tmp_path / "out"
    assert _scan(spec, out) == 0
    (out / "f.mcap.tmp").write_bytes(b"\x89MCAP0\r\n a crashed run's start")
    assert _scan(spec, out) == 0  # reuses the complete journal
    capsys.readouterr()
    assert sorted(p.name for p in out.iterdir()) == ["f.mcap", "f.rrd"]
