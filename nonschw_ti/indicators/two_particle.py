"""The two-particle FLI of Zhang, Zhou, Liu & Wu, Universe 8 (2022) (the paper's method).

A neighbour orbit starts at r0 + d0 with its p_theta re-solved on H = -1/2 and is stepped with
the same scheme; d is the Euclidean distance in (r, theta, p_r, p_theta). Whenever d >= 0.1 the
neighbour is pulled back along the separation to distance d0 and log10(d/d0) is accumulated:

    FLI(w) = accumulated + log10(d(w)/d0),     lambda = ln(10) FLI(w) / w

The paper reads FLI >= 6 at w = 2e6 (S4, sigma = 4) as chaotic.
"""

import math

import numpy as np

from .._taichi import ti
from ..integrators.flows import classify_step
from ..system import p_theta_squared
from .contract import HookContext, Hooks, Indicator, masked

#: The neighbour is pulled back once its distance reaches this (Zhang et al. 2022).
PULL_BACK = 0.1
LN10 = math.log(10.0)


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


@ti.func
def distance4(a: ti.template(), b: ti.template()) -> ti.f64:
    """Euclidean distance in (r, theta, p_r, p_theta)."""
    d2 = 0.0
    for c in ti.static(range(4)):
        d2 += (a[c] - b[c]) * (a[c] - b[c])
    return ti.sqrt(d2)


def make_hooks(ctx: HookContext) -> Hooks:
    lg, fl = ctx.offset, ctx.offset + 1  # columns: log_growth, fli

    @ti.func
    def advance(y: ti.template(), aux: ti.template(), p: ti.template(), s: ti.f64, escape_radius: ti.f64) -> ti.i32:
        v = ti.Vector([0.0, 0.0, 0.0, 0.0])
        code = classify_step(y, ctx.step(y, v, p, s), escape_radius)
        bn = ctx.step(aux, v, p, s)
        if code == 0:
            code = classify_step(aux, bn, escape_radius)
        return code

    @ti.func
    def update(y: ti.template(), aux: ti.template(), acc: ti.template(), k: ti.i64, d0: ti.f64) -> ti.i32:
        code = 0
        d = distance4(y, aux)
        if not (d < ti.math.inf) or d == 0.0:
            code = 5
        else:
            if d >= PULL_BACK:
                acc[lg] += ti.log(d / d0) / LN10
                for c in ti.static(range(4)):
                    aux[c] = y[c] + (aux[c] - y[c]) * (d0 / d)
                d = d0
            acc[fl] = acc[lg] + ti.log(d / d0) / LN10
        return code

    @ti.func
    def fli(acc: ti.template()) -> ti.f64:
        return acc[fl]

    return Hooks(advance=advance, update=update, fli=fli)


def finish(acc: dict, steps: np.ndarray, sigma: np.ndarray, ok: np.ndarray) -> dict:
    w = steps * sigma
    with np.errstate(all="ignore"):
        fli = masked(acc["fli"], ok)
        lyapunov = masked(acc["fli"] * math.log(10.0) / np.abs(w), ok & (w != 0))
    return {"fli": fli, "lyapunov": lyapunov}


INDICATOR = Indicator(
    name="two-particle", role="carrier", columns=("log_growth", "fli"), outputs=("fli", "lyapunov"),
    make_hooks=make_hooks, finish=finish, start=neighbour_states,
    summary="FLI from a neighbour orbit at distance d0, pulled back at d >= 0.1 (the paper's method)",
    citation="Zhang, Zhou, Liu & Wu, Universe 8 (2022)")
