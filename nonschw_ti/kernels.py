"""Batch kernels: one Taichi thread per orbit, many steps per launch.

``propagate_kernel(scheme, fused, history, spread)`` builds (once, then cached) a kernel that
advances every orbit whose status is OK by up to ``n_launch`` steps of its own sigma, until
its own target step count. After every step it classifies the state (captured, non-finite,
escaped, axis); a failing step is undone and the orbit keeps the last good state and the
status. |H + 1/2| is evaluated every ``dj_stride`` steps and at the end of each launch (max and
final kept), and with ``history`` a row (w, tau, dJ, r, theta, p_r, p_theta) is written every
``hist_stride`` steps (and at the orbit's last step) into a per-orbit buffer of fixed capacity.

Kernels only compute and write codes; ``nonschw_ti.api`` turns codes into results and errors.

CPU thread mapping: Taichi 1.7 hands each CPU thread blocks of 512 consecutive loop
iterations, so a batch of <= 512 orbits on ``range(n)`` would run on one thread. With
``spread`` the loop runs over 512 * n_blocks iterations and iteration j handles orbit
(j % 512) * n_blocks + j // 512: block b holds orbits b, b + n_blocks, ..., and the blocks are
shared out among the threads.
"""

import taichi as ti

from . import runtime
from .flows import hamiltonian, make_step, vec5, vec7
from .schemes import Scheme

_cache: dict = {}
runtime.on_reset(_cache.clear)

f64nd1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
f64nd2 = ti.types.ndarray(dtype=ti.f64, ndim=2)
f64nd3 = ti.types.ndarray(dtype=ti.f64, ndim=3)
i32nd1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
i64nd1 = ti.types.ndarray(dtype=ti.i64, ndim=1)

HIST_COLS = ("w", "tau", "dJ", "r", "theta", "p_r", "p_theta")
BLOCK = 512


@ti.func
def classify(y: ti.template(), bmin: ti.f64, escape_radius: ti.f64) -> ti.i32:
    """Status after a step, first match: 2 captured (a finite C bracket <= 0, or r <= 2),
    5 non-finite, 3 escaped (r > escape_radius), 4 axis (theta outside (0, pi)), else 0."""
    code = 0
    finite = True
    for c in ti.static(range(5)):
        if not (ti.abs(y[c]) < ti.math.inf):
            finite = False
    if (bmin <= 0.0 and bmin > -ti.math.inf) or y[0] <= 2.0:
        code = 2
    elif not finite:
        code = 5
    elif y[0] > escape_radius:
        code = 3
    elif y[1] <= 0.0 or y[1] >= ti.math.pi:
        code = 4
    return code


def propagate_kernel(scheme: Scheme, fused: bool, history: bool, spread: bool):
    key = (scheme.name, scheme.stages, bool(fused), bool(history), bool(spread))
    if key in _cache:
        return _cache[key]
    step = make_step(scheme.stages, fused)

    @ti.kernel
    def propagate(state: f64nd2, params: f64nd2, sigma: f64nd1, target: i64nd1, steps: i64nd1,
                  status: i32nd1, max_dj: f64nd1, final_dj: f64nd1,
                  hist: f64nd3, hist_count: i32nd1, hist_stride: ti.i64,
                  n_launch: ti.i32, dj_stride: ti.i32, escape_radius: ti.f64, n_blocks: ti.i32):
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
                    y = vec5(0.0)
                    for c in ti.static(range(5)):
                        y[c] = state[i, c]
                    p = vec7(0.0)
                    for c in ti.static(range(7)):
                        p[c] = params[i, c]
                    s = sigma[i]
                    k = steps[i]
                    mx = max_dj[i]
                    code = 0
                    todo = ti.cast(ti.min(ti.cast(n_launch, ti.i64), target[i] - k), ti.i32)
                    for t in range(todo):
                        prev = y
                        bmin = step(y, p, s)
                        code = classify(y, bmin, escape_radius)
                        k_new = k + 1
                        record = False
                        if ti.static(history):
                            record = k_new % hist_stride == 0 or k_new == target[i]
                        if code == 0 and (record or (t + 1) % dj_stride == 0 or t + 1 == todo):
                            dj = ti.abs(hamiltonian(y, p) + 0.5)
                            if not (dj < ti.math.inf):
                                code = 5
                            else:
                                mx = ti.max(mx, dj)
                                if ti.static(history):
                                    if record:
                                        m = hist_count[i]
                                        if m < hist.shape[1]:
                                            hist[i, m, 0] = ti.cast(k_new, ti.f64) * s
                                            hist[i, m, 1] = y[4]
                                            hist[i, m, 2] = dj
                                            for c in ti.static(range(4)):
                                                hist[i, m, 3 + c] = y[c]
                                            hist_count[i] = m + 1
                        if code != 0:
                            y = prev
                            break
                        k = k_new
                    for c in ti.static(range(5)):
                        state[i, c] = y[c]
                    steps[i] = k
                    status[i] = code
                    max_dj[i] = mx
                    final_dj[i] = ti.abs(hamiltonian(y, p) + 0.5)

    _cache[key] = propagate
    return propagate
