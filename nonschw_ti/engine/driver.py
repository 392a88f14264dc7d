"""The kernel driver: explicit states advanced by the Taichi kernels, their checks and results.

``drive(state, params, sigma, n_steps, options)`` checks every argument (one-line
``NonschwError``s), allocates the kernel's arrays, builds (or reuses) the kernel for its
``KernelConfig``, runs the launches (``batch.run_launches``) and turns the status codes and
accumulators into an ``OrbitResult``. ``RunOptions`` is the frozen record of a run's options;
``nonschw_ti.api.propagate`` is the public call, with the same options as keywords. Nothing here
names a system: the run takes the ``System`` its options give (default: ``contract.DEFAULT``).
"""
from __future__ import annotations

import dataclasses
import inspect
import math
import time
from typing import Callable

import numpy as np

from .. import compat, indicators, xarray_io
from ..errors import NonschwError
from ..indicators import section as section_event
from ..indicators.section import Section, SectionPoints
from ..indicators.two_particle import PULL_BACK
from ..integrators.schemes import SCHEMES, Scheme, get_scheme
from ..system import Status
from ..system.contract import MAX_PARAMS, System, get_system
from . import batch, history, runtime
from .kernel import ARRAYS as KERNEL_ARRAYS
from .kernel import KernelConfig, accumulator_start, launch_options, orbit_kernel
from .kernel import describe as describe_kernel
from .kernel import is_built as kernel_built
from .kernel import mark_built

MAX_STEPS = batch.MAX_STEPS
#: The largest per-orbit count of section points or history rows (32-bit counters in the kernels).
MAX_COUNT = 2**31 - 1
#: Columns of ``OrbitResult.history``.
HISTORY_COLS = history.HISTORY_COLS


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
            indicator; megno: (N,) mean MEGNO <Y> with the tangent method; sup_fli: (N,) the
            largest FLI over the run (``indicators.sup_fli``). NaN where status != ok.
        outputs: every indicator output by name (the four above and those of any other
            registered indicator).
        section: ``SectionPoints`` when a ``Section`` was given.
        wall_s: seconds of the stepping; build_s: seconds spent building and loading the kernel
            first (0 when this process had built it already).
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
    build_s: float = 0.0
    indicator: str | None = None
    d0: float | None = None
    outputs: dict = dataclasses.field(default_factory=dict)
    section: SectionPoints | None = None
    system: "str | System | None" = None  # the system the orbits belong to (``contract.get_system``; None: DEFAULT)
    aux: np.ndarray | None = None  # (N, aux_width) the indicator's companion at the end (neighbour, vectors)
    acc: np.ndarray | None = None  # (N, width) the indicators' accumulators at the end (``Carry``)
    at_marks: dict | None = None  # with ``marks``: every indicator output at each mark, {name: (N, K)}

    def carry(self) -> "Carry":
        """What ``propagate(..., carry=)`` needs, with ``state`` and ``aux``, to go on from where this
        run stopped, bit for bit as one longer run."""
        return Carry(acc=self.acc, steps=self.steps, max_dj=self.max_dJ, final_dj=self.final_dJ)

    @property
    def fli(self) -> np.ndarray | None:
        return self.outputs.get("fli")

    @property
    def lyapunov(self) -> np.ndarray | None:
        return self.outputs.get("lyapunov")

    @property
    def megno(self) -> np.ndarray | None:
        return self.outputs.get("megno")

    @property
    def sup_fli(self) -> np.ndarray | None:
        return self.outputs.get("sup_fli")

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
        """The final value of the state column ``name`` (the system's ``state_names``) per orbit."""
        return self.state[:, get_system(self.system).state_names.index(name)]

    def summary(self, i: int = 0) -> dict:
        """The JSON summary of orbit ``i`` (keys as printed by ``nonschw-ti orbit --json``)."""
        y = self.state[i]
        return {
            "status": Status(int(self.status[i])).label,
            "steps": int(self.steps[i]),
            "w": float(self.w[i]),
            "max_dJ": float(self.max_dJ[i]),
            "final_dJ": float(self.final_dJ[i]),
            "final": {name: float(v) for name, v in zip(get_system(self.system).state_names, y)},
            "wall_s": float(self.wall_s),
            "build_s": float(self.build_s),
        }

    def to_xarray(self):
        """The result as an ``xarray.Dataset`` on an ``orbit`` dimension, with NaN-padded samples
        and section points (``nonschw_ti.xarray_io``; needs the ``xarray`` extra)."""
        return xarray_io.result_to_xarray(self)


