"""A charged particle around a Reissner-Nordstrom black hole in a uniform magnetic field, split
into five exactly solvable parts as Wang, Sun, Liu & Wu (2021, arXiv:2103.02864) do. Units
G = c = M = 1; BH charge Qe (|Qe| < 1), particle charge per mass q, field B; the parameters
are E, L, Q = qB (as in the paper's metric), C = q Qe (the Coulomb coupling) and Qe.

    f = 1 - 2/r + Qe^2/r^2,   A_t = -Qe/r,   A_phi = B r^2 sin^2(theta)/2,   u = L - Q r^2 sin^2/2
    H = -(E - C/r)^2/(2 f) + u^2/(2 r^2 sin^2) + f p_r^2/2 + p_theta^2/(2 r^2) = -1/2

    H1 = -(E - C/r)^2/(2 f) + u^2/(2 r^2 sin^2)      (a kick: r, theta fixed)
    H2 = p_r^2/2,  H3 = -p_r^2/r,  H4 = Qe^2 p_r^2/(2 r^2),  H5 = p_theta^2/(2 r^2)

No time transformation is needed (w is the proper time). With Qe = C = 0 it is the paper's
system at k0..k3 = 0, split differently (docs/systems.md). The Taichi side is
``systems.reissner_nordstrom.kernel``.
"""
from __future__ import annotations

import math

import numpy as np

from ...system.contract import System
from ...system.status import Status

PARAM_NAMES = ("E", "L", "Q", "C", "Qe")


def _p(params):
    p = np.asarray(params, dtype=np.float64)
    return tuple(p[..., i] for i in range(5))


def outer_horizon(qe):
    """r_+ = 1 + sqrt(1 - Qe^2)."""
    return 1.0 + np.sqrt(1.0 - np.asarray(qe, dtype=np.float64) ** 2)


def _parts(r, theta, params):
    """(f, f', N = E - C/r, N', Phi, Phi_X, sin, cos) at (r, theta)."""
    E, L, Q, C, qe = _p(params)
    f = 1.0 - 2.0 / r + qe * qe / (r * r)
    fp = 2.0 / r**2 - 2.0 * qe * qe / r**3
    n, npr = E - C / r, C / r**2
    sn, cs = np.sin(theta), np.cos(theta)
    X = r * sn
    u = L - 0.5 * Q * X * X
    return f, fp, n, npr, u * u / (2.0 * X * X), -u * (Q + u / (X * X)) / X, sn, cs


def hamiltonian(state, params):
    s = np.asarray(state, dtype=np.float64)
    r, theta, pr, pt = (s[..., i] for i in range(4))
    f, _fp, n, _np, phi, _phx, _sn, _cs = _parts(r, theta, params)
    return -n * n / (2.0 * f) + phi + 0.5 * f * pr * pr + pt * pt / (2.0 * r * r)


def gradient(state, params):
    """dH/d(r, theta, p_r, p_theta), (..., 4)."""
    s = np.asarray(state, dtype=np.float64)
    r, theta, pr, pt = (s[..., i] for i in range(4))
    f, fp, n, npr, _phi, phx, sn, cs = _parts(r, theta, params)
    h_r = -n * npr / f + n * n * fp / (2.0 * f * f) + phx * sn + 0.5 * fp * pr * pr - pt * pt / r**3
    return np.stack([h_r, phx * r * cs, f * pr, pt / (r * r)], axis=-1)


def p_theta_squared(r, theta, pr, params):
    """p_theta^2 that puts (r, theta, p_r) on H = -1/2."""
    f, _fp, n, _np, phi, _phx, _sn, _cs = _parts(np.asarray(r, dtype=np.float64), theta, params)
    return 2.0 * r * r * (-0.5 + n * n / (2.0 * f) - phi - 0.5 * f * pr * pr)


def energy(params) -> np.ndarray:
    return np.full(np.atleast_2d(params).shape[0], -0.5)


