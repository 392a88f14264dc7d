"""An independent integrator (scipy DOP853 on Hamilton's equations), reversibility, symplecticity."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from nonschw_ti import propagate
from nonschw_ti.systems import deformed_schwarzschild as metric

from conftest import FIG1, FIG6A


def grad_H(y, p):
    """Analytic gradient of (H1), written out independently of the split flows:
    returns (dH/dr, dH/dtheta, dH/dp_r, dH/dp_theta)."""
    E, L, Q, k0, k1, k2, k3 = p
    r, th, pr, pt = y[:4]
    s, c = math.sin(th), math.cos(th)
    f, fp = 1 - 2 / r, 2 / r**2
    g = 1 + k0 + k1 / r + k2 / r**2 + k3 / r**3
    gp = -k1 / r**2 - 2 * k2 / r**3 - 3 * k3 / r**4
    u = L - Q * r * r * s * s / 2
    u_r, u_th = -Q * r * s * s, -Q * r * r * s * c
    dH_dr = (E * E / 2 * (fp * g + f * gp) / (f * g) ** 2
             + u * u_r / (r * r * s * s) - u * u / (r**3 * s * s)
             + pr * pr / 2 * (fp * g - f * gp) / g**2 - pt * pt / r**3)
    dH_dth = u * u_th / (r * r * s * s) - u * u * c / (r * r * s**3)
    return np.array([dH_dr, dH_dth, f * pr / g, pt / (r * r)]), g


def rhs(w, y, p):
    """d/dw of (r, theta, p_r, p_theta, tau) for the time-transformed Hamiltonian (1+h)(H + 1/2),
    on the constraint H = -1/2: dq/dw = g dH/dp, dp/dw = -g dH/dq, dtau/dw = g."""
    (h_r, h_th, h_pr, h_pt), g = grad_H(y, p)
    return [g * h_pr, g * h_pt, -g * h_r, -g * h_th, g]


def test_gradient_is_that_of_the_hamiltonian():
    p = FIG1.as_row()
    y = np.array([17.3, 1.2, 0.11, 2.7])
    grad, _ = grad_H(y, p)
    for i in range(4):
        e = np.zeros(4)
        e[i] = 1e-6 * max(1.0, abs(y[i]))
        fd = (metric.hamiltonian(y + e, p) - metric.hamiltonian(y - e, p)) / (2 * e[i])
        assert fd == pytest.approx(grad[i], rel=1e-7, abs=1e-12)


@pytest.mark.parametrize("params,r0", [(FIG1, 15.0), (FIG1, 50.0), (FIG6A, 70.0)])
def test_s4_agrees_with_dop853(params, r0):
    p = params.as_row()
    y0, status = metric.initial_states(p[None], r0)
    assert status[0] == 0
    w_end, sigma = 200.0, 0.05
    sol = solve_ivp(rhs, (0.0, w_end), y0[0], method="DOP853", rtol=1e-13, atol=1e-13, args=(p,))
    assert sol.success
    exact = sol.y[:, -1]
    res = propagate(y0, p, sigma, int(round(w_end / sigma)), scheme="S4")
    got = res.state[0]
    scale = np.array([abs(exact[0]), 1.0, 1.0, abs(exact[3]) + 1.0, abs(exact[4])])
    assert np.all(np.abs(got - exact) <= 2e-9 * scale), (got - exact) / scale
    # and the split integrator stays on H = -1/2 where DOP853 drifts only slightly
    assert res.max_dJ[0] < 1e-11


@pytest.mark.parametrize("fused", [False, True])
def test_time_reversibility(fused):
    p = FIG1.as_row()
    y0, _ = metric.initial_states(np.tile(p, (2, 1)), [15.0, 50.0])
    fwd = propagate(y0, p, 1.0, 2000, fused=fused)
    back = propagate(fwd.state, p, -1.0, 2000, fused=fused)
    scale = np.maximum(np.abs(y0[:, :4]), 1.0)
    assert np.max(np.abs(back.state[:, :4] - y0[:, :4]) / scale) < 1e-10
    assert np.max(np.abs(back.state[:, 4])) < 1e-9  # proper time runs back to zero


def _step_jacobian(y, p, sigma, h=1e-6):
    """Central finite-difference Jacobian of one S4 step in (r, theta, p_r, p_theta)."""
    scales = np.maximum(np.abs(y[:4]), 1e-2)
    batch = []
    for i in range(4):
        for sgn in (1.0, -1.0):
            z = y.copy()
            z[i] += sgn * h * scales[i]
            batch.append(z)
    out = propagate(np.array(batch), p, sigma, 1).state[:, :4]
    m = np.empty((4, 4))
    for i in range(4):
        m[:, i] = (out[2 * i] - out[2 * i + 1]) / (2 * h * scales[i])
    return m


@pytest.mark.parametrize("r0,sigma", [(15.0, 1.0), (50.0, 4.0)])
def test_one_s4_step_is_symplectic(r0, sigma):
    p = FIG1.as_row()
    y0, _ = metric.initial_states(p[None], r0)
    y = propagate(y0, p, 1.0, 37).state[0]  # a generic point with p_r != 0
    assert abs(y[2]) > 1e-3
    m = _step_jacobian(y, p, sigma)
    omega = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.eye(2), np.zeros((2, 2))]])
    defect = m.T @ omega @ m - omega
    assert np.max(np.abs(defect)) < 1e-6, defect
    assert np.linalg.det(m) == pytest.approx(1.0, abs=1e-6)
    # the test can tell: a map that is not symplectic (the same step with a 1e-3 error in one
    # Jacobian column) fails it by far
    bad = m.copy()
    bad[:, 2] *= 1.001
    assert np.max(np.abs(bad.T @ omega @ bad - omega)) > 1e-4
