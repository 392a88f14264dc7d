"""Refusals by class: a number outside what an option means, modes that exclude each other, an
empty selection, arrays the API cannot run, a bad environment (warnings as errors, a bogus
MPLBACKEND, an unusable TMPDIR) and an interrupted Zarr replacement either work or are refused
in one line (exit 2, no traceback; the API: the package's own errors). Most cases call the
command line in-process; hypothesis draws the numbers."""
import errno
import math
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nonschw_ti import Params, integrate, propagate
from nonschw_ti.api import STEP_TOLERANCE, threshold_problem, whole_steps
from nonschw_ti.cli import main
from nonschw_ti.errors import NonschwError
from nonschw_ti.indicators import carrier
from nonschw_ti.system import Status
from nonschw_ti.systems.deformed_schwarzschild import initial_states

from conftest import FIG6A, params_toml

QUICK = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

MAP = """name = "tiny_refusals"
""" + params_toml(FIG6A, r0=70.0) + """[integrator]
until = 40.0
[indicator]
kind = "fli"
[[axes]]
name = "Q"
start = 0.0004
stop = 0.0014
num = 3
[[axes]]
name = "k0"
start = -0.01
stop = 0.008
num = 2
"""


def _refused(capsys, argv, *words) -> str:
    """``main(argv)`` exits 2 (its return or argparse's exit) with one line on stderr."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def tiny_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("refusals")
    spec = out / "tiny.toml"
    spec.write_text(MAP)
    assert main(["scan", str(spec), "--out", str(out), "--no-plots"]) == 0
    return out / "tiny_refusals.mcap"


OFF_AXIS = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300]),
                     st.floats(0.0017, 1e10), st.floats(-1e10, 0.00014))


@QUICK
@given(q=OFF_AXIS)
def test_explore_at_refuses_non_finite_and_off_map_values(tiny_map, tmp_path, capsys, q):
    """nan, inf or a value beyond the axis (past half a cell) would explore an edge cell or cell 0."""
    line = _refused(capsys, ["explore", tiny_map, f"--at={q!r},0", "--out", tmp_path / "x.rrd", "--overwrite"], "Q")
    assert "finite" in line or "0.0004 .. 0.0014" in line
    assert not (tmp_path / "x.rrd").exists()


def test_explore_at_inside_the_axes_runs(tiny_map, tmp_path, capsys):
    assert main(["explore", str(tiny_map), "--at=0.00142,0.0085", "--out", str(tmp_path / "x.rrd")]) in (0, 1)
    assert (tmp_path / "x.rrd").is_file()


BAD_BELOW = st.one_of(st.floats(max_value=0.0, allow_nan=False), st.floats(min_value=1.0, allow_nan=False),
                      st.just(math.nan))


@QUICK
@given(method=st.sampled_from(["sali", "gali"]), x=BAD_BELOW)
def test_alignment_thresholds_outside_0_1_are_refused(capsys, method, x):
    """SALI and GALI_2 fall from about 1 towards 0: a threshold at or below 0 reads nothing
    chaotic, one at 1 or above nearly everything (nan and inf: not numbers at all)."""
    _refused(capsys, ["fli", "--method", method, f"--threshold={x!r}", "--until", "8"], "--threshold")


@QUICK
@given(x=st.floats(max_value=0.0))
def test_fli_thresholds_at_or_below_0_are_refused(capsys, x):
    _refused(capsys, ["fli", f"--threshold={x!r}", "--until", "8"], "--threshold")


@QUICK
@given(x=st.floats(allow_nan=False, allow_infinity=False))
def test_a_method_without_a_reading_takes_no_threshold(capsys, x):
    _refused(capsys, ["fli", "--method", "spectrum", f"--threshold={x!r}", "--until", "8"], "no reading")


@settings(max_examples=200, deadline=None)
@given(x=st.floats(min_value=1e-300, max_value=1.0, exclude_max=True), method=st.sampled_from(["sali", "gali"]))
def test_thresholds_inside_the_range_read(x, method):
    assert threshold_problem(carrier(method).reads, x) is None
    assert threshold_problem(carrier("two-particle").reads, x * 1e6) is None


def test_api_stop_at_follows_the_same_ranges():
    with pytest.raises(NonschwError, match=r"stop_at = 0.0 must be in \(0, 1\)"):
        integrate(Params(), indicator="sali", until=8, stop_at=0.0)


@pytest.mark.parametrize("argv, words", [
    (["bench", "--startup", "--map"], "not allowed with"),
    (["bench", "--map", "--startup", "--out", "x"], "not allowed with"),
    (["bench", "--startup", "--quick"], "--quick is an option of the kernel rates"),
    (["bench", "--map", "--out", "x", "--peer-until", "10"], "--peer-until"),
    (["claims", "--figures", ""], "names no figure"),
    (["claims", "--figures", " , "], "names no figure"),
])
def test_exclusive_modes_and_empty_selections_are_refused(capsys, tmp_path, monkeypatch, argv, words):
    monkeypatch.chdir(tmp_path)  # (nothing is written; were it, here)
    _refused(capsys, argv, words)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("where", ["missing", "a file", "full"])
def test_bench_startup_names_an_unusable_tmpdir(capsys, tmp_path, monkeypatch, where):
    import nonschw_ti.bench.startup as startup

    folder = tmp_path / "tmp"
    if where == "a file":
        folder.write_text("")
    elif where == "full":
        folder.mkdir()

        def full(fd):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        monkeypatch.setattr(startup.os, "fsync", full)
    monkeypatch.setenv("TMPDIR", str(folder))
    _refused(capsys, ["bench", "--startup"], f"TMPDIR={folder}")


P = Params().as_row()


def _one():
    return initial_states(P[None], 15.0)[0]


@pytest.mark.parametrize("call, words", [
    (lambda: integrate(Params(), r0=np.array([])), "r0 is empty"),
    (lambda: integrate(Params(), vary={"Q": []}), "Q is empty"),
    (lambda: integrate(Params(), r0=[15.0, 50.0], vary={"Q": [1e-4, 2e-4, 3e-4]}), "do not broadcast"),
    (lambda: propagate(np.zeros((0, 5)), P, 4.0, 10), "no orbit"),
    (lambda: propagate(_one(), P, 4.0, 10, status=[0, 0]), "status has shape (2,)"),
    (lambda: propagate(_one(), np.zeros((2, 7)), 4.0, 10), "params has shape (2, 7)"),
    (lambda: propagate(_one(), P, [4.0, 2.0], 10), "sigma has shape (2,)"),
    (lambda: propagate(_one(), P, 4.0, [10, 2]), "n_steps has shape (2,)"),
    (lambda: propagate(_one(), P, 4.0, 10.5), "n_steps = 10.5 is not a whole number"),
    (lambda: propagate(_one(), P, 4.0, 10, indicator="tangent", aux=np.zeros((3, 4))), "aux has shape (3, 4)"),
    (lambda: propagate("x", P, 4.0, 10), "state must be numbers"),
])
def test_the_api_refuses_arrays_it_cannot_run_with_its_own_error(call, words):
    with pytest.raises(NonschwError) as exc:
        call()
    assert words in str(exc.value)


@settings(max_examples=50, deadline=None)
@given(code=st.integers(-2**70, 2**70).filter(lambda c: c not in {int(s) for s in Status}))
def test_unknown_status_codes_are_refused(code):
    with pytest.raises(NonschwError, match="status"):
        propagate(_one(), P, 4.0, 10, status=[code])


@settings(max_examples=300, deadline=None)
@given(k=st.integers(1, 10**9), step=st.sampled_from([4.0, 1.0, 0.1, 0.04, 0.3, 1e-3, 7.0 / 3.0, 2.5e-5]))
def test_a_span_of_k_steps_is_k_steps_and_a_span_past_it_one_more(k, step):
    """The rule of docs/cli.md: until/step rounded up, the division's rounding adding no step."""
    assert whole_steps(k * step, step) == k
    assert whole_steps(sum([step] * min(k, 50)), step) == min(k, 50)  # (a span added up: a few roundings)
    past = k * step * (1 + 1000 * STEP_TOLERANCE)
    assert whole_steps(past, step) == k + 1 and whole_steps(past, -step) == k + 1


