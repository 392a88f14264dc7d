"""The Reissner-Nordstrom system's five exact parts (``systems.reissner_nordstrom``) as Taichi
functions, with their Jacobians on deviation vectors; p = (E, L, Q, C, Qe, 0, 0).

    H1 (kick, r and theta fixed), with N = E - C/r, f = 1 - 2/r + Qe^2/r^2, G = -N^2/(2f),
       X = r sin(theta), u = L - Q X^2/2, W = Q + u/X^2, Phi = u^2/(2 X^2), Phi_X = -u W/X,
       Phi_XX = Q W + u Q/X^2 + 2 u^2/X^4 + u W/X^2 (as ``tangent.h1_derivatives``):
         p_r -= s (G' + Phi_X sin),  p_theta -= s Phi_X r cos,  tau += s
         G'  = -N N'/f + N^2 f'/(2 f^2)
         G'' = -(N'^2 + N N'')/f + 2 N N' f'/f^2 + N^2 f''/(2 f^2) - N^2 f'^2/f^3
       with N' = C/r^2, N'' = -2C/r^3, f' = 2/r^2 - 2Qe^2/r^3, f'' = -4/r^3 + 6Qe^2/r^4; its
       bracket is r - r_+ (<= 0: inside the outer horizon, captured).
    H2 = p_r^2/2 (drift) and H3 = -p_r^2/r: the paper's flows B and C (``flows``, ``tangent``).
    H4 = Qe^2 p_r^2/(2 r^2): p_r/r is conserved and r^2 grows linearly,
         b = r^2 + 2 Qe^2 s p_r/r,  r' = sqrt(b),  p_r' = p_r (r'/r)        (b <= 0: plunged)
         db = (2r - 2 Qe^2 s p_r/r^2) dr + (2 Qe^2 s/r) dp_r,  dr' = db/(2 r'),
         dp_r' = (r'/r) dp_r + p_r (dr'/r - r' dr/r^2)
    H5 = p_theta^2/(2 r^2): the paper's flow D at k0 = 0.

Composed outside in as H5 H4 H3 H2 H1 H2 H3 H4 H5 (``composer.make_split_step``): with Qe = C = 0
the same sequence as the paper's G..D C B A B C D..G at k0..k3 = 0.
"""
from ..._taichi import ti
from ...system.contract import KernelSide
from ...integrators.composer import make_split_step
from ..deformed_schwarzschild.flows import flow_B, flow_C, flow_n
from ...integrators.lanemath import sin_cos
from ..deformed_schwarzschild.tangent import flow_B_tan, flow_C_tan, flow_n_tan


@ti.func
def _fields(y: ti.template(), p: ti.template()):
    """(1/r, sin, cos, f, N = E - C/r, X = r sin, u = L - Q X^2/2) at y."""
    ir = 1.0 / y[0]
    sn, cs = sin_cos(y[1])
    X = y[0] * sn
    return ir, sn, cs, 1.0 - 2.0 * ir + p[4] * p[4] * ir * ir, p[0] - p[3] * ir, X, p[1] - 0.5 * p[2] * X * X


@ti.func
def _kick_terms(y: ti.template(), p: ti.template()):
    """(dH1/dr, dH1/dtheta, H1_rr, H1_rtheta, H1_thetatheta, r - r_+) at y."""
    Q, C, q2 = p[2], p[3], p[4] * p[4]
    r = y[0]
    ir, sn, cs, f, n, X, u = _fields(y, p)
    fp = ir * ir * (2.0 - 2.0 * q2 * ir)
    fpp = ir * ir * ir * (-4.0 + 6.0 * q2 * ir)
    n1 = C * ir * ir
    n2 = -2.0 * C * ir * ir * ir
    if_ = 1.0 / f
    g1 = -n * n1 * if_ + 0.5 * n * n * fp * if_ * if_
    g2 = (-(n1 * n1 + n * n2) * if_ + 2.0 * n * n1 * fp * if_ * if_ + 0.5 * n * n * fpp * if_ * if_
          - n * n * fp * fp * if_ * if_ * if_)
    X2 = X * X
    W = Q + u / X2
    phx = -u * W / X
    phxx = Q * W + u * Q / X2 + 2.0 * u * u / (X2 * X2) + u * W / X2
    v_r = g1 + phx * sn
    v_t = phx * r * cs
    v_rr = g2 + phxx * sn * sn
    v_rt = phxx * r * sn * cs + phx * cs
    v_tt = phxx * r * r * cs * cs - phx * r * sn
    return v_r, v_t, v_rr, v_rt, v_tt, r - (1.0 + ti.sqrt(1.0 - q2))


