"""The exact sub-flows of the time-transformed Hamiltonian, as Taichi functions.

Extended phase space (r, theta, p_r, p_theta; q0 = tau, p0 = 1/2); new time w with
d tau = (1 + h) dw. The Hamiltonian (1 + h) (H + p0) splits into seven parts, each solved
exactly over a step s (Zhang, Zhou, Liu & Wu, Universe 7, 488 (2021), with the typos of the
printed operators corrected; see docs/physics.md):

    H1 = -E^2/(2f) + (1+h) u^2/(2 r^2 sin^2) + p0 (1+h)     -> flow_A (kick)
    H2 = p_r^2/2                                              -> flow_B (drift)
    H3 = -p_r^2/r                                             -> flow_C
    H4..H7 = c p_theta^2/(2 r^m), (c, m) = (1+k0, 2), (k1, 3), (k2, 4), (k3, 5)  -> flow_n

A state ``y`` is a local ``ti.Vector`` of 5 (r, theta, p_r, p_theta, tau), updated in place;
``p`` is a ``ti.Vector`` of 7 (E, L, Q, k0, k1, k2, k3). The NumPy twins live in
``reference`` with the same operation order; ``PAPER`` bundles the flows for the one composer
(``splitting.make_step``).
"""

from ..._taichi import ti
from .splitting import FlowSet
from ...integrators.lanemath import cbrt_guess, cbrt_near, sin_cos

vec5 = ti.types.vector(5, ti.f64)
vec7 = ti.types.vector(7, ti.f64)

@ti.func
def cbrt_pos(x):
    """Cube root of x > 0 without libm (Taichi has no cbrt): ``lanemath.cbrt_guess`` (the
    exponent bits divided by 3, within 3.2 %), two Halley steps and a Newton polish; within
    1 ulp of the correctly rounded cube root (glibc's cbrt is within 3) for 1e-225 <= x <= 1e230,
    bit-identical to ``reference.cbrt_pos``. Works on an f64 or on W lanes; returns (root, ok)
    with ok = 0 where the polish did not converge (x <= 0, non-finite, out of that range)."""
    return cbrt_near(x, cbrt_guess(x), 2)


@ti.func
def flow_A(y: ti.template(), p: ti.template(), s):
    """Kick of H1 (r, theta fixed). With u = L - Q r^2 sin^2/2, W = Q + u/(r^2 sin^2) and
    h' = -k1/r^2 - 2 k2/r^3 - 3 k3/r^4:

        p_r     += s [ -E^2/(r^2 f^2) - h' u^2/(2 r^2 sin^2) + (1+h) u W / r - p0 h' ]
        p_theta += s (1+h) u W cot(theta)
        tau     += s (1+h)

    (the p0 term appears once; the paper prints it twice). Evaluated with three divisions:
    1/r, 1/(r^2 sin^2) and 1/(r - 2) = 1/(r f).
    """
    E, L, Q, k0, k1, k2, k3 = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    r = y[0]
    sn, cs = sin_cos(y[1])
    ir = 1.0 / r
    hh = k0 + ir * (k1 + ir * (k2 + ir * k3))
    dh = -ir * ir * (k1 + ir * (2.0 * k2 + ir * 3.0 * k3))
    s2 = sn * sn
    u = L - 0.5 * Q * r * r * s2
    ir2s2 = ir * ir / s2  # 1/(r^2 sin^2)
    W = Q + u * ir2s2
    irf = 1.0 / (r - 2.0)  # 1/(r f)
    f1 = -E * E * irf * irf - 0.5 * dh * u * u * ir2s2 + (1.0 + hh) * u * W * ir - 0.5 * dh
    f2 = (1.0 + hh) * u * W * cs / sn
    y[2] += s * f1
    y[3] += s * f2
    y[4] += s * (1.0 + hh)


@ti.func
def flow_B(y: ti.template(), s):
    """Drift of H2 = p_r^2/2: r += s p_r (the paper prints d/dp_r; it is d/dr)."""
    y[0] += s * y[2]


@ti.func
def flow_C(y: ti.template(), s):
    """Exact flow of H3 = -p_r^2/r, along which p_r^2/r is conserved:

        r_new = (r^(3/2) - 3 s p_r / sqrt(r))^(2/3),   p_r,new = p_r sqrt(r_new / r)

    computed as b = (r^2 - 3 s p_r)/sqrt(r), c = b^(1/3) = sqrt(r_new), r_new = c^2,
    p_r,new = p_r c / sqrt(r) (one square root, one division and one cube root).
    Returns the bracket b; b <= 0 means the orbit plunged (status captured), and so does a
    cube root that did not converge (then 0 is returned: b far outside 1e-225..1e230).
    """
    r = y[0]
    pr = y[2]
    isr = 1.0 / ti.sqrt(r)
    b = (r * r - 3.0 * s * pr) * isr
    c, ok = cbrt_pos(b)  # b^(1/3) = sqrt(r_new)
    y[2] = pr * c * isr
    y[0] = c * c
    return ti.select(ok, b, ti.min(b, 0.0))


