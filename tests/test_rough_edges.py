"""What a new user runs into, each answered in one line that says why and what to do instead."""
import os
import pathlib
import shutil
import subprocess
import sys

DATA = pathlib.Path(__file__).resolve().parent / "data"
TINY = "[presets.tiny]\nnum = [2]\nuntil = 2e3\n"


def _cli(*args, cwd):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    proc = subprocess.run([sys.executable, "-m", "nonschw_ti", *map(str, args)], capture_output=True, text=True,
                          env=env, cwd=cwd, timeout=300)
    return proc.returncode, proc.stdout, proc.stderr.strip()


def test_a_journal_given_to_scan_is_named_as_one(tmp_path):
    shutil.copy(DATA / "fig06a.mcap", tmp_path / "fig06a.mcap")
    shutil.copy(DATA / "fig06a.mcap", tmp_path / "run_without_suffix")
    for given in ("fig06a.mcap", "./run_without_suffix"):
        code, _out, err = _cli("scan", given, cwd=tmp_path)
        assert code == 2 and len(err.splitlines()) == 1, err
        assert f"{given} is a journal (a stored run), not a spec file" in err and "nonschw-ti plot" in err


def test_two_presets_of_one_spec_in_one_folder_are_told_apart(tmp_path):
    from conftest import fig6a_spec

    spec = tmp_path / "two.toml"
    spec.write_text(fig6a_spec(2e3, num=3) + "\n" + TINY)
    code, _out, err = _cli("scan", spec, "--preset", "quick", "--out", "runs", "--no-plots", cwd=tmp_path)
    assert code == 0, err
    before = (tmp_path / "runs" / "resume_test.mcap").read_bytes()
    code, _out, err = _cli("scan", spec, "--preset", "tiny", "--out", "runs", "--no-plots", cwd=tmp_path)
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "holds resume_test with preset quick (this run: preset tiny" in err and "--out runs/tiny" in err
    assert (tmp_path / "runs" / "resume_test.mcap").read_bytes() == before
    code, _out, err = _cli("scan", spec, "--preset", "tiny", "--out", "runs/tiny", "--no-plots", cwd=tmp_path)
    assert code == 0, err
