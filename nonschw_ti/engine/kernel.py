"""Kernel assembly: one Taichi thread per orbit, many steps per launch, indicators as hooks.

``orbit_kernel(config)`` builds (once, then cached) the kernel for a ``KernelConfig``: the
scheme's step from the one composer (``integrators.composer``) over the paper's flows or the
alpha-flows, an indicator carrier and its observers (``indicators``), and optionally the
Poincare section event and the history. The kernel advances every orbit whose status is OK by
up to ``n_launch`` steps of its own sigma, until its own target step count (or proper time):

    for each step:  code = carrier.advance        (step the orbit and its companion; classify)
                    |H + 1/2| every dj_stride steps, at recorded rows and at the launch's end
                    code = carrier.update         (renormalise, accumulate; on an ok step)
                    a failing step is undone: the orbit keeps its last good state and the code
                    observers, section event, history row

Kernels only compute and write status codes; ``nonschw_ti.api`` turns codes into results and
errors.

CPU thread mapping: Taichi 1.7 hands each CPU thread blocks of 512 consecutive loop iterations,
so a batch of <= 512 orbits on ``range(n)`` would run on one thread. With ``spread`` the loop
runs over 512 * n_blocks iterations and iteration j handles orbit (j % 512) * n_blocks + j // 512
(``batch.orbit_of``): block b holds orbits b, b + n_blocks, ..., and the blocks are shared out
among the threads.
"""

import dataclasses

from .. import indicators
from .._taichi import ti
from ..indicators import section as section_event
from ..indicators.contract import AUX_WIDTH, HookContext
from ..integrators.composer import make_step
from ..integrators.flows import PAPER, hamiltonian, vec5, vec7
from ..integrators.schemes import Scheme
from ..integrators.sundman import alpha_flows
from ..integrators.tangent import PAPER_TANGENT
from . import history, runtime
from .batch import BLOCK

_cache: dict = {}
runtime.on_reset(_cache.clear)

f64nd1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
f64nd2 = ti.types.ndarray(dtype=ti.f64, ndim=2)
f64nd3 = ti.types.ndarray(dtype=ti.f64, ndim=3)
i32nd1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
i64nd1 = ti.types.ndarray(dtype=ti.i64, ndim=1)


@dataclasses.dataclass(frozen=True)
class KernelConfig:
    """What a kernel is compiled for (every field is a compile-time choice).

    ``alpha`` != 0 (or ``alpha_path``) steps with the Sundman-type flows d tau = (1 + h) r^alpha dw
    of ``integrators.sundman``; alpha = 0 without ``alpha_path`` is the paper's scheme."""

    scheme: Scheme
    fused: bool = False
    indicator: str | None = None
    section: bool = False
    history: bool = False
    spread: bool = True
    alpha: float = 0.0
    alpha_path: bool = False

    @property
    def key(self) -> tuple:
        observers = tuple(row.name for row in indicators.observers_for(indicators.carrier(self.indicator)))
        return (self.scheme.name, self.scheme.stages, bool(self.fused), self.indicator, observers,
                bool(self.section), bool(self.history), bool(self.spread), float(self.alpha), self.generic)

    @property
    def generic(self) -> bool:
        return bool(self.alpha_path) or float(self.alpha) != 0.0


def composed_steps(config: KernelConfig):
    """(step, step_tangent): one step of the scheme without and with the tangent map."""
    if config.generic:
        plain, tangent = alpha_flows(float(config.alpha), False), alpha_flows(float(config.alpha), True)
    else:
        plain, tangent = PAPER, PAPER_TANGENT
    return (make_step(plain, config.scheme.stages, config.fused),
            make_step(tangent, config.scheme.stages, config.fused))


def accumulator_layout(indicator: str | None) -> tuple[list, int]:
    """[(indicator row, first column)] for the carrier and its observers, and the total width."""
    carrier = indicators.carrier(indicator)
    rows, offset = [], 0
    for row in (carrier, *indicators.observers_for(carrier)):
        rows.append((row, offset))
        offset += len(row.columns)
    return rows, offset


