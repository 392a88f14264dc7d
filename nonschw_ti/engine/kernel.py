"""Kernel assembly: W orbits per thread as SIMD lanes, many steps per launch, indicators as hooks.

``orbit_kernel(config)`` builds (once, then cached) the kernel for a ``KernelConfig``: the
scheme's step from the system's Taichi side (``config.system``: the paper's flows or the
alpha-flows, another system's parts, each through ``integrators.composer``), an indicator carrier
and its observers (``indicators``), and optionally the Poincare section event and the history.
Each thread carries a group of ``config.lanes`` = W orbits: every state component, parameter,
sigma, step count and status is a ti.Vector of W lanes (W = 1: plain f64, the scalar kernel), and
the flows and hooks are branch-free, so LLVM packs the lanes into SIMD instructions. The kernel's
orbit arrays hold the launch's live orbits by groups of W (``lane_types``; packed and unpacked by
``batch.group`` / ``batch.unpack`` around each launch of ``batch.run_launches``), and it advances
each by up to ``n_launch`` steps of its own sigma, until its own target step count, proper time or
the threshold of its indicator's reading:

    for each step:  code = carrier.advance        (step every lane's orbit and companion; classify)
                    |H + 1/2| every dj_stride steps, at recorded rows and at the launch's end
                    code = carrier.update         (renormalise, accumulate)
                    per-step observers (if any: they read the carrier's fli)
                    a lane whose step failed, or that is done, keeps its last good state (selects)
                    carrier.refresh (readings costly to keep: GALI's volumes) where they are read
                    lane by lane: section event, history row, a stop that ends the orbit
    at the launch's end: settling observers read the carrier's peak (the sup-FLI)

With ``config.marks`` = K > 0 the kernel also keeps each orbit's readings along the way: at the
first accepted step whose proper time (``marks_in_tau``) or step count reaches marks[c], the
accumulators as a run ending there would hold them (a copy, refreshed and settled) and the step
count go to snap[orbit, c] and snap_steps[orbit, c]; ``marks_taken`` counts the marks an orbit has
passed and ``mark_next`` holds its next one. A run stopped at each mark reads the same, bit for
bit, so readings along the way cost no second run (``api.propagate(marks=)``).

Kernels only compute and write status codes; ``nonschw_ti.api`` turns codes into results and
errors. A lane count never changes a result (tests/engine/test_lanes.py).

CPU thread mapping: Taichi 1.7 hands each CPU thread blocks of 512 consecutive loop iterations,
so a batch of <= 512 groups on ``range(n)`` would run on one thread. With ``spread`` the loop
runs over 512 * n_blocks iterations and iteration j handles group (j % 512) * n_blocks + j // 512
(``batch.orbit_of``): block b holds groups b, b + n_blocks, ..., and the blocks are shared out
among the threads.
"""

import dataclasses
import inspect
import types

import numpy as np

from .. import indicators
from .._taichi import ti
from ..indicators import section as section_event
from ..indicators.contract import NONFINITE, OK, HookContext
from ..integrators.schemes import Scheme
from ..system.contract import SystemKernel, get_system
from . import history, runtime
from .batch import BLOCK

_cache: dict = {}
runtime.on_reset(_cache.clear)
_built: set = set()  # the configs whose kernel is compiled and loaded in this process (``mark_built``)
runtime.on_reset(_built.clear)

f64nd1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
f64nd3 = ti.types.ndarray(dtype=ti.f64, ndim=3)
i32nd1 = ti.types.ndarray(dtype=ti.i32, ndim=1)

#: A launch's scalar settings, one struct argument of the kernel (``launch_options``): the
#: two-particle d0; the section's plane, direction, tolerance and iterations; the history's stride
#: and proper-time spacing; the steps of this launch; the |H + 1/2| stride; the escape radius; the
#: threshold of the carrier's reading that stops an orbit; and the blocks the groups are spread
#: over (``batch.blocks_for``).
LaunchOptions = ti.types.struct(
    d0=ti.f64, theta_s=ti.f64, direction=ti.f64, sec_tol=ti.f64, sec_iter=ti.i32, hist_stride=ti.i64,
    hist_dtau=ti.f64, n_launch=ti.i32, dj_stride=ti.i32, escape_radius=ti.f64, stop_at=ti.f64, n_blocks=ti.i32)
