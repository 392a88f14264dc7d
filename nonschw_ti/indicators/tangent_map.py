"""FLI, Lyapunov exponent and MEGNO from the exact tangent map of the splitting scheme.

A unit deviation vector tangent to H = -1/2 is carried by the exact Jacobians of the sub-flows
(the system's tangent maps), composed in the order of the scheme, renormalised every step with the
growth ln|v| accumulated (Froeschle, Lega & Gonczi, Celest. Mech. 67 (1997) 41):

    FLI(w) = sum_j log10 |v_j|,     lambda = (sum_j ln |v_j|) / w

and the discrete MEGNO (Cincotta, Giordano & Simo, Physica D 182 (2003) 151)

    Y_k = (2/k) sum_{j<=k} j ln(|v_j|/|v_{j-1}|),    <Y>_k = (1/k) sum_{j<=k} Y_j

which tends to 2 for quasi-periodic orbits, to 0 for stable periodic ones and grows like
lambda w / 2 for chaotic ones. No d0 to choose.
"""

import math

import numpy as np

from ..system.contract import get_system
from .contract import FLI, LYAPUNOV, NONFINITE, OK, HookContext, Hooks, Indicator, Output, deviation_advance, masked

LN10 = math.log(10.0)
#: The mean MEGNO <Y> (Cincotta, Giordano & Simo 2003): 2 for quasi-periodic orbits.
MEGNO = Output("megno", "mean MEGNO <Y>", "1", 18, history=True)


def tangent_start(state, params, system=None):
    """Unit deviation vectors tangent to the energy surface, along the two-particle
    neighbour's direction: (1, 0, 0, -H_r/H_pth) normalised; where |H_pth| is negligible, the
    projection of e_r onto the surface. Shape (N, 4). (In the coordinates (q1, q2, p1, p2) of
    ``system``, default the paper's: e_q1 with p2 adjusted.)"""
    grad = get_system(system).gradient(np.atleast_2d(state), params)
    v = np.zeros_like(grad)
    v[:, 0] = 1.0
    gnorm2 = np.sum(grad * grad, axis=-1)
    along = np.abs(grad[:, 3]) > 1e-6 * np.sqrt(gnorm2)
    with np.errstate(invalid="ignore", divide="ignore"):
        v[:, 3] = np.where(along, -grad[:, 0] / np.where(along, grad[:, 3], 1.0), 0.0)
        proj = v - (grad[:, 0] / gnorm2)[:, None] * grad
    v = np.where(along[:, None], v, proj)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def start(state, params, d0, system=None):
    """The companion of every orbit: its unit tangent deviation vector (N, 4)."""
    aux = tangent_start(state, params, system)
    return aux, np.ones(aux.shape[0], dtype=bool)


def make_hooks(ctx: HookContext) -> Hooks:
    from .._taichi import ti
    from ..integrators.lanemath import log_pos

    lg, s1, sy, fl, pk = (ctx.offset + j for j in range(5))  # log_growth, megno_s1, megno_sum_y, fli, fli_peak

    @ti.func
    def update(y: ti.template(), aux: ti.template(), acc: ti.template(), k, d0: ti.f64):
        """Renormalise and accumulate; branch-free (lanes), ``lanemath.log_pos`` for ln |v|."""
        nrm = ti.sqrt(aux[0] * aux[0] + aux[1] * aux[1] + aux[2] * aux[2] + aux[3] * aux[3])
        bad = ~(nrm < ti.math.inf) | (nrm == 0.0)
        dl = log_pos(nrm)
        kf = ti.cast(k, ti.f64)
        for c in ti.static(range(4)):
            aux[c] = ti.select(bad, aux[c], aux[c] / nrm)
        acc[lg] = ti.select(bad, acc[lg], acc[lg] + dl)
        acc[s1] = ti.select(bad, acc[s1], acc[s1] + kf * dl)
        acc[sy] = ti.select(bad, acc[sy], acc[sy] + 2.0 * acc[s1] / kf)
        acc[fl] = ti.select(bad, acc[fl], acc[lg] / LN10)
        acc[pk] = ti.max(acc[pk], acc[fl])  # (unchanged where bad: the largest FLI so far)
        return ti.select(bad, NONFINITE, OK)

    @ti.func
    def fli(acc: ti.template()):
        return acc[fl]

    @ti.func
    def peak(acc: ti.template()):
        return acc[pk]

    @ti.func
    def history(acc: ti.template(), k, s):
        return ti.Vector([acc[fl], acc[sy] / ti.cast(k, ti.f64)])

    return Hooks(advance=deviation_advance(ctx, 4), update=update, fli=fli, peak=peak, history=history)


def finish(acc: dict, steps: np.ndarray, sigma: np.ndarray, ok: np.ndarray) -> dict:
    w = steps * sigma
    with np.errstate(all="ignore"):
        return {"fli": masked(acc["fli"], ok), "lyapunov": masked(acc["log_growth"] / np.abs(w), ok & (w != 0)),
                "megno": masked(acc["megno_sum_y"] / steps, ok & (steps > 0))}


INDICATOR = Indicator(
    name="tangent", role="carrier", columns=("log_growth", "megno_s1", "megno_sum_y", "fli", "fli_peak"),
    outputs=(FLI, LYAPUNOV, MEGNO), make_hooks=make_hooks, finish=finish, start=start, aux_width=4,
    summary="FLI, lambda and MEGNO from the exact tangent map of the scheme (no d0)",
    citation="Froeschle, Lega & Gonczi, Celest. Mech. 67 (1997) 41; Cincotta, Giordano & Simo, Physica D 182 (2003) 151")
