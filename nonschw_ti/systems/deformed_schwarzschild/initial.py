"""Initial conditions on the constraint H = -1/2: theta0 and p_r0 given, p_theta > 0 solved for."""
from __future__ import annotations

import math

import numpy as np

from ...errors import ForbiddenOrbitError
from .hamiltonian import p_theta_squared
from .params import HORIZON, Params, deformation_valid
from ...system.status import Status


def initial_states(params, r0, *, theta0=math.pi / 2, pr0=0.0):
    """Initial states on H = -1/2 with p_theta > 0, vectorised over orbits.

    Args:
        params: array (N, 7) in ``PARAM_NAMES`` order.
        r0, theta0, pr0: arrays broadcastable to (N,).
    Returns:
        state (N, 5) = (r0, theta0, pr0, p_theta0, tau = 0), and status (N,) int32:
        ``INVALID`` for a deformation with 1 + h = 0 in r >= 2, ``FORBIDDEN`` where r0 <= 2,
        theta0 is outside (0, pi) or p_theta^2 < 0. Rows with a non-OK status carry NaN p_theta.
    """
    params = np.atleast_2d(np.asarray(params, dtype=np.float64))
    n = params.shape[0]
    r0 = np.broadcast_to(np.asarray(r0, dtype=np.float64), (n,))
    theta0 = np.broadcast_to(np.asarray(theta0, dtype=np.float64), (n,))
    pr0 = np.broadcast_to(np.asarray(pr0, dtype=np.float64), (n,))
    status = np.zeros(n, dtype=np.int32)
    valid = deformation_valid(params[:, 3], params[:, 4], params[:, 5], params[:, 6])
    status[~valid] = Status.INVALID
    with np.errstate(invalid="ignore", divide="ignore"):
        pt2 = p_theta_squared(r0, theta0, pr0, params)
    inside = (r0 > HORIZON) & (theta0 > 0.0) & (theta0 < math.pi) & np.isfinite(pt2) & (pt2 >= 0.0)
    status[valid & ~inside] = Status.FORBIDDEN
    ok = status == Status.OK
    state = np.zeros((n, 5))
    state[:, 0], state[:, 1], state[:, 2] = r0, theta0, pr0
    state[:, 3] = np.where(ok, np.sqrt(np.where(ok, pt2, 0.0)), np.nan)
    return state, status


def require_allowed(params: Params, r0: float, *, theta0: float = math.pi / 2, pr0: float = 0.0) -> None:
    """Raise ``ForbiddenOrbitError`` (one line) if a single requested start is not allowed."""
    if not (math.isfinite(r0) and r0 > HORIZON):
        raise ForbiddenOrbitError(f"r0 = {r0!r} must be a finite radius > 2 (outside the horizon)")
    if not (0.0 < theta0 < math.pi):
        raise ForbiddenOrbitError(f"theta0 = {theta0!r} must lie in (0, pi)")
    with np.errstate(all="ignore"):  # (overflow near 1e300 is reported below, in one line)
        pt2 = float(p_theta_squared(r0, theta0, pr0, params.as_row()))
    if not (math.isfinite(pt2) and pt2 >= 0.0):
        why = f"= {pt2:.6g} < 0" if math.isfinite(pt2) else f"is not a finite number ({pt2})"
        raise ForbiddenOrbitError(
            f"r0 = {r0!r}: forbidden initial condition, p_theta^2 {why} on H = -1/2 "
            f"(theta0 = {theta0:g}, p_r0 = {pr0:g})")