#: The kernel's per-orbit arrays, in the order of its arguments (the ``buf`` of ``make_orbit_runner``).
ARRAYS = ("orbit", "state", "params", "sigma", "target", "steps", "status", "max_dj", "final_dj", "aux", "acc",
          "sec", "sec_count", "hist", "hist_count", "tau_end", "marks", "snap", "snap_steps", "marks_taken",
          "mark_next")


def launch_options(**values):
    """The ``LaunchOptions`` struct of one launch (every field by name)."""
    return LaunchOptions(**values)


@dataclasses.dataclass(frozen=True)
class KernelConfig:
    """What a kernel is compiled for (every field is a compile-time choice).

    ``system``: the system and the values of its kernel options (``System.kernel_for``; the
    metric's alpha != 0, or ``alpha_path``, steps with the Sundman-type flows d tau = (1 + h)
    r^alpha dw of its ``sundman`` module); the default is the paper's metric, alpha = 0."""

    scheme: Scheme
    fused: bool = False
    indicator: str | None = None
    section: bool = False
    history: bool = False
    spread: bool = True
    lanes: int = 1
    stop_at_threshold: bool = False
    system: SystemKernel = dataclasses.field(default_factory=lambda: get_system().kernel_for())
    marks: int = 0  # readings kept along the way (at K marks; the module doc)
    marks_in_tau: bool = False  # the marks are proper times (else step counts)

    @property
    def plan(self) -> indicators.Plan:
        """Its indicators, resolved (``indicators.plan``: made once per registry)."""
        return indicators.plan(self.indicator)

    @property
    def key(self) -> tuple:
        return (self.scheme.name, self.scheme.stages, bool(self.fused), *self.plan.key,
                bool(self.section), bool(self.history), bool(self.spread), int(self.lanes),
                bool(self.stop_at_threshold), self.system, int(self.marks), bool(self.marks_in_tau))


def describe(config: KernelConfig) -> str:
    """What a kernel computes, in a few words (for the line printed while it builds)."""
    carrier = config.plan.carrier
    parts = [f"{carrier.name} FLI" if carrier.has_fli else carrier.name if carrier.outputs else "orbits",
             config.scheme.name + (" fused" if config.fused else "")]
    parts += config.system.describe()
    stop = f"stop at {carrier.reads.name.upper()}" if carrier.reads is not None else ""
    parts += [name for name, on in (("sections", config.section), ("history", config.history),
                                    (stop, config.stop_at_threshold and carrier.reads is not None)) if on]
    if int(config.marks):
        parts.append(f"{int(config.marks)} mark{'s' if int(config.marks) > 1 else ''}")
    parts.append(f"{int(config.lanes)} lane{'s' if int(config.lanes) > 1 else ''}")
    return ", ".join(parts)


def is_built(config: KernelConfig) -> bool:
    """Whether ``config``'s kernel has been built and loaded in this process (``mark_built``)."""
    return config.key in _built


def mark_built(config: KernelConfig) -> None:
    _built.add(config.key)


def composed_steps(config: KernelConfig):
    """(step, step_tangent): one step of the scheme without and with the tangent map, from the
    system's ``KernelSide.make_step`` with its options (``SystemKernel``)."""
    unroll = config.plan.carrier.steps_per_step == 1
    return tuple(config.system.make_step(config.scheme.stages, config.fused, unroll, tangent)
                 for tangent in (False, True))


def accumulator_layout(indicator: str | None) -> tuple[tuple, int]:
    """[(indicator row, first column)] for the carrier and its observers, and the total width."""
    plan = indicators.plan(indicator)
    return plan.layout, plan.width


