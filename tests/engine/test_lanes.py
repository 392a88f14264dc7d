"""Orbits as SIMD lanes: W = 1, 2, 4, 8 orbits per thread give the same results, bit for bit, for
every kernel variant; padding never reaches a result; a lane whose orbit ends keeps its last good
state while the others go on; stop_at_fli ends an orbit at the threshold; launches pack the
live orbits (the lane refill)."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from nonschw_ti.api import check_lanes, propagate
from nonschw_ti.engine import batch, runtime
from nonschw_ti.errors import NonschwError
from nonschw_ti.indicators.section import Section
from nonschw_ti.integrators.schemes import SCHEMES
from nonschw_ti.systems.deformed_schwarzschild import Params, initial_states
from nonschw_ti.system import Status

FIG6A = Params(E=0.9915, L=4.0, Q=8e-4, k0=1e-4, k1=1e-2, k2=0.1, k3=1.0)


def _batch():
    """11 orbits (not a multiple of 2, 4 or 8): Q over Fig. 6a's range, r0 = 70 and 15, one
    orbit started at r0 = 3 that plunges, a per-orbit step and step count."""
    n = 11
    params = np.tile(FIG6A.as_row(), (n, 1))
    params[:, 2] = np.linspace(5e-4, 1.2e-3, n)
    r0 = np.where(np.arange(n) % 3 == 0, 15.0, 70.0)
    r0[4] = 3.0  # just outside the horizon: this orbit plunges within the run
    state, status = initial_states(params, r0)
    sigma = np.where(np.arange(n) % 2 == 0, 4.0, 3.0)
    steps = 1500 + 37 * np.arange(n)
    return state, params, sigma, steps, status


def _arrays(res) -> list:
    out = [res.state, res.steps, res.status, res.max_dJ, res.final_dJ] + [res.outputs[k] for k in sorted(res.outputs)]
    if res.history is not None:
        out += [res.history[k] for k in sorted(res.history)] + [res.history_count]
    if res.section is not None:
        out += [res.section.data, res.section.crossings]
    return out


def _same(a: list, b: list) -> bool:
    return all(np.array_equal(x, y, equal_nan=True) for x, y in zip(a, b))


VARIANTS = {
    "literal": dict(),
    "two-particle": dict(indicator="two-particle"),
    "tangent-megno": dict(indicator="tangent"),
    "sali": dict(indicator="sali", alpha=1.5, until_tau=2000.0, step=0.04),
    "gali-history-stop": dict(indicator="gali", samples=40, stop_at=0.05),  # (K = 4 vectors, as the spectrum)
    "section": dict(section=Section(capacity=32)),
    "history": dict(indicator="two-particle", samples=40),
    "alpha-3/2": dict(indicator="two-particle", alpha=1.5, until_tau=2000.0, step=0.04),
}
OTHER = {"fused": dict(fused=True, indicator="two-particle"),
         **{f"scheme-{name}": dict(scheme=name) for name in SCHEMES if name != "S4"}}


def _run(options: dict, lanes: int):
    state, params, sigma, steps, status = _batch()
    options = dict(options)
    step = options.pop("step", None)
    if step is not None:
        sigma = np.full_like(sigma, step)
        steps = np.full_like(steps, 200000)
    return propagate(state, params, sigma, steps, status=status, lanes=lanes, dj_stride=7, **options)


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_every_lane_count_gives_the_same_bits(variant):
    base = _run(VARIANTS[variant], 1)
    assert (base.status == Status.OK).sum() >= 8 and (base.status == Status.CAPTURED).any()  # a mixed batch
    for lanes in (2, 4, 8):
        assert _same(_arrays(_run(VARIANTS[variant], lanes)), _arrays(base)), (variant, lanes)


@pytest.mark.parametrize("variant", sorted(OTHER))
def test_other_schemes_and_the_fused_step_give_the_same_bits_at_four_lanes(variant):
    assert _same(_arrays(_run(OTHER[variant], 4)), _arrays(_run(OTHER[variant], 1))), variant


def test_a_lane_is_its_orbit_alone():
    """Each orbit of a W = 4 batch equals the orbit integrated alone (one lane): captures and
    step counts of the neighbours in its group do not leak into it, and neither does padding."""
    state, params, sigma, steps, status = _batch()
    together = propagate(state, params, sigma, steps, status=status, lanes=4, indicator="two-particle")
    for i in (3, 4, 5, 10):  # 4 plunges; 10 is the last orbit, whose group is padded
        alone = propagate(state[i:i + 1], params[i:i + 1], sigma[i:i + 1], steps[i:i + 1], lanes=1,
                          indicator="two-particle")
        for a, b in zip(_arrays(alone), _arrays(together)):
            np.testing.assert_array_equal(a[0], b[i])


def test_orbits_not_ok_are_left_as_they_are():
    state, params, sigma, steps, status = _batch()
    status = status.copy()
    status[[1, 6]] = Status.FORBIDDEN
    res = propagate(state, params, sigma, steps, status=status, lanes=4)
    assert list(res.steps[[1, 6]]) == [0, 0] and list(res.status[[1, 6]]) == [Status.FORBIDDEN] * 2
    np.testing.assert_array_equal(res.state[[1, 6]], state[[1, 6]])


#: A threshold that the chaotic orbits of the batch reach within w = 8e4 and the regular ones do not.
THRESHOLD = 3.0


def test_stop_at_fli_ends_each_orbit_at_the_threshold():
    state, params, sigma, steps, status = _batch()
    steps = np.full_like(steps, 20000)
    stopped = propagate(state, params, 4.0, steps, status=status, lanes=4, indicator="two-particle",
                        stop_at_fli=THRESHOLD)
    ok = stopped.status == Status.OK
    early = ok & (stopped.steps < 20000)
    assert early.any() and (ok & ~early).any()
    assert np.all(stopped.fli[early] >= THRESHOLD) and np.all(stopped.fli[ok & ~early] < THRESHOLD)
    # the stopped orbit is the unstopped one at that step, and it was below the threshold one step before
    i = int(np.flatnonzero(early)[0])
    k = int(stopped.steps[i])
    at = propagate(state[i:i + 1], params[i:i + 1], 4.0, k, indicator="two-particle", lanes=1)
    before = propagate(state[i:i + 1], params[i:i + 1], 4.0, k - 1, indicator="two-particle", lanes=1)
    assert at.fli[0] == stopped.fli[i] and before.fli[0] < THRESHOLD
    assert _same(_arrays(stopped), _arrays(propagate(state, params, 4.0, steps, status=status, lanes=1,
                                                      indicator="two-particle", stop_at_fli=THRESHOLD)))
    with pytest.raises(NonschwError, match="stop_at_fli needs an indicator read by its FLI"):
        propagate(state, params, 4.0, 10, stop_at_fli=THRESHOLD)
    with pytest.raises(NonschwError, match="stop_at_fli needs an indicator read by its FLI"):
        propagate(state, params, 4.0, 10, indicator="sali", stop_at_fli=1e-8)
    with pytest.raises(NonschwError, match="stop_at needs an indicator with a reading"):
        propagate(state, params, 4.0, 10, indicator="spectrum", stop_at=1.0)


def test_launches_pack_the_live_orbits():
    """run_launches hands the kernel only the orbits still live, so lanes never idle on ended orbits."""
    status = np.array([0, 0, 2, 0, 0], np.int32)
    steps = np.zeros(5, np.int64)
    target = np.array([3, 1, 5, 2, 0], np.int64)
    seen = []

    def launch(n_launch, order):
        seen.append(list(order))
        steps[order] += 1

    batch.run_launches(launch, status, steps, target, threads=1, work_per_step=1)
    assert seen == [[0, 1, 3], [0, 3], [0]]


def test_lane_counts_are_checked():
    assert check_lanes(None, "cuda") == 1 and check_lanes(8, "cpu") == 8
    assert check_lanes(None, "cpu") == runtime.default_lanes("cpu") in runtime.LANES
    for bad in (3, 0, 16, 2.0, True):
        with pytest.raises(NonschwError, match="must be one of 1, 2, 4, 8"):
            check_lanes(bad, "cpu")
    with pytest.raises(NonschwError, match="is for the CPU"):
        check_lanes(4, "cuda")


def test_the_default_never_gives_a_thread_more_lanes_than_orbits(monkeypatch):
    monkeypatch.delenv("NONSCHW_TI_LANES", raising=False)
    full = runtime.DEFAULT_LANES
    assert runtime.default_lanes("cpu", 1) == 1 and runtime.default_lanes("cpu", 0.5) == 1
    assert runtime.default_lanes("cpu", 3) == min(2, full) and runtime.default_lanes("cpu", 1000) == full
    assert runtime.default_lanes("cpu") == full and runtime.default_lanes("cuda", 1000) == 1


def test_the_lane_choice_and_its_environment_variable(monkeypatch):
    monkeypatch.setenv("NONSCHW_TI_LANES", "2")
    assert runtime.default_lanes() == 2
    runtime.choose_lanes(8)
    try:
        assert runtime.default_lanes() == 8 and runtime.default_lanes("cuda") == 1
    finally:
        runtime.choose_lanes(None)
    monkeypatch.setenv("NONSCHW_TI_LANES", "three")
    with pytest.raises(NonschwError, match="NONSCHW_TI_LANES = 'three' must be one of 1, 2, 4, 8"):
        runtime.default_lanes()


def test_the_command_line_gives_the_same_numbers_at_every_lane_count(tmp_path):
    """``--lanes`` end to end: the FLI, lambda and MEGNO printed as JSON are the same at 1 and 4
    lanes and at the shipped default (whatever the suite's NONSCHW_TI_LANES)."""
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    env.pop("NONSCHW_TI_LANES", None)
    outs = []
    for lanes in (["--lanes", "1"], ["--lanes", "4"], []):
        proc = subprocess.run([sys.executable, "-m", "nonschw_ti", "fli", "--r0", "50", "--until", "2e4",
                               "--method", "tangent", "--json", *lanes], capture_output=True, text=True, env=env,
                              timeout=600)
        assert proc.returncode == 0, proc.stderr[-2000:]
        out = json.loads(proc.stdout)
        out.pop("wall_s"), out.pop("build_s")  # (timings)
        outs.append(out)
    assert outs[0] == outs[1] == outs[2] and math.isfinite(outs[0]["megno"])
    bad = subprocess.run([sys.executable, "-m", "nonschw_ti", "fli", "--lanes", "3"], capture_output=True, text=True,
                         env=env, timeout=300)
    assert bad.returncode == 2 and "--lanes" in bad.stderr and "Traceback" not in bad.stderr
