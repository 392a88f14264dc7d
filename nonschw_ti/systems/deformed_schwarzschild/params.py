"""The constants of an orbit family and the deformation h(r) of the metric.

Units G = c = M = m = 1; Schwarzschild-like coordinates (t, r, theta, phi):

    f(r) = 1 - 2/r
    h(r) = k0 + k1/r + k2/r^2 + k3/r^3
    ds^2 = -f (1+h) dt^2 + (1+h)/f dr^2 + r^2 dtheta^2 + r^2 sin^2(theta) dphi^2

E = -p_t and L = p_phi are conserved, Q = qB (charge x field). A deformation is valid when
1 + h(r) > 0 for every r >= 2 (Zhang, Zhou, Liu & Wu, Universe 7, 488 (2021)).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ...errors import DeformationError, NonschwError

#: Column order of a parameter array of shape (N, 7).
PARAM_NAMES: tuple[str, ...] = ("E", "L", "Q", "k0", "k1", "k2", "k3")
#: Column order of a state array of shape (N, 5): the extended phase space less p0 = 1/2.
STATE_NAMES: tuple[str, ...] = ("r", "theta", "p_r", "p_theta", "tau")
#: The horizon radius of the (undeformed) f(r) = 1 - 2/r.
HORIZON = 2.0


@dataclasses.dataclass(frozen=True, kw_only=True)
class Params:
    """Constants of one orbit family: energy, angular momentum, field and deformation.

    Defaults are the parameters of Fig. 1 of Zhang et al. (2021):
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
