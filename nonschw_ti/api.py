"""Python API: integrate one orbit or a batch, get numpy arrays and status codes back.

    >>> from nonschw_ti import Params, integrate
    >>> res = integrate(Params(), r0=[15.0, 50.0], scheme="S4", step=4.0, until=1e5)
    >>> res.max_dJ, res.status_labels

``integrate`` solves the initial states on H = -1/2 and calls ``propagate``, which advances
explicit states (any point of phase space) with the Taichi kernels: the driver
(``engine.driver.drive``, its options one frozen ``RunOptions``) checks, builds and runs them.
``fast_lyapunov_indicator`` and ``poincare_section`` are ``integrate`` with the paper's defaults.
This module is the façade: the metric's front ends and the public names.
"""
from __future__ import annotations

import math
from typing import Callable, Mapping, Sequence

import numpy as np

from .engine.batch import STEP_TOLERANCE, whole_steps  # noqa: F401 (part of the API)
from .engine.driver import (BUILD_LOG, HISTORY_COLS, MAX_COUNT, MAX_STEPS, THRESHOLD_RANGES,  # noqa: F401 (the API's)
                            Carry, OrbitResult, RunOptions, check_buffers, check_lanes, drive, memory_limit,
                            threshold_problem)
from .engine.driver import _numbers
from .errors import NonschwError, did_you_mean
from .indicators.reading import FLI_THRESHOLD
from .indicators.section import Section
from .integrators.schemes import Scheme
from .system.contract import DEFAULT as SYSTEM_DEFAULT
from .system.contract import System, get_system
from .systems.deformed_schwarzschild import PARAM_NAMES, Params, initial_states, min_time_factor

#: Names that ``integrate(vary=...)`` accepts besides the parameters.
START_NAMES = ("r0", "theta0", "pr0")


def propagate(state, params, sigma, n_steps, *, scheme: str | Scheme = "S4", fused: bool = False,
              indicator: str | None = None, d0: float = 1e-8, aux=None, section: Section | None = None,
              samples: int | None = None, escape_radius: float = 1e5, dj_stride: int = 1,
              status=None, arch: str = "cpu", threads: int | None = None,
              progress: Callable[[int, int], None] | None = None, alpha: float = 0.0,
              until_tau=None, alpha_path: bool = False, lanes: int | None = None,
              stop_at_fli: float | None = None, stop_at: float | None = None,
              system: str | System | None = None, carry: Carry | None = None, marks=None) -> OrbitResult:
    """Advance explicit states with the Taichi kernels.

    Args:
        state: (N, 5) r, theta, p_r, p_theta, tau (a system's ``state_names``).   params: (N, 7) or (7,).
        sigma: step in w, scalar or (N,) (negative steps integrate backwards).   n_steps: per orbit, scalar or (N,).
        scheme: a registered composition (``nonschw_ti.SCHEMES``); fused: D..G as one flow (faster).
        indicator: None or a carrier of ``indicators.REGISTRY`` ("two-particle": the paper's FLI;
            "tangent", "sali", "gali", "spectrum", "rem"), with the observers it feeds (the sup-FLI).
        d0: the two-particle initial separation and pull-back distance (default 1e-8).
        aux: the companions to start from (neighbours (N, 5), deviation vectors); default: ``start``.
        section: collect refined crossings of a Poincare ``Section``.
        samples: keep a strided history of about this many rows per orbit (plus the start).
        escape_radius: r beyond which an orbit is stopped as escaped.
        dj_stride: evaluate |H + 1/2| for max_dJ every this many steps (1 = every step).
        status: (N,) initial status codes; orbits not OK are not advanced.
        progress: called as progress(done, total) after every launch.
        alpha: the Sundman-type transformation d tau = (1 + h) r^alpha dw (0: the paper's).
        until_tau: stop each orbit once its proper time reaches this (scalar or (N,)); n_steps is
            then a cap (the two-particle FLI: both orbits on the reference orbit's clock).
        alpha_path: use the alpha-flows even at alpha = 0 (for testing them against the paper's).
        lanes: orbits per CPU thread as SIMD lanes (1, 2, 4, 8; CUDA: 1); never changes a bit.
        stop_at: end an orbit once the output its indicator is read by reaches this value on
            its chaotic side (FLI >= it; SALI, GALI_2 <= it; ``Indicator.reads``): its steps
            say when, a time-to-chaos reading; None runs every orbit to its end.
        stop_at_fli: the same for an indicator read by its FLI (0.2's spelling).
        system: a registered system's name or a ``System`` (default: the paper's metric).
        carry: go on from a stop (``OrbitResult.carry``, with its end ``state``, ``aux``, ``status``):
            n_steps counts from the first start; bit for bit one run (tests/engine/test_carry.py).
        marks: keep every indicator output along the way, at these rising step counts (with
            ``until_tau``: proper times), each as a run stopped there reads (``at_marks``).
    """
    return drive(state, params, sigma, n_steps, RunOptions(
        scheme=scheme, fused=fused, indicator=indicator, d0=d0, aux=aux, section=section, samples=samples,
        escape_radius=escape_radius, dj_stride=dj_stride, status=status, arch=arch, threads=threads,
        progress=progress, alpha=alpha, until_tau=until_tau, alpha_path=alpha_path, lanes=lanes,
        stop_at_fli=stop_at_fli, stop_at=stop_at, system=system, carry=carry, marks=marks))