def accumulator_start(plan: indicators.Plan, n: int):
    """The accumulators of n orbits at the start: (n, width) of every column's initial value."""
    start = np.zeros(plan.width)
    for row, offset in plan.layout:
        start[offset:offset + len(row.columns)] = row.start_values
    return np.tile(start, (n, 1))


def lane_types(W: int) -> dict:
    """The kernel's ndarray types for W lanes: each orbit quantity is stored by groups of W
    orbits, one W-vector per group (W = 1: plain scalars), so that a group's lanes are read and
    written as one vector value (``batch.group``)."""
    def nd(dtype, ndim):
        return ti.types.ndarray(dtype=dtype if W == 1 else ti.types.vector(W, dtype), ndim=ndim)
    return {"f1": nd(ti.f64, 1), "f2": nd(ti.f64, 2), "f3": nd(ti.f64, 3), "i1": nd(ti.i32, 1), "l1": nd(ti.i64, 1),
            "l2": nd(ti.i64, 2)}


def lane_tools(W: int):
    """Static helpers for a group of W orbits carried as the lanes of ti.Vectors (W = 1: plain
    f64 scalars, so that the one-lane kernel is the scalar kernel)."""

    @ti.func
    def lane(x, l: ti.template()):
        """Lane l of a lane value."""
        if ti.static(W == 1):
            return x
        else:
            return x[l]

    @ti.func
    def pick(x, l):
        """Lane l of a lane value, l known at run time only."""
        out = lane(x, 0)
        for j in ti.static(range(1, W)):
            out = ti.select(l == j, x[j], out)
        return out

    @ti.func
    def anyof(m):
        """Whether any lane of the 0/1 mask m is set."""
        out = 0
        if ti.static(W == 1):
            out = m
        else:
            out = m[0]
            for l in ti.static(range(1, W)):
                out = out | m[l]
        return out

    @ti.func
    def maxof(x):
        out = lane(x, 0)
        for l in ti.static(range(1, W)):
            out = ti.max(out, x[l])
        return out

    @ti.func
    def ints(v):
        """An i32 lane value filled with v."""
        if ti.static(W == 1):
            return ti.cast(v, ti.i32)
        else:
            return ti.Vector([ti.cast(v, ti.i32) for _ in ti.static(range(W))])

    return dataclasses.make_dataclass("LaneTools", ["lane", "pick", "anyof", "maxof", "ints"])(
        lane, pick, anyof, maxof, ints)


def make_events(L, W: int, n_acc: int, record_section, write_row, with_section: bool, with_history: bool):
    """``events(...)``: the rare per-orbit work after an accepted step: the section crossings (lane
    after lane in a run-time loop, ``section.make_hooks``) and the history rows (lane by lane)."""

    @ti.func
    def events(idx, keep, record, prev: ti.template(), y: ti.template(), p: ti.template(), s, k,
               k_new, dj, a: ti.template(), buf: ti.template(), opt: ti.template()):
        if ti.static(with_section):
            record_section(idx, keep, prev, y, p, s, k, buf["sec"], buf["sec_count"], opt.theta_s, opt.direction,
                           opt.sec_tol, opt.sec_iter)
        if ti.static(with_history):
            for l in ti.static(range(W)):
                if L.lane(keep & record, l) != 0:
                    yl = [L.lane(y[c], l) for c in ti.static(range(5))]
                    al = [L.lane(a[c], l) for c in ti.static(range(n_acc))]
                    write_row(L.lane(idx, l), buf["hist"], buf["hist_count"], L.lane(k_new, l), L.lane(s, l), yl,
                              L.lane(dj, l), al)
    return events


