"""The smaller alignment index (SALI) of two deviation vectors under the exact tangent map
(Ch. Skokos, J. Phys. A 34 (2001) 10029):

    SALI(w) = min(|u1 + u2|, |u1 - u2|),    u_i = v_i / |v_i|

Both vectors start tangent to the energy surface H = -1/2 and orthogonal to each other, are
carried by the same Jacobians (the system's tangent maps: one Jacobian per sub-flow for both) and
are renormalised every step. On a regular orbit they stay apart in the torus' tangent space and
SALI fluctuates around a positive value; on a chaotic one both align with the most unstable
direction and SALI falls exponentially, as exp(-(lambda_1 - lambda_2) w), to the rounding floor.
The run keeps the current SALI and its least value; the stored output is the least value, the
reading "chaotic below the threshold" (Skokos uses 1e-8).
"""

import numpy as np

from ..system.contract import get_system
from .contract import NONFINITE, OK, HookContext, Hooks, Indicator, Output, deviation_advance, masked
from .tangent_map import tangent_start

#: The least SALI of the run (chaotic below a threshold such as 1e-8).
SALI = Output("sali", "smaller alignment index, least over the run", "1", 100, chaotic="below", threshold=1e-8,
              since="0.3", history=True)


def second_start(state, params, first, system=None):
    """A second unit deviation vector tangent to the energy surface and orthogonal to ``first``:
    e_theta projected onto the surface (orthogonal to grad H) and then off ``first``. (N, 4)."""
    grad = get_system(system).gradient(np.atleast_2d(state), params)
    v = np.zeros_like(grad)
    v[:, 1] = 1.0
    for w in (grad / np.linalg.norm(grad, axis=-1, keepdims=True), first):
        v = v - np.sum(v * w, axis=-1, keepdims=True) * w
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def start(state, params, d0, system=None):
    """The companions: two orthonormal deviation vectors tangent to H = -1/2, (N, 8)."""
    first = tangent_start(state, params, system)
    aux = np.concatenate([first, second_start(state, params, first, system)], axis=-1)
    return aux, np.all(np.isfinite(aux), axis=-1)


def make_hooks(ctx: HookContext) -> Hooks:
    from .._taichi import ti

    now, least = ctx.offset, ctx.offset + 1  # columns: sali, sali_min

    @ti.func
    def update(y: ti.template(), aux: ti.template(), acc: ti.template(), k, d0: ti.f64):
        """Renormalise both vectors and read SALI; branch-free (lanes)."""
        n1 = ti.sqrt(aux[0] * aux[0] + aux[1] * aux[1] + aux[2] * aux[2] + aux[3] * aux[3])
        n2 = ti.sqrt(aux[4] * aux[4] + aux[5] * aux[5] + aux[6] * aux[6] + aux[7] * aux[7])
        bad = ~(n1 < ti.math.inf) | ~(n2 < ti.math.inf) | (n1 == 0.0) | (n2 == 0.0)
        for c in ti.static(range(4)):
            aux[c] = ti.select(bad, aux[c], aux[c] / n1)
            aux[4 + c] = ti.select(bad, aux[4 + c], aux[4 + c] / n2)
        plus = aux[0] * 0.0
        minus = aux[0] * 0.0
        for c in ti.static(range(4)):
            plus += (aux[c] + aux[4 + c]) * (aux[c] + aux[4 + c])
            minus += (aux[c] - aux[4 + c]) * (aux[c] - aux[4 + c])
        value = ti.sqrt(ti.min(plus, minus))
        acc[now] = ti.select(bad, acc[now], value)
        acc[least] = ti.select(bad, acc[least], ti.min(acc[least], value))
        return ti.select(bad, NONFINITE, OK)

    @ti.func
    def value(acc: ti.template()):
        return acc[least]

    @ti.func
    def history(acc: ti.template(), k, s):
        return ti.Vector([acc[least]])

    return Hooks(advance=deviation_advance(ctx, 8), update=update, value=value, history=history)


def finish(acc: dict, steps: np.ndarray, sigma: np.ndarray, ok: np.ndarray) -> dict:
    return {"sali": masked(acc["sali_min"], ok & (steps > 0))}


INDICATOR = Indicator(
    name="sali", role="carrier", columns=("sali", "sali_min"), initial=(np.sqrt(2.0), np.sqrt(2.0)),
    outputs=(SALI,), make_hooks=make_hooks, finish=finish, start=start, lanes=4, aux_width=8,
    summary="SALI of two deviation vectors under the exact tangent map (-> 0 exponentially when chaotic)",
    citation="Ch. Skokos, J. Phys. A 34 (2001) 10029")
