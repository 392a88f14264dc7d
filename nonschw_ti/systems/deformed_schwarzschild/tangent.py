"""Tangent maps: the exact Jacobians of the sub-flows, applied to a deviation vector.

Each ``*_tan`` function advances the state ``y`` exactly as its twin in ``flows`` (same
operations, so a tangent run follows the same orbit bit for bit) and the deviation ``v`` = (dr,
dtheta, dp_r, dp_theta) by the Jacobian of that flow at the old state; ``v`` may hold K such
vectors one after the other (4K values), each advanced by the same Jacobian, computed once (a
vector's operations do not depend on K: K = 1 is the single vector). Composed in the order of the
scheme, they give the exact tangent map of the splitting scheme, which is symplectic like the
scheme itself.

Jacobians (derived by differentiating the closed-form flows of ``flows.py``):

A (kick by -grad V, V = H1(r, theta)): dp_r -= s (V_rr dr + V_rt dth), dp_th -= s (V_rt dr + V_tt dth).
  With X = r sin(theta), u = L - Q X^2/2, W = Q + u/X^2, Phi(X) = u^2/(2 X^2):
      Phi_X  = -u W / X
      Phi_XX = Q W + u Q / X^2 + 2 u^2 / X^4 + u W / X^2
  and V = -E^2 r/(2 (r-2)) + (1+h) Phi(X) + p0 (1+h):
      V_rr = -2 E^2/(r-2)^3 + h'' Phi + 2 h' Phi_X sin + (1+h) Phi_XX sin^2 + p0 h''
      V_rt = h' Phi_X r cos + (1+h) (Phi_XX r sin cos + Phi_X cos)
      V_tt = (1+h) (Phi_XX r^2 cos^2 - Phi_X r sin)
  h'' = 2 k1/r^3 + 6 k2/r^4 + 12 k3/r^5.
B: dr += s dp_r.
C: b = r^(3/2) - 3 s p_r / sqrt(r), r' = b^(2/3), p_r' = p_r sqrt(r'/r):
      db    = (3/2) (sqrt(r) + s p_r / r^(3/2)) dr - 3 s / sqrt(r) dp_r
      dr'   = (2/3) (r'/b) db
      dp_r' = sqrt(r'/r) dp_r + (p_r'/2) (dr'/r' - dr/r)
D..G (c p_th^2/(2 r^m)):
      dth += s c (dp_th / r^m - m p_th dr / r^(m+1))
      dp_r += s (m/2) c (2 p_th dp_th / r^(m+1) - (m+1) p_th^2 dr / r^(m+2))
D..G fused, with G1 = (1+h)/r^2 and G2 = [(1+k0) + 3k1/(2r) + 2k2/r^2 + 5k3/(2r^3)]/r^3:
      G1' = -2 G2,   G2' = -[3(1+k0) + 6 k1/r + 10 k2/r^2 + 15 k3/r^3]/r^4
      dth += s (G1 dp_th + p_th G1' dr),   dp_r += s (2 p_th G2 dp_th + p_th^2 G2' dr)
"""
from ..._taichi import ti
from .splitting import FlowSet
from .flows import cbrt_pos, flow_A, flow_B, flow_DG, flow_n
from ...integrators.lanemath import sin_cos

vec4 = ti.types.vector(4, ti.f64)


@ti.func
def h1_derivatives(y: ti.template(), p: ti.template()):
    """(1 + h, H1, dH1/dr, dH1/dtheta, and the second derivatives rr, r-theta, theta-theta) of the
    kick potential H1(r, theta) = -E^2/(2f) + (1+h) Phi(X) + p0 (1+h), X = r sin(theta); see
    the module doc. Shared by the tangent of A and by the alpha-kick of ``sundman``."""
    E, L, Q, k0, k1, k2, k3 = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    r = y[0]
    sn, cs = sin_cos(y[1])
    ir = 1.0 / r
    g = 1.0 + (k0 + ir * (k1 + ir * (k2 + ir * k3)))
    dh = -ir * ir * (k1 + ir * (2.0 * k2 + ir * 3.0 * k3))
    d2h = ir * ir * ir * (2.0 * k1 + ir * (6.0 * k2 + ir * 12.0 * k3))
    X = r * sn
    X2 = X * X
    u = L - 0.5 * Q * X2
    W = Q + u / X2
    phi = u * u / (2.0 * X2)
    phi_x = -u * W / X
    phi_xx = Q * W + u * Q / X2 + 2.0 * u * u / (X2 * X2) + u * W / X2
    rm2 = r - 2.0
    V = -E * E * r / (2.0 * rm2) + g * phi + 0.5 * g
    V_r = E * E / (rm2 * rm2) + dh * phi + g * phi_x * sn + 0.5 * dh
    V_t = g * phi_x * r * cs
    V_rr = (-2.0 * E * E / (rm2 * rm2 * rm2) + d2h * phi + 2.0 * dh * phi_x * sn
            + g * phi_xx * sn * sn + 0.5 * d2h)
    V_rt = dh * phi_x * r * cs + g * (phi_xx * r * sn * cs + phi_x * cs)
    V_tt = g * (phi_xx * r * r * cs * cs - phi_x * r * sn)
    return g, V, V_r, V_t, V_rr, V_rt, V_tt


