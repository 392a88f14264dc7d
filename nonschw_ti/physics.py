"""The system: metric functions, the Hamiltonian (H1), the constraint and validity checks.

Plain NumPy, vectorised over orbits. Units G = c = M = m = 1; coordinates (r, theta) with
conjugate momenta (p_r, p_theta); E = -p_t and L = p_phi are conserved, Q = qB.

    f(r) = 1 - 2/r
    h(r) = k0 + k1/r + k2/r^2 + k3/r^3
    u    = L - Q r^2 sin^2(theta) / 2
    H    = -E^2 / (2 f (1+h)) + u^2 / (2 r^2 sin^2 theta) + f p_r^2 / (2 (1+h)) + p_theta^2 / (2 r^2)

Physical orbits lie on H = -1/2 (rest-mass constraint). Source: Zhang, Zhou, Liu & Wu,
Universe 8 (2022), eq. for the Hamiltonian of a charged particle in the deformed metric.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from .errors import DeformationError, ForbiddenOrbitError, NonschwError
from .status import Status

#: Column order of a parameter array of shape (N, 7).
PARAM_NAMES: tuple[str, ...] = ("E", "L", "Q", "k0", "k1", "k2", "k3")
#: Column order of a state array of shape (N, 5): the extended phase space less p0 = 1/2.
STATE_NAMES: tuple[str, ...] = ("r", "theta", "p_r", "p_theta", "tau")
#: The horizon radius of the (undeformed) f(r) = 1 - 2/r.
HORIZON = 2.0


@dataclasses.dataclass(frozen=True, kw_only=True)
class Params:
    """Constants of one orbit family: energy, angular momentum, field and deformation.

    Defaults are the parameters of Fig. 1 of Zhang et al. (2022):
    E = 0.9965, L = 4, Q = 6e-4, k0 = 1e-3, k1 = 1e-2, k2 = 0.1, k3 = 1.

    Raises ``NonschwError`` for a non-finite value or E <= 0, and ``DeformationError`` when
    1 + h(r) vanishes (or is negative) somewhere in r >= 2.
    """

    E: float = 0.9965
    L: float = 4.0
    Q: float = 6e-4
    k0: float = 1e-3
    k1: float = 1e-2
    k2: float = 0.1
    k3: float = 1.0

    def __post_init__(self) -> None:
        for name in PARAM_NAMES:
            value = getattr(self, name)
            try:
                fvalue = float(value)
            except (TypeError, ValueError):
                raise NonschwError(f"{name} = {value!r} is not a number") from None
            if not math.isfinite(fvalue):
                raise NonschwError(f"{name} = {value!r} is not finite")
            object.__setattr__(self, name, fvalue)
        if self.E <= 0:
            raise NonschwError(f"E = {self.E!r} must be positive (E = -p_t)")
        message = deformation_problem(self.k0, self.k1, self.k2, self.k3)
        if message:
            raise DeformationError(message)

    def as_row(self) -> np.ndarray:
        """The parameters as a float64 array of shape (7,) in ``PARAM_NAMES`` order."""
        return np.array([getattr(self, n) for n in PARAM_NAMES], dtype=np.float64)

    def replace(self, **changes: float) -> "Params":
        unknown = set(changes) - set(PARAM_NAMES)
        if unknown:
            raise NonschwError(f"unknown parameter {sorted(unknown)[0]!r}; allowed: {', '.join(PARAM_NAMES)}")
        return dataclasses.replace(self, **changes)


def h(r, k0, k1, k2, k3):
    """Deformation h(r) = k0 + k1/r + k2/r^2 + k3/r^3."""
    ir = 1.0 / r
    return k0 + ir * (k1 + ir * (k2 + ir * k3))


def dh_dr(r, k1, k2, k3):
    """h'(r) = -k1/r^2 - 2 k2/r^3 - 3 k3/r^4."""
    ir = 1.0 / r
    return -ir * ir * (k1 + ir * (2.0 * k2 + ir * 3.0 * k3))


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


