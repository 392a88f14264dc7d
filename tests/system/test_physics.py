"""Parameters, Hamiltonian, initial states and validity checks (plain NumPy)."""
import dataclasses
import math

import numpy as np
import pytest

from nonschw_ti import DeformationError, NonschwError, Params, Status
from nonschw_ti.systems import deformed_schwarzschild as metric

from conftest import FIG1


def test_initial_p_theta_matches_independent_implementation():
    # ../shared/REFERENCE_VALUES.md: separate C implementation of PHYSICS.md.
    state, status = metric.initial_states(np.tile(FIG1.as_row(), (2, 1)), [15.0, 50.0])
    assert list(status) == [Status.OK, Status.OK]
    assert state[0, 3] == pytest.approx(4.0887111456589675, rel=1e-14)
    assert state[1, 3] == pytest.approx(8.496095212896446, rel=1e-14)
    assert np.all(metric.constraint_error(state, FIG1.as_row()) < 1e-14)


def test_initial_state_off_plane_and_with_radial_momentum_is_on_shell():
    state, status = metric.initial_states(FIG1.as_row()[None], 20.0, theta0=1.3, pr0=0.05)
    assert status[0] == Status.OK and state[0, 3] > 0
    assert abs(metric.hamiltonian(state, FIG1.as_row())[0] + 0.5) < 1e-14


def test_hamiltonian_terms():
    # Q = 0, no deformation, theta = pi/2: H = -E^2/(2f) + L^2/(2 r^2) + f p_r^2/2 + p_th^2/(2 r^2)
    p = Params(E=0.97, L=3.5, Q=0.0, k0=0.0, k1=0.0, k2=0.0, k3=0.0).as_row()
    r, pr, pt = 12.0, 0.1, 0.7
    f = 1 - 2 / r
    want = -0.97**2 / (2 * f) + 3.5**2 / (2 * r * r) + f * pr * pr / 2 + pt * pt / (2 * r * r)
    assert metric.hamiltonian([r, math.pi / 2, pr, pt], p) == pytest.approx(want, rel=1e-15)


def test_forbidden_starts_are_statuses_in_a_batch():
    rows = np.tile(FIG1.as_row(), (4, 1))
    state, status = metric.initial_states(rows, [1000.0, 1.5, 15.0, 15.0], theta0=[math.pi / 2] * 3 + [0.0])
    assert list(status) == [Status.FORBIDDEN, Status.FORBIDDEN, Status.OK, Status.FORBIDDEN]
    assert np.isnan(state[[0, 1, 3], 3]).all()


def test_deformation_root_is_found_and_reported():
    # 1 + h(r) = 0 <=> (1+k0) r^3 + k1 r^2 + k2 r + k3 = 0
    k = (1e-3, 1e-2, 0.1, -30.0)
    root = metric.deformation_roots(*k)
    assert (1 + k[0]) * root**3 + k[1] * root**2 + k[2] * root + k[3] == pytest.approx(0.0, abs=1e-9)
    assert root > 2
    with pytest.raises(DeformationError, match=r"vanishes at r = 3\.09"):
        Params(k3=-30.0)
    with pytest.raises(DeformationError, match="1 \\+ k0"):
        Params(k0=-1.5)
    assert metric.deformation_problem(*FIG1.as_row()[3:]) is None
    # vectorised validity: a root inside the horizon is harmless, one outside is not
    valid = metric.deformation_valid([0.0, 0.0, 0.0], [0.0, 0.0, -3.0], [0.0, 0.0, 0.0], [0.0, -1.0, 0.0])
    assert list(valid) == [True, True, False]


@pytest.mark.parametrize("kwargs,match", [
    ({"E": float("nan")}, "E = nan"), ({"L": float("inf")}, "L = inf"), ({"E": -1.0}, "positive"),
    ({"Q": "x"}, "not a number"),
])
def test_params_reject_bad_values(kwargs, match):
    with pytest.raises(NonschwError, match=match):
        Params(**kwargs)


def test_params_are_frozen_and_keyword_only():
    with pytest.raises(TypeError):
        Params(0.99)  # noqa
    with pytest.raises(dataclasses.FrozenInstanceError):
        FIG1.E = 1.0
    with pytest.raises(NonschwError, match="unknown parameter 'K0'"):
        FIG1.replace(K0=1.0)