@ti.func
def flow_A_tan(y: ti.template(), v: ti.template(), p: ti.template(), s):
    """Kick A and its Jacobian (minus the Hessian of H1 in (r, theta)); see the module doc."""
    _g, _V, _V_r, _V_t, v_rr, v_rt, v_tt = h1_derivatives(y, p)
    for q in ti.static(range(0, len(v), 4)):  # (each deviation vector v[q:q + 4])
        dr = v[q]
        dth = v[q + 1]
        v[q + 2] -= s * (v_rr * dr + v_rt * dth)
        v[q + 3] -= s * (v_rt * dr + v_tt * dth)
    flow_A(y, p, s)


@ti.func
def flow_B_tan(y: ti.template(), v: ti.template(), s):
    """Drift B and its Jacobian: dr += s dp_r."""
    for q in ti.static(range(0, len(v), 4)):
        v[q] += s * v[q + 2]
    flow_B(y, s)


@ti.func
def flow_C_tan(y: ti.template(), v: ti.template(), s):
    """Flow C (p_r^2/r conserved) and its Jacobian; returns the bracket b."""
    r = y[0]
    pr = y[2]
    isr = 1.0 / ti.sqrt(r)
    b = (r * r - 3.0 * s * pr) * isr
    c, ok = cbrt_pos(b)
    prn = pr * c * isr
    rn = c * c
    ir = isr * isr
    for q in ti.static(range(0, len(v), 4)):
        db = 1.5 * (1.0 / isr + s * pr * ir * isr) * v[q] - 3.0 * s * isr * v[q + 2]
        drn = (2.0 / 3.0) * (rn / b) * db
        dprn = c * isr * v[q + 2] + 0.5 * prn * (drn / rn - v[q] * ir)
        v[q] = drn
        v[q + 2] = dprn
    y[2] = prn
    y[0] = rn
    return ti.select(ok, b, ti.min(b, 0.0))  # (a cube root that did not converge: a plunge, as in flow_C)


@ti.func
def flow_n_tan(y: ti.template(), v: ti.template(), c, m: ti.template(), s):
    """Flow of c p_theta^2/(2 r^m) and its Jacobian (r, p_theta fixed)."""
    r = y[0]
    pt = y[3]
    rm = r * r
    for _ in ti.static(range(2, m)):
        rm = rm * r
    for q in ti.static(range(0, len(v), 4)):
        dr = v[q]
        dpt = v[q + 3]
        v[q + 1] += s * c * (dpt / rm - m * pt * dr / (rm * r))
        v[q + 2] += s * 0.5 * m * c * (2.0 * pt * dpt / (rm * r) - (m + 1) * pt * pt * dr / (rm * r * r))
    flow_n(y, c, m, s)


@ti.func
def flow_DG_tan(y: ti.template(), v: ti.template(), p: ti.template(), s):
    """Fused D..G and its Jacobian."""
    k0, k1, k2, k3 = p[3], p[4], p[5], p[6]
    r = y[0]
    pt = y[3]
    ir = 1.0 / r
    ir2 = ir * ir
    g1 = ir2 * ((1.0 + k0) + ir * (k1 + ir * (k2 + ir * k3)))
    g2 = ir2 * ir * ((1.0 + k0) + ir * (1.5 * k1 + ir * (2.0 * k2 + ir * 2.5 * k3)))
    g2p = -ir2 * ir2 * (3.0 * (1.0 + k0) + ir * (6.0 * k1 + ir * (10.0 * k2 + ir * 15.0 * k3)))
    for q in ti.static(range(0, len(v), 4)):
        dr = v[q]
        dpt = v[q + 3]
        v[q + 1] += s * (g1 * dpt - 2.0 * pt * g2 * dr)
        v[q + 2] += s * (2.0 * pt * g2 * dpt + pt * pt * g2p * dr)
    flow_DG(y, p, s)


@ti.func
def _drift_tan(y: ti.template(), v: ti.template(), p: ti.template(), s):
    flow_B_tan(y, v, s)
    return ti.math.inf


@ti.func
def _radial_tan(y: ti.template(), v: ti.template(), p: ti.template(), s):
    return flow_C_tan(y, v, s)


def _angular_tan(j: int):
    """D, E, F, G (j = 0..3) with their Jacobians."""
    m = j + 2

    @ti.func
    def angular(y: ti.template(), v: ti.template(), p: ti.template(), s):
        if ti.static(j == 0):
            flow_n_tan(y, v, 1.0 + p[3], m, s)
        else:
            flow_n_tan(y, v, p[3 + j], m, s)
    return angular


#: The paper's flows with their tangent maps, for ``splitting.make_step``.
PAPER_TANGENT = FlowSet(name="paper-tangent", kick=flow_A_tan, drift=_drift_tan, radial=_radial_tan,
                        angular=tuple(_angular_tan(j) for j in range(4)), angular_all=flow_DG_tan,
                        drift_bracket=False)
