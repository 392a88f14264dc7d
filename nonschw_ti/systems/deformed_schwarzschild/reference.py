"""NumPy reference of the exact sub-flows and their compositions, vectorised over orbits.

The oracle for the Taichi kernels (same formulas, same operation order) and the NumPy
baseline of the benchmark. States are arrays (N, 5) = (r, theta, p_r, p_theta, tau), updated
in place; params are arrays (N, 7) = (E, L, Q, k0, k1, k2, k3); sigma is a scalar or (N,).
The formulas are documented in ``flows``; the composition is ``splitting.schedule``.
"""
from __future__ import annotations

import numpy as np

from ...system import Status
from .hamiltonian import constraint_error
from .splitting import schedule
from ...integrators.lanemath import cbrt_guess_np, cbrt_near_np, sin_cos_np
from ...integrators.schemes import Scheme, get_scheme


def cbrt_pos(x):
    """Cube root of x > 0, the same IEEE operations as ``flows.cbrt_pos`` (bit-identical):
    within 1 ulp of the correctly rounded cube root. Returns (root, ok)."""
    return cbrt_near_np(x, cbrt_guess_np(x), 2)


def flow_A(y, p, s):
    """Kick of H1 = -E^2/(2f) + (1+h) u^2/(2 r^2 s^2) + p0 (1+h), p0 = 1/2."""
    E, L, Q, k0, k1, k2, k3 = p.T
    r, th = y[:, 0], y[:, 1]
    sn, cs = sin_cos_np(th)
    ir = 1.0 / r
    hh = k0 + ir * (k1 + ir * (k2 + ir * k3))
    dh = -ir * ir * (k1 + ir * (2.0 * k2 + ir * 3.0 * k3))
    s2 = sn * sn
    u = L - 0.5 * Q * r * r * s2
    ir2s2 = ir * ir / s2
    W = Q + u * ir2s2
    irf = 1.0 / (r - 2.0)
    f1 = -E * E * irf * irf - 0.5 * dh * u * u * ir2s2 + (1.0 + hh) * u * W * ir - 0.5 * dh
    f2 = (1.0 + hh) * u * W * cs / sn
    y[:, 2] += s * f1
    y[:, 3] += s * f2
    y[:, 4] += s * (1.0 + hh)


def flow_B(y, s):
    """Drift of H2 = p_r^2/2: r += s p_r."""
    y[:, 0] += s * y[:, 2]


def flow_C(y, s):
    """Exact flow of H3 = -p_r^2/r; returns the bracket (<= 0 means captured)."""
    r, pr = y[:, 0].copy(), y[:, 2].copy()
    isr = 1.0 / np.sqrt(r)
    b = (r * r - 3.0 * s * pr) * isr
    c, ok = cbrt_pos(b)  # b^(1/3) = sqrt(r_new)
    y[:, 2] = pr * c * isr
    y[:, 0] = c * c
    return np.where(ok, b, np.minimum(b, 0.0))


def flow_n(y, c, m, s):
    """Exact flow of c p_theta^2/(2 r^m): theta += s c p_th/r^m, p_r += s (m/2) c p_th^2/r^(m+1)."""
    ir = 1.0 / y[:, 0]
    pt = y[:, 3]
    irm = ir * ir
    for _ in range(2, m):
        irm = irm * ir
    y[:, 1] += s * c * pt * irm
    y[:, 2] += s * 0.5 * m * c * pt * pt * irm * ir


def flow_DG(y, p, s):
    """D E F G as one exact flow of (1+h) p_theta^2/(2 r^2) (they commute)."""
    k0, k1, k2, k3 = p[:, 3], p[:, 4], p[:, 5], p[:, 6]
    r, pt = y[:, 0], y[:, 3]
    ir = 1.0 / r
    ir2 = ir * ir
    y[:, 1] += s * pt * ir2 * ((1.0 + k0) + ir * (k1 + ir * (k2 + ir * k3)))
    y[:, 2] += s * pt * pt * ir2 * ir * ((1.0 + k0) + ir * (1.5 * k1 + ir * (2.0 * k2 + ir * 2.5 * k3)))