def make_due(L, W: int, due):
    """``rows_due(...)``: per lane, whether this step writes a history row (0/1 lanes)."""

    @ti.func
    def rows_due(idx, y: ti.template(), k_new, reached, tgt, buf: ti.template(), opt: ti.template()):
        record = L.ints(0)
        for l in ti.static(range(W)):
            yl = [L.lane(y[c], l) for c in ti.static(range(5))]
            rl = due(L.lane(idx, l), yl, L.lane(k_new, l), L.lane(reached, l), L.lane(tgt, l), buf["hist_count"],
                     opt.hist_stride, opt.hist_dtau)
            if ti.static(W == 1):
                record = rl
            else:
                record[l] = rl
        return record
    return rows_due


def make_store(aux_width: int, width: int, energy_error):
    """``store(...)``: write group g's lanes back (the padding lanes too: ``batch.unpack`` skips them)."""

    @ti.func
    def store(g, y: ti.template(), ya: ti.template(), a: ti.template(), k, code, mx, tgt, p: ti.template(),
              buf: ti.template()):
        for c in ti.static(range(5)):
            buf["state"][g, c] = y[c]
        for c in ti.static(range(aux_width)):
            buf["aux"][g, c] = ya[c]
        for c in ti.static(range(width)):
            buf["acc"][g, c] = a[c]
        buf["steps"][g] = k
        buf["status"][g] = code
        buf["max_dj"][g] = mx
        buf["final_dj"][g] = energy_error(y, p)
        buf["target"][g] = tgt
    return store


def make_restore(aux_width: int, n_acc: int):
    """``restore(...)``: the lanes that did not keep this step go back to their last good state."""

    @ti.func
    def restore(keep, y: ti.template(), ya: ti.template(), a: ti.template(), prev: ti.template(),
                prev_aux: ti.template(), prev_acc: ti.template()):
        for c in ti.static(range(5)):
            y[c] = ti.select(keep != 0, y[c], prev[c])
        for c in ti.static(range(aux_width)):
            ya[c] = ti.select(keep != 0, ya[c], prev_aux[c])
        for c in ti.static(range(n_acc)):
            a[c] = ti.select(keep != 0, a[c], prev_acc[c])
    return restore


def make_marks(L, K: int, in_tau: bool, width: int, n_acc: int, refresh, settling: tuple, peak):
    """The readings along the way (the module doc), two ti.funcs for K > 0. ``reached(keep, y,
    k_new, nxt)``: the lanes that kept a step and reached their next mark ``nxt`` (held in
    ``mark_next``; the marks are proper times with ``in_tau``, else step counts, both as float64).
    ``take(g, hit, y, ya, a, k_new, buf)``: for those lanes, the readings of a run ending at this
    step (a copy of the accumulators, refreshed and settled as at a launch's end) at every mark
    reached, in order, counted in ``marks_taken``, and the next mark. ``make_orbit_runner`` calls
    ``take`` outside its step loop: inside it, the check and the rare branch cost 15 to 30 % of the
    step (measured)."""
    has_refresh = refresh is not None

    @ti.func
    def clock(y: ti.template(), k_new):
        out = y[4]
        if ti.static(not in_tau):
            out = ti.cast(k_new, ti.f64)
        return out

    @ti.func
    def take(g, hit, y: ti.template(), ya: ti.template(), a: ti.template(), k_new, buf: ti.template()):
        snap = [a[c] for c in ti.static(range(n_acc))]
        if ti.static(has_refresh):
            refresh(ya, snap)
        if ti.static(len(settling) > 0):
            top = peak(snap)
            for j in ti.static(range(len(settling))):
                settling[j].settle(snap, top)
        now_clock = clock(y, k_new)
        taken = buf["marks_taken"][g]
        for c in ti.static(range(K)):
            now = hit & ti.select(taken == c, 1, 0) & ti.select(now_clock >= buf["marks"][c], 1, 0)
            for col in ti.static(range(width)):
                buf["snap"][g, c, col] = ti.select(now != 0, snap[col], buf["snap"][g, c, col])
            buf["snap_steps"][g, c] = ti.select(now != 0, k_new, buf["snap_steps"][g, c])
            taken = taken + now
        buf["marks_taken"][g] = taken
        coming = ti.select(taken >= 0, buf["marks"][K], 0.0)  # (entry K: a mark no run reaches)
        for c in ti.static(range(K)):
            coming = ti.select(taken == c, buf["marks"][c], coming)
        buf["mark_next"][g] = coming

    @ti.func
    def reached(keep, y: ti.template(), k_new, nxt):
        return keep & ti.select(clock(y, k_new) >= nxt, 1, 0)

    return dataclasses.make_dataclass("Marks", ["reached", "take"])(reached, take)


