"""The Lyapunov spectrum: all four exponents of the exact tangent map by repeated QR (Benettin,
Galgani, Giorgilli & Strelcyn, Meccanica 15 (1980) 9).

Four deviation vectors start as the unit vectors of (r, theta, p_r, p_theta), are carried by the
same Jacobians (the system's tangent maps: one per sub-flow for all four) and after every step are
orthonormalised by modified Gram-Schmidt, in order; the logarithms of the four norms before
normalisation accumulate, and

    lambda_i = (sum_steps ln |u_i|) / w,        lambda_1 >= lambda_2 >= lambda_3 >= lambda_4 (as w grows)

For this symplectic map they pair as lambda_1 + lambda_4 = lambda_2 + lambda_3 = 0, and the flow
direction and the energy make lambda_2 = lambda_3 = 0: a chaotic orbit shows lambda_1 > 0, a
regular one a lambda_1 that falls like ln(w)/w.
"""

import numpy as np

from .contract import NONFINITE, OK, HookContext, Hooks, Indicator, Output, deviation_advance, gram_schmidt, masked

#: The four exponents (per unit w, as ``lyapunov``).
EXPONENTS = tuple(Output(f"lyapunov_{i + 1}", f"Lyapunov exponent {i + 1} of 4 (QR), per unit w", "1/M", 101 + i,
                         since="0.3", history=True) for i in range(4))


def start(state, params, d0, system=None):
    """The companions: the unit vectors of (r, theta, p_r, p_theta), (N, 16)."""
    n = np.atleast_2d(state).shape[0]
    return np.tile(np.eye(4).ravel(), (n, 1)), np.ones(n, dtype=bool)


def make_hooks(ctx: HookContext) -> Hooks:
    from .._taichi import ti
    from ..integrators.lanemath import log_pos

    first = ctx.offset  # columns: the four log sums
    orthonormalise = gram_schmidt(4)

    @ti.func
    def update(y: ti.template(), aux: ti.template(), acc: ti.template(), k, d0: ti.f64):
        """Modified Gram-Schmidt of the four vectors, in order, and the log of each norm;
        branch-free (lanes): a lane with a zero or non-finite norm keeps its vectors."""
        u = [aux[c] for c in ti.static(range(16))]
        norms = orthonormalise(u)
        bad = ~(norms[0] < ti.math.inf) | (norms[0] == 0.0)
        for i in ti.static(range(1, 4)):
            bad = bad | ~(norms[i] < ti.math.inf) | (norms[i] == 0.0)
        for c in ti.static(range(16)):
            aux[c] = ti.select(bad, aux[c], u[c])
        for i in ti.static(range(4)):
            acc[first + i] = ti.select(bad, acc[first + i], acc[first + i] + log_pos(norms[i]))
        return ti.select(bad, NONFINITE, OK)

    @ti.func
    def history(acc: ti.template(), k, s):
        w = ti.abs(ti.cast(k, ti.f64) * s)
        return ti.Vector([acc[first + i] / w for i in ti.static(range(4))])

    return Hooks(advance=deviation_advance(ctx, 16), update=update, history=history)


def finish(acc: dict, steps: np.ndarray, sigma: np.ndarray, ok: np.ndarray) -> dict:
    w = np.abs(steps * sigma)
    with np.errstate(all="ignore"):
        return {out.name: masked(acc[f"log_sum_{i + 1}"] / w, ok & (w != 0)) for i, out in enumerate(EXPONENTS)}


INDICATOR = Indicator(
    name="spectrum", role="carrier", aliases=("lyapunov_spectrum", "lyapunov-spectrum"), columns=tuple(f"log_sum_{i + 1}" for i in range(4)), outputs=EXPONENTS,
    make_hooks=make_hooks, finish=finish, start=start, lanes=4, aux_width=16,
    summary="all four Lyapunov exponents of the exact tangent map (QR, modified Gram-Schmidt every step)",
    citation="Benettin, Galgani, Giorgilli & Strelcyn, Meccanica 15 (1980) 9")
