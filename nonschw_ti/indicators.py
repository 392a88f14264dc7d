"""Chaos indicators on top of the batch kernels: FLI (two-particle or tangent map), the
Lyapunov exponent, MEGNO and Poincare sections.

Definitions (Zhang et al. 2022 for the two-particle FLI; Froeschle, Lega & Gonczi, Celest.
Mech. 67 (1997) 41 for the FLI; Cincotta, Giordano & Simo, Physica D 182 (2003) 151 for MEGNO):

- two-particle FLI: a neighbour started at r0 + d0 with p_theta re-solved on H = -1/2 is stepped
  with the same scheme; d is the Euclidean distance in (r, theta, p_r, p_theta); whenever
  d >= 0.1 the neighbour is pulled back along the separation to distance d0 and log10(d/d0) is
  accumulated. FLI(w) = accumulated + log10(d(w)/d0).
- tangent FLI: a unit deviation vector tangent to H = -1/2 is carried by the exact tangent map
  of the scheme and renormalised every step; FLI(w) = sum of log10 growth factors.
- Lyapunov exponent (per unit w): lambda = ln(10) FLI(w) / w.
- MEGNO (tangent only): Y_k = (2/k) sum_{j<=k} j ln(|v_j|/|v_{j-1}|), <Y>_k = (1/k) sum_{j<=k} Y_j;
  <Y> -> 2 for quasi-periodic orbits, -> 0 for stable periodic ones, grows ~ lambda w / 2 for
  chaotic ones.

The paper reads an orbit as chaotic when FLI >= 6 at w = 2e6 (S4, sigma = 4).
"""
from __future__ import annotations

import math

import numpy as np

from .api import OrbitResult, integrate
from .physics import Params
from .section import Section

#: The paper's reading: FLI >= 6 at w = 2e6 (S4, sigma = 4) means chaotic.
FLI_THRESHOLD = 6.0
METHODS = ("two-particle", "tangent")


def fast_lyapunov_indicator(params: Params, r0, *, method: str = "two-particle", d0: float = 1e-8,
                            until: float | None = 2e6, step: float = 4.0, scheme: str = "S4", **kwargs) -> OrbitResult:
    """FLI, lambda (and MEGNO for ``method="tangent"``) of the orbits started at ``r0``.

    Defaults are the paper's: S4, sigma = 4, w = 2e6, d0 = 1e-8. Other keyword arguments go to
    ``integrate`` (vary, theta0, pr0, samples, fused, section, alpha, until_tau, arch, threads, ...);
    with ``until_tau`` pass ``until=None``.
    Indicators of orbits whose status is not ok are NaN.
    """
    return integrate(params, r0, indicator=method, d0=d0, until=until, step=step, scheme=scheme, **kwargs)


def poincare_section(params: Params, r0, *, section: Section = Section(), until: float | None = 1e6,
                     step: float = 4.0, scheme: str = "S4", **kwargs) -> OrbitResult:
    """Refined crossings of ``section`` (default theta = pi/2 upwards) for orbits started at r0.

    The points are in ``result.section`` (``SectionPoints``: r, p_r, w, tau, dJ, theta, p_theta).
    """
    return integrate(params, r0, section=section, until=until, step=step, scheme=scheme, **kwargs)


def classify(fli: np.ndarray, threshold: float = FLI_THRESHOLD) -> np.ndarray:
    """'chaotic' where FLI >= threshold, 'regular' below, 'n/a' where the FLI is NaN."""
    fli = np.asarray(fli, dtype=np.float64)
    return np.where(np.isnan(fli), "n/a", np.where(fli >= threshold, "chaotic", "regular"))


def log_w_slope(w: np.ndarray, fli: np.ndarray) -> float:
    """Least-squares slope of FLI against log10 w (about 1 for a regular orbit's linear
    growth of deviations, unbounded for a chaotic one)."""
    keep = (w > 0) & np.isfinite(fli)
    return float(np.polyfit(np.log10(w[keep]), fli[keep], 1)[0]) if keep.sum() >= 2 else math.nan