def runner_parts(config: KernelConfig) -> types.SimpleNamespace:
    """What the step and the launch of ``config`` are built from: the lane tools, the system's
    kernel side, the indicators' hooks and layout, and the flags of the module doc's loop."""
    W, plan, side = int(config.lanes), config.plan, config.system.side()
    L, (step, step_tangent) = lane_tools(W), composed_steps(config)
    layout, width, carrier = plan.layout, plan.width, plan.carrier
    hooks = [row.make_hooks(HookContext(step, step_tangent, offset, side.classify)) for row, offset in layout]
    ch = hooks[0]
    current = ch.value or ch.fli  # the value of the output the carrier reads by, for the stop
    with_stop = bool(config.stop_at_threshold) and carrier.reads is not None and current is not None
    refresh = ch.refresh  # (readings brought up to date only where read: rows, the stop, the launch's end)
    aux_width, n_acc = carrier.aux_width, max(1, width)
    due, write_row = history.make_hooks(layout, hooks, history.columns(plan.rows))
    sections = section_event.make_hooks(step, L, W, side.energy_error, config.system.system.section_plane)
    return types.SimpleNamespace(
        W=W, L=L, side=side, width=width, ch=ch, current=current, with_stop=with_stop, refresh=refresh,
        has_refresh=refresh is not None,
        per_step=tuple(h for h in hooks[1:] if h.observe is not None),  # these read fli(acc) every step
        settling=tuple(h for h in hooks[1:] if h.settle is not None),  # these read peak(acc) per launch
        refresh_each_step=refresh is not None and with_stop, refresh_at_rows=refresh is not None and bool(config.history),
        above=carrier.reads is not None and carrier.reads.chaotic == "above", aux_width=aux_width, n_acc=n_acc,
        events=make_events(L, W, n_acc, sections, write_row, config.section, config.history),
        rows_due=make_due(L, W, due), store=make_store(aux_width, width, side.energy_error),
        restore=make_restore(aux_width, n_acc))


