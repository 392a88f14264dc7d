"""Batch kernels: one Taichi thread per orbit, many steps per launch.

``orbit_kernel(scheme, fused, indicator, section, history, spread)`` builds (once, then
cached) a kernel that advances every orbit whose status is OK by up to ``n_launch`` steps of
its own sigma, until its own target step count. After every step it classifies the state
(captured, non-finite, escaped, axis); a failing step is undone and the orbit keeps the last
good state and the status. |H + 1/2| is evaluated every ``dj_stride`` steps and at the end of
each launch (max and final kept). Optional parts, chosen at compile time:

- ``indicator="two-particle"``: a neighbour orbit (``aux``) is stepped in lockstep; when the
  distance d in (r, theta, p_r, p_theta) reaches 0.1 it is pulled back along the separation to
  d0 and log10(d/d0) is accumulated; FLI = accumulated + log10(d/d0).
- ``indicator="tangent"``: a deviation vector (``aux[:, :4]``) is carried by the exact
  tangent map (``nonschw_ti.tangent``), renormalised every step with ln|v| accumulated
  (FLI = accumulated / ln 10, lambda = accumulated / w) and the discrete MEGNO
  Y_k = (2/k) sum_j j ln(|v_j|/|v_{j-1}|), <Y>_k = (1/k) sum_j Y_j (Cincotta, Giordano & Simo,
  Physica D 182 (2003) 151).
- ``section``: upward (or downward) crossings of theta = theta_s are refined onto the plane by
  re-stepping from the last state before the crossing with a fractional step found by the
  Illinois iteration; points go to a per-orbit buffer, crossings past its capacity are counted.
- ``history``: a row (w, tau, dJ, r, theta, p_r, p_theta, FLI, MEGNO) every ``hist_stride``
  steps and at the orbit's last step, into a per-orbit buffer of fixed capacity.

Kernels only compute and write codes; ``nonschw_ti.api`` turns codes into results and errors.

CPU thread mapping: Taichi 1.7 hands each CPU thread blocks of 512 consecutive loop
iterations, so a batch of <= 512 orbits on ``range(n)`` would run on one thread. With
``spread`` the loop runs over 512 * n_blocks iterations and iteration j handles orbit
(j % 512) * n_blocks + j // 512: block b holds orbits b, b + n_blocks, ..., and the blocks are
shared out among the threads.
"""
import math

import taichi as ti

from . import runtime
from .flows import (flow_A, flow_B, flow_C, flow_DG, flow_n, hamiltonian, make_step, vec5, vec7)
from .schemes import Scheme
from .tangent import (flow_A_tan, flow_B_tan, flow_C_tan, flow_DG_tan, flow_n_tan, make_step_tan, vec4)

_cache: dict = {}
runtime.on_reset(_cache.clear)

f64nd1 = ti.types.ndarray(dtype=ti.f64, ndim=1)
f64nd2 = ti.types.ndarray(dtype=ti.f64, ndim=2)
f64nd3 = ti.types.ndarray(dtype=ti.f64, ndim=3)
i32nd1 = ti.types.ndarray(dtype=ti.i32, ndim=1)
i64nd1 = ti.types.ndarray(dtype=ti.i64, ndim=1)

HIST_COLS = ("w", "tau", "dJ", "r", "theta", "p_r", "p_theta", "fli", "megno")
#: Columns of ``acc``: accumulated log growth (log10 for two-particle, ln for tangent),
#: MEGNO running sums S1 = sum k dl and sum Y, and the FLI at the orbit's current step.
ACC_COLS = ("log_growth", "megno_s1", "megno_sum_y", "fli")
INDICATORS = (None, "two-particle", "tangent")
BLOCK = 512
PULL_BACK = 0.1
LN10 = math.log(10.0)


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


@ti.func
def distance4(a: ti.template(), b: ti.template()) -> ti.f64:
    """Euclidean distance in (r, theta, p_r, p_theta)."""
    d2 = 0.0
    for c in ti.static(range(4)):
        d2 += (a[c] - b[c]) * (a[c] - b[c])
    return ti.sqrt(d2)


