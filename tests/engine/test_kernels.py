"""The Taichi kernels against the NumPy reference; literal against fused; history buffer."""
import decimal
import math

import numpy as np
import pytest

from nonschw_ti import integrate, propagate
from nonschw_ti.systems import deformed_schwarzschild as metric
from nonschw_ti.systems.deformed_schwarzschild import reference

from conftest import FIG1, FIG6A, FIG12, rel_err

CASES = [(FIG1, 15.0), (FIG1, 50.0), (FIG6A, 70.0), (FIG6A, 30.0), (FIG12, 15.0), (FIG12, 40.0)]


def _batch():
    params = np.stack([p.as_row() for p, _ in CASES])
    y, status = metric.initial_states(params, [r for _, r in CASES])
    assert (status == 0).all()
    return y, params


@pytest.mark.parametrize("scheme", ["S2", "S4"])
@pytest.mark.parametrize("fused", [False, True])
@pytest.mark.parametrize("sigma", [1.0, 4.0])
def test_kernel_equals_numpy_reference_at_w_1e3(scheme, fused, sigma):
    y, params = _batch()
    n = int(1000 / sigma)
    ref = reference.propagate(y, params, sigma, n, scheme=scheme, fused=fused)
    res = propagate(y, params, sigma, n, scheme=scheme, fused=fused)
    assert (res.status == 0).all() and (ref[1] == 0).all()
    assert rel_err(ref[0], res.state).max() <= 1e-12
    assert np.all(np.abs(ref[0][:, 4] - res.state[:, 4]) <= 1e-12 * np.abs(ref[0][:, 4]))
    np.testing.assert_allclose(res.max_dJ, ref[3], rtol=1e-9)


@pytest.mark.parametrize("scheme", ["S2", "S4"])
def test_literal_and_fused_agree_to_rounding(scheme):
    y, params = _batch()
    lit = propagate(y, params, 1.0, 1000, scheme=scheme)
    fus = propagate(y, params, 1.0, 1000, scheme=scheme, fused=True)
    assert rel_err(lit.state, fus.state).max() <= 1e-12
    # one step: the same map to a few ulps
    lit1 = propagate(y, params, 4.0, 1, scheme=scheme)
    fus1 = propagate(y, params, 4.0, 1, scheme=scheme, fused=True)
    assert rel_err(lit1.state, fus1.state).max() <= 1e-14


def _correctly_rounded_cbrt(x: float) -> float:
    """x^(1/3) rounded once from 60 significant digits (libm's cbrt is not correctly rounded:
    glibc's is off by up to 3 ulp on some machines, so it is no reference)."""
    with decimal.localcontext() as ctx:
        ctx.prec = 60
        return float(decimal.Decimal(x) ** (decimal.Decimal(1) / decimal.Decimal(3)))


def test_reference_cube_root_is_accurate():
    x = np.geomspace(1e-10, 1e12, 3001)
    c, ok = reference.cbrt_pos(x)
    assert ok.all()
    exact = np.array([_correctly_rounded_cbrt(float(v)) for v in x])
    assert np.max(np.abs(c - exact) / np.spacing(exact)) <= 1.0


def test_history_is_strided_and_ends_at_the_last_step():
    res = integrate(FIG1, r0=[15.0, 50.0], step=1.0, until=1000.0, samples=10)
    m = res.history_count
    assert list(m) == [11, 11]  # the start and every 100th step, the 1000th being the last
    np.testing.assert_array_equal(res.history["w"][0, :11], np.arange(0.0, 1001.0, 100.0))
    np.testing.assert_array_equal(res.history["r"][:, 10], res.state[:, 0])
    # recorded dJ is |H + 1/2| of the recorded state
    hs = np.stack([res.history[k][0, :11] for k in ("r", "theta", "p_r", "p_theta")], axis=-1)
    np.testing.assert_allclose(res.history["dJ"][0, :11], metric.constraint_error(hs, FIG1.as_row()), atol=1e-16)
    assert np.isnan(res.history["r"][0, 11:]).all()
    odd = integrate(FIG1, r0=15.0, step=1.0, until=1000.0, samples=3)
    assert odd.history_count[0] == 4
    np.testing.assert_array_equal(odd.history["w"][0, :4], [0.0, 334.0, 668.0, 1000.0])
    np.testing.assert_array_equal(odd.history["tau"][0, 3], odd.state[0, 4])


def test_launches_resume_exactly():
    # many short launches give the same bits as one long launch
    from nonschw_ti.engine import batch as api

    y, params = _batch()
    one = propagate(y, params, 4.0, 3000)
    saved = api.LAUNCH_WORK
    try:
        api.LAUNCH_WORK = 1  # -> 1000 steps per launch
        many = propagate(y, params, 4.0, 3000)
    finally:
        api.LAUNCH_WORK = saved
    np.testing.assert_array_equal(one.state, many.state)
    np.testing.assert_array_equal(one.max_dJ, many.max_dJ)


def test_per_orbit_steps_and_targets():
    y, params = _batch()
    sig = np.array([1.0, 2.0, 4.0, 0.5, 1.0, 3.0])
    n = np.array([10, 20, 0, 7, 1, 100])
    res = propagate(y, params, sig, n)
    np.testing.assert_array_equal(res.steps, n)
    np.testing.assert_array_equal(res.state[2], y[2])
    for i in (0, 3, 5):
        one = propagate(y[i:i + 1], params[i], sig[i], n[i])
        np.testing.assert_array_equal(one.state[0], res.state[i])
    assert math.isclose(res.w[5], 300.0)