@dataclasses.dataclass(frozen=True)
class Carry:
    """The counters and accumulators of a run that stopped, for ``propagate(carry=)`` to go on
    from (with the run's end ``state``, ``aux`` and ``status``; ``OrbitResult.carry``): the
    indicators' accumulators (N, width), the steps taken (N,), the largest and the last
    |H + 1/2| (N,). ``n_steps`` then counts from the first start: the run goes on to it."""

    acc: np.ndarray | None
    steps: np.ndarray
    max_dj: np.ndarray
    final_dj: np.ndarray


def _check_alpha(alpha, system: System) -> float:
    """alpha as a float, checked by the system's ``alpha_problem`` (the metric: in the range its
    alpha-flows are tested over); a system without a time transformation takes 0 only."""
    try:
        alpha = float(alpha)
    except (TypeError, ValueError):
        raise NonschwError(f"alpha = {alpha!r} is not a number") from None
    problem = system.alpha_problem(alpha) if system.has_alpha and system.alpha_problem is not None else None
    if problem:
        raise NonschwError(f"alpha = {problem}")
    return alpha


def _numbers(name: str, values, ndmin: int = 0) -> np.ndarray:
    """``values`` as a float64 array, or one line naming ``name`` (not numpy's ValueError)."""
    try:
        return np.array(values, dtype=np.float64, ndmin=ndmin)
    except (TypeError, ValueError):
        raise NonschwError(f"{name} must be numbers (an array of floats), not {type(values).__name__}") from None


def _whole_numbers(name: str, values) -> np.ndarray:
    """``values`` as an int64 array of whole numbers (10.5 steps or a status 0.5 is refused, not cut)."""
    try:
        exact = np.asarray(values)
    except (TypeError, ValueError):
        exact = None
    if exact is not None and (exact.dtype.kind in "iu" or exact.dtype == bool) and exact.dtype != np.uint64:
        return exact.astype(np.int64)  # (integers as they are: above 2^53 a float would round them)
    a = _numbers(name, values)
    if not np.all(np.isfinite(a) & (a == np.round(a))):
        bad = float(a[~(np.isfinite(a) & (a == np.round(a)))].ravel()[0])
        raise NonschwError(f"{name} = {bad!r} is not a whole number")
    if np.any(np.abs(a) > 2.0**63 - 1024):
        raise NonschwError(f"{name} = {a.ravel()[np.argmax(np.abs(a.ravel()))]:g} is too large")
    return a.astype(np.int64)


def _per_orbit(name: str, a: np.ndarray, shape: tuple) -> np.ndarray:
    """``a`` broadcast to ``shape`` (one row per orbit), or one line naming both shapes."""
    try:
        return np.broadcast_to(a, shape)
    except ValueError:
        raise NonschwError(f"{name} has shape {a.shape}; expected {shape[1:] or '()'} or one per orbit, "
                           f"{shape}") from None


def _status_codes(status, n: int) -> np.ndarray:
    """The initial status codes, (N,), each a ``Status`` (0 ok to run)."""
    if status is None:
        return np.zeros(n, np.int32)
    codes = np.array(_per_orbit("status", _whole_numbers("status", status), (n,)), dtype=np.int64)
    known = np.isin(codes, [int(c) for c in Status])
    if not known.all():
        raise NonschwError(f"status = {int(codes[~known][0])} is not a status code "
                           f"({', '.join(f'{int(c)} {c.label}' for c in Status)})")
    return codes.astype(np.int32)


