"""Beyond the paper: the Sundman-type time transformation d tau = g_alpha dw,
g_alpha(r) = (1 + h(r)) r^alpha, with every part of the split still solved exactly.

The time-transformed Hamiltonian is r^alpha times the paper's (1 + h) J, so each of the seven
parts picks up a factor r^alpha (alpha = 0 is the paper's scheme):

A_alpha   V = r^alpha H1(r, theta) (r, theta fixed: a kick):
              p_r += s (r^alpha f1 - alpha r^(alpha-1) H1),  p_theta += s r^alpha f2,
              tau += s (1 + h) r^alpha       (f1, f2 the paper's kicks, H1 its value)
B_alpha, C_alpha   c r^beta p_r^2 / 2 with (c, beta) = (1, alpha) and (-2, alpha - 1):
              r^beta p_r^2 is conserved, so with e = 1 - beta/2
                  r^e = r0^e + e c p_r0 r0^(beta/2) s,    p_r = p_r0 (r0/r)^(beta/2)
              (a base <= 0 means a plunge: captured); beta = 2 (e = 0) is the exponential
                  r = r0 exp(c p_r0 r0 s),  p_r = p_r0 r0 / r
D..G_alpha  c_n r^alpha p_theta^2 / (2 r^(2+n)), c_n = (1 + k0, k1, k2, k3) (r, p_theta fixed):
              theta += s p_theta c_n r^(alpha-2-n),  p_r += s (p_theta^2/2) c_n (2+n-alpha) r^(alpha-3-n)

Derivation of B/C: with H = c r^beta p^2/2, dr/dw = c r^beta p and r^beta p^2 = K is constant,
so d(r^e)/dw = e r^(e-1) c r^beta p = e c p r^(beta/2) = e c sqrt(K) sign(p): r^e moves linearly.

Powers are compile-time exponents: ``spow`` turns x^(m/d) with d in {1, 2, 3, 4, 6, 12} into
square roots, cube roots and products (alpha = 1 and 3/2 need nothing else), other exponents
fall back to ``ti.pow``. The tangent maps (exact Jacobians) follow each flow.
"""
import functools
from fractions import Fraction

from ..._taichi import ti
from . import ALPHA_RANGE, alpha_problem  # noqa: F401 (defined with the system)
from .splitting import FlowSet
from .flows import cbrt_pos
from ...integrators.lanemath import full_like
from .tangent import h1_derivatives

_ROOTS = (1, 2, 3, 4, 6, 12)


def _as_fraction(q: float):
    f = Fraction(q).limit_denominator(12)
    return f if abs(float(f) - q) < 1e-15 and f.denominator in _ROOTS else None


@ti.func
def _root1(x):
    return x


@ti.func
def _root2(x):
    return ti.sqrt(x)


@ti.func
def _root3(x):
    c3, _ok = cbrt_pos(x)
    return c3


@ti.func
def _root4(x):
    return ti.sqrt(ti.sqrt(x))


@ti.func
def _root6(x):
    c3, _ok = cbrt_pos(x)
    return ti.sqrt(c3)


@ti.func
def _root12(x):
    c3, _ok = cbrt_pos(x)
    return ti.sqrt(ti.sqrt(c3))


#: x^(1/d) for the denominators of ``_ROOTS``, each its own small ti.func (chosen in Python, so
#: that a kernel's code holds only the root it uses).
_ROOT_OF = {1: _root1, 2: _root2, 3: _root3, 4: _root4, 6: _root6, 12: _root12}


@ti.func
def _one(x):
    return full_like(x, 1.0)


def spow(q: float):
    """A ti.func computing x^q for x > 0 and a compile-time exponent q (see the module doc):
    x^(m/d) = root^|m| (then 1/that for m < 0) with root = x^(1/d), the product taken as
    root * root * ... (the same bits as 1 * root * root ...)."""
    frac = _as_fraction(float(q))
    if frac is None:
        qq = float(q)

        @ti.func
        def general(x):
            return ti.pow(x, qq)
        return general
    m, d = frac.numerator, frac.denominator
    if m == 0:
        return _one
    root_of, n = _ROOT_OF[d], abs(m)

    @ti.func
    def rational(x):
        root = root_of(x)
        out = root
        for _ in ti.static(range(n - 1)):
            out = out * root
        if ti.static(m < 0):
            out = 1.0 / out
        return out
    return rational


