"""Every status code is reachable and reported; failed orbits keep their last good state."""
import math

import numpy as np
import pytest

from nonschw_ti import Status, integrate, propagate
from nonschw_ti.systems import deformed_schwarzschild as metric
from nonschw_ti.systems.deformed_schwarzschild import reference

from conftest import FIG1


def test_forbidden_and_invalid_starts_are_not_advanced():
    res = integrate(FIG1, r0=[1000.0, 1.5, 15.0, 15.0], vary={"k3": [1.0, 1.0, 1.0, -30.0]}, step=1.0, until=100)
    assert [Status(s) for s in res.status] == [Status.FORBIDDEN, Status.FORBIDDEN, Status.OK, Status.INVALID]
    assert list(res.steps) == [0, 0, 100, 0]
    assert np.isnan(res.max_dJ[[0, 1, 3]]).all() and np.isfinite(res.max_dJ[2])


def test_plunging_orbit_is_captured():
    res = integrate(FIG1, r0=3.0, step=1.0, until=1e3)
    assert res.status[0] == Status.CAPTURED
    assert 0 < res.steps[0] < 1000
    assert res.state[0, 0] > 2.0  # the last good state, outside the horizon
    assert np.isfinite(res.state[0]).all()


def test_escape_radius():
    res = integrate(FIG1, r0=15.0, step=1.0, until=1e4, escape_radius=50.0)
    assert res.status[0] == Status.ESCAPED
    assert res.state[0, 0] <= 50.0 < 60.0


def test_axis_is_reported_for_a_polar_orbit():
    # L = 0: nothing keeps the orbit off the axis; theta leaves (0, pi)
    res = integrate(FIG1.replace(L=0.0), r0=15.0, step=1.0, until=1e4)
    assert res.status[0] == Status.AXIS
    assert 0.0 < res.state[0, 1] < math.pi


def test_non_finite_values_are_reported():
    y = np.array([[15.0, math.pi / 2, 0.0, 1e200, 0.0]])  # p_theta^2 overflows in the kicks
    res = propagate(y, FIG1.as_row(), 1.0, 10)
    assert res.status[0] == Status.NONFINITE and res.steps[0] == 0
    np.testing.assert_array_equal(res.state, y)


def test_reference_reports_the_same_codes():
    p = FIG1.as_row()
    y0, _ = metric.initial_states(np.tile(p, (2, 1)), [3.0, 15.0])
    y = np.vstack([y0, [[15.0, math.pi / 2, 0.0, 1e200, 0.0]]])
    params = np.tile(p, (3, 1))
    ref_state, ref_status, ref_steps, _ = reference.propagate(y, params, 1.0, 300, escape_radius=50.0)
    res = propagate(y, params, 1.0, 300, escape_radius=50.0)
    np.testing.assert_array_equal(res.status, ref_status)
    np.testing.assert_array_equal(res.steps, ref_steps)
    np.testing.assert_array_equal(res.state, ref_state)
    assert [Status(s) for s in res.status] == [Status.CAPTURED, Status.ESCAPED, Status.NONFINITE]


def test_status_labels_and_counts():
    from nonschw_ti.system import status_counts

    assert status_counts(np.array([0, 0, 2, 6])) == {"ok": 2, "captured": 1, "invalid": 1}
    assert Status.NONFINITE.label == "non-finite"


@pytest.mark.parametrize("bad", [dict(step=0.0), dict(step=float("nan")), dict(until=-1.0), dict(samples=0),
                                 dict(escape_radius=1.0), dict(scheme="S5"), dict(arch="tpu")])
def test_bad_arguments_raise_one_line_errors(bad):
    from nonschw_ti import NonschwError

    with pytest.raises(NonschwError) as info:
        integrate(FIG1, r0=15.0, **{"step": 1.0, "until": 10.0, **bad})
    assert "\n" not in str(info.value)


def test_plunge_with_a_large_step_is_captured_not_non_finite():
    # 1 + h(2) small (k1 = -0.5): with sigma = 4 a plunging orbit's drift jumps inside r = 2 within
    # a step, after which the kicks overflow; the step is still reported as a capture. (These are
    # chaotic orbits: which of them plunge before w = 2e6 depends on rounding, that some do does not.)
    from nonschw_ti import Params

    base = Params(E=0.9915, L=4.0, Q=8e-4, k0=1e-4, k1=-0.5, k2=-2.0, k3=1.0)
    res = integrate(base, r0=70.0, vary={"k2": np.linspace(-2.0, 2.0, 12)}, step=4.0, until=2e6)
    codes = [Status(s) for s in res.status]
    assert Status.NONFINITE not in codes
    assert set(codes) == {Status.OK, Status.CAPTURED} and codes.count(Status.CAPTURED) >= 3
    plunged = res.status == Status.CAPTURED
    assert np.all(res.state[plunged, 0] > 2.0) and np.isfinite(res.state).all()
    assert np.all(res.state[plunged, 0] < 6.0)  # the last good states are close to the hole
    ref = reference.propagate(res.state[plunged], res.params[plunged], 4.0, 3)
    assert set(ref[1]) == {Status.CAPTURED}