def _parts(tangent: bool) -> tuple:
    """(H5, H4, H3, H2, H1) as f(y, v, p, s) -> bracket, outside in."""

    @ti.func
    def kick(y: ti.template(), v: ti.template(), p: ti.template(), s):
        v_r, v_t, v_rr, v_rt, v_tt, gap = _kick_terms(y, p)
        if ti.static(tangent):
            for k in ti.static(range(0, len(v), 4)):
                dr, dt = v[k], v[k + 1]
                v[k + 2] -= s * (v_rr * dr + v_rt * dt)
                v[k + 3] -= s * (v_rt * dr + v_tt * dt)
        y[2] -= s * v_r
        y[3] -= s * v_t
        y[4] += s
        return gap

    @ti.func
    def drift(y: ti.template(), v: ti.template(), p: ti.template(), s):
        if ti.static(tangent):
            flow_B_tan(y, v, s)
        else:
            flow_B(y, s)
        return y[0] - (1.0 + ti.sqrt(1.0 - p[4] * p[4]))

    @ti.func
    def radial(y: ti.template(), v: ti.template(), p: ti.template(), s):
        out = y[0] * 0.0
        if ti.static(tangent):
            out = flow_C_tan(y, v, s)
        else:
            out = flow_C(y, s)
        return out

    @ti.func
    def charge(y: ti.template(), v: ti.template(), p: ti.template(), s):
        q2 = p[4] * p[4]
        r, pr = y[0], y[2]
        ir = 1.0 / r
        b = r * r + 2.0 * q2 * s * pr * ir
        rn = ti.sqrt(ti.max(b, 0.0))
        ratio = rn * ir
        if ti.static(tangent):
            for k in ti.static(range(0, len(v), 4)):
                dr, dp = v[k], v[k + 2]
                db = (2.0 * r - 2.0 * q2 * s * pr * ir * ir) * dr + 2.0 * q2 * s * ir * dp
                drn = 0.5 * db / rn
                v[k] = drn
                v[k + 2] = ratio * dp + pr * (drn * ir - rn * dr * ir * ir)
        y[0] = rn
        y[2] = pr * ratio
        return b

    @ti.func
    def angular(y: ti.template(), v: ti.template(), p: ti.template(), s):
        if ti.static(tangent):
            flow_n_tan(y, v, 1.0, 2, s)
        else:
            flow_n(y, 1.0, 2, s)
        return ti.math.inf
    return angular, charge, radial, drift, kick


def make_step(stages, fused: bool, unroll: bool, tangent: bool):
    """One step of the composition with S2 weights ``stages`` (the tangent map rides along when
    ``tangent``)."""
    return make_split_step(_parts(bool(tangent)), stages, fused, unroll)


@ti.func
def energy_error(y: ti.template(), p: ti.template()):
    ir, _sn, _cs, f, n, X, u = _fields(y, p)
    h = -n * n / (2.0 * f) + u * u / (2.0 * X * X) + 0.5 * f * y[2] * y[2] + y[3] * y[3] * ir * ir * 0.5
    return ti.abs(h + 0.5)


@ti.func
def classify(y: ti.template(), bmin, escape_radius: ti.f64):
    """2 captured (a finite bracket <= 0: inside r_+ or a plunging flow), 5 non-finite, 3 escaped,
    4 axis, else 0."""
    finite = ti.abs(y[0]) < ti.math.inf
    for c in ti.static(range(1, 5)):
        finite = finite & (ti.abs(y[c]) < ti.math.inf)
    captured = (bmin <= 0.0) & (bmin > -ti.math.inf)
    axis = (y[1] <= 0.0) | (y[1] >= ti.math.pi)
    return ti.select(captured, 2, ti.select(~finite, 5, ti.select(y[0] > escape_radius, 3, ti.select(axis, 4, 0))))


KERNEL = KernelSide(make_step=make_step, energy_error=energy_error, classify=classify)