def _run_arrays(state, params, sigma, n_steps, until_tau, system: System) -> tuple:
    """Contiguous float64 copies: state (N, 5), params (N, 7), sigma (N,), target steps (N,), tau_end (N,)."""
    y = np.ascontiguousarray(_numbers("state", state, ndmin=2))
    n = y.shape[0]
    if y.ndim != 2 or y.shape != (n, 5):
        raise NonschwError(f"state has shape {y.shape}; expected (N, 5)")
    if n == 0:
        raise NonschwError("state holds no orbit (shape (0, 5)); give at least one")
    p = _numbers("params", params)
    if p.ndim and p.shape[-1] != MAX_PARAMS:
        p = system.params_array(p)
    p = np.ascontiguousarray(_per_orbit("params", p, (n, MAX_PARAMS)))
    s = np.ascontiguousarray(_per_orbit("sigma", _numbers("sigma", sigma), (n,)))
    if not np.all(np.isfinite(s) & (s != 0.0)):
        raise NonschwError(f"step = {s[~(np.isfinite(s) & (s != 0.0))][0]!r} must be finite and non-zero")
    target = np.array(_per_orbit("n_steps", _whole_numbers("n_steps", n_steps), (n,)), dtype=np.int64)  # written
    if np.any(target < 0) or np.any(target > MAX_STEPS):
        raise NonschwError(f"n_steps = {int(target.max())} out of range [0, 2^62]")
    if until_tau is None:
        tau_end = np.full(n, np.inf)
    else:
        tau_end = np.array(_per_orbit("until_tau", _numbers("until_tau", until_tau), (n,)), dtype=np.float64)
        if not np.all(np.isfinite(tau_end) & (tau_end > 0)):
            raise NonschwError(f"until_tau = {until_tau!r} must be finite and > 0")
    return y, p, s, target, tau_end


