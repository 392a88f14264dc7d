"""The two-particle FLI of Zhang, Zhou, Liu & Wu, Universe 7, 488 (2021) (the paper's method).

A neighbour orbit starts at r0 + d0 with its p_theta re-solved on H = -1/2 and is stepped with
the same scheme; d is the Euclidean distance in (r, theta, p_r, p_theta). Whenever d >= 0.1 the
neighbour is pulled back along the separation to distance d0 and log10(d/d0) is accumulated:

    FLI(w) = accumulated + log10(d(w)/d0),     lambda = ln(10) FLI(w) / w

The paper reads FLI >= 6 at w = 2e6 (S4, sigma = 4) as chaotic.
"""

import math

import numpy as np

from ..system.contract import get_system
from .contract import FLI, LYAPUNOV, NONFINITE, OK, HookContext, Hooks, Indicator, masked

#: The neighbour is pulled back once its distance reaches this (Zhang et al. 2021).
PULL_BACK = 0.1
LN10 = math.log(10.0)


def neighbour_states(state, params, d0, system=None):
    """The neighbours' starts, the system's (``System.neighbour``; the paper's: r + d0 with
    p_theta re-solved on H = -1/2). Returns (neighbour (N, 5), ok (N,) bool)."""
    return get_system(system).neighbour(state, params, d0)


def make_hooks(ctx: HookContext) -> Hooks:
    """Branch-free hooks (every value may be W lanes): the pull-back is a select, the logarithm
    ``lanemath.log_pos`` (no libm call). Per step the carrier keeps the distance ratio d/d0 and
    its largest value since the last pull-back, and the FLI is read only where it is used (the
    history, ``stop_at_fli``, the end of the run; the sup-FLI once per launch):

        FLI(w)    = log_growth + log10(ratio)
        supFLI(w) = log_growth + log10(ratio_peak)

    The second is the largest FLI of the run exactly: log10 is monotone (checked for log_pos,
    tests/indicators/test_contract.py), every pull-back adds log10(d/d0) >= log10(0.1/d0) > 0 to
    log_growth, and within a stretch between pull-backs the ratio is below 0.1/d0 until the
    pull-back's own step, so no earlier stretch reaches the current log_growth."""
    from .._taichi import ti
    from ..integrators.lanemath import full_like, log_pos

    lg, rt, pk = ctx.offset, ctx.offset + 1, ctx.offset + 2  # columns: log_growth, ratio, ratio_peak

    @ti.func
    def distance4(a: ti.template(), b: ti.template()):
        """Euclidean distance in (r, theta, p_r, p_theta) (lanes: per lane)."""
        d2 = (a[0] - b[0]) * (a[0] - b[0])
        for c in ti.static(range(1, 4)):
            d2 += (a[c] - b[c]) * (a[c] - b[c])
        return ti.sqrt(d2)

    @ti.func
    def advance(y: ti.template(), aux: ti.template(), p: ti.template(), s, escape_radius: ti.f64):
        v = [full_like(y[0], 0.0) for _ in ti.static(range(4))]  # (no deviation vector: plain steps)
        code = ctx.classify(y, ctx.step(y, v, p, s), escape_radius)
        bn = ctx.step(aux, v, p, s)
        return ti.select(code == OK, ctx.classify(aux, bn, escape_radius), code)

    @ti.func
    def update(y: ti.template(), aux: ti.template(), acc: ti.template(), k, d0: ti.f64):
        d = distance4(y, aux)
        bad = ~(d < ti.math.inf) | (d == 0.0)
        pulled = (d >= PULL_BACK) & ~bad
        ratio = d / d0
        acc[lg] = ti.select(pulled, acc[lg] + log_pos(ratio) / LN10, acc[lg])
        for c in ti.static(range(4)):
            aux[c] = ti.select(pulled, y[c] + (aux[c] - y[c]) * (d0 / d), aux[c])
        # after a pull-back d = d0: ratio 1, log10(1) = 0 exactly, and the FLI is log_growth
        acc[rt] = ti.select(bad, acc[rt], ti.select(pulled, 1.0, ratio))
        acc[pk] = ti.select(bad, acc[pk], ti.select(pulled, 1.0, ti.max(acc[pk], ratio)))
        return ti.select(bad, NONFINITE, OK)

    @ti.func
    def fli(acc: ti.template()):
        return acc[lg] + log_pos(acc[rt]) / LN10

    @ti.func
    def peak(acc: ti.template()):
        return acc[lg] + log_pos(acc[pk]) / LN10

    @ti.func
    def history(acc: ti.template(), k, s):
        return ti.Vector([fli(acc)])

    return Hooks(advance=advance, update=update, fli=fli, peak=peak, history=history)


def finish(acc: dict, steps: np.ndarray, sigma: np.ndarray, ok: np.ndarray) -> dict:
    from ..integrators.lanemath import log_pos_np  # (with the kernel's logarithm; lanemath holds Taichi functions)

    w = steps * sigma
    with np.errstate(all="ignore"):
        value = acc["log_growth"] + log_pos_np(acc["ratio"]) / LN10  # = the kernel's fli(acc), bit for bit
        fli = masked(value, ok)
        lyapunov = masked(value * LN10 / np.abs(w), ok & (w != 0))
    return {"fli": fli, "lyapunov": lyapunov}


INDICATOR = Indicator(
    name="two-particle", role="carrier", columns=("log_growth", "ratio", "ratio_peak"), initial=(0.0, 1.0, 1.0),
    outputs=(FLI, LYAPUNOV),
    steps_per_step=2,
    make_hooks=make_hooks, finish=finish, start=neighbour_states, aux_width=5,
    summary="FLI from a neighbour orbit at distance d0, pulled back at d >= 0.1 (the paper's method)",
    citation="Zhang, Zhou, Liu & Wu, Universe 7, 488 (2021)")
