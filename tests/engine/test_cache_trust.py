"""Kernel caches are ours: Taichi loads compiled kernels from its offline cache and runs them, so
a cache folder that another user can write, or that lies in a folder another user can write or
owns, is refused (exit 2, one line naming the folder and what to do), from whichever source
names it: TI_OFFLINE_CACHE_FILE_PATH, XDG_CACHE_HOME or HOME."""
import os
import pathlib
import stat
import subprocess
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nonschw_ti.engine.runtime import untrusted

OTHER_UID = 65534  # (nobody)


def _folder(base: pathlib.Path, name: str, mode: int) -> pathlib.Path:
    path = base / name
    path.mkdir()
    path.chmod(mode)
    return path


@settings(max_examples=60, deadline=None)
@given(mode=st.integers(0, 0o777), other_group=st.booleans())
def test_a_cache_folder_is_trusted_exactly_when_nobody_else_can_write_it(tmp_path_factory, mode, other_group):
    base = tmp_path_factory.mktemp("modes")
    base.chmod(0o700)
    folder = _folder(base, "cache", mode | 0o700)  # (the user's own bits: a cache the user can use)
    if other_group:
        if os.getuid() != 0:
            pytest.fail("this test changes a folder's group and needs root (CI and the developers' machines run as root)")
        os.chown(folder, -1, os.getgid() + 1)
    loose = bool(mode & stat.S_IWOTH or (mode & stat.S_IWGRP and other_group))
    assert (untrusted(folder) is not None) == loose, (oct(mode), other_group, untrusted(folder))


def test_the_folders_above_a_cache_count_unless_they_are_sticky(tmp_path):
    tmp_path.chmod(0o700)
    open_ = _folder(tmp_path, "shared", 0o777)
    inside = _folder(open_, "mine", 0o700)
    assert "other users can write" in untrusted(inside)  # (another user could rename "mine" and put theirs)
    open_.chmod(0o777 | stat.S_ISVTX)  # like /tmp: nobody else may rename what is ours
    assert untrusted(inside) is None
    theirs = _folder(tmp_path, "theirs", 0o755)
    below = _folder(theirs, "mine", 0o700)
    os.chown(theirs, OTHER_UID, -1)
    assert f"belongs to user {OTHER_UID}" in untrusted(below)
    os.chown(below, OTHER_UID, -1)
    assert "not to you" in untrusted(below)
    link = tmp_path / "link"
    link.symlink_to(open_)  # (a link to a folder others can write is that folder)
    open_.chmod(0o777)
    assert "can be written by other users" in untrusted(link)
    assert untrusted(tmp_path / "missing") is not None


@pytest.mark.parametrize("source", ["TI_OFFLINE_CACHE_FILE_PATH", "XDG_CACHE_HOME", "HOME"])
def test_a_command_refuses_a_cache_others_can_write_in_one_line(tmp_path, source):
    tmp_path.chmod(0o700)
    shared = _folder(tmp_path, "shared", 0o777)
    env = {k: v for k, v in os.environ.items() if k not in ("TI_OFFLINE_CACHE_FILE_PATH", "XDG_CACHE_HOME")}
    env["TI_SKIP_VERSION_CHECK"] = "ON"
    env[source] = str(shared)
    run = subprocess.run([sys.executable, "-m", "nonschw_ti", "orbit", "--until", "10"], capture_output=True,
                         text=True, env=env, timeout=300, cwd=pathlib.Path(__file__).parents[2])
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1, run.stderr
    assert f"(from {source})" in lines[0] and str(shared) in lines[0] and "TI_OFFLINE_CACHE_FILE_PATH" in lines[0]
    shared.chmod(0o755)  # made private, the same command runs
    run = subprocess.run([sys.executable, "-m", "nonschw_ti", "orbit", "--until", "10"], capture_output=True,
                         text=True, env=env, timeout=300, cwd=pathlib.Path(__file__).parents[2])
    assert run.returncode == 0, run.stderr
