"""Budgets before the work: every size a user controls is checked against a bound before memory
is allocated or work starts, in one line: an axis' points (never expanded beyond the bound), the
map's orbits (a refined map's finest level), the ring ``guard`` of a refined map, the estimated
memory of the run against what this process may take, and ``--workers`` against the cores."""
import os
import resource
import subprocess
import sys

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nonschw_ti import resources
from nonschw_ti.scan import SpecError, parse_spec
from nonschw_ti.scan import spec_toml
from nonschw_ti.scan.spec import MAX_ORBITS

MAP = """
name = "budget"
description = "a map of the given size"
[params]
E = 0.9915
L = 4.0
Q = 0.0008
k0 = 0.0001
k1 = 0.01
k2 = 0.1
k3 = 1.0
r0 = 70.0
[integrator]
scheme = "S4"
step = 4.0
until = 400.0
[indicator]
kind = "fli"
method = "two-particle"
threshold = 6.0
[[axes]]
name = "Q"
start = 0.0004
stop = 0.0014
num = {n0}
{second}
{refine}
"""
SECOND = '[[axes]]\nname = "k0"\nstart = -0.01\nstop = 0.008\nnum = {n1}\n'


def spec_text(n0, n1=None, refine=""):
    return MAP.format(n0=n0, second="" if n1 is None else SECOND.format(n1=n1), refine=refine)


def _refused(text, *words):
    real = spec_toml.np.linspace

    def small_only(start, stop, num, *args, **kwargs):  # (refused before any axis is made)
        assert num <= 4096, f"an axis of {num} points was made before the refusal"
        return real(start, stop, num, *args, **kwargs)
    spec_toml.np.linspace = small_only
    try:
        with pytest.raises(SpecError) as info:
            parse_spec(text)
    finally:
        spec_toml.np.linspace = real
    message = str(info.value)
    assert "\n" not in message and all(w in message for w in words), message
    return message


@pytest.mark.parametrize("n0, n1, refine, words", [
    (10**8, None, "", ["2^24"]),                                  # one axis of 10^8: never expanded
    (10**4, 10**4 + 1, "", [f"at most {MAX_ORBITS} orbits"]),    # 10^8 + 10^4 orbits
    (1 << 26, None, "[refine]\nstart = [1]\n", ["2^24"]),         # a 2^26-cell refined map from start = [1]
])
def test_maps_beyond_the_bounds_are_refused_while_the_spec_is_read(n0, n1, refine, words):
    _refused(spec_text(n0, n1, refine), *words)


def test_a_map_that_does_not_fit_in_memory_is_refused_with_the_estimate_and_the_limit(monkeypatch):
    monkeypatch.setattr(resources, "memory_room", lambda: (2 << 30, "the process limit as (2 GiB)"))
    message = _refused(spec_text(8192, 8192, "[refine]\nstart = [64, 64]\n"), "8192 x 8192", "its finest level",
                       "GiB of memory", "the process limit as (2 GiB) leaves 2 GiB")
    assert f"{spec_toml.map_bytes([8192, 8192], True) / 2**30:.3g} GiB" in message
    parse_spec(spec_text(64, 64))  # a small map fits


@settings(max_examples=80, deadline=None)
@given(n0=st.integers(1, 1 << 30), n1=st.one_of(st.none(), st.integers(1, 1 << 30)),
       room=st.integers(1 << 20, 1 << 40), refined=st.booleans())
def test_the_size_check_refuses_exactly_what_exceeds_a_bound(n0, n1, room, refined):
    counts = [n0] if n1 is None else [n0, n1]
    total = n0 * (n1 or 1)
    over = (max(counts) > spec_toml.MAX_AXIS_POINTS or total > MAX_ORBITS
            or spec_toml.map_bytes(counts, refined) > room)
    original = resources.memory_room
    resources.memory_room = lambda: (room, "the test's limit")
    try:
        spec_toml._check_map_size("<spec>", counts, refined)
        refused = False
    except SpecError as exc:
        refused = True
        assert "\n" not in str(exc)
    finally:
        resources.memory_room = original
    assert refused == over


def test_other_presets_are_bounded_but_not_budgeted(monkeypatch):
    """An unused preset's axes are checked against the bounds (they are made, to validate it) but
    not against the memory: only the run asked for is."""
    monkeypatch.setattr(resources, "memory_room", lambda: (512 << 20, "the test's limit"))
    text = spec_text(16, 16) + "[presets.big]\nnum = [4096, 4096]\n"
    parse_spec(text)  # (the big preset is not run)
    _refused(text + "[presets.huge]\nnum = [100000000, 1]\n", "with preset 'huge'", "2^24")
    with pytest.raises(SpecError, match="4096 x 4096"):
        parse_spec(text, preset="big")


def test_a_guard_wider_than_the_map_is_refused():
    _refused(spec_text(16, 16, "[refine]\nstart = [4, 4]\nguard = 1000000000\n"), "refine.guard = 1000000000",
             "at most 16")
    assert parse_spec(spec_text(16, 16, "[refine]\nstart = [4, 4]\nguard = 16\n")).refine.guard == 16


def test_a_memory_limit_refuses_a_large_map_in_one_line_in_a_fresh_command(tmp_path):
    """Under ulimit -v 2 GiB a 4096^2 map (about 12 GiB at its peak) is refused before any tile:
    exit 2, one line naming the estimate and the limit."""
    spec = tmp_path / "big.toml"
    spec.write_text(spec_text(4096, 4096))

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))

    run = subprocess.run([sys.executable, "-m", "nonschw_ti", "scan", str(spec), "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, preexec_fn=limit, timeout=120,
                         env=dict(os.environ, TI_SKIP_VERSION_CHECK="ON"))
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1, run.stderr[-2000:]
    assert "4096 x 4096" in lines[0] and "the process limit as (2 GiB)" in lines[0], lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("workers", [resources.cores() + 1, 100000])
def test_more_local_workers_than_cores_are_refused_at_once(tmp_path, workers):
    spec = tmp_path / "small.toml"
    spec.write_text(spec_text(4))
    run = subprocess.run([sys.executable, "-m", "nonschw_ti", "scan", str(spec), "--out", str(tmp_path / "out"),
                          "--workers", str(workers)], capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, TI_SKIP_VERSION_CHECK="ON"))
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1, run.stderr[-2000:]
    assert f"--workers {workers}" in lines[0] and f"{resources.cores()} cores" in lines[0]
    assert not (tmp_path / "out").exists()  # (refused before a cluster or a journal was started)


@pytest.mark.parametrize("argv, words", [
    (["--resume", "--overwrite"], "not both"),
    (["--tile-size", str(10**30)], "a tile has at most 100000000 orbits"),
])
def test_contradicting_or_oversized_scan_options_are_refused_before_the_spec_is_read(tmp_path, capsys, argv, words):
    from nonschw_ti.cli import main

    assert main(["scan", str(tmp_path / "absent.toml"), "--out", str(tmp_path / "out"), *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert not (tmp_path / "out").exists()


def test_the_api_refuses_the_same(tmp_path):
    from nonschw_ti.scan import ScanError, run_scan

    spec = parse_spec(spec_text(4))
    with pytest.raises(ScanError, match="not both"):
        run_scan(spec, tmp_path, resume=True, overwrite=True, show_progress=False)
    with pytest.raises(ScanError, match="must be in 1"):
        run_scan(spec, tmp_path, tile_size=10**30, show_progress=False)
    assert not list(tmp_path.iterdir())