def make_orbit_runner(config: KernelConfig):
    """A ti.func advancing orbit i through one launch (the loop of the module doc)."""
    step, step_tangent = composed_steps(config)
    layout, width = accumulator_layout(config.indicator)
    carrier = layout[0][0]
    hooks = [row.make_hooks(HookContext(step, step_tangent, offset)) for row, offset in layout]
    ch, observers = hooks[0], tuple(hooks[1:])
    record_section = section_event.make_hooks(step)
    due, write_row = history.make_hooks(ch, carrier.has_fli, carrier.has_megno)
    has_aux, n_acc = carrier.start is not None, max(1, width)
    with_section, with_history = config.section, config.history

    @ti.func
    def run(i: ti.i32, state: ti.template(), params: ti.template(), sigma: ti.template(), target: ti.template(),
            steps: ti.template(), status: ti.template(), max_dj: ti.template(), final_dj: ti.template(),
            aux: ti.template(), acc: ti.template(), d0: ti.f64, sec: ti.template(), sec_count: ti.template(),
            theta_s: ti.f64, direction: ti.f64, sec_tol: ti.f64, sec_iter: ti.i32, hist: ti.template(),
            hist_count: ti.template(), hist_stride: ti.i64, hist_dtau: ti.f64, tau_end: ti.template(),
            n_launch: ti.i32, dj_stride: ti.i32, escape_radius: ti.f64):
        y = vec5(0.0)
        p = vec7(0.0)
        ya = vec5(0.0)  # the carrier's companion: a neighbour state or a deviation vector
        a = ti.Vector.zero(ti.f64, n_acc)  # the indicators' accumulators
        for c in ti.static(range(5)):
            y[c] = state[i, c]
        for c in ti.static(range(7)):
            p[c] = params[i, c]
        if ti.static(has_aux):
            for c in ti.static(range(AUX_WIDTH)):
                ya[c] = aux[i, c]
        for c in ti.static(range(width)):
            a[c] = acc[i, c]
        s = sigma[i]
        k = steps[i]
        mx = max_dj[i]
        code = 0
        todo = ti.cast(ti.min(ti.cast(n_launch, ti.i64), target[i] - k), ti.i32)
        for t in range(todo):
            prev = y
            prev_aux = ya
            code = ch.advance(y, ya, p, s, escape_radius)
            k_new = k + 1
            reached = y[4] >= tau_end[i]  # the reference orbit's proper time ends the run
            record = 0
            if ti.static(with_history):
                record = due(i, y, k_new, reached, target, hist_count, hist_stride, hist_dtau)
            dj = -1.0
            if code == 0 and (record != 0 or reached or (t + 1) % dj_stride == 0 or t + 1 == todo):
                dj = ti.abs(hamiltonian(y, p) + 0.5)
                if not (dj < ti.math.inf):
                    code = 5
            if code == 0:
                code = ch.update(y, ya, a, k_new, d0)
            if code != 0:
                y = prev
                ya = prev_aux
                break
            for j in ti.static(range(len(observers))):
                observers[j].observe(a, ch.fli(a), k_new)
            if dj >= 0.0:
                mx = ti.max(mx, dj)
            if ti.static(with_section):
                record_section(i, prev, y, p, s, k, sec, sec_count, theta_s, direction, sec_tol, sec_iter)
            if ti.static(with_history):
                if record != 0:
                    write_row(i, hist, hist_count, k_new, s, y, dj, a)
            k = k_new
            if reached:
                target[i] = k
                break
        for c in ti.static(range(5)):
            state[i, c] = y[c]
        if ti.static(has_aux):
            for c in ti.static(range(AUX_WIDTH)):
                aux[i, c] = ya[c]
        for c in ti.static(range(width)):
            acc[i, c] = a[c]
        steps[i] = k
        status[i] = code
        max_dj[i] = mx
        final_dj[i] = ti.abs(hamiltonian(y, p) + 0.5)
    return run


def orbit_kernel(config: KernelConfig):
    """The batch kernel for ``config`` (compiled on first use, cached until Taichi is reset)."""
    if config.key in _cache:
        return _cache[config.key]
    run = make_orbit_runner(config)
    spread = config.spread

    @ti.kernel
    def advance(state: f64nd2, params: f64nd2, sigma: f64nd1, target: i64nd1, steps: i64nd1,
                status: i32nd1, max_dj: f64nd1, final_dj: f64nd1, aux: f64nd2, acc: f64nd2, d0: ti.f64,
                sec: f64nd3, sec_count: i32nd1, theta_s: ti.f64, direction: ti.f64, sec_tol: ti.f64,
                sec_iter: ti.i32, hist: f64nd3, hist_count: i32nd1, hist_stride: ti.i64, hist_dtau: ti.f64,
                tau_end: f64nd1, n_launch: ti.i32, dj_stride: ti.i32, escape_radius: ti.f64, n_blocks: ti.i32):
        n = state.shape[0]
        n_iter = n
        if ti.static(spread):
            n_iter = BLOCK * n_blocks
        for j in range(n_iter):
            i = j
            if ti.static(spread):
                i = (j % BLOCK) * n_blocks + j // BLOCK
            if i < n:
                if status[i] == 0:
                    run(i, state, params, sigma, target, steps, status, max_dj, final_dj, aux, acc, d0, sec,
                        sec_count, theta_s, direction, sec_tol, sec_iter, hist, hist_count, hist_stride, hist_dtau,
                        tau_end, n_launch, dj_stride, escape_radius)

    _cache[config.key] = advance
    return advance