def make_step(config: KernelConfig, P: types.SimpleNamespace):
    """``one_step(t, act, ...) -> keep``: step t of a launch for the lanes ``act`` (the body of the
    module doc's loop), the group's state passed by reference; returns the lanes that kept it."""
    L, ch, side, aux_width, n_acc = P.L, P.ch, P.side, P.aux_width, P.n_acc

    @ti.func
    def one_step(t, act, idx, y: ti.template(), p: ti.template(), ya: ti.template(), a: ti.template(), s, t_end,
                 todo, k: ti.template(), code: ti.template(), mx: ti.template(), tgt: ti.template(),
                 live: ti.template(), buf: ti.template(), opt: ti.template()):
        prev, prev_aux = [y[c] for c in ti.static(range(5))], [ya[c] for c in ti.static(range(aux_width))]
        prev_acc = [a[c] for c in ti.static(range(n_acc))]
        code_s = ch.advance(y, ya, p, s, opt.escape_radius)
        k_new = k + 1
        reached = ti.select(y[4] >= t_end, 1, 0)  # the reference orbit's proper time ends the run
        record = L.ints(0)
        if ti.static(config.history):
            record = P.rows_due(idx, y, k_new, reached, tgt, buf, opt)
        need = act & ti.select(code_s == OK, 1, 0) & (record | reached | ti.select((t + 1) % opt.dj_stride == 0, 1, 0)
                                                      | ti.select(t + 1 == todo, 1, 0))
        dj = y[0] * 0.0 - 1.0
        if L.anyof(need):
            h = side.energy_error(y, p)
            dj = ti.select(need != 0, h, dj)
            code_s = ti.select((need != 0) & ~(h < ti.math.inf), NONFINITE, code_s)
        code_s = ti.select(code_s == OK, ch.update(y, ya, a, k_new, opt.d0), code_s)
        if ti.static(len(P.per_step) > 0):
            now = ch.fli(a)
            for j in ti.static(range(len(P.per_step))):
                P.per_step[j].observe(a, now, k_new)
        keep = act & ti.select(code_s == OK, 1, 0)
        if ti.static(aux_width > 0):
            if L.anyof(1 - keep):  # rare; measured: +4-7 % with a companion, -9 % without (plain)
                P.restore(keep, y, ya, a, prev, prev_aux, prev_acc)
        else:
            P.restore(keep, y, ya, a, prev, prev_aux, prev_acc)
        if ti.static(P.refresh_each_step):
            P.refresh(ya, a)
        elif ti.static(P.refresh_at_rows):
            if L.anyof(record):
                P.refresh(ya, a)
        code = ti.select((act != 0) & (code_s != OK), code_s, code)
        mx = ti.select((keep != 0) & (dj >= 0.0), ti.max(mx, dj), mx)
        if ti.static(config.section or config.history):
            P.events(idx, keep, record, prev, y, p, s, k, k_new, dj, a, buf, opt)
        k = ti.select(keep != 0, k_new, k)
        stop = reached
        if ti.static(P.with_stop):
            if ti.static(P.above):
                stop = stop | ti.select(P.current(a) >= opt.stop_at, 1, 0)
            else:
                stop = stop | ti.select(P.current(a) <= opt.stop_at, 1, 0)
        stop = keep & stop
        tgt = ti.select(stop != 0, k, tgt)  # (a padding lane never keeps a step: stop is 0 there)
        live = live & (1 - (act & ti.select(code_s != OK, 1, 0))) & (1 - stop)
        return keep
    return one_step


def make_orbit_runner(config: KernelConfig):
    """A ti.func advancing group g of W = config.lanes orbits through one launch (the loop of the
    module doc, with every orbit a lane: a lane that fails, finishes or reaches its target keeps
    its last good state by selects while the others go on).

    With marks the step loop breaks off after a step where a lane reached its next mark, takes the
    readings there and goes on (``make_marks``): the readings' code outside the step loop leaves
    the step as fast as without marks (measured: a check and a rare branch inside it cost 15 to
    30 %, by how the compiler laid the loop out); without marks the loop is the plain one."""
    P = runner_parts(config)
    L, width, aux_width, n_acc, K = P.L, P.width, P.aux_width, P.n_acc, int(config.marks)
    one_step = make_step(config, P)
    marks = make_marks(L, K, config.marks_in_tau, width, n_acc, P.refresh, P.settling, P.ch.peak)

    @ti.func
    def run(g: ti.i32, buf: ti.template(), opt: ti.template()):
        """Group g through one launch: ``buf`` the kernel's arrays by name (ARRAYS), ``opt`` its
        LaunchOptions."""
        # group g's lanes, one vector per quantity (padding lanes have no steps to do: never written back)
        idx = buf["orbit"][g]
        y = [buf["state"][g, c] for c in ti.static(range(5))]
        p = [buf["params"][g, c] for c in ti.static(range(7))]
        ya = [buf["aux"][g, c] for c in ti.static(range(aux_width))]  # the carrier's companion
        a = [y[0] * 0.0 for _ in ti.static(range(n_acc))]  # the indicators' accumulators
        for c in ti.static(range(width)):
            a[c] = buf["acc"][g, c]
        s, k, mx, t_end, tgt = buf["sigma"][g], buf["steps"][g], buf["max_dj"][g], buf["tau_end"][g], buf["target"][g]
        todo = ti.min(ti.cast(opt.n_launch, ti.i64), tgt - k)
        code = buf["status"][g]
        live = ti.select(todo > 0, 1, 0)
        if ti.static(K == 0):
            for t in range(ti.cast(L.maxof(todo), ti.i32)):
                act = live & ti.select(t < todo, 1, 0)
                if not L.anyof(act):
                    break
                one_step(t, act, idx, y, p, ya, a, s, t_end, todo, k, code, mx, tgt, live, buf, opt)
        else:
            t0, n_t = 0, ti.cast(L.maxof(todo), ti.i32)
            while t0 < n_t:
                t_next, hit, nxt = n_t, L.ints(0), buf["mark_next"][g]
                for t in range(t0, n_t):
                    act = live & ti.select(t < todo, 1, 0)
                    if not L.anyof(act):
                        break  # (t_next = n_t: the launch ends)
                    keep = one_step(t, act, idx, y, p, ya, a, s, t_end, todo, k, code, mx, tgt, live, buf, opt)
                    hit = marks.reached(keep, y, k, nxt)
                    if L.anyof(hit):
                        t_next = t + 1
                        break
                if L.anyof(hit):
                    marks.take(g, hit, y, ya, a, k, buf)
                t0 = t_next
        if ti.static(P.has_refresh):
            P.refresh(ya, a)
        if ti.static(len(P.settling) > 0):
            top = P.ch.peak(a)
            for j in ti.static(range(len(P.settling))):
                P.settling[j].settle(a, top)
        P.store(g, y, ya, a, k, code, mx, tgt, p, buf)
    return run