def orbit_kernel(scheme: Scheme, fused: bool, indicator=None, section: bool = False,
                 history: bool = False, spread: bool = True, alpha: float = 0.0, alpha_path: bool = False):
    """The batch kernel for this combination of options (compiled on first use, cached).

    ``alpha`` != 0 (or ``alpha_path``) uses the Sundman-type flows of ``nonschw_ti.sundman``
    with d tau = (1 + h) r^alpha dw; alpha = 0 without ``alpha_path`` is the paper's scheme."""
    if indicator not in INDICATORS:
        raise ValueError(f"indicator {indicator!r} not in {INDICATORS}")
    alpha = float(alpha)
    generic = bool(alpha_path) or alpha != 0.0
    key = (scheme.name, scheme.stages, bool(fused), indicator, bool(section), bool(history), bool(spread),
           alpha, generic)
    if key in _cache:
        return _cache[key]
    if generic:
        from .sundman import make_step_alpha

        step = make_step_alpha(scheme.stages, fused, alpha, tangent=False)
        step_tan = make_step_alpha(scheme.stages, fused, alpha, tangent=True)
    else:
        step = make_step(scheme.stages, fused)
        step_tan = make_step_tan(scheme.stages, fused)
    two_particle = indicator == "two-particle"
    tangent = indicator == "tangent"
    has_indicator = indicator is not None

    @ti.func
    def refine(z: ti.template(), y0: ti.template(), p: ti.template(), s: ti.f64, theta_s: ti.f64,
               direction: ti.f64, ga0: ti.f64, gb0: ti.f64, tol: ti.f64, max_iter: ti.i32) -> ti.f64:
        """z <- the state one fractional step e from y0 with theta(z) on the plane; returns e.

        Illinois iteration on g(e) = direction (theta(e) - theta_s), g(0) = ga0 < 0 <= gb0 = g(s)."""
        a = 0.0
        b = s
        ga = ga0
        gb = gb0
        side = 0
        e = s
        for _ in range(max_iter):
            e = (a * gb - b * ga) / (gb - ga)
            z = y0
            step(z, p, e)
            ge = direction * (z[1] - theta_s)
            if ti.abs(ge) <= tol:
                break
            if ge < 0.0:
                a = e
                ga = ge
                if side == -1:
                    gb *= 0.5
                side = -1
            else:
                b = e
                gb = ge
                if side == 1:
                    ga *= 0.5
                side = 1
        return e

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
                    y = vec5(0.0)
                    for c in ti.static(range(5)):
                        y[c] = state[i, c]
                    p = vec7(0.0)
                    for c in ti.static(range(7)):
                        p[c] = params[i, c]
                    yn = vec5(0.0)  # neighbour (two-particle) or deviation vector (tangent)
                    if ti.static(has_indicator):
                        for c in ti.static(range(5)):
                            yn[c] = aux[i, c]
                    lg = 0.0
                    s1 = 0.0
                    sum_y = 0.0
                    fli = 0.0
                    if ti.static(has_indicator):
                        lg = acc[i, 0]
                        s1 = acc[i, 1]
                        sum_y = acc[i, 2]
                        fli = acc[i, 3]
                    s = sigma[i]
                    k = steps[i]
                    mx = max_dj[i]
                    code = 0
                    todo = ti.cast(ti.min(ti.cast(n_launch, ti.i64), target[i] - k), ti.i32)
                    for t in range(todo):
                        prev = y
                        prev_n = yn
                        bmin = 0.0
                        if ti.static(tangent):
                            v = vec4(yn[0], yn[1], yn[2], yn[3])
                            bmin = step_tan(y, v, p, s)
                            for c in ti.static(range(4)):
                                yn[c] = v[c]
                        else:
                            bmin = step(y, p, s)
                        code = classify(y, bmin, escape_radius)
                        if ti.static(two_particle):
                            bn = step(yn, p, s)
                            if code == 0:
                                code = classify(yn, bn, escape_radius)
                        k_new = k + 1
                        reached = y[4] >= tau_end[i]  # the reference orbit's proper time ends the run
                        record = False
                        if ti.static(history):
                            if hist_dtau > 0.0:
                                record = y[4] >= ti.cast(hist_count[i], ti.f64) * hist_dtau or reached
                            else:
                                record = k_new % hist_stride == 0 or k_new == target[i]
                        dj = -1.0
                        if code == 0 and (record or reached or (t + 1) % dj_stride == 0 or t + 1 == todo):
                            dj = ti.abs(hamiltonian(y, p) + 0.5)
                            if not (dj < ti.math.inf):
                                code = 5
                        # indicators (on the accepted step)
                        if code == 0:
                            if ti.static(two_particle):
                                d = distance4(y, yn)
                                if not (d < ti.math.inf) or d == 0.0:
                                    code = 5
                                else:
                                    if d >= PULL_BACK:
                                        lg += ti.log(d / d0) / LN10
                                        for c in ti.static(range(4)):
                                            yn[c] = y[c] + (yn[c] - y[c]) * (d0 / d)
                                        d = d0
                                    fli = lg + ti.log(d / d0) / LN10
                            if ti.static(tangent):
                                nrm = ti.sqrt(yn[0] * yn[0] + yn[1] * yn[1] + yn[2] * yn[2] + yn[3] * yn[3])
                                if not (nrm < ti.math.inf) or nrm == 0.0:
                                    code = 5
                                else:
                                    dl = ti.log(nrm)
                                    for c in ti.static(range(4)):
                                        yn[c] = yn[c] / nrm
                                    lg += dl
                                    s1 += ti.cast(k_new, ti.f64) * dl
                                    sum_y += 2.0 * s1 / ti.cast(k_new, ti.f64)
                                    fli = lg / LN10
                        if code != 0:
                            y = prev
                            yn = prev_n
                            break
                        if dj >= 0.0:
                            mx = ti.max(mx, dj)
                        if ti.static(section):
                            ga = direction * (prev[1] - theta_s)
                            gb = direction * (y[1] - theta_s)
                            if ga < 0.0 and gb >= 0.0:
                                z = prev
                                e = refine(z, prev, p, s, theta_s, direction, ga, gb, sec_tol, sec_iter)
                                m = sec_count[i]
                                if m < sec.shape[1]:
                                    sec[i, m, 0] = z[0]
                                    sec[i, m, 1] = z[2]
                                    sec[i, m, 2] = ti.cast(k, ti.f64) * s + e
                                    sec[i, m, 3] = z[4]
                                    sec[i, m, 4] = ti.abs(hamiltonian(z, p) + 0.5)
                                    sec[i, m, 5] = z[1]
                                    sec[i, m, 6] = z[3]
                                sec_count[i] = m + 1
                        if ti.static(history):
                            if record:
                                m = hist_count[i]
                                if m < hist.shape[1]:
                                    hist[i, m, 0] = ti.cast(k_new, ti.f64) * s
                                    hist[i, m, 1] = y[4]
                                    hist[i, m, 2] = dj
                                    for c in ti.static(range(4)):
                                        hist[i, m, 3 + c] = y[c]
                                    if ti.static(has_indicator):
                                        hist[i, m, 7] = fli
                                    if ti.static(tangent):
                                        hist[i, m, 8] = sum_y / ti.cast(k_new, ti.f64)
                                    hist_count[i] = m + 1
                        k = k_new
                        if reached:
                            target[i] = k
                            break
                    for c in ti.static(range(5)):
                        state[i, c] = y[c]
                    if ti.static(has_indicator):
                        for c in ti.static(range(5)):
                            aux[i, c] = yn[c]
                        acc[i, 0] = lg
                        acc[i, 1] = s1
                        acc[i, 2] = sum_y
                        acc[i, 3] = fli
                    steps[i] = k
                    status[i] = code
                    max_dj[i] = mx
                    final_dj[i] = ti.abs(hamiltonian(y, p) + 0.5)

    _cache[key] = advance
    return advance