def start_status(state, params) -> np.ndarray:
    """OK; NONFINITE; INVALID for |Qe| >= 1 (no horizon); FORBIDDEN inside r_+ or off the axis range."""
    y, p = np.atleast_2d(state), np.atleast_2d(params)
    status = np.zeros(y.shape[0], np.int32)
    finite = np.isfinite(y[:, :4]).all(axis=1) & np.isfinite(p).all(axis=1)
    status[~finite] = Status.NONFINITE
    valid = np.abs(p[:, 4]) < 1.0
    status[finite & ~valid] = Status.INVALID
    with np.errstate(invalid="ignore"):
        outside = (y[:, 0] > outer_horizon(np.where(valid, p[:, 4], 0.0))) & (y[:, 1] > 0) & (y[:, 1] < math.pi)
    status[finite & valid & ~outside] = Status.FORBIDDEN
    return status


def initial_states(params, r0, *, theta0=math.pi / 2, pr0=0.0):
    """States on H = -1/2 with p_theta > 0 (N, 5) and ok (N,): as the paper's metric's."""
    params = np.atleast_2d(np.asarray(params, dtype=np.float64))
    n = params.shape[0]
    state = np.zeros((n, 5))
    state[:, 0], state[:, 1], state[:, 2] = (np.broadcast_to(np.asarray(a, dtype=np.float64), (n,))
                                             for a in (r0, theta0, pr0))
    with np.errstate(all="ignore"):
        pt2 = p_theta_squared(state[:, 0], state[:, 1], state[:, 2], params)
    ok = np.isfinite(pt2) & (pt2 >= 0.0) & (start_status(state, params) == Status.OK)
    state[:, 3] = np.where(ok, np.sqrt(np.where(ok, pt2, 0.0)), np.nan)
    return state, ok


def scan_start(params, r0, pr0):
    """A scan's orbits: on H = -1/2 at r0, theta = pi/2, p_r0; FORBIDDEN where p_theta^2 < 0 or
    inside the horizon, NONFINITE for a non-finite number."""
    state, ok = initial_states(params, r0, pr0=pr0)
    probe = state.copy()
    probe[:, 3] = np.where(ok, probe[:, 3], 0.0)  # (p_theta is NaN where it has no root)
    status = start_status(probe, params)
    status[(status == Status.OK) & ~ok] = Status.FORBIDDEN
    return state, status


QUANTITIES = {"r0": ("initial radius", "M"), "pr0": ("initial radial momentum p_r", "1"), "r": ("radius", "M"),
              "theta": ("polar angle", "rad"), "p_r": ("radial momentum", "1"), "p_theta": ("polar momentum", "M"),
              "E": ("energy E = -p_t", "1"), "L": ("angular momentum L = p_phi", "M"),
              "Q": ("Q = qB", "1/M"), "C": ("Coulomb coupling C = q Qe", "1"), "Qe": ("black hole charge Qe", "M")}
LABELS = {"L": "L  [M]", "Q": "Q = qB  [1/M]", "Qe": "Qe  [M]", "r0": "r0  [M]", "pr0": "p_r0"}


def neighbour_states(state, params, d0):
    """The two-particle neighbours: r + d0, p_theta re-solved on H = -1/2 with its sign."""
    state = np.atleast_2d(np.asarray(state, dtype=np.float64))
    nb = state.copy()
    nb[:, 0] += d0
    with np.errstate(all="ignore"):
        pt2 = p_theta_squared(nb[:, 0], nb[:, 1], nb[:, 2], params)
    ok = np.isfinite(pt2) & (pt2 >= 0.0)
    nb[:, 3] = np.where(ok, np.where(state[:, 3] < 0.0, -1.0, 1.0) * np.sqrt(np.where(ok, pt2, 0.0)), np.nan)
    return nb, ok


SYSTEM = System(
    name="reissner-nordstrom",
    summary="a charged particle around a Reissner-Nordstrom black hole in a uniform magnetic field, five exactly "
            "solvable parts",
    citation="Wang, Sun, Liu & Wu (2021), arXiv:2103.02864",
    state_names=("r", "theta", "p_r", "p_theta", "tau"), param_names=PARAM_NAMES,
    defaults=(0.995, 4.6, 1e-3, 0.0, 0.2),
    hamiltonian=hamiltonian, gradient=gradient, energy=energy, start_status=start_status,
    neighbour=neighbour_states, kernel="nonschw_ti.systems.reissner_nordstrom.kernel:KERNEL",
    section_plane=1, section_at=math.pi / 2, start_names=("r0", "pr0"), positive_starts=("r0",), start=scan_start,
    quantities=QUANTITIES, labels=LABELS)