def _batch(params, r0, vary: Mapping[str, Sequence[float]] | None, theta0, pr0):
    """Broadcast a base point and per-orbit overrides into (N, 7) params and start arrays."""
    if isinstance(params, Params):
        rows = None
        columns = {name: getattr(params, name) for name in PARAM_NAMES}
    else:
        rows = [q.as_row() if isinstance(q, Params) else None for q in params]
        if not rows or any(r is None for r in rows):
            raise NonschwError("params must be a Params or a non-empty sequence of Params")
        columns = {"_orbit": np.arange(len(rows))}  # one Params per orbit: broadcast the starts against them
    columns.update(r0=r0, theta0=theta0, pr0=pr0)
    for name, values in (vary or {}).items():
        if name not in PARAM_NAMES + START_NAMES:
            raise NonschwError(f"unknown parameter {name!r} in vary{did_you_mean(name, PARAM_NAMES + START_NAMES)}")
        if rows is not None and name in PARAM_NAMES:
            raise NonschwError(f"vary[{name!r}] needs a single Params base point")
        columns[name] = values
    arrays = {k: _numbers(k, v) for k, v in columns.items()}
    try:
        shaped = np.broadcast_arrays(*arrays.values())
    except ValueError:
        shapes = {k: a.shape for k, a in arrays.items() if a.ndim}
        raise NonschwError(f"per-orbit values do not broadcast together: {shapes}") from None
    flat = {k: a.ravel() for k, a in zip(arrays, shaped)}
    if flat["r0"].size == 0:
        empty = next(k for k, a in arrays.items() if a.size == 0)
        raise NonschwError(f"{empty} is empty: no orbit to integrate")
    if rows is not None:
        if flat["_orbit"].size != len(rows):
            raise NonschwError(f"{len(rows)} Params but {flat['_orbit'].size} starts")
        p = np.stack(rows)[flat["_orbit"].astype(np.int64)]
    else:
        p = np.stack([flat[k] for k in PARAM_NAMES], axis=-1)
    bad = ~np.isfinite(p)
    if bad.any():
        i, c = np.argwhere(bad)[0]
        raise NonschwError(f"{PARAM_NAMES[c]} = {p[i, c]!r} is not finite")
    if np.any(p[:, 0] <= 0):
        raise NonschwError(f"E = {p[p[:, 0] <= 0, 0][0]!r} must be positive")
    return p, flat["r0"], flat["theta0"], flat["pr0"]


