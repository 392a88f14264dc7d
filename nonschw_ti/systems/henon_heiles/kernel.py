"""The Henon-Heiles system's exact parts as Taichi functions (``systems.henon_heiles``):

    V (kick):   p_x -= s (x + 2 x y),   p_y -= s (y + x^2 - y^2)
    T (drift):  x += s p_x,  y += s p_y,  t += s

with their Jacobians on deviation vectors v = (dx, dy, dp_x, dp_y) (K of them, one after the other):

    V:  dp_x -= s ((1 + 2 y) dx + 2 x dy),   dp_y -= s (2 x dx + (1 - 2 y) dy)
    T:  dx += s dp_x,  dy += s dp_y

composed by ``composer.make_split_step`` with V outside: S2(s) = V(s/2) T(s) V(s/2).
"""
from ..._taichi import ti
from ...system.contract import KernelSide
from ...integrators.composer import make_split_step


def _parts(tangent: bool) -> tuple:
    """(V, T) as f(y, v, p, s) -> bracket; with ``tangent`` their Jacobians act on ``v``."""

    @ti.func
    def kick(y: ti.template(), v: ti.template(), p: ti.template(), s):
        x, q = y[0], y[1]
        if ti.static(tangent):
            for k in ti.static(range(0, len(v), 4)):  # (the Jacobian at the old state)
                dx, dy = v[k], v[k + 1]
                v[k + 2] -= s * ((1.0 + 2.0 * q) * dx + 2.0 * x * dy)
                v[k + 3] -= s * (2.0 * x * dx + (1.0 - 2.0 * q) * dy)
        y[2] -= s * (x + 2.0 * x * q)
        y[3] -= s * (q + x * x - q * q)
        return ti.math.inf

    @ti.func
    def drift(y: ti.template(), v: ti.template(), p: ti.template(), s):
        if ti.static(tangent):
            for k in ti.static(range(0, len(v), 4)):
                v[k] += s * v[k + 2]
                v[k + 1] += s * v[k + 3]
        y[0] += s * y[2]
        y[1] += s * y[3]
        y[4] += s
        return ti.math.inf
    return kick, drift


def make_step(stages, fused: bool, unroll: bool, tangent: bool):
    """One step of the composition with S2 weights ``stages``, carrying the deviation vectors
    of ``v`` by the exact tangent map when ``tangent``."""
    return make_split_step(_parts(bool(tangent)), stages, fused, unroll)


@ti.func
def energy_error(y: ti.template(), p: ti.template()):
    x, q = y[0], y[1]
    h = 0.5 * (y[2] * y[2] + y[3] * y[3]) + 0.5 * (x * x + q * q) + x * x * q - q * q * q / 3.0
    return ti.abs(h - p[0])


@ti.func
def classify(y: ti.template(), bmin, escape_radius: ti.f64):
    """5 non-finite, 3 escaped (x^2 + y^2 > escape_radius^2), else 0."""
    finite = ti.abs(y[0]) < ti.math.inf
    for c in ti.static(range(1, 5)):
        finite = finite & (ti.abs(y[c]) < ti.math.inf)
    far = y[0] * y[0] + y[1] * y[1] > escape_radius * escape_radius
    return ti.select(~finite, 5, ti.select(far, 3, 0))


KERNEL = KernelSide(make_step=make_step, energy_error=energy_error, classify=classify)
