"""What a scan will cost, before it starts: the work from the spec, the time from a calibration
run of its own orbits, and the refusal of a very long scan without --yes. (How close the time
comes to the run's is measured, not asserted: a busy machine's rate is not this test's to judge.)"""
import json
import os
import subprocess
import sys

import numpy as np

from nonschw_ti.scan import find_spec, load_spec
from nonschw_ti.scan import estimate as est

from test_budgets import spec_text

#: a 2000 x 2000 map to w = 2e6 (test_budgets' map of that size, run longer)
BIG = spec_text(2000, 2000).replace("until = 400.0", "until = 2e6")


def _cli(*args, cwd):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    proc = subprocess.run([sys.executable, "-m", "nonschw_ti", "scan", *map(str, args)], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=300)
    return proc.returncode, proc.stdout.strip(), proc.stderr.strip()


def test_the_work_of_a_dense_and_a_refined_map_is_counted_from_the_spec():
    w = est.work(load_spec(find_spec("fig06a"), "quick"))
    assert (w.orbits, w.fewest, w.steps_per_orbit, w.orbit_steps) == (29, 29, 500_000, 29 * 500_000.0)
    r = est.work(load_spec(find_spec("map_Q_k0"), "refined"))
    assert (r.fewest, r.orbits) == (32 * 32, 256 * 256) and r.memory > 0


def test_the_calibration_runs_a_sample_of_the_maps_own_orbits():
    spec = load_spec(find_spec("map_Q_k0"), "tiny")
    e = est.estimate(spec, threads=1, sample=9)
    assert e.sample == 9 and e.threads == 1 and e.taken > 0.0 and e.rate > 0  # (in proper time an orbit may
    # take more steps than at the base point: taken is the sample's steps over the typical count)
    assert np.isclose(e.seconds, e.work.orbit_steps * e.taken / e.rate) and e.low == e.seconds
    line = est.estimate_line(spec, e)
    assert line.startswith("map_Q_k0 (tiny): 36 orbits, 3.07e+05 orbit-steps (8536 per orbit)") and "on 1 thread " in line
    assert [est.duration(s) for s in (40, 600, 3.6e4, 6e5, 1e8)] == ["40 s", "10 min", "10 h", "6.9 days", "38 months"]


def test_scan_estimate_runs_nothing_and_a_long_scan_asks_for_yes(tmp_path):
    code, out, err = _cli("fig06a", "--preset", "quick", "--estimate", cwd=tmp_path)
    assert code == 0 and out.startswith("fig06a (quick): 29 orbits, 1.45e+07 orbit-steps") and " s on " in out, err
    code, out, err = _cli("fig06a", "--preset", "quick", "--estimate", "--json", "--threads", "1", cwd=tmp_path)
    assert code == 0 and json.loads(out)["orbit_steps"] == 1.45e7 and json.loads(out)["threads"] == 1, err
    (tmp_path / "big.toml").write_text(BIG)
    code, out, err = _cli("big.toml", "--out", "runs", cwd=tmp_path)
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "4000000 orbits, 2e+12 orbit-steps" in err and "--estimate says how long here, --yes runs it" in err
    assert sorted(os.listdir(tmp_path)) == ["big.toml"]  # (nothing run, nothing written)
