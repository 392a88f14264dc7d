"""The Hamiltonian (H1) of a charged particle in the deformed metric, its gradient and the
constraint H = -1/2, vectorised over orbits (plain NumPy).

    u = L - Q r^2 sin^2(theta) / 2
    H = -E^2 / (2 f (1+h)) + u^2 / (2 r^2 sin^2 theta) + f p_r^2 / (2 (1+h)) + p_theta^2 / (2 r^2)

Physical orbits lie on H = -1/2 (the rest-mass constraint); Delta J = |H + 1/2| is the error
measure of Zhang, Zhou, Liu & Wu, Universe 7, 488 (2021).
"""
from __future__ import annotations

import numpy as np

from .params import HORIZON, dh_dr, h


def _unpack(params):
    params = np.asarray(params, dtype=np.float64)
    return tuple(params[..., i] for i in range(7))


def hamiltonian(state, params):
    """H of (H1) for states (..., >=4) = (r, theta, p_r, p_theta, ...) and params (..., 7)."""
    state = np.asarray(state, dtype=np.float64)
    E, L, Q, k0, k1, k2, k3 = _unpack(params)
    r, theta, p_r, p_theta = (state[..., i] for i in range(4))
    f = 1.0 - 2.0 / r
    g = 1.0 + h(r, k0, k1, k2, k3)
    s2 = np.sin(theta) ** 2
    u = L - 0.5 * Q * r * r * s2
    return (-E * E / (2.0 * f * g) + u * u / (2.0 * r * r * s2)
            + f * p_r * p_r / (2.0 * g) + p_theta * p_theta / (2.0 * r * r))


def constraint_error(state, params):
    """Delta J = |H + 1/2|, the error measure of the paper."""
    return np.abs(hamiltonian(state, params) + 0.5)


def p_theta_squared(r, theta, p_r, params):
    """p_theta^2 that puts (r, theta, p_r) on H = -1/2:

        p_theta^2 = 2 r^2 [ -1/2 + E^2/(2 f (1+h)) - u^2/(2 r^2 sin^2) - f p_r^2/(2 (1+h)) ]
    """
    E, L, Q, k0, k1, k2, k3 = _unpack(params)
    r = np.asarray(r, dtype=np.float64)
    f = 1.0 - 2.0 / r
    g = 1.0 + h(r, k0, k1, k2, k3)
    s2 = np.sin(theta) ** 2
    u = L - 0.5 * Q * r * r * s2
    return 2.0 * r * r * (-0.5 + E * E / (2.0 * f * g) - u * u / (2.0 * r * r * s2) - f * p_r * p_r / (2.0 * g))


def hamiltonian_gradient(state, params):
    """grad H of (H1) in (r, theta, p_r, p_theta), vectorised; shape (..., 4).

    With X = r sin(theta), u = L - Q X^2/2, W = Q + u/X^2 and Phi(X) = u^2/(2 X^2):
    dPhi/dX = -u W / X, so
        H_r   = E^2 (f' g + f g')/(2 (f g)^2) + Phi_X sin + p_r^2 (f' g - f g')/(2 g^2) - p_theta^2/r^3
        H_th  = Phi_X r cos,   H_pr = f p_r / g,   H_pth = p_theta / r^2
    with f' = 2/r^2, g = 1 + h, g' = h'.
    """
    state = np.asarray(state, dtype=np.float64)
    E, L, Q, k0, k1, k2, k3 = _unpack(params)
    r, theta, p_r, p_theta = (state[..., i] for i in range(4))
    sn, cs = np.sin(theta), np.cos(theta)
    f, fp = 1.0 - 2.0 / r, 2.0 / (r * r)
    g = 1.0 + h(r, k0, k1, k2, k3)
    gp = dh_dr(r, k1, k2, k3)
    X = r * sn
    u = L - 0.5 * Q * X * X
    phi_x = -u * (Q + u / (X * X)) / X
    h_r = (E * E * (fp * g + f * gp) / (2.0 * (f * g) ** 2) + phi_x * sn
           + p_r * p_r * (fp * g - f * gp) / (2.0 * g * g) - p_theta * p_theta / r**3)
    return np.stack([h_r, phi_x * r * cs, f * p_r / g, p_theta / (r * r)], axis=-1)


def min_time_factor(params, alpha: float, r_max: float, n_grid: int = 512) -> np.ndarray:
    """A lower bound of d tau/dw = (1 + h(r)) r^alpha over r in [2, r_max], per orbit (N,):
    min(1 + h) on a log grid (less 1 %) times min(r^alpha) at an end of the interval."""
    params = np.atleast_2d(np.asarray(params, dtype=np.float64))
    r = np.geomspace(HORIZON, r_max, n_grid)
    keys, inverse = np.unique(params[:, 3:7], axis=0, return_inverse=True)
    g_min = np.empty(keys.shape[0])
    for start in range(0, keys.shape[0], 2048):
        k = keys[start:start + 2048]
        g = 1.0 + h(r[None, :], k[:, 0:1], k[:, 1:2], k[:, 2:3], k[:, 3:4])
        g_min[start:start + 2048] = 0.99 * g.min(axis=1)
    ra = min(HORIZON**alpha, r_max**alpha)
    return g_min[np.asarray(inverse).ravel()] * ra
