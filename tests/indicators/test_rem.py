"""The reversibility error (REM; Panichi, Ciotti & Turchetti 2016): the return of a symmetric
scheme misses the start by rounding only (short runs), the miss grows by a power of T on the
integrable Q = 0 orbits and exponentially on a chaotic one; REM reads Fig. 6a's points as the
two-particle FLI does, with and without alpha; an orbit that ends reads NaN; lanes never change
it; what it cannot do is refused in one line; ``fli --method rem`` and ``kind = "rem"`` maps."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from nonschw_ti.api import Carry, propagate
from nonschw_ti.errors import NonschwError
from nonschw_ti.indicators import Section
from nonschw_ti.scan import parse_spec, read_dataset, run_scan
from nonschw_ti.scan.extend import extended_spec
from nonschw_ti.scan.run import ScanError
from nonschw_ti.scan.spec import SpecError
from nonschw_ti.systems.deformed_schwarzschild import Params, initial_states

from conftest import fig6a_spec

FIG6A = Params(E=0.9915, L=4.0, Q=8e-4, k0=1e-4, k1=1e-2, k2=0.1, k3=1.0)
SCHWARZSCHILD = Params(E=0.9915, L=4.0, Q=0.0, k0=0.0, k1=0.0, k2=0.0, k3=0.0)


def _orbits(params: Params, r0, q=None):
    rows = np.tile(params.as_row(), (len(r0), 1))
    if q is not None:
        rows[:, 2] = q
    state, status = initial_states(rows, np.asarray(r0, dtype=np.float64))
    return state, rows, status


def _rem(state, rows, status, until, **kw):
    return propagate(state, rows, 4.0, int(until / 4), status=status, indicator="rem", **kw).outputs["rem"]


def test_a_short_return_misses_the_start_by_rounding_only():
    rem = _rem(*_orbits(SCHWARZSCHILD, [15.0, 40.0, 70.0]), 40.0)  # 10 steps there and 10 back
    assert np.all(rem < 3.5)  # a few hundred rounding units at most


def test_the_miss_grows_by_a_power_of_t_on_integrable_orbits_and_exponentially_on_a_chaotic_one():
    """Q = 0, k = 0 (Schwarzschild, integrable): from w = 2e4 to 1.28e6 (64x) the REM grows by less
    than T^2.5 (4.5 decades; measured 2.9 - 3.6); the chaotic Fig. 6a orbit at Q = 1e-3 grows by
    more than that in the last factor 8 alone (measured 8.1 decades), as an exponential does."""
    regular = _orbits(SCHWARZSCHILD, [15.0, 40.0, 70.0])
    growth = _rem(*regular, 1.28e6) - _rem(*regular, 2e4)
    assert np.all(growth > 0) and np.all(growth < 2.5 * np.log10(64.0))
    chaotic = _orbits(FIG6A, [70.0], q=1e-3)
    assert (_rem(*chaotic, 1.28e6) - _rem(*chaotic, 1.6e5))[0] > 2.5 * np.log10(64.0)


def test_rem_reads_fig6a_points_as_the_two_particle_fli_does():
    """Points of the quick Fig. 6a scan far from the FLI threshold at w = 2e6: Q = 5e-4 .. 6.25e-4
    regular (FLI < 2), 9e-4 .. 1.2e-3 chaotic (FLI > 13)."""
    q = np.array([5e-4, 5.5e-4, 6.25e-4, 9e-4, 1e-3, 1.2e-3])
    state, rows, status = _orbits(FIG6A, np.full(q.size, 70.0), q)
    rem = _rem(state, rows, status, 2e6)
    fli = propagate(state, rows, 4.0, 500000, status=status, indicator="two-particle").outputs["fli"]
    assert np.array_equal(rem >= 12.0, fli >= 6.0) and np.array_equal(rem >= 12.0, q >= 9e-4)


def test_with_alpha_the_return_takes_each_orbits_own_steps_back():
    state, rows, status = _orbits(FIG6A, [70.0, 70.0, 3.0], q=np.array([5e-4, 1.2e-3, 8e-4]))
    res = propagate(state, rows, 0.04, 10**9, status=status, indicator="rem", alpha=1.5, until_tau=1e6)
    assert res.state[0, 4] >= 1e6 and res.steps[0] != res.steps[1]  # (each orbit on its own clock)
    rem = res.outputs["rem"]
    assert rem[0] < 12.0 <= rem[1] and np.isnan(rem[2]) and res.status[2] != 0  # (r0 = 3 plunges: NaN)


def test_lanes_and_threads_never_change_the_rem():
    state, rows, status = _orbits(FIG6A, np.full(5, 70.0), np.linspace(5e-4, 1.2e-3, 5))
    one = _rem(state, rows, status, 4e4, lanes=1, threads=1)
    assert np.array_equal(one, _rem(state, rows, status, 4e4, lanes=8, threads=2))


def test_what_the_rem_cannot_do_is_refused():
    state, rows, status = _orbits(FIG6A, [70.0])
    for kwargs, words in [(dict(stop_at=12.0), "stop at the threshold"), (dict(section=Section(capacity=4)),
                                                                         "Poincare section"),
                          (dict(carry=Carry(None, np.zeros(1, np.int64), np.zeros(1), np.zeros(1))), "carry")]:
        with pytest.raises(NonschwError, match=words):
            propagate(state, rows, 4.0, 10, status=status, indicator="rem", **kwargs)
    text = fig6a_spec("2e4", num=4).split("[presets.quick]")[0].replace('method = "two-particle"', 'method = "rem"')
    text = text.replace("threshold = 6.0", "threshold = 12.0")
    with pytest.raises(SpecError, match="reads once, at the end"):
        parse_spec(text + "[convergence]\ncheckpoints = 2\n")
    with pytest.raises(ScanError, match="extend cannot carry"):
        extended_spec(parse_spec(text), until=4e4)


def test_a_rem_map_and_the_command_line(tmp_path):
    text = fig6a_spec("2e5", num=6).split("[presets.quick]")[0]
    text = text.replace('kind = "fli"\nmethod = "two-particle"\nd0 = 1e-8\nthreshold = 6.0', 'kind = "rem"')
    ds = read_dataset(run_scan(parse_spec(text), tmp_path, show_progress=False).mcap)
    assert ds.method == "rem" and ds.reads.name == "rem" and ds.threshold == 12.0
    assert np.all(np.isfinite(ds.arrays["rem"])) and np.all(np.isnan(ds.fli))
    env = {**os.environ, "TI_SKIP_VERSION_CHECK": "ON"}
    out = subprocess.run([sys.executable, "-m", "nonschw_ti", "fli", "--method", "rem", "--E", "0.9915", "--L", "4",
                          "--Q", "1e-3", "--k0", "1e-4", "--k1", "1e-2", "--k2", "0.1", "--k3", "1", "--r0", "70",
                          "--until", "2e5", "--json"], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    row = json.loads(out.stdout)
    state, rows, status = _orbits(FIG6A, [70.0], q=1e-3)
    assert row["rem"] == _rem(state, rows, status, 2e5)[0] and row["fli"] is None and row["steps"] == 50000
    bad = subprocess.run([sys.executable, "-m", "nonschw_ti", "fli", "--method", "rem", "--stop-at-threshold"],
                         capture_output=True, text=True, env=env, timeout=300)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1 and "stop at the threshold" in bad.stderr