def test_orbit_until_just_past_a_step_takes_the_step_that_covers_it(capsys):
    import json

    for until, steps in (("4.000000001", 2), ("4", 1), ("1e-300", 1)):
        assert main(["orbit", "--until", until, "--step", "4", "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["steps"] == steps, until
    assert whole_steps(2e6, 4.0) == 500000 and whole_steps(1.1, 0.1) == 11 and whole_steps(0.0, 4.0) == 0


def _run(env: dict, *args):
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=300,
                          env={**os.environ, "TI_SKIP_VERSION_CHECK": "ON", **env})


def test_warnings_as_errors_and_a_bogus_mplbackend_do_not_break_a_command(tmp_path):
    """Third parties' import-time warnings (Taichi's locale.getdefaultlocale) stay theirs; the
    figures choose Agg whatever MPLBACKEND says."""
    plot = tmp_path / "s.png"
    p = _run({"PYTHONWARNINGS": "error", "MPLBACKEND": "bogus"}, "-m", "nonschw_ti", "section", "--until", "400",
             "--plot", str(plot), "--json")
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr[-2000:]
    assert plot.stat().st_size > 0
    p = _run({"MPLBACKEND": "bogus"}, "-c", "from nonschw_ti.products import plots; import os; "
             "print(plots._pyplot().get_backend(), os.environ['MPLBACKEND'])")
    assert p.returncode == 0 and [w.lower() for w in p.stdout.split()] == ["agg", "bogus"], p.stderr[-2000:]


def _store(path, n):
    import xarray as xr

    from nonschw_ti import xarray_io

    return xarray_io.write_zarr(xr.Dataset({"x": ("i", np.arange(n))}, attrs={"producer": "nonschw-ti"}), path)


@pytest.mark.parametrize("back_fails", [False, True])
def test_a_failed_zarr_replacement_keeps_the_old_store(tmp_path, monkeypatch, back_fails):
    """The new store cannot be moved in: the old one is back at its name, or (when that rename
    fails too) one line says where it is and the next write puts it back first."""
    import xarray as xr

    from nonschw_ti import xarray_io

    path = tmp_path / "a.zarr"
    _store(path, 3)
    real = os.replace

    def refusing(src, dst):
        if str(dst) == str(path) and (back_fails or ".part-" in str(src)):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(src))
        return real(src, dst)
    monkeypatch.setattr(xarray_io.os, "replace", refusing)
    with pytest.raises((OSError, NonschwError)) as exc:
        _store(path, 4)
    monkeypatch.setattr(xarray_io.os, "replace", real)
    if back_fails:
        assert isinstance(exc.value, NonschwError) and "kept as" in str(exc.value)
        assert "\n" not in str(exc.value)
        xarray_io._restore_stale(path)  # (what the next write does first)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.zarr"]
    assert xr.open_zarr(path)["x"].size == 3
    _store(path, 5)
    assert xr.open_zarr(path)["x"].size == 5 and sorted(p.name for p in tmp_path.iterdir()) == ["a.zarr"]


@pytest.mark.parametrize("kind", ["folder", "file"])
def test_a_name_in_the_working_folder_passed_over_for_a_shipped_spec_is_named(tmp_path, monkeypatch, capsys, kind):
    """A bare name is the shipped spec even where ./NAME exists; one line on stderr says so."""
    from nonschw_ti.scan import find_spec, shipped_specs_dir

    monkeypatch.chdir(tmp_path)
    assert find_spec("fig06a") == shipped_specs_dir() / "fig06a.toml" and capsys.readouterr().err == ""
    if kind == "folder":
        (tmp_path / "fig06a").mkdir()
    else:
        (tmp_path / "fig06a").write_text("name = 'mine'\n")
    assert find_spec("fig06a") == shipped_specs_dir() / "fig06a.toml"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "./fig06a" in err[0] and "using the shipped spec fig06a" in err[0], err
    assert ("is a folder" in err[0]) == (kind == "folder")
    if kind == "file":
        assert find_spec("./fig06a") == pathlib.Path("./fig06a")  # (the way to read that file)