def angular(y, p, j, s):
    """D, E, F, G (j = 0..3): the flow of c p_theta^2/(2 r^m), (c, m) = (1 + k0, 2), (k1, 3), (k2, 4), (k3, 5)."""
    flow_n(y, 1.0 + p[:, 3] if j == 0 else p[:, 3 + j], j + 2, s)


def core(y, p, s):
    """C B A(s) B C with s/2 on the outer factors; returns the smallest bracket (r - 2 after each drift)."""
    hs = 0.5 * s
    b1 = flow_C(y, hs)
    flow_B(y, hs)
    b1 = np.fmin(b1, y[:, 0] - 2.0)  # a drift inside the horizon: a plunge
    flow_A(y, p, s)
    flow_B(y, hs)
    b1 = np.fmin(b1, y[:, 0] - 2.0)
    b2 = flow_C(y, hs)
    return np.fmin(b1, b2)  # NaN-ignoring, as ti.min


def step(y, p, s, scheme: Scheme, fused: bool = False):
    """One step of ``scheme``: the schedule of ``splitting.schedule`` walked with the NumPy flows
    (literal seven-operator S2 stages, or D..G fused with merged half-steps)."""
    bmin = np.full(y.shape[0], np.inf)
    for op in (op for stage in schedule(scheme.stages, fused) for op in stage):
        if op[0] == "core":
            bmin = np.fmin(bmin, core(y, p, op[1] * s))
        elif op[0] == "angular":
            angular(y, p, op[1], op[2] * s)
        else:
            flow_DG(y, p, op[1] * s)
    return bmin


def classify(y, bmin, escape_radius):
    """Status code of each state after a step (the same rules as the kernels)."""
    code = np.zeros(y.shape[0], dtype=np.int32)
    finite = np.all(np.isfinite(y), axis=1)
    th = y[:, 1]
    code[(th <= 0.0) | (th >= np.pi)] = Status.AXIS
    code[y[:, 0] > escape_radius] = Status.ESCAPED
    code[~finite] = Status.NONFINITE
    code[((bmin <= 0.0) & (bmin > -np.inf)) | (y[:, 0] <= 2.0)] = Status.CAPTURED
    return code


def propagate(state, params, sigma, n_steps, *, scheme="S4", fused=False, escape_radius=1e5):
    """Advance copies of ``state`` by ``n_steps`` steps of ``sigma``; stop orbits that fail.

    Returns (state (N, 5), status (N,), steps (N,), max_dJ (N,)), with max_dJ over every step.
    """
    scheme = get_scheme(scheme) if isinstance(scheme, str) else scheme
    y = np.array(state, dtype=np.float64, copy=True)
    p = np.asarray(params, dtype=np.float64)
    n = y.shape[0]
    s = np.broadcast_to(np.asarray(sigma, dtype=np.float64), (n,)).copy()
    status = np.zeros(n, dtype=np.int32)
    steps = np.zeros(n, dtype=np.int64)
    with np.errstate(all="ignore"):
        max_dj = constraint_error(y, p)
        for _ in range(int(n_steps)):
            live = status == Status.OK
            if not live.any():
                break
            prev = y.copy()
            bmin = step(y, p, s, scheme, fused)
            code = classify(y, bmin, escape_radius)
            dj = constraint_error(y, p)
            code[(code == Status.OK) & ~np.isfinite(dj)] = Status.NONFINITE
            code[~live] = Status.OK
            failed = code != Status.OK
            y[~live | failed] = prev[~live | failed]
            status[failed] = code[failed]
            advanced = live & ~failed
            steps[advanced] += 1
            max_dj = np.where(advanced, np.maximum(max_dj, dj), max_dj)
    return y, status, steps, max_dj
