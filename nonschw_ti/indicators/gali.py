"""The generalised alignment indices GALI_2, GALI_3 and GALI_4 of four deviation vectors under
the exact tangent map (Ch. Skokos, T. C. Bountis & Ch. Antonopoulos, Physica D 231 (2007) 30):

    GALI_k(w) = |u_1 ^ ... ^ u_k|,   u_i = v_i / |v_i|

the volume of the parallelepiped of the first k unit vectors: the product of the first k
diagonal entries of R in their QR factorisation, found by modified Gram-Schmidt on a copy (a
product of norms resolves volumes down to rounding; the square root of the Gram determinant
would stop near 1e-8). The vectors themselves are only normalised, every step, so that they
align as the dynamics makes them (they are never orthogonalised).

On a regular orbit of this two-degree-of-freedom system GALI_2 stays away from 0 while GALI_3
and GALI_4 fall as powers of w (measured on Fig. 1's r0 = 15 up to w = 8e6: about w^-1 and w^-2;
Skokos et al. derive w^-2 and w^-4 as the asymptotic laws for generic vectors on a 2-torus); on
a chaotic one GALI_k falls as exp(-sum_{j<=k} (lambda_1 - lambda_j) w), to the rounding floor
(about 1e-14 for GALI_2). The vectors start as those of the spectrum: the unit vectors of (r, theta,
p_r, p_theta).

The stored outputs are the values at the end (or at the stop); the reading is GALI_2's, chaotic
below a threshold (1e-8, as SALI's: at any instant GALI_2 <= SALI <= sqrt(2) GALI_2, the two being
2 sin(phi/2) cos(phi/2) and 2 min(sin(phi/2), cos(phi/2)) for vectors at an angle phi).
"""

import numpy as np

from .contract import NONFINITE, OK, HookContext, Hooks, Indicator, Output, deviation_advance, gram_schmidt, masked
from .spectrum import start

#: GALI_2 .. GALI_4 at the end of the run (GALI_2 reads chaotic below 1e-8, as SALI).
GALIS = (Output("gali_2", "generalised alignment index GALI_2", "1", 105, chaotic="below", threshold=1e-8,
                since="0.3", history=True),
         Output("gali_3", "generalised alignment index GALI_3", "1", 106, since="0.3", history=True),
         Output("gali_4", "generalised alignment index GALI_4", "1", 107, since="0.3", history=True))


def make_hooks(ctx: HookContext) -> Hooks:
    from .._taichi import ti

    first = ctx.offset  # columns: gali_2, gali_3, gali_4
    orthonormalise = gram_schmidt(4)

    @ti.func
    def update(y: ti.template(), aux: ti.template(), acc: ti.template(), k, d0: ti.f64):
        """Normalise the four vectors; branch-free (lanes): a lane with a zero or non-finite norm
        keeps its vectors. (The volumes wait for ``refresh``.)"""
        bad = aux[0] != aux[0]  # (a lane-shaped mask: set where a norm is NaN)
        u = [aux[c] for c in ti.static(range(16))]
        for i in ti.static(range(4)):
            n2 = u[4 * i] * u[4 * i]
            for c in ti.static(range(1, 4)):
                n2 += u[4 * i + c] * u[4 * i + c]
            n = ti.sqrt(n2)
            bad = bad | ~(n < ti.math.inf) | (n == 0.0)
            for c in ti.static(range(4)):
                u[4 * i + c] = u[4 * i + c] / n
        for c in ti.static(range(16)):
            aux[c] = ti.select(bad, aux[c], u[c])
        return ti.select(bad, NONFINITE, OK)

    @ti.func
    def refresh(aux: ti.template(), acc: ti.template()):
        """GALI_2..4 of the (unit) vectors: the diagonal of R in their QR factorisation, by
        modified Gram-Schmidt on a copy; a product of norms keeps volumes down to rounding (a Gram
        determinant would stop at sqrt(eps)). Only where the kernel reads them: it costs as much
        as the normalisation (measured: 2.47 against 2.88e6 orbit-steps/s every step)."""
        q = [aux[c] for c in ti.static(range(16))]
        r = orthonormalise(q)  # (r[0] = 1: the vectors are unit)
        volume = r[1]
        for i in ti.static(range(1, 4)):
            if ti.static(i > 1):
                volume = volume * r[i]
            acc[first + i - 1] = volume

    @ti.func
    def value(acc: ti.template()):
        return acc[first]

    @ti.func
    def history(acc: ti.template(), k, s):
        return ti.Vector([acc[first], acc[first + 1], acc[first + 2]])

    return Hooks(advance=deviation_advance(ctx, 16), update=update, refresh=refresh, value=value, history=history)


def finish(acc: dict, steps: np.ndarray, sigma: np.ndarray, ok: np.ndarray) -> dict:
    return {out.name: masked(acc[out.name], ok & (steps > 0)) for out in GALIS}


INDICATOR = Indicator(
    name="gali", role="carrier", columns=tuple(out.name for out in GALIS), initial=(1.0, 1.0, 1.0), outputs=GALIS,
    make_hooks=make_hooks, finish=finish, start=start, lanes=4, aux_width=16,
    summary="GALI_2..4 of four deviation vectors under the exact tangent map (power-law decay when regular)",
    citation="Skokos, Bountis & Antonopoulos, Physica D 231 (2007) 30")