def orbit_kernel(config: KernelConfig):
    """The batch kernel for ``config`` (compiled on first use, cached until Taichi is reset).

    Called as ``kernel(n_groups, *arrays, options)``: the arrays in the order of ARRAYS, the orbit
    arrays by groups of W lanes (``lane_types``, ``batch.group``; ``orbit`` holds the orbits'
    rows, for the per-orbit section and history buffers), and one ``launch_options`` struct."""
    if config.key in _cache:
        return _cache[config.key]
    run = make_orbit_runner(config)
    spread = config.spread
    nd = lane_types(int(config.lanes))
    f1, f2, f3, i1, l1, l2 = nd["f1"], nd["f2"], nd["f3"], nd["i1"], nd["l1"], nd["l2"]

    def advance(n_groups: ti.i32, orbit: i1, state: f2, params: f2, sigma: f1, target: l1, steps: l1, status: i1,
                max_dj: f1, final_dj: f1, aux: f2, acc: f2, sec: f64nd3, sec_count: i32nd1, hist: f64nd3,
                hist_count: i32nd1, tau_end: f1, marks: f64nd1, snap: f3, snap_steps: l2, marks_taken: i1,
                mark_next: f1, opt: LaunchOptions):
        n_iter = n_groups
        if ti.static(spread):
            n_iter = BLOCK * opt.n_blocks
        for j in range(n_iter):
            g = j
            if ti.static(spread):
                g = (j % BLOCK) * opt.n_blocks + j // BLOCK
            if g < n_groups:  # (the arrays by name: a dict made while compiling, not a variable)
                run(g, {"orbit": orbit, "state": state, "params": params, "sigma": sigma, "target": target,
                        "steps": steps, "status": status, "max_dj": max_dj, "final_dj": final_dj, "aux": aux,
                        "acc": acc, "sec": sec, "sec_count": sec_count, "hist": hist, "hist_count": hist_count,
                        "tau_end": tau_end, "marks": marks, "snap": snap, "snap_steps": snap_steps,
                        "marks_taken": marks_taken, "mark_next": mark_next}, opt)

    names = tuple(inspect.signature(advance).parameters)
    if names != ("n_groups", *ARRAYS, "opt"):  # pragma: no cover - a guard for whoever edits the signature
        raise RuntimeError(f"the kernel's arguments {names} are not n_groups, ARRAYS, opt")
    advance = ti.kernel(advance)
    _cache[config.key] = advance
    return advance