#: Sub-flows that ``probe_kernel`` can apply, for the Jacobian tests.
PROBE_FLOWS = ("A", "B", "C", "D", "E", "F", "G", "DG")


def _probe_from(plain, tangent):
    """A kernel applying ``plain(y, v, p, s)`` or ``tangent(y, v, p, s)`` (the flow with its tangent
    map) to states (N, 5) and deviation vectors (N, 4)."""
    @ti.kernel
    def probe(state: f64nd2, vec: f64nd2, params: f64nd2, s: ti.f64, with_tangent: ti.i32):
        for i in range(state.shape[0]):
            y = vec5(0.0)
            for c in ti.static(range(5)):
                y[c] = state[i, c]
            v = vec4(0.0)
            for c in ti.static(range(4)):
                v[c] = vec[i, c]
            p = vec7(0.0)
            for c in ti.static(range(7)):
                p[c] = params[i, c]
            if with_tangent:
                tangent(y, v, p, s)
            else:
                plain(y, v, p, s)
            for c in ti.static(range(5)):
                state[i, c] = y[c]
            for c in ti.static(range(4)):
                vec[i, c] = v[c]
    return probe


def probe_kernel(name: str, scheme: Scheme | None = None, fused: bool = False):
    """A kernel applying one sub-flow (``PROBE_FLOWS``) or one step of ``scheme`` with its
    tangent map: for testing the Jacobians."""
    key = ("probe", name, scheme.stages if scheme else None, fused)
    if key in _cache:
        return _cache[key]
    if name == "step":
        step, step_t = make_step(scheme.stages, fused), make_step_tan(scheme.stages, fused)

        @ti.func
        def plain(y: ti.template(), v: ti.template(), p: ti.template(), s: ti.f64):
            step(y, p, s)

        @ti.func
        def tan(y: ti.template(), v: ti.template(), p: ti.template(), s: ti.f64):
            step_t(y, v, p, s)
    else:
        m = {"D": 2, "E": 3, "F": 4, "G": 5}.get(name, 0)
        j = m - 2

        @ti.func
        def plain(y: ti.template(), v: ti.template(), p: ti.template(), s: ti.f64):
            if ti.static(name == "A"):
                flow_A(y, p, s)
            elif ti.static(name == "B"):
                flow_B(y, s)
            elif ti.static(name == "C"):
                flow_C(y, s)
            elif ti.static(name == "DG"):
                flow_DG(y, p, s)
            else:
                flow_n(y, p[3 + j] + ti.static(1.0 if j == 0 else 0.0), m, s)

        @ti.func
        def tan(y: ti.template(), v: ti.template(), p: ti.template(), s: ti.f64):
            if ti.static(name == "A"):
                flow_A_tan(y, v, p, s)
            elif ti.static(name == "B"):
                flow_B_tan(y, v, s)
            elif ti.static(name == "C"):
                flow_C_tan(y, v, s)
            elif ti.static(name == "DG"):
                flow_DG_tan(y, v, p, s)
            else:
                flow_n_tan(y, v, p[3 + j] + ti.static(1.0 if j == 0 else 0.0), m, s)
    _cache[key] = _probe_from(plain, tan)
    return _cache[key]


def alpha_probe_kernel(name: str, alpha: float):
    """Like ``probe_kernel`` for the alpha-flows of ``nonschw_ti.sundman`` (A, B, C, D..G, DG)."""
    key = ("alpha-probe", name, float(alpha))
    if key in _cache:
        return _cache[key]
    from .sundman import make_flows

    kick, flow_B_a, flow_C_a, single, fused_dg = make_flows(alpha)
    index = {"D": 0, "E": 1, "F": 2, "G": 3}

    def make(tangent: bool):
        @ti.func
        def apply(y: ti.template(), v: ti.template(), p: ti.template(), s: ti.f64):
            if ti.static(name == "A"):
                kick(y, v, p, s, tangent)
            elif ti.static(name == "B"):
                flow_B_a(y, v, s, tangent)
            elif ti.static(name == "C"):
                flow_C_a(y, v, s, tangent)
            elif ti.static(name == "DG"):
                fused_dg(y, v, p, s, tangent)
            else:
                single[index[name]](y, v, p, s, tangent)
        return apply

    _cache[key] = _probe_from(make(False), make(True))
    return _cache[key]