def memory_limit() -> int:
    """Bytes a run may allocate for its buffers: half the memory available now (Linux
    /proc/meminfo), or 8 GiB where that cannot be read."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024 // 2
    except (OSError, ValueError, IndexError):
        pass
    return 8 << 30


def check_buffers(n: int, samples, target: np.ndarray, section: Section | None, until_tau,
                  columns: int = len(HISTORY_COLS)) -> None:
    """Refuse, before allocating, history (of ``columns`` columns) and section buffers that cannot
    fit (one line naming the value and the limit); section and history counts are 32-bit in the
    kernels."""
    limit = memory_limit()
    if section is not None:
        if int(section.capacity) > MAX_COUNT:
            raise NonschwError(f"section capacity = {section.capacity} must be <= {MAX_COUNT}")
        need = n * int(section.capacity) * 7 * 8
        if need > limit:
            raise NonschwError(f"section capacity = {section.capacity} needs {need / 2**30:.3g} GiB for {n} orbits; "
                               f"the limit here is {limit / 2**30:.3g} GiB (half the available memory)")
    if samples is not None:
        rows = int(samples) + 3 if until_tau is not None else min(int(samples), int(target.max(initial=0))) + 2
        if rows > MAX_COUNT:
            raise NonschwError(f"samples = {samples} must be <= {MAX_COUNT}")
        need = n * rows * columns * 8
        if need > limit:
            raise NonschwError(f"samples = {samples} needs {need / 2**30:.3g} GiB of history for {n} orbits; "
                               f"the limit here is {limit / 2**30:.3g} GiB (half the available memory)")


def check_lanes(lanes, arch: str, per_thread: float | None = None, most: int | None = None) -> int:
    """The lane count for ``arch`` (None: ``runtime.default_lanes`` for ``per_thread`` orbits per
    thread, at most ``most``: the indicator's ``Indicator.lanes``), checked: one of runtime.LANES;
    CUDA: 1."""
    if lanes is None:
        lanes = runtime.default_lanes(arch, per_thread, most)
    if isinstance(lanes, bool) or not isinstance(lanes, (int, np.integer)) or int(lanes) not in runtime.LANES:
        raise NonschwError(f"lanes = {lanes!r} must be one of {', '.join(map(str, runtime.LANES))}")
    if arch != "cpu" and int(lanes) != 1:
        raise NonschwError(f"lanes = {lanes} is for the CPU; --arch {arch} runs one orbit per thread (lanes = 1)")
    return int(lanes)


#: The thresholds that read anything, by how an output reads: an FLI starts at 0 and a regular
#: orbit's grows about one per decade of w (at or below 0 every orbit reads chaotic); SALI and
#: GALI_2 are alignments of unit vectors, about 1 apart and falling by decades when chaotic
#: (at or below 0 none reads chaotic, at 1 nearly all).
THRESHOLD_RANGES = {"above": (0.0, math.inf), "below": (0.0, 1.0)}


def threshold_problem(output, value) -> str | None:
    """Why ``value`` is no threshold for ``output`` (an ``indicators.Output`` with a reading), or None."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        return f"{value!r} is not a number"
    lo, hi = THRESHOLD_RANGES[output.chaotic]
    if not math.isfinite(value):
        return f"{value!r} must be a finite value of {output.name}"
    if not lo < value < hi:
        where = f"> {lo:g}" if math.isinf(hi) else f"in ({lo:g}, {hi:g})"
        return f"{value!r} must be {where} for {output.name} (it reads chaotic {output.chaotic} the threshold)"
    return None


def _check_stop(stop_at_fli, stop_at, carrier) -> float:
    """The threshold of the carrier's reading at which an orbit ends (inf: never): ``stop_at``
    for any carrier with a reading (``Indicator.reads``), ``stop_at_fli`` (0.2's spelling) for
    one read by its FLI."""
    if stop_at_fli is not None and stop_at is not None:
        raise NonschwError("give either stop_at or stop_at_fli (its spelling for the FLI), not both")
    if stop_at_fli is None and stop_at is None:
        return math.inf
    if stop_at_fli is not None:
        compat.used("stop_at_fli")
    name, given = ("stop_at_fli", stop_at_fli) if stop_at is None else ("stop_at", stop_at)
    reads = carrier.reads
    if reads is None or (name == "stop_at_fli" and reads.name != "fli"):
        readers = [r.name for r in indicators.REGISTRY.values() if r.role == "carrier" and r.reads is not None
                   and (name == "stop_at" or r.reads.name == "fli")]
        raise NonschwError(f"{name} needs an indicator {'read by its FLI' if name == 'stop_at_fli' else 'with a reading'}"
                           f" (indicator = {' or '.join(map(repr, readers))})")
    problem = threshold_problem(reads, given)
    if problem:
        raise NonschwError(f"{name} = {problem}")
    return float(given)


def _check_options(indicator, d0, escape_radius, dj_stride, samples) -> None:
    if not (escape_radius > 2.0):
        raise NonschwError(f"escape_radius = {escape_radius!r} must be > 2")
    if int(dj_stride) < 1:
        raise NonschwError(f"dj_stride = {dj_stride!r} must be >= 1")
    indicators.carrier(indicator)  # unknown names: one line with the nearest method
    if indicator == "two-particle" and not (np.isfinite(d0) and 0.0 < d0 < PULL_BACK):
        raise NonschwError(f"d0 = {d0!r} must be in (0, {PULL_BACK:g})")
    if samples is not None and int(samples) < 1:
        raise NonschwError(f"samples = {int(samples)} must be >= 1")


def _section_plane(section: Section | None, system: System, transformed: bool) -> float | None:
    """The value of the section's plane: ``section.at``, else ``section.theta`` on a system whose
    plane is theta (the paper's metric), else the system's ``section_at`` (a theta given to a
    system without one is refused). Refuses a time transformation (``transformed``) on a system
    without one."""
    if transformed and not system.has_alpha:
        raise NonschwError(f"alpha: the system {system.name} has no time transformation (alpha = 0 only)")
    if section is None or section.at is not None:
        return None if section is None else float(section.at)
    if system.state_names[system.section_plane] == "theta":
        return float(section.theta)
    if float(section.theta) != math.pi / 2:
        raise NonschwError(f"section theta = {section.theta!r}: {system.name} has no theta; its plane is "
                           f"{system.state_names[system.section_plane]} = at (default {system.section_at:g})")
    return float(system.section_at)


def _system_argument(carrier, system: System) -> dict:
    """``{"system": system}`` for a carrier whose ``start`` takes it (the shipped ones); nothing
    for one written for the paper's metric alone (0.2's contract), which then runs on it only."""
    params = inspect.signature(carrier.start).parameters
    if "system" in params or any(q.kind is q.VAR_KEYWORD for q in params.values()):
        return {"system": system}
    compat.used("start_without_system")
    if system is not get_system():
        raise NonschwError(f"the indicator {carrier.name}'s start takes no system: it runs on "
                           f"{get_system().name} only, not on {system.name}")
    return {}


def _companions(plan, y, p, status, d0, aux, system: System) -> tuple[np.ndarray, np.ndarray]:
    """The carrier's companion states (N, aux_width) and the accumulators at their start (N, width);
    orbits whose companion cannot start (a forbidden neighbour) get status FORBIDDEN. Dummies
    without one. Given companions keep their first aux_width columns (deviation vectors may come
    as (N, 5), as 0.1 took them)."""
    carrier, width = plan.carrier, plan.width
    if carrier.start is None:
        return np.zeros((1, 1)), np.zeros((1, max(1, width)))
    n = y.shape[0]
    with np.errstate(all="ignore"):
        if aux is None:
            aux, ok = carrier.start(y, p, d0, **_system_argument(carrier, system))
            status[(status == Status.OK) & ~ok] = Status.FORBIDDEN
        else:
            aux = _numbers("aux", aux, ndmin=2)
            if aux.ndim != 2 or aux.shape[0] != n or aux.shape[1] < carrier.aux_width:
                raise NonschwError(f"aux has shape {aux.shape}; {carrier.name} takes ({n}, {carrier.aux_width}), "
                                   "one row per orbit")
            if aux.shape[1] > carrier.aux_width:
                compat.used("wide_companions")
            aux = aux[:, :carrier.aux_width]
    aux = np.array(aux, dtype=np.float64).reshape(n, carrier.aux_width)
    return np.ascontiguousarray(aux), accumulator_start(plan, n)


def _start_arrays(plan, y, p, st, d0, aux, system: System, carry: Carry | None = None) -> tuple:
    """|H + 1/2| (the system's ``energy_error``) at the start, the companions and accumulators
    (``_companions``), and the step counts, largest and final error that the kernel carries (NaN
    for orbits not ok); with ``carry`` the accumulators and counters of a run that stopped."""
    with np.errstate(all="ignore"):
        dj0 = system.energy_error(y, p)
    aux_arr, acc = _companions(plan, y, p, st, d0, aux, system)
    if carry is not None:
        return (dj0, aux_arr, *_carried(carry, acc, y.shape[0], plan.carrier.start is None))
    max_dj = np.where(st == Status.OK, dj0, np.nan)
    return dj0, aux_arr, acc, np.zeros(y.shape[0], np.int64), max_dj, max_dj.copy()


def _carried(carry: Carry, acc: np.ndarray, n: int, dummy: bool) -> tuple:
    """(accumulators, steps, max |H + 1/2|, final |H + 1/2|) of ``carry``, checked against the run's
    own shapes (``acc``: the accumulators the run's plan starts from; ``dummy``: the plan keeps none)."""
    if carry.acc is None and not dummy:
        raise NonschwError("carry holds no accumulators, but the indicator keeps some: carry the run's own")
    out = [acc if dummy else np.ascontiguousarray(_numbers("carry.acc", carry.acc, ndmin=2))]
    if out[0].shape != acc.shape:
        raise NonschwError(f"carry.acc has shape {out[0].shape}; this indicator keeps {acc.shape}")
    steps = np.array(_per_orbit("carry.steps", _whole_numbers("carry.steps", carry.steps), (n,)), dtype=np.int64)
    if np.any(steps < 0) or np.any(steps > MAX_STEPS):
        raise NonschwError(f"carry.steps = {int(steps.max())} out of range [0, 2^62]")
    out.append(steps)
    for name in ("max_dj", "final_dj"):
        out.append(np.array(_per_orbit(f"carry.{name}", _numbers(f"carry.{name}", getattr(carry, name)), (n,)),
                            dtype=np.float64))
    return tuple(out)


def _indicator_outputs(plan, acc, steps, sigma, ok) -> dict:
    """The finished outputs (fli, lyapunov, megno, sup_fli) of the carrier and its observers."""
    out: dict = {}
    for row, offset in plan.layout:
        cols = {name: acc[:, offset + j] for j, name in enumerate(row.columns)}
        out.update(row.finish(cols, steps, sigma, ok))
    return out


def _progress_report(progress, until_tau, y, st, steps, target, tau_end):
    """A callable reporting (done, total) to ``progress`` after each launch (None without one)."""
    if progress is None:
        return None
    total = int(target[st == Status.OK].sum())
    n = y.shape[0]

    def report():
        if until_tau is None:
            progress(int(steps.sum()), total)
        else:
            done = np.where(st == Status.OK, np.minimum(y[:, 4] / tau_end, 1.0), 1.0)
            progress(int(1000 * done.sum()), 1000 * n)
    return report


BUILD_LOG = runtime.BUILD_LOG


def _build(config: KernelConfig, zero_launch: Callable[[], None]) -> float:
    """Build and load ``config``'s kernel on its first use in this process (Taichi's front end,
    then its offline cache or LLVM) by a launch over no orbit, reported on ``BUILD_LOG``;
    returns the seconds it took (0 once built)."""
    if kernel_built(config):
        return 0.0
    what = describe_kernel(config)
    BUILD_LOG.info("building kernel: %s", what, extra={"phase": "start", "kernel": what})
    t0 = time.perf_counter()
    zero_launch()
    seconds = time.perf_counter() - t0
    mark_built(config)
    BUILD_LOG.info("built kernel: %s in %.2f s", what, seconds, extra={"phase": "done", "kernel": what,
                                                                     "seconds": seconds})
    return seconds


def _start_status(y: np.ndarray, p: np.ndarray, status: np.ndarray, system: System) -> np.ndarray:
    """The given status, with the orbits that cannot start set apart by the system's
    ``start_status`` (the paper's: a non-finite number is ``NONFINITE``, a deformation with
    1 + h <= 0 somewhere in r >= 2 ``INVALID``): such orbits are not advanced, rather than read as
    captured by the first step."""
    status = status.copy()
    ok = status == Status.OK
    status[ok] = system.start_status(y[ok], p[ok])
    return status


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """The options of one run (``api.propagate`` documents each); their defaults are the API's."""

    scheme: "str | Scheme" = "S4"
    fused: bool = False
    indicator: str | None = None
    d0: float = 1e-8
    aux: "np.ndarray | None" = None
    section: Section | None = None
    samples: int | None = None
    escape_radius: float = 1e5
    dj_stride: int = 1
    status: "np.ndarray | None" = None
    arch: str = "cpu"
    threads: int | None = None
    progress: "Callable[[int, int], None] | None" = None
    alpha: float = 0.0
    until_tau: "float | np.ndarray | None" = None
    alpha_path: bool = False
    lanes: int | None = None
    stop_at_fli: float | None = None
    stop_at: float | None = None
    system: "str | System | None" = None
    carry: "Carry | None" = None
    marks: "np.ndarray | None" = None

    def keywords(self) -> dict:
        """{option: value}, as the keywords of a run."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


def drive(state, params, sigma, n_steps, options: RunOptions = RunOptions()) -> OrbitResult:
    """Advance explicit states ``state`` (N, state width) with parameters ``params`` by ``n_steps``
    steps of ``sigma`` each, with ``options``: the checks, the kernel, the launches and the result
    (the module doc)."""
    return _advance(state, params, sigma, n_steps, **options.keywords())


def _driven(call: dict) -> OrbitResult:
    """A run's call (its arguments, as ``locals()`` holds them on entry) handed to the
    driver of its indicator (``Indicator.driver``: the REM), which makes its own plain runs
    (``propagate``-like: keywords of ``RunOptions``)."""
    driver = indicators.carrier(call.pop("indicator")).driver

    def plain(state, params, sigma, n_steps, **options):
        return drive(state, params, sigma, n_steps, RunOptions(**options))

    return driver(plain, call.pop("state"), call.pop("params"), call.pop("sigma"), call.pop("n_steps"), **call)


def _advance(state, params, sigma, n_steps, *, scheme: str | Scheme, fused: bool, indicator: str | None, d0: float,
             aux, section: Section | None, samples: int | None, escape_radius: float, dj_stride: int, status,
             arch: str, threads: int | None, progress: Callable[[int, int], None] | None, alpha: float, until_tau,
             alpha_path: bool, lanes: int | None, stop_at_fli: float | None, stop_at: float | None,
             system: str | System | None, carry: Carry | None, marks) -> OrbitResult:
    """One run with every option of ``RunOptions`` as a keyword (``drive``; ``api.propagate``
    documents them): the defaults are RunOptions' alone."""
    if indicators.carrier(indicator).driver is not None:  # (read from whole runs: the REM)
        return _driven(dict(locals()))
    system = get_system(system)
    scheme = _scheme(scheme)
    y, p, s, target, tau_end = _run_arrays(state, params, sigma, n_steps, until_tau, system)
    _check_options(indicator, d0, escape_radius, dj_stride, samples)
    plan = indicators.plan(indicator)
    columns = history.columns(plan.rows)
    check_buffers(y.shape[0], samples, target, section, until_tau, len(columns))
    alpha, n = _check_alpha(alpha, system), y.shape[0]
    at = _section_plane(section, system, alpha != 0.0 or alpha_path)
    st = _start_status(y, p, _status_codes(status, n), system)
    desc = runtime.ensure(arch, threads)
    lanes = check_lanes(lanes, desc["arch"], n / desc["threads"], plan.carrier.lanes)
    stop_value = _check_stop(stop_at_fli, stop_at, plan.carrier)
    dj0, aux_arr, acc, steps, max_dj, final_dj = _start_arrays(plan, y, p, st, d0, aux, system, carry)
    hist = history.allocate(None if samples is None else int(samples), y, dj0, st, target, tau_end,
                            until_tau is not None, plan.carrier.has_fli, len(columns))
    sec = section_event.allocate(section, n, at)
    mk = _mark_arrays(marks, until_tau, n, plan.width)
    config = KernelConfig(scheme=scheme, fused=bool(fused), indicator=indicator, section=section is not None,
                          history=samples is not None, spread=desc["arch"] == "cpu", lanes=lanes,
                          stop_at_threshold=math.isfinite(stop_value),
                          system=system.kernel_for(alpha=alpha, alpha_path=bool(alpha_path)), marks=mk["count"],
                          marks_in_tau=until_tau is not None)
    kernel = orbit_kernel(config)

    per_orbit = {"state": y, "params": p, "sigma": s, "target": target, "steps": steps, "status": st,
                 "max_dj": max_dj, "final_dj": final_dj, "aux": aux_arr, "acc": acc, "tau_end": tau_end,
                 **{name: mk[name] for name in MARK_OUTPUTS}}
    shared = {"sec": sec["sec"], "sec_count": sec["sec_count"], "hist": hist["hist"], "hist_count": hist["hist_count"],
              "marks": mk["marks"]}
    launch = _launcher(kernel, per_orbit, shared, n, lanes, desc["threads"],
                       _settings(d0, sec, hist, dj_stride, escape_radius, stop_value))
    build_s = _build(config, lambda: launch(0, np.zeros(1, np.int32), run=False))

    t0 = time.perf_counter()
    batch.run_launches(launch, st, steps, target, desc["threads"], 1 if indicator is None else 2,
                       _progress_report(progress, until_tau, y, st, steps, target, tau_end))
    wall = time.perf_counter() - t0
    outputs = _indicator_outputs(plan, acc, steps, s, st == Status.OK) if indicator is not None else {}
    rows = {name: hist["hist"][:, :, c] for c, name in enumerate(columns)} if samples is not None else None
    return OrbitResult(
        params=p, initial=np.array(state, dtype=np.float64, ndmin=2), state=y, status=st, steps=steps, sigma=s,
        max_dJ=max_dj, final_dJ=final_dj, history=_named_by(system, rows),
        history_count=hist["hist_count"] if samples is not None else None, scheme=scheme.name, fused=bool(fused),
        arch=desc["arch"], threads=desc["threads"], wall_s=wall, build_s=build_s, indicator=indicator,
        d0=float(d0) if indicator == "two-particle" else None, outputs=outputs,
        section=(SectionPoints(sec["sec"], sec["sec_count"].astype(np.int64), system.section_names)
                 if section is not None else None), system=system,
        **({} if plan.carrier.start is None else {"aux": aux_arr, "acc": acc}),
        at_marks=_at_marks(plan, mk, acc, steps, s, st) if mk["count"] else None)


def _launcher(kernel, per_orbit: dict, shared: dict, n: int, lanes: int, threads: int, settings: dict):
    """``launch(n_launch, order, run=True)``: one kernel launch over the live orbits ``order``, packed
    by groups of W lanes (the padding repeats the last one with no steps to do) and written back;
    ``run=False``: a launch over no group, which builds and loads the kernel and changes nothing.
    ``shared``: the arrays that are not per orbit (section and history buffers, the marks)."""
    def launch(n_launch: int, order: np.ndarray, run: bool = True) -> None:
        rows = batch.pad_order(order, lanes)
        padded_target = per_orbit["target"][rows]
        padded_target[order.size:] = per_orbit["steps"][rows[order.size:]]
        g = {name: batch.group(padded_target if name == "target" else a[rows] if a.shape[0] == n else a, lanes)
             for name, a in per_orbit.items()}
        n_groups = rows.size // lanes if run else 0
        arrays = {**g, **shared, "orbit": batch.group(rows, lanes)}
        kernel(n_groups, *(arrays[name] for name in KERNEL_ARRAYS),
               launch_options(**settings, n_launch=n_launch, n_blocks=batch.blocks_for(n_groups, threads)))
        for name in ("state", "target", "steps", "status", "max_dj", "final_dj", "aux", "acc", *MARK_OUTPUTS):
            if run and per_orbit[name].shape[0] == n:
                batch.unpack(per_orbit[name], order, g[name])
    return launch


#: The largest step count a mark may have (the kernel compares step counts with marks as float64,
#: exact up to 2^53; an i64 mark array written in the step loop cost 30 % of the step, measured).
MARK_STEPS = 2**53


#: The per-orbit arrays of the readings along the way (``kernel.make_marks``), written by the kernel.
MARK_OUTPUTS = ("snap", "snap_steps", "marks_taken", "mark_next")


def _mark_arrays(marks, until_tau, n: int, width: int) -> dict:
    """The kernel's arrays of the marks (``propagate(marks=)``): "marks" (the K marks, proper times
    with ``until_tau``, else step counts, as float64, and an entry K that no run reaches), the
    per-orbit arrays (MARK_OUTPUTS) and "count" K; one-entry dummies without marks."""
    if marks is None:
        return {"count": 0, "marks": np.array([np.inf]), "snap": np.zeros((1, 1, 1)),
                "snap_steps": np.zeros((1, 1), np.int64), "marks_taken": np.zeros(1, np.int32),
                "mark_next": np.array([np.inf])}
    values = _numbers("marks", marks, ndmin=1)
    if values.ndim != 1 or values.size == 0 or not np.all(np.isfinite(values) & (values >= 0)) \
            or np.any(np.diff(values) <= 0):
        raise NonschwError(f"marks = {marks!r} must be rising finite values >= 0, at least one")
    if until_tau is None:
        steps = _whole_numbers("marks", marks).reshape(-1)
        if np.any(steps > MARK_STEPS):
            raise NonschwError(f"marks = {int(steps.max())} steps: at most 2^53 (the kernel compares them as float64)")
        values = steps.astype(np.float64)
    k = values.size
    return {"count": k, "marks": np.append(values, np.inf), "snap": np.full((n, k, max(1, width)), np.nan),
            "snap_steps": np.zeros((n, k), np.int64), "marks_taken": np.zeros(n, np.int32),
            "mark_next": np.full(n, values[0])}


def _at_marks(plan, mk: dict, acc, steps, sigma, status) -> dict:
    """Every indicator output at each mark, {name: (N, K)}: as the kernel kept it where the orbit
    reached the mark, and its end reading where it did not (it stopped, at the threshold or the
    step cap, or failed before it: the run stopped at that mark ends as it does)."""
    snap, taken = mk["snap"], mk["marks_taken"]
    out: dict = {}
    for c in range(mk["count"]):
        reached = taken > c
        at = _indicator_outputs(plan, np.where(reached[:, None], snap[:, c, :acc.shape[1]], acc),
                                np.where(reached, mk["snap_steps"][:, c], steps), sigma,
                                reached | (status == Status.OK))
        for name, values in at.items():
            out.setdefault(name, np.empty((steps.size, mk["count"])))[:, c] = values
    return out


def _scheme(scheme) -> Scheme:
    scheme = get_scheme(scheme) if isinstance(scheme, str) else scheme
    if not isinstance(scheme, Scheme):
        raise NonschwError(f"scheme = {scheme!r} must be a scheme name ({', '.join(SCHEMES)}) or a Scheme")
    return scheme


def _settings(d0, sec: dict, hist: dict, dj_stride, escape_radius, stop_value) -> dict:
    """A launch's scalar settings but its steps and blocks (``kernel.LaunchOptions``)."""
    return dict(d0=float(d0), theta_s=sec["theta_s"], direction=sec["direction"], sec_tol=sec["tol"],
                sec_iter=sec["max_iter"], hist_stride=hist["stride"], hist_dtau=hist["dtau"],
                dj_stride=int(dj_stride), escape_radius=float(escape_radius), stop_at=float(stop_value))


def _named_by(system: System, rows: dict | None) -> dict | None:
    """History columns with the system's state names (the kernel's are ``history.STATE_COLS``)."""
    if rows is None:
        return rows
    rename = dict(zip(history.STATE_COLS, system.state_names))
    return {rename.get(name, name): v for name, v in rows.items()}
