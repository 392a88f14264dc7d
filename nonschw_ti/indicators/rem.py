"""The reversibility error method (REM) of Panichi, Ciotti & Turchetti, Commun. Nonlinear Sci.
Numer. Simul. 35 (2016) 53-68: integrate an orbit to T, then back to its start with the same
symmetric scheme (the step -sigma), and read the distance of the return to the start.

A symmetric composition (S2 and every scheme built of it, the S4 among them) is its own adjoint:
the step -sigma undoes the step sigma exactly in exact arithmetic, so the return misses the start
only by the rounding errors of the two runs, amplified by the flow: slowly (by a power of T) on a
regular orbit, exponentially on a chaotic one. The reading is

    REM = log10( |Phi_{-T}(Phi_T(x)) - x| / 2^-52 )

with |.| the Euclidean distance in the four phase-space coordinates (r, theta, p_r, p_theta; a
system's first four state columns), in units of the rounding unit 2^-52: the decades by which the
rounding errors have grown. It needs no companion orbit and no deviation vectors: its cost is two
plain runs, and it is independent of the FLI's neighbour and of d0. On the quick Fig. 6a points at
w = 2e6 (S4, sigma = 4) regular orbits read 7.0 - 7.7 and chaotic ones 16 - 17.3 (the return has
lost the start altogether); the default threshold 12 reads them as the two-particle FLI does.

The run is a driver (``Indicator.driver``): ``propagate`` hands it the whole call, and it makes two
plain runs. With ``until_tau`` the forward run stops each orbit on its proper-time clock and the
return takes the same number of steps back. It reads at the end only: no stop at the threshold,
no readings along the way (``[convergence] checkpoints``), no carrying on (``extend``), no section.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import NonschwError
from ..system import Status
from .contract import PLAIN, Indicator, Output

#: The rounding unit of float64 (2^-52): the REM is read in decades above it.
ROUNDING = 2.0 ** -52

REM = Output("rem", "reversibility error: log10 of the distance of the return to the start, in units of 2^-52",
             "1", 108, chaotic="above", threshold=12.0, since="0.4")


def distance4(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distance of the rows of ``a`` and ``b`` in their first four columns."""
    d = a[:, :4] - b[:, :4]
    return np.sqrt(np.sum(d * d, axis=1))


def run(propagate, state, params, sigma, n_steps, *, aux=None, section=None, stop_at=None, stop_at_fli=None,
        carry=None, progress=None, marks=None, **options):
    """``propagate(..., indicator="rem")``: the forward run, the return with -sigma for each orbit's
    own steps, and the REM of each orbit (NaN where either run did not end ok). The result is the
    forward run's (its end state, steps, w, |H + 1/2|), with the return's time added to ``wall_s``."""
    refused = [what for what, value in (("companion (aux)", aux), ("Poincare section", section),
                                        ("stop at the threshold", stop_at), ("stop at the threshold", stop_at_fli),
                                        ("carry from an earlier stop", carry),
                                        ("readings along the way (marks)", marks)) if value is not None]
    if refused:
        raise NonschwError(f"the REM reads once, at the end of the run and its return: it takes no {refused[0]}")
    start = np.array(state, dtype=np.float64, ndmin=2)

    def halves(k: int):  # (progress over both runs: the forward one, then the return)
        if progress is None:
            return None
        return lambda done, whole: progress(k * whole + done, 2 * whole)

    forward = propagate(start, params, sigma, n_steps, progress=halves(0), **options)
    back_options = {k: v for k, v in options.items() if k not in ("until_tau", "samples", "status")}
    back = propagate(forward.state, params, -np.asarray(sigma, dtype=np.float64), forward.steps, status=forward.status,
                     progress=halves(1), **back_options)
    ok = (forward.status == Status.OK) & (back.status == Status.OK)
    with np.errstate(all="ignore"):
        rem = np.where(ok, np.log10(np.maximum(distance4(back.state, start), np.finfo(np.float64).tiny) / ROUNDING),
                       np.nan)
    return dataclasses.replace(forward, outputs={"rem": rem}, indicator="rem", wall_s=forward.wall_s + back.wall_s,
                               build_s=forward.build_s + back.build_s)


INDICATOR = Indicator(
    name="rem", role="carrier", columns=(), outputs=(REM,), make_hooks=PLAIN.make_hooks,
    finish=lambda acc, steps, sigma, ok: {}, driver=run,
    summary="reversibility error: to T and back with the same symmetric scheme, the distance to the start",
    citation="Panichi, Ciotti & Turchetti, Commun. Nonlinear Sci. Numer. Simul. 35 (2016)")
