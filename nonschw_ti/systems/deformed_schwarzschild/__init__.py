"""The paper's system: a charged particle around a deformed Schwarzschild black hole in a
uniform magnetic field (Zhang, Zhou, Liu & Wu 2021; docs/physics.md), in units G = c = M = 1.

State (r, theta, p_r, p_theta, tau), parameters (E, L, Q, k0, k1, k2, k3); orbits lie on
H = -1/2. Its folder: the NumPy side in ``params`` (``Params``, the deformation h),
``hamiltonian`` (H, its gradient, the constraint) and ``initial`` (starts on H = -1/2), the
``System`` row here; the seven exactly solvable parts in ``flows``, their tangent maps in
``tangent``, the alpha-flows of the time transformation in ``sundman``, the Taichi side in
``kernel`` (composed by ``splitting.make_step``) and the NumPy reference step in
``reference``.
"""
from __future__ import annotations

import math


import numpy as np

from ...errors import NonschwError
from ...system.contract import System
from .hamiltonian import constraint_error, hamiltonian, hamiltonian_gradient, min_time_factor, p_theta_squared
from .initial import initial_states, require_allowed
from .params import (HORIZON, PARAM_NAMES, STATE_NAMES, Params, deformation_problem, deformation_roots,
                     deformation_valid, dh_dr, h)
from ...system.status import Status


def energy(params) -> np.ndarray:
    """Every orbit keeps H = -1/2 (the rest-mass constraint)."""
    return np.full(np.atleast_2d(params).shape[0], -0.5)


def start_status(state, params) -> np.ndarray:
    """OK, or NONFINITE (a non-finite number in the state or the parameters), or INVALID (a
    deformation with 1 + h <= 0 somewhere in r >= 2)."""
    y, p = np.atleast_2d(state), np.atleast_2d(params)
    status = np.zeros(y.shape[0], np.int32)
    finite = np.isfinite(y[:, :4]).all(axis=1) & np.isfinite(p).all(axis=1)
    status[~finite] = Status.NONFINITE
    valid = deformation_valid(p[:, 3], p[:, 4], p[:, 5], p[:, 6])
    status[finite & ~valid] = Status.INVALID
    return status


def neighbour_states(state, params, d0):
    """The two-particle FLI neighbours: r + d0, same theta and p_r, p_theta re-solved on
    H = -1/2 with the sign of p_theta. Returns (neighbour (N, 5), ok (N,) bool)."""
    state = np.atleast_2d(np.asarray(state, dtype=np.float64))
    nb = state.copy()
    nb[:, 0] += d0
    with np.errstate(invalid="ignore", divide="ignore"):
        pt2 = p_theta_squared(nb[:, 0], nb[:, 1], nb[:, 2], params)
    ok = np.isfinite(pt2) & (pt2 >= 0.0)
    sign = np.where(state[:, 3] < 0.0, -1.0, 1.0)
    nb[:, 3] = np.where(ok, sign * np.sqrt(np.where(ok, pt2, 0.0)), np.nan)
    return nb, ok


def scan_start(params, r0, pr0):
    """A scan's orbits: on H = -1/2 at r0, theta = pi/2, p_r0 (``initial_states``)."""
    return initial_states(params, r0, pr0=pr0)


#: The exponents alpha of the time transformation d tau = (1 + h) r^alpha dw
#: (``sundman``) the flows are tested over (every scheme, order and conservation).
ALPHA_RANGE = (-4.0, 4.0)


def alpha_problem(alpha) -> str | None:
    """Why ``alpha`` cannot be used (one phrase: "... must lie in [-4, 4]"), or None."""
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)):
        return f"{alpha!r} is not a number"
    if not (math.isfinite(alpha) and ALPHA_RANGE[0] <= alpha <= ALPHA_RANGE[1]):
        return f"{alpha!r} must lie in [{ALPHA_RANGE[0]:g}, {ALPHA_RANGE[1]:g}]"
    return None


#: The radius up to which ``time_factor`` bounds d tau/dw from below (orbits beyond it escape).
FAR = 1e5


def time_factor(params, alpha: float, r0=None):
    """d tau/dw = (1 + h(r)) r^alpha at r0, or (r0 None) a lower bound over 2 <= r <= FAR."""
    params = np.atleast_2d(np.asarray(params, dtype=np.float64))
    if r0 is None:
        return min_time_factor(params, alpha, FAR)
    r0 = np.asarray(r0, dtype=np.float64)
    return (1.0 + h(r0, params[:, 3], params[:, 4], params[:, 5], params[:, 6])) * r0**alpha


def problem(values: dict) -> str | None:
    """Why the parameters ``values`` cannot be used (``Params``' own checks), None if they can."""
    try:
        Params(**values)
    except NonschwError as exc:
        return str(exc)
    return None


#: Descriptions and units (file attributes; h(r) = k0 + k1/r + k2/r^2 + k3/r^3, so k_n has units
#: M^n; E and L are per unit rest mass, Q = qB per unit rest mass).
QUANTITIES = {
    "r0": ("initial radius", "M"), "pr0": ("initial radial momentum p_r", "1"),
    "theta0": ("initial polar angle", "rad"), "p_theta0": ("initial polar momentum p_theta", "M"),
    "tau0": ("initial proper time", "M"),
    "r": ("radius", "M"), "theta": ("polar angle", "rad"), "p_r": ("radial momentum", "1"),
    "p_theta": ("polar momentum", "M"),
    "E": ("energy E = -p_t", "1"), "L": ("angular momentum L = p_phi", "M"), "Q": ("Q = qB", "1/M"),
    "k0": ("deformation k0", "1"), "k1": ("deformation k1", "M"), "k2": ("deformation k2", "M2"),
    "k3": ("deformation k3", "M3"),
}
#: Axis labels with their units in plain text (the recordings show them too).
LABELS = {"E": "E", "L": "L  [M]", "Q": "Q = qB  [1/M]", "k0": "k0", "k1": "k1  [M]", "k2": "k2  [M²]",
          "k3": "k3  [M³]", "r0": "r0  [M]", "pr0": "p_r0"}

_DEFAULTS = Params()

SYSTEM = System(
    name="deformed-schwarzschild",
    summary="a charged particle around a deformed Schwarzschild black hole in a uniform magnetic field, "
            "seven exactly solvable parts",
    citation="Zhang, Zhou, Liu & Wu, Universe 7, 488 (2021)",
    state_names=STATE_NAMES, param_names=PARAM_NAMES,
    defaults=tuple(float(getattr(_DEFAULTS, k)) for k in PARAM_NAMES),
    hamiltonian=hamiltonian, gradient=hamiltonian_gradient, energy=energy, start_status=start_status,
    neighbour=neighbour_states, kernel="nonschw_ti.systems.deformed_schwarzschild.kernel:KERNEL",
    section_plane=1, section_at=math.pi / 2, start_names=("r0", "pr0"), positive_starts=("r0",), start=scan_start,
    time_factor=time_factor,
    quantities=QUANTITIES, labels=LABELS, problem=problem, alpha_problem=alpha_problem,
    kernel_options=(("alpha", 0.0), ("alpha_path", False)), initial_names=("r0", "theta0", "pr0", "p_theta0", "tau0"))

__all__ = ["ALPHA_RANGE", "HORIZON", "PARAM_NAMES", "STATE_NAMES", "SYSTEM", "Params", "constraint_error",
           "deformation_problem", "deformation_roots", "deformation_valid", "dh_dr", "h", "hamiltonian",
           "hamiltonian_gradient", "initial_states", "min_time_factor", "p_theta_squared", "require_allowed"]
