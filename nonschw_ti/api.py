"""Python API: integrate one orbit or a batch, get numpy arrays and status codes back.

    >>> from nonschw_ti import Params, integrate
    >>> res = integrate(Params(), r0=[15.0, 50.0], scheme="S4", step=4.0, until=1e5)
    >>> res.max_dJ, res.status_labels

``integrate`` solves the initial states on H = -1/2 and calls ``propagate``, which advances
explicit states (any point of phase space) with the Taichi kernels.
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import time
from typing import Callable, Mapping, Sequence

import numpy as np

from . import physics, runtime
from .errors import NonschwError
from .physics import PARAM_NAMES, Params
from .schemes import Scheme, get_scheme
from .section import POINT_COLS, Section, SectionPoints
from .status import Status

#: Names that ``integrate(vary=...)`` accepts besides the parameters.
START_NAMES = ("r0", "theta0", "pr0")
#: Orbit-steps per thread handed to one kernel launch (about a second of work).
LAUNCH_WORK = 4_000_000
MAX_STEPS = 2**62
#: The two-particle neighbour is pulled back once its distance reaches this (Zhang et al. 2022).
PULL_BACK_DISTANCE = 0.1
#: Columns of ``OrbitResult.history``.
HISTORY_COLS = ("w", "tau", "dJ", "r", "theta", "p_r", "p_theta", "fli", "megno")


@dataclasses.dataclass(frozen=True)
class OrbitResult:
    """What a batch integration returns; arrays are indexed by orbit (shape (N,) or (N, ...)).

    Attributes:
        params: (N, 7) E, L, Q, k0, k1, k2, k3.   initial, state: (N, 5) r, theta, p_r, p_theta, tau.
        status: (N,) ``Status`` codes.            steps: (N,) steps taken; w = steps * sigma.
        max_dJ, final_dJ: (N,) max over checked steps and final |H + 1/2| (NaN if never started).
        history: with ``samples``: dict of (N, S) arrays w, tau, dJ, r, theta, p_r, p_theta,
            fli, megno (NaN past ``history_count``); row 0 is the start, the last row the final step.
        indicator: None, "two-particle" or "tangent"; fli, lyapunov (per unit w): (N,) with an
            indicator; megno: (N,) mean MEGNO <Y> with the tangent method. NaN where status != ok.
        section: ``SectionPoints`` when a ``Section`` was given.
    """

    params: np.ndarray
    initial: np.ndarray
    state: np.ndarray
    status: np.ndarray
    steps: np.ndarray
    sigma: np.ndarray
    max_dJ: np.ndarray
    final_dJ: np.ndarray
    history: dict | None
    history_count: np.ndarray | None
    scheme: str
    fused: bool
    arch: str
    threads: int
    wall_s: float
    indicator: str | None = None
    d0: float | None = None
    fli: np.ndarray | None = None
    lyapunov: np.ndarray | None = None
    megno: np.ndarray | None = None
    section: SectionPoints | None = None

    @property
    def n(self) -> int:
        return int(self.status.shape[0])

    @property
    def w(self) -> np.ndarray:
        return self.steps * self.sigma

    @property
    def ok(self) -> np.ndarray:
        return self.status == Status.OK

    @property
    def status_labels(self) -> list[str]:
        return [Status(int(c)).label for c in self.status]

    def final(self, name: str) -> np.ndarray:
        return self.state[:, physics.STATE_NAMES.index(name)]

    def summary(self, i: int = 0) -> dict:
        """The JSON summary of orbit ``i`` (keys as printed by ``nonschw-ti orbit --json``)."""
        y = self.state[i]
        return {
            "status": Status(int(self.status[i])).label,
            "steps": int(self.steps[i]),
            "w": float(self.w[i]),
            "max_dJ": float(self.max_dJ[i]),
            "final_dJ": float(self.final_dJ[i]),
            "final": {name: float(v) for name, v in zip(physics.STATE_NAMES, y)},
            "wall_s": float(self.wall_s),
        }


def _n_blocks(n: int, threads: int) -> int:
    """Blocks of 512 iterations to spread n orbits over: enough for every orbit, and at
    least 4 per thread (for balance) when there are that many orbits."""
    return max(-(-n // 512), min(n, 4 * threads))


def propagate(state, params, sigma, n_steps, *, scheme: str | Scheme = "S4", fused: bool = False,
              indicator: str | None = None, d0: float = 1e-8, aux=None, section: Section | None = None,
              samples: int | None = None, escape_radius: float = 1e5, dj_stride: int = 1,
              status=None, arch: str = "cpu", threads: int | None = None,
              progress: Callable[[int, int], None] | None = None, alpha: float = 0.0,
              until_tau=None, alpha_path: bool = False) -> OrbitResult:
    """Advance explicit states with the Taichi kernels.

    Args:
        state: (N, 5) r, theta, p_r, p_theta, tau.   params: (N, 7) or (7,).
        sigma: step in w, scalar or (N,) (negative steps integrate backwards).
        n_steps: steps per orbit, scalar or (N,).
        scheme: a registered composition (``nonschw_ti.schemes.SCHEMES``); fused: D..G as one
            flow with merged half-steps (same map to rounding, faster).
        indicator: None, "two-particle" (FLI from a neighbour at distance d0, the paper's
            method) or "tangent" (FLI, lambda and MEGNO from the exact tangent map).
        d0: the two-particle initial separation and pull-back distance (default 1e-8).
        aux: the neighbour states (N, 5) or deviation vectors (N, 4) to start from; default:
            ``physics.neighbour_states`` (r + d0, p_theta re-solved) or ``physics.tangent_start``.
        section: collect refined crossings of a Poincare ``Section``.
        samples: keep a strided history of about this many rows per orbit (plus the start).
        escape_radius: r beyond which an orbit is stopped as escaped.
        dj_stride: evaluate |H + 1/2| for max_dJ every this many steps (1 = every step).
        status: (N,) initial status codes; orbits not OK are not advanced.
        progress: called as progress(done, total) after every launch.
        alpha: the Sundman-type transformation d tau = (1 + h) r^alpha dw (0: the paper's).
        until_tau: stop each orbit once its proper time reaches this (scalar or (N,)); n_steps
            is then a cap. The two-particle FLI stops both orbits on the reference orbit's clock.
        alpha_path: use the alpha-flows even at alpha = 0 (for testing them against the paper's).
    """
    scheme = get_scheme(scheme) if isinstance(scheme, str) else scheme
    y = np.ascontiguousarray(np.array(state, dtype=np.float64, ndmin=2))
    n = y.shape[0]
    if y.shape != (n, 5):
        raise NonschwError(f"state has shape {y.shape}; expected (N, 5)")
    p = np.ascontiguousarray(np.broadcast_to(np.asarray(params, dtype=np.float64), (n, 7)))
    s = np.ascontiguousarray(np.broadcast_to(np.asarray(sigma, dtype=np.float64), (n,)))
    if not np.all(np.isfinite(s) & (s != 0.0)):
        raise NonschwError(f"step = {s[~(np.isfinite(s) & (s != 0.0))][0]!r} must be finite and non-zero")
    target = np.array(np.broadcast_to(np.asarray(n_steps, dtype=np.int64), (n,)), dtype=np.int64)  # written
    if np.any(target < 0) or np.any(target > MAX_STEPS):
        raise NonschwError(f"n_steps = {int(target.max())} out of range [0, 2^62]")
    if not (escape_radius > 2.0):
        raise NonschwError(f"escape_radius = {escape_radius!r} must be > 2")
    if int(dj_stride) < 1:
        raise NonschwError(f"dj_stride = {dj_stride!r} must be >= 1")
    if indicator not in (None, "two-particle", "tangent"):
        near = difflib.get_close_matches(str(indicator), ["two-particle", "tangent"], n=1, cutoff=0.0)
        raise NonschwError(f"unknown FLI method {indicator!r} (did you mean {near[0]!r}?); "
                           "allowed: two-particle, tangent")
    if indicator == "two-particle" and not (np.isfinite(d0) and 0.0 < d0 < PULL_BACK_DISTANCE):
        raise NonschwError(f"d0 = {d0!r} must be in (0, {PULL_BACK_DISTANCE:g})")
    try:
        alpha = float(alpha)
    except (TypeError, ValueError):
        raise NonschwError(f"alpha = {alpha!r} is not a number") from None
    if not (math.isfinite(alpha) and -4.0 <= alpha <= 4.0):
        raise NonschwError(f"alpha = {alpha!r} must lie in [-4, 4]")
    if until_tau is None:
        tau_end = np.full(n, np.inf)
    else:
        tau_end = np.array(np.broadcast_to(np.asarray(until_tau, dtype=np.float64), (n,)), dtype=np.float64)
        if not np.all(np.isfinite(tau_end) & (tau_end > 0)):
            raise NonschwError(f"until_tau = {until_tau!r} must be finite and > 0")
    st = np.zeros(n, np.int32) if status is None else np.array(status, dtype=np.int32)
    desc = runtime.ensure(arch, threads)
    from .kernels import orbit_kernel  # imports taichi: only once Taichi is initialised

    with np.errstate(all="ignore"):
        dj0 = physics.constraint_error(y, p)
        if indicator == "two-particle":
            if aux is None:
                aux, nb_ok = physics.neighbour_states(y, p, d0)
                st[(st == Status.OK) & ~nb_ok] = Status.FORBIDDEN
            aux = np.array(aux, dtype=np.float64).reshape(n, 5)
        elif indicator == "tangent":
            vec = physics.tangent_start(y, p) if aux is None else np.asarray(aux, dtype=np.float64)[:, :4]
            aux = np.zeros((n, 5))
            aux[:, :4] = vec
    if indicator is None:
        aux_arr, acc = np.zeros((1, 5)), np.zeros((1, 4))
    else:
        aux_arr, acc = np.ascontiguousarray(aux), np.zeros((n, 4))
    steps = np.zeros(n, np.int64)
    max_dj = np.where(st == Status.OK, dj0, np.nan)
    final_dj = max_dj.copy()
    total = int(target[st == Status.OK].sum())
    if samples is not None:
        samples = int(samples)
        if samples < 1:
            raise NonschwError(f"samples = {samples} must be >= 1")
        if until_tau is None:
            hist_stride, hist_dtau = max(1, -(-int(target.max(initial=0)) // samples)), 0.0
            cap = int(target.max(initial=0)) // hist_stride + 2  # start, strided rows, last step
        else:  # a row each time tau passes a multiple of until_tau / samples
            hist_stride, hist_dtau = 1, float(tau_end.max()) / samples
            cap = samples + 3
        hist = np.full((n, cap, len(HISTORY_COLS)), np.nan)
        hist[:, 0, 0] = 0.0
        hist[:, 0, 1] = y[:, 4]
        hist[:, 0, 2] = dj0
        hist[:, 0, 3:7] = y[:, :4]
        if indicator is not None:
            hist[:, 0, 7] = 0.0
        hist_count = np.where(st == Status.OK, 1, 0).astype(np.int32)
        hist[st != Status.OK] = np.nan
    else:
        hist_stride, hist_dtau, hist = 1, 0.0, np.zeros((1, 1, len(HISTORY_COLS)))
        hist_count = np.zeros(1, np.int32)
    if section is not None:
        sec = np.full((n, int(section.capacity), len(POINT_COLS)), np.nan)
        sec_count = np.zeros(n, np.int32)
        theta_s, direction, tol, max_iter = float(section.theta), float(section.direction), float(section.tol), int(section.max_iter)
    else:
        sec, sec_count = np.zeros((1, 1, len(POINT_COLS))), np.zeros(1, np.int32)
        theta_s, direction, tol, max_iter = math.pi / 2, 1.0, 1e-12, 1
    spread = desc["arch"] == "cpu"
    kernel = orbit_kernel(scheme, fused, indicator, section is not None, samples is not None, spread,
                          alpha=alpha, alpha_path=alpha_path)
    work = {None: 1, "two-particle": 2, "tangent": 2}[indicator]
    t0 = time.perf_counter()
    while True:
        live = (st == Status.OK) & (steps < target)
        n_live = int(live.sum())
        if n_live == 0:
            break
        n_launch = int(min(2**31 - 1, max(1000, LAUNCH_WORK * desc["threads"] // (n_live * work))))
        kernel(y, p, s, target, steps, st, max_dj, final_dj, aux_arr, acc, float(d0), sec, sec_count,
               theta_s, direction, tol, max_iter, hist, hist_count, hist_stride, hist_dtau, tau_end,
               n_launch, int(dj_stride), float(escape_radius), _n_blocks(n, desc["threads"]))
        if progress is not None:
            if until_tau is None:
                progress(int(steps.sum()), total)
            else:
                done = np.where(st == Status.OK, np.minimum(y[:, 4] / tau_end, 1.0), 1.0)
                progress(int(1000 * done.sum()), 1000 * n)
    wall = time.perf_counter() - t0
    history = None
    if samples is not None:
        history = {name: hist[:, :, c] for c, name in enumerate(HISTORY_COLS)}
    ok = st == Status.OK
    fli = lyap = megno = None
    if indicator is not None:
        w = steps * s
        with np.errstate(all="ignore"):
            fli = np.where(ok, acc[:, 3], np.nan)
            growth = acc[:, 0] if indicator == "tangent" else acc[:, 3] * math.log(10.0)
            lyap = np.where(ok & (w != 0), growth / np.abs(w), np.nan)
            if indicator == "tangent":
                megno = np.where(ok & (steps > 0), acc[:, 2] / steps, np.nan)
    return OrbitResult(params=p, initial=np.array(state, dtype=np.float64, ndmin=2), state=y, status=st,
                       steps=steps, sigma=s, max_dJ=max_dj, final_dJ=final_dj, history=history,
                       history_count=hist_count if samples is not None else None, scheme=scheme.name,
                       fused=bool(fused), arch=desc["arch"], threads=desc["threads"], wall_s=wall,
                       indicator=indicator, d0=float(d0) if indicator == "two-particle" else None,
                       fli=fli, lyapunov=lyap, megno=megno,
                       section=SectionPoints(sec, sec_count.astype(np.int64)) if section is not None else None)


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
            near = difflib.get_close_matches(name, PARAM_NAMES + START_NAMES, n=1, cutoff=0.0)
            raise NonschwError(f"unknown parameter {name!r} in vary (did you mean {near[0]!r}?)")
        if rows is not None and name in PARAM_NAMES:
            raise NonschwError(f"vary[{name!r}] needs a single Params base point")
        columns[name] = values
    arrays = {k: np.asarray(v, dtype=np.float64) for k, v in columns.items()}
    try:
        shaped = np.broadcast_arrays(*arrays.values())
    except ValueError:
        shapes = {k: a.shape for k, a in arrays.items() if a.ndim}
        raise NonschwError(f"per-orbit values do not broadcast together: {shapes}") from None
    flat = {k: a.ravel() for k, a in zip(arrays, shaped)}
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
              until_tau: float | None = None) -> OrbitResult:
    """Integrate orbits started on H = -1/2 (theta0, p_r0 given, p_theta > 0 solved for).

    Args:
        params: a base ``Params`` (with ``vary`` overriding any of E L Q k0..k3 r0 theta0 pr0
            per orbit, all broadcast together), or one ``Params`` per orbit.
        r0, theta0, pr0: start radius, polar angle and radial momentum (scalars or arrays).
        step: sigma, the step in w.  until: integrate to w = ceil(until/step) * step (default
            1e5), or until_tau: until each orbit's proper time reaches until_tau (exactly one).
        alpha: d tau = (1 + h) r^alpha dw (0, the default, is the paper's transformation).
        See ``propagate`` for the other arguments.
    Orbits with an invalid deformation (status ``INVALID``) or a forbidden start
    (``FORBIDDEN``; also when the two-particle neighbour's start is forbidden) are not
    advanced; their results are NaN.
    """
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
    state, status = physics.initial_states(p, r0a, theta0=th0, pr0=pr0a)
    if until is not None:
        n_steps = math.ceil(until / abs(step) - 1e-9)
    else:  # a cap: d tau/dw >= min over r in [2, escape_radius] of (1 + h) r^alpha
        g_min = physics.min_time_factor(p, float(alpha), escape_radius)
        n_steps = np.ceil(until_tau / (abs(step) * np.maximum(g_min, 1e-300))).astype(np.float64) + 2
        n_steps = np.minimum(n_steps, MAX_STEPS).astype(np.int64)
    if np.any(np.asarray(n_steps) > MAX_STEPS):
        raise NonschwError(f"until/step = {until / abs(step):g} steps is too many")
    return propagate(state, p, step, n_steps, scheme=scheme, fused=fused, indicator=indicator, d0=d0,
                     section=section, samples=samples, escape_radius=escape_radius, dj_stride=dj_stride,
                     status=status, arch=arch, threads=threads, progress=progress, alpha=alpha,
                     until_tau=until_tau)
