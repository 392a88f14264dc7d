"""Reissner-Nordstrom in a uniform magnetic field (issue 26, item 3): its five-part splitting
against the paper's seven-part one at zero charge, H conservation, order slopes, DOP853 on
Hamilton's equations, finite-difference gradient and tangent map."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from nonschw_ti import api
from nonschw_ti.systems.deformed_schwarzschild import Params, initial_states
from nonschw_ti.systems import reissner_nordstrom as rn

from tangent_check import tangent_vs_differences

CHARGED = np.array([[0.995, 4.6, 1e-3, 0.05, 0.3]])  # E, L, Q, C, Qe
NEUTRAL = np.array([[0.995, 4.6, 1e-3, 0.0, 0.0]])
PAPER_AT_K0 = Params(E=0.995, L=4.6, Q=1e-3, k0=0.0, k1=0.0, k2=0.0, k3=0.0)


def _rn(state, params, step, n, **kw):
    return api.propagate(state, params, step, n, system="reissner-nordstrom", threads=1, **kw)


def test_at_zero_charge_it_is_the_papers_system_at_zero_deformation():
    """Two splittings of one Hamiltonian: the same starts and, step by step, the same orbit to the
    integrators' accuracy (the flows are the same sequence; only their rounding differs)."""
    ours, _ = initial_states(np.tile(PAPER_AT_K0.as_row(), (2, 1)), [15.0, 50.0])
    theirs, ok = rn.initial_states(np.repeat(NEUTRAL, 2, axis=0), [15.0, 50.0])
    assert ok.all() and np.array_equal(ours, theirs)
    for scheme in ("S2", "S4", "S6-Yoshida"):
        a = api.propagate(ours, PAPER_AT_K0.as_row(), 0.5, 20_000, scheme=scheme, threads=1, indicator="tangent")
        b = _rn(theirs, np.repeat(NEUTRAL, 2, axis=0), 0.5, 20_000, scheme=scheme, indicator="tangent")
        assert (a.status == 0).all() and (b.status == 0).all()
        assert np.max(np.abs(a.state - b.state) / np.maximum(1.0, np.abs(a.state))) < 1e-7
        np.testing.assert_allclose(b.outputs["fli"], a.outputs["fli"], atol=1e-5)


def test_the_gradient_is_the_derivative_of_h():
    state, ok = rn.initial_states(CHARGED, 12.0, theta0=1.2, pr0=0.05)
    assert ok.all()
    g = rn.gradient(state, CHARGED)[0]
    for c in range(4):
        e = np.zeros(5)
        e[c] = 1e-6
        fd = (rn.hamiltonian(state + e, CHARGED) - rn.hamiltonian(state - e, CHARGED))[0] / 2e-6
        assert g[c] == pytest.approx(fd, rel=1e-7, abs=1e-10)


def test_a_charged_orbit_agrees_with_dop853_and_conserves_h_at_the_schemes_order():
    state, ok = rn.initial_states(CHARGED, 15.0, theta0=1.4)
    assert ok.all()

    def rhs(t, y):
        g = rn.gradient(np.append(y, 0.0), CHARGED[0])
        return [g[2], g[3], -g[0], -g[1]]
    ref = solve_ivp(rhs, (0.0, 200.0), state[0, :4], method="DOP853", rtol=1e-13, atol=1e-13)
    res = _rn(state, CHARGED, 0.05, 4000, scheme="S6-Yoshida")
    assert res.status[0] == 0 and res.state[0, 4] == pytest.approx(200.0)
    assert np.max(np.abs(res.state[0, :4] - ref.y[:, -1])) < 1e-8
    for scheme, order in (("S2", 2), ("S4", 4)):
        errors = [float(_rn(state, CHARGED, h, round(1e4 / h), scheme=scheme).max_dJ[0]) for h in (0.5, 0.25)]
        assert math.log2(errors[0] / errors[1]) == pytest.approx(order, abs=0.4) and errors[1] < 1e-6


def test_the_tangent_map_is_the_derivative_of_the_step_map():
    state, _ = rn.initial_states(CHARGED, 15.0, theta0=1.4)
    # (the shifted starts leave H = -1/2 by O(eps): they run as given)
    pairs = tangent_vs_differences(_rn, state, lambda s: np.repeat(CHARGED, len(s), axis=0), 0.5, 200, seed=3)
    for tangent, differences in pairs:
        assert tangent == pytest.approx(differences, abs=1e-6)


def test_starts_inside_the_horizon_or_without_one_are_refused_and_a_plunge_is_captured():
    bad = np.array([[0.995, 4.6, 1e-3, 0.0, 1.2], *CHARGED])
    state = np.array([[15.0, 1.5, 0.0, 3.0, 0.0], [1.5, 1.5, 0.0, 3.0, 0.0]])
    assert list(rn.start_status(state, bad)) == [6, 1]  # invalid (|Qe| > 1), forbidden (r < r_+)
    # a low-L orbit falls in: captured at the outer horizon r_+ = 1 + sqrt(1 - Qe^2)
    falling = np.array([[0.98, 2.0, 0.0, 0.0, 0.3]])
    f = 1 - 2 / 10 + 0.09 / 100  # (p_r0 that leaves p_theta nearly 0: no angular barrier)
    pr0 = -0.99 * math.sqrt(2 * (-0.5 + 0.98**2 / (2 * f) - 4 / 200) / f)
    start, ok = rn.initial_states(falling, 10.0, pr0=pr0)
    res = _rn(start, falling, 0.1, 10_000, scheme="S4")
    assert ok.all() and res.status[0] == 2 and rn.outer_horizon(0.3) < res.state[0, 0] < 3.0  # (its last good state)
