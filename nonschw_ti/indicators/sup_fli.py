"""The sup-FLI: the largest FLI reached over the run (Froeschle, Lega & Gonczi, Celest. Mech.
67 (1997) 41 define the FLI as the supremum of log |v| up to time t).

    supFLI(w) = max_{w' <= w} FLI(w')          (FLI(0) = 0, so supFLI >= 0)

The paper's reading is the FLI at one instant, and for a regular orbit that value swings with
the orbit's phase (Fig. 1's regular orbit reads 2.6 at w = 2e6 but -0.04 at 1e6); the supremum
does not. An observer: it runs with either FLI method and settles, at the end of every launch,
on the carrier's ``peak`` (the largest FLI so far, which each carrier keeps without a logarithm
per step).
"""

import numpy as np

from .contract import HookContext, Hooks, Indicator, Output, masked

#: The largest FLI of the run (in journals since 0.2).
SUP_FLI = Output("sup_fli", "largest FLI over the run", "1", 26, chaotic="above", threshold=6.0, since="0.2")


def make_hooks(ctx: HookContext) -> Hooks:
    from .._taichi import ti

    col = ctx.offset

    @ti.func
    def settle(acc: ti.template(), peak):
        acc[col] = ti.max(acc[col], peak)

    return Hooks(settle=settle)


def finish(acc: dict, steps: np.ndarray, sigma: np.ndarray, ok: np.ndarray) -> dict:
    return {"sup_fli": masked(acc["sup_fli"], ok)}


INDICATOR = Indicator(
    name="sup-fli", role="observer", columns=("sup_fli",), outputs=(SUP_FLI,), requires=("fli",),
    make_hooks=make_hooks, finish=finish,
    summary="the largest FLI reached over the run (insensitive to the phase of a regular orbit)",
    citation="Froeschle, Lega & Gonczi, Celest. Mech. 67 (1997) 41")