def deformation_roots(k0, k1, k2, k3) -> np.ndarray:
    """Smallest r >= 2 where 1 + h(r) = 0, vectorised; NaN where there is none.

    1 + h = P(r)/r^3 with P(r) = (1+k0) r^3 + k1 r^2 + k2 r + k3; the real roots of P come
    from the eigenvalues of its companion matrix.
    """
    k0, k1, k2, k3 = np.broadcast_arrays(*(np.asarray(k, dtype=np.float64) for k in (k0, k1, k2, k3)))
    shape = k0.shape
    a = (1.0 + k0).ravel()
    c = np.stack([k1.ravel(), k2.ravel(), k3.ravel()], axis=-1)
    out = np.full(a.shape, np.nan)
    cubic = a != 0.0
    if np.any(cubic):
        m = np.zeros((int(cubic.sum()), 3, 3))
        m[:, 0, :] = -c[cubic] / a[cubic, None]
        m[:, 1, 0] = 1.0
        m[:, 2, 1] = 1.0
        roots = np.linalg.eigvals(m)
        real = np.abs(roots.imag) <= 1e-9 * np.maximum(1.0, np.abs(roots.real))
        cand = np.where(real & (roots.real >= HORIZON), roots.real, np.inf).min(axis=-1)
        out[cubic] = np.where(np.isfinite(cand), cand, np.nan)
    for i in np.flatnonzero(~cubic):  # degenerate 1 + k0 = 0: at most a quadratic
        rr = np.roots(c[i]) if np.any(c[i]) else np.array([])
        rr = rr[(np.abs(rr.imag) <= 1e-9 * np.maximum(1.0, np.abs(rr.real))) & (rr.real >= HORIZON)].real
        out[i] = rr.min() if rr.size else np.nan
    return out.reshape(shape)


def deformation_valid(k0, k1, k2, k3) -> np.ndarray:
    """True where 1 + h(r) > 0 for every r >= 2 (and 1 + k0 > 0, its limit as r -> inf)."""
    k0, k1, k2, k3 = np.broadcast_arrays(*(np.asarray(k, dtype=np.float64) for k in (k0, k1, k2, k3)))
    finite = np.isfinite(k0) & np.isfinite(k1) & np.isfinite(k2) & np.isfinite(k3)
    with np.errstate(invalid="ignore"):
        at_horizon = 1.0 + h(HORIZON, k0, k1, k2, k3)
        roots = deformation_roots(np.where(finite, k0, 0.0), np.where(finite, k1, 0.0),
                                  np.where(finite, k2, 0.0), np.where(finite, k3, 0.0))
    return finite & (1.0 + k0 > 0.0) & (at_horizon > 0.0) & np.isnan(roots)


def deformation_problem(k0: float, k1: float, k2: float, k3: float) -> str | None:
    """One-line description of why (k0..k3) is not a valid deformation, or None if it is."""
    ks = f"k0={k0:g}, k1={k1:g}, k2={k2:g}, k3={k3:g}"
    if 1.0 + k0 <= 0.0:
        return f"invalid deformation ({ks}): 1 + k0 = {1.0 + k0:g} <= 0, so 1 + h(r) is not positive as r -> infinity"
    root = float(deformation_roots(k0, k1, k2, k3))
    if not math.isnan(root):
        return f"invalid deformation ({ks}): 1 + h(r) vanishes at r = {root:.10g}, outside the horizon r = 2"
    at_horizon = 1.0 + float(h(HORIZON, k0, k1, k2, k3))
    if at_horizon <= 0.0:
        return f"invalid deformation ({ks}): 1 + h(2) = {at_horizon:g} <= 0"
    return None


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
    pt2 = float(p_theta_squared(r0, theta0, pr0, params.as_row()))
    if not (math.isfinite(pt2) and pt2 >= 0.0):
        raise ForbiddenOrbitError(
            f"r0 = {r0!r}: forbidden initial condition, p_theta^2 = {pt2:.6g} < 0 on H = -1/2 "
            f"(theta0 = {theta0:g}, p_r0 = {pr0:g})")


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


def tangent_start(state, params):
    """Unit deviation vectors tangent to the energy surface, along the two-particle
    neighbour's direction: (1, 0, 0, -H_r/H_pth) normalised; where |H_pth| is negligible, the
    projection of e_r onto the surface. Shape (N, 4)."""
    grad = hamiltonian_gradient(np.atleast_2d(state), params)
    v = np.zeros_like(grad)
    v[:, 0] = 1.0
    gnorm2 = np.sum(grad * grad, axis=-1)
    along = np.abs(grad[:, 3]) > 1e-6 * np.sqrt(gnorm2)
    with np.errstate(invalid="ignore", divide="ignore"):
        v[:, 3] = np.where(along, -grad[:, 0] / np.where(along, grad[:, 3], 1.0), 0.0)
        proj = v - (grad[:, 0] / gnorm2)[:, None] * grad
    v = np.where(along[:, None], v, proj)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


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