@ti.func
def flow_n(y: ti.template(), c, m: ti.template(), s):
    """Exact flow of c p_theta^2/(2 r^m) (r, p_theta fixed):

        theta += s c p_theta / r^m,    p_r += s (m/2) c p_theta^2 / r^(m+1)

    (D, E, F, G for (c, m) = (1+k0, 2), (k1, 3), (k2, 4), (k3, 5); the p_r sign is plus.)
    """
    ir = 1.0 / y[0]
    pt = y[3]
    irm = ir * ir
    for _ in ti.static(range(2, m)):
        irm = irm * ir
    y[1] += s * c * pt * irm
    y[2] += s * 0.5 * m * c * pt * pt * irm * ir


@ti.func
def flow_DG(y: ti.template(), p: ti.template(), s):
    """D E F G fused: the exact flow of (1+h) p_theta^2/(2 r^2) (the four commute):

        theta += s p_theta (1+h) / r^2
        p_r   += s p_theta^2 [ (1+k0) + 3 k1/(2r) + 2 k2/r^2 + 5 k3/(2 r^3) ] / r^3
    """
    k0, k1, k2, k3 = p[3], p[4], p[5], p[6]
    r = y[0]
    pt = y[3]
    ir = 1.0 / r
    ir2 = ir * ir
    y[1] += s * pt * ir2 * ((1.0 + k0) + ir * (k1 + ir * (k2 + ir * k3)))
    y[2] += s * pt * pt * ir2 * ir * ((1.0 + k0) + ir * (1.5 * k1 + ir * (2.0 * k2 + ir * 2.5 * k3)))


@ti.func
def hamiltonian(y: ti.template(), p: ti.template()):
    """H of (H1): -E^2/(2 f (1+h)) + u^2/(2 r^2 sin^2) + f p_r^2/(2 (1+h)) + p_theta^2/(2 r^2)."""
    E, L, Q, k0, k1, k2, k3 = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    r = y[0]
    sn, _ = sin_cos(y[1])
    f = 1.0 - 2.0 / r
    ir = 1.0 / r
    g = 1.0 + (k0 + ir * (k1 + ir * (k2 + ir * k3)))
    s2 = sn * sn
    u = L - 0.5 * Q * r * r * s2
    return (-E * E / (2.0 * f * g) + u * u / (2.0 * r * r * s2)
            + f * y[2] * y[2] / (2.0 * g) + y[3] * y[3] / (2.0 * r * r))


@ti.func
def classify_step(y: ti.template(), bmin, escape_radius: ti.f64):
    """Status after a step, first match: 2 captured (a finite bracket <= 0, or r <= 2),
    5 non-finite, 3 escaped (r > escape_radius), 4 axis (theta outside (0, pi)), else 0
    (the codes of ``system.Status``). Branch-free: y[c] and bmin may be W lanes, and so is the code."""
    finite = ti.abs(y[0]) < ti.math.inf
    for c in ti.static(range(1, 5)):
        finite = finite & (ti.abs(y[c]) < ti.math.inf)
    captured = ((bmin <= 0.0) & (bmin > -ti.math.inf)) | (y[0] <= 2.0)
    axis = (y[1] <= 0.0) | (y[1] >= ti.math.pi)
    return ti.select(captured, 2, ti.select(~finite, 5, ti.select(y[0] > escape_radius, 3, ti.select(axis, 4, 0))))


@ti.func
def _kick(y: ti.template(), v: ti.template(), p: ti.template(), s):
    flow_A(y, p, s)


@ti.func
def _drift(y: ti.template(), v: ti.template(), p: ti.template(), s):
    flow_B(y, s)
    return ti.math.inf  # a drift alone cannot plunge (the composer guards r - 2 after it)


@ti.func
def _radial(y: ti.template(), v: ti.template(), p: ti.template(), s):
    return flow_C(y, s)


def _angular(j: int):
    """D, E, F, G (j = 0..3): c p_theta^2/(2 r^m) with (c, m) = (1 + k0, 2), (k1, 3), (k2, 4), (k3, 5)."""
    m = j + 2

    @ti.func
    def angular(y: ti.template(), v: ti.template(), p: ti.template(), s):
        if ti.static(j == 0):
            flow_n(y, 1.0 + p[3], m, s)
        else:
            flow_n(y, p[3 + j], m, s)
    return angular


@ti.func
def _angular_all(y: ti.template(), v: ti.template(), p: ti.template(), s):
    flow_DG(y, p, s)


#: The paper's seven flows (alpha = 0) for ``splitting.make_step``.
PAPER = FlowSet(name="paper", kick=_kick, drift=_drift, radial=_radial,
                angular=tuple(_angular(j) for j in range(4)), angular_all=_angular_all, drift_bracket=False)