def integrate(params: Params | Sequence[Params] = Params(), r0=15.0, *, vary=None,
              theta0=math.pi / 2, pr0=0.0, scheme: str | Scheme = "S4", step: float = 1.0,
              until: float | None = None, samples: int | None = None, fused: bool = False,
              indicator: str | None = None, d0: float = 1e-8, section: Section | None = None,
              escape_radius: float = 1e5, dj_stride: int = 1, arch: str = "cpu",
              threads: int | None = None, progress=None, alpha: float = 0.0,
              until_tau: float | None = None, lanes: int | None = None,
              stop_at_fli: float | None = None, stop_at: float | None = None,
              system: str | System | None = None, state=None) -> OrbitResult:
    """Integrate orbits started on H = -1/2 (theta0, p_r0 given, p_theta > 0 solved for).

    With ``system`` (another registered system than the paper's): orbits of that system from
    ``state`` (N, 4) or (N, 5), its phase coordinates (the clock starts at 0), and ``params`` a
    mapping of its parameters by name (missing ones: ``System.params_for``) or an (N, k) array;
    ``until`` is then in the system's time (there is no time transformation).

    Args:
        params: a base ``Params`` (with ``vary`` overriding any of E L Q k0..k3 r0 theta0 pr0
            per orbit, all broadcast together), or one ``Params`` per orbit.
        r0, theta0, pr0: start radius, polar angle and radial momentum (scalars or arrays).
        step: sigma, the step in w.  until: integrate to w = n * step, n = ceil(until/step) but for
            rounding (``whole_steps``) (default 1e5), or until_tau: until each orbit's proper time reaches until_tau (exactly one).
        alpha: d tau = (1 + h) r^alpha dw (0, the default, is the paper's transformation).
        See ``propagate`` for the other arguments.
    Orbits with an invalid deformation (status ``INVALID``) or a forbidden start
    (``FORBIDDEN``; also when the two-particle neighbour's start is forbidden) are not
    advanced; their results are NaN.
    """
    if system is not None and get_system(system).name != SYSTEM_DEFAULT:
        return _integrate_system(get_system(system), params, state, vary=vary, step=step, until=until,
                                 until_tau=until_tau, scheme=scheme, samples=samples, fused=fused,
                                 indicator=indicator, d0=d0, section=section, escape_radius=escape_radius,
                                 dj_stride=dj_stride, arch=arch, threads=threads, progress=progress, alpha=alpha,
                                 lanes=lanes, stop_at_fli=stop_at_fli, stop_at=stop_at)
    if state is not None:
        raise NonschwError("state = ... starts orbits of another system (system = ...); the paper's are started "
                           "from r0, theta0 and pr0")
    if until is not None and until_tau is not None:
        raise NonschwError("give either until (in w) or until_tau (in proper time), not both")
    if until is None and until_tau is None:
        until = 1e5
    try:
        step = float(step)
        until = None if until is None else float(until)
        until_tau = None if until_tau is None else float(until_tau)
    except (TypeError, ValueError):
        raise NonschwError(f"step = {step!r}, until = {until!r} and until_tau = {until_tau!r} must be numbers") from None
    if not (math.isfinite(step) and step != 0.0):
        raise NonschwError(f"step = {step!r} must be finite and non-zero")
    if until is not None and not (math.isfinite(until) and until >= 0.0):
        raise NonschwError(f"until = {until!r} must be finite and >= 0")
    if until_tau is not None and not (math.isfinite(until_tau) and until_tau > 0.0):
        raise NonschwError(f"until_tau = {until_tau!r} must be finite and > 0")
    p, r0a, th0, pr0a = _batch(params, r0, vary, theta0, pr0)
    state, status = initial_states(p, r0a, theta0=th0, pr0=pr0a)
    if until is not None:
        if not until / abs(step) <= MAX_STEPS:
            raise NonschwError(f"until/step = {until / abs(step):g} steps is too many (at most 2^62)")
        n_steps = whole_steps(until, step)
    else:  # a cap: d tau/dw >= min over r in [2, escape_radius] of (1 + h) r^alpha
        g_min = min_time_factor(p, float(alpha), escape_radius)
        n_steps = np.ceil(until_tau / (abs(step) * np.maximum(g_min, 1e-300))).astype(np.float64) + 2
        if np.any(n_steps > MAX_STEPS):  # (as a spec refuses it: such a run would never end)
            raise NonschwError(f"until_tau = {until_tau:g} at step {step:g} can take more than 2^62 steps "
                               f"(d tau/dw reaches {float(np.min(g_min)):.3g}); use a larger step or a shorter run")
        n_steps = n_steps.astype(np.int64)
    if np.any(np.asarray(n_steps) > MAX_STEPS):
        raise NonschwError(f"until/step = {until / abs(step):g} steps is too many")
    return propagate(state, p, step, n_steps, scheme=scheme, fused=fused, indicator=indicator, d0=d0,
                     section=section, samples=samples, escape_radius=escape_radius, dj_stride=dj_stride,
                     status=status, arch=arch, threads=threads, progress=progress, alpha=alpha,
                     until_tau=until_tau, lanes=lanes, stop_at_fli=stop_at_fli, stop_at=stop_at)