def radial_flow(c: float, beta: float):
    """The exact flow of c r^beta p_r^2 / 2 (B_alpha: (1, alpha); C_alpha: (-2, alpha - 1))."""
    e = 1.0 - 0.5 * beta
    if abs(e) < 1e-15:  # beta = 2: logarithmic form
        @ti.func
        def flow_log(y: ti.template(), v: ti.template(), s, tangent: ti.template()):
            r0 = y[0]
            p0 = y[2]
            k = c * s * p0 * r0
            r = r0 * ti.exp(k)
            p = p0 * r0 / r
            if ti.static(tangent):
                for q in ti.static(range(0, len(v), 4)):  # (each deviation vector v[q:q + 4])
                    dr = ti.exp(k) * v[q] + r * c * s * (p0 * v[q] + r0 * v[q + 2])
                    dp = (r0 / r) * v[q + 2] + p * (v[q] / r0 - dr / r)
                    v[q] = dr
                    v[q + 2] = dp
            y[0] = r
            y[2] = p
            return r
        return flow_log
    r_e, r_hb, r_hb1, r_e1 = spow(e), spow(0.5 * beta), spow(0.5 * beta - 1.0), spow(e - 1.0)
    b_inv = spow(1.0 / e)
    ratio_hb = spow(0.5 * beta)

    @ti.func
    def flow(y: ti.template(), v: ti.template(), s, tangent: ti.template()):
        r0 = y[0]
        p0 = y[2]
        base = r_e(r0) + e * c * s * p0 * r_hb(r0)
        r = b_inv(base)
        p = p0 * ratio_hb(r0 / r)
        if ti.static(tangent):
            for q in ti.static(range(0, len(v), 4)):
                dB = (e * r_e1(r0) + e * c * s * p0 * 0.5 * beta * r_hb1(r0)) * v[q] + e * c * s * r_hb(r0) * v[q + 2]
                dr = r / (e * base) * dB
                dp = ratio_hb(r0 / r) * v[q + 2] + p * 0.5 * beta * (v[q] / r0 - dr / r)
                v[q] = dr
                v[q + 2] = dp
        y[0] = r
        y[2] = p
        out = base
        if ti.static(e < 0.0):  # r^e -> 0 is r -> infinity, not a plunge (r is then non-finite)
            out = full_like(base, 1.0)
        return out
    return flow


def make_flows(alpha: float):
    """The alpha-flows and their tangent maps, specialised for a compile-time alpha."""
    a = float(alpha)
    r_a, r_am1, r_am2 = spow(a), spow(a - 1.0), spow(a - 2.0)

    @ti.func
    def kick(y: ti.template(), v: ti.template(), p: ti.template(), s, tangent: ti.template()):
        """A_alpha: p -= s grad(r^alpha V), tau += s (1+h) r^alpha (and the tangent: -s Hess)."""
        g, V, V_r, V_t, V_rr, V_rt, V_tt = h1_derivatives(y, p)
        r = y[0]
        ra = r_a(r)
        ra1 = r_am1(r)
        if ti.static(tangent):
            ra2 = r_am2(r)
            w_rr = a * (a - 1.0) * ra2 * V + 2.0 * a * ra1 * V_r + ra * V_rr
            w_rt = a * ra1 * V_t + ra * V_rt
            w_tt = ra * V_tt
            for q in ti.static(range(0, len(v), 4)):
                dr = v[q]
                dth = v[q + 1]
                v[q + 2] -= s * (w_rr * dr + w_rt * dth)
                v[q + 3] -= s * (w_rt * dr + w_tt * dth)
        y[2] -= s * (ra * V_r + a * ra1 * V)
        y[3] -= s * ra * V_t
        y[4] += s * g * ra

    flow_B = radial_flow(1.0, a)
    flow_C = radial_flow(-2.0, a - 1.0)
    powers = [(spow(a - 2.0 - n), spow(a - 3.0 - n), spow(a - 4.0 - n)) for n in range(4)]

    def angular(ns: tuple):
        """D..G_alpha for the terms n in ``ns`` (one term: a literal operator; all four: fused)."""
        @ti.func
        def flow(y: ti.template(), v: ti.template(), p: ti.template(), s, tangent: ti.template()):
            r = y[0]
            pt = y[3]
            g1 = full_like(r, 0.0)
            g2 = full_like(r, 0.0)
            g2p = full_like(r, 0.0)
            for j in ti.static(ns):
                cn = p[3 + j] + ti.static(1.0 if j == 0 else 0.0)  # 1 + k0, k1, k2, k3
                g1 += cn * powers[j][0](r)
                g2 += 0.5 * cn * (2.0 + j - a) * powers[j][1](r)
                if ti.static(tangent):
                    g2p += 0.5 * cn * (2.0 + j - a) * (a - 3.0 - j) * powers[j][2](r)
            if ti.static(tangent):
                for q in ti.static(range(0, len(v), 4)):
                    dr = v[q]
                    dpt = v[q + 3]
                    v[q + 1] += s * (g1 * dpt - 2.0 * pt * g2 * dr)
                    v[q + 2] += s * (2.0 * pt * g2 * dpt + pt * pt * g2p * dr)
            y[1] += s * pt * g1
            y[2] += s * pt * pt * g2
        return flow

    single = [angular((n,)) for n in range(4)]
    fused_dg = angular((0, 1, 2, 3))
    return kick, flow_B, flow_C, single, fused_dg


@functools.lru_cache(maxsize=None)
def alpha_flows(alpha: float, tangent: bool) -> FlowSet:
    """The alpha-flows (with their tangent maps if ``tangent``) for ``splitting.make_step``."""
    kick, drift, radial, single, fused_dg = make_flows(alpha)

    @ti.func
    def kick_(y: ti.template(), v: ti.template(), p: ti.template(), s):
        kick(y, v, p, s, tangent)

    @ti.func
    def drift_(y: ti.template(), v: ti.template(), p: ti.template(), s):
        return drift(y, v, s, tangent)  # a base <= 0 of B_alpha is a plunge too

    @ti.func
    def radial_(y: ti.template(), v: ti.template(), p: ti.template(), s):
        return radial(y, v, s, tangent)

    def angular_(flow):
        @ti.func
        def angular(y: ti.template(), v: ti.template(), p: ti.template(), s):
            flow(y, v, p, s, tangent)
        return angular

    return FlowSet(name=f"alpha={float(alpha):g}{'-tangent' if tangent else ''}", kick=kick_, drift=drift_,
                   radial=radial_, angular=tuple(angular_(f) for f in single), angular_all=angular_(fused_dg),
                   drift_bracket=True)