def _integrate_system(system: System, params, state, *, vary, step, until, until_tau, **options) -> OrbitResult:
    """``integrate`` for another system: explicit starts, its own parameters, its own time."""
    if vary is not None:
        raise NonschwError(f"vary = ... varies the paper's parameters; give {system.name}'s per orbit in params")
    if state is None:
        raise NonschwError(f"{system.name} starts from state = (N, 4) phase coordinates "
                           f"({', '.join(system.state_names[:4])})")
    y = np.array(state, dtype=np.float64, ndmin=2)
    if y.ndim != 2 or y.shape[1] not in (4, 5):
        raise NonschwError(f"state has shape {y.shape}; expected (N, 4) or (N, 5)")
    y = np.concatenate([y[:, :4], np.zeros((y.shape[0], 1))], axis=1)
    if isinstance(params, Params):
        if params != Params():
            raise NonschwError(f"params: {system.name} takes its own parameters ({', '.join(system.param_names)}), "
                               "not the paper's Params")
        params = {}  # (integrate's default: the system's own defaults)
    p = system.params_for(y, dict(params)) if isinstance(params, Mapping) else system.params_array(params, y.shape[0])
    if until is not None and until_tau is not None:
        raise NonschwError("give either until or until_tau (both are the system's time), not both")
    span = 1e5 if until is None and until_tau is None else until if until is not None else until_tau
    try:
        step, span = float(step), float(span)
    except (TypeError, ValueError):
        raise NonschwError(f"step = {step!r} and until = {span!r} must be numbers") from None
    if not (math.isfinite(step) and step != 0.0):
        raise NonschwError(f"step = {step!r} must be finite and non-zero")
    if not (math.isfinite(span) and span > 0.0):
        raise NonschwError(f"until = {span!r} must be finite and > 0")
    if not span / abs(step) <= MAX_STEPS:
        raise NonschwError(f"until/step = {span / abs(step):g} steps is too many (at most 2^62)")
    n_steps = whole_steps(span, step) + (2 if until_tau is not None else 0)
    return propagate(y, p, step, n_steps, system=system, until_tau=until_tau, **options)


def fast_lyapunov_indicator(params: Params, r0, *, method: str = "two-particle", d0: float = 1e-8,
                            until: float | None = 2e6, step: float = 4.0, scheme: str = "S4", **kwargs) -> OrbitResult:
    """FLI, lambda, sup-FLI (and MEGNO for ``method="tangent"``) of the orbits started at ``r0``.

    Defaults are the paper's: S4, sigma = 4, w = 2e6, d0 = 1e-8; the paper reads FLI >= 6
    (``FLI_THRESHOLD``) as chaotic. Other keyword arguments go to ``integrate`` (vary, theta0,
    pr0, samples, fused, section, alpha, until_tau, arch, threads, ...); with ``until_tau`` pass
    ``until=None``. Indicators of orbits whose status is not ok are NaN.
    """
    return integrate(params, r0, indicator=method, d0=d0, until=until, step=step, scheme=scheme, **kwargs)


def poincare_section(params: Params, r0, *, section: Section = Section(), until: float | None = 1e6,
                     step: float = 4.0, scheme: str = "S4", **kwargs) -> OrbitResult:
    """Refined crossings of ``section`` (default theta = pi/2 upwards) for orbits started at r0.

    The points are in ``result.section`` (``SectionPoints``: r, p_r, w, tau, dJ, theta, p_theta).
    """
    return integrate(params, r0, section=section, until=until, step=step, scheme=scheme, **kwargs)


__all__ = ["FLI_THRESHOLD", "HISTORY_COLS", "OrbitResult", "fast_lyapunov_indicator", "integrate",
           "poincare_section", "propagate"]
