"""One composer: a scheme's S2 stages turned into one step, for every path.

A symmetric composition S(sigma) = S2(c_1 sigma) ... S2(c_m sigma) of the seven-operator leapfrog

    S2(s) = G F E D C B . A(s) . B C D E F G          (each outer factor with s/2)

is written down once, as a *schedule*: per stage, a tuple of operations with constant
weights, the sub-step of an operation being weight * sigma:

    ("angular", j, w)    the flow of one of D, E, F, G (j = 0..3) over w sigma
    ("angular_all", w)   D..G as one exact flow (they commute) over w sigma
    ("core", c)          C B A B C: C and B over c sigma / 2, the kick A over c sigma

Literal: every stage is G F E D core D E F G. Fused: D..G as one flow, and the two half-steps
of D..G between neighbouring stages merged into one of weight (c_i + c_{i+1})/2 (the same map
up to rounding, fewer operations).

``make_step(flows, stages, fused)`` unrolls the schedule over a ``FlowSet`` (the paper's flows,
their tangent maps, or the alpha-flows of ``sundman``) into one Taichi function; the NumPy
reference (``reference.step``) walks the same schedule, so the two cannot drift apart.
Every step returns the smallest plunge bracket met (the C brackets, r - 2 after each drift,
and the B_alpha bases): <= 0 means the orbit was captured inside the step.
"""

import dataclasses
from typing import Callable

from .._taichi import ti


@dataclasses.dataclass(frozen=True)
class FlowSet:
    """The exact sub-flows of one splitting, each a ``ti.func`` f(y, v, p, s).

    y: the state (r, theta, p_r, p_theta, tau), v: the deviation vector (dr, dtheta, dp_r,
    dp_theta) carried by tangent flow sets (ignored by the others), p: (E, L, Q, k0..k3), s:
    the sub-step. ``drift`` (B) and ``radial`` (C) return a plunge bracket; ``drift_bracket``
    says whether B's counts (the alpha-drift can plunge; the paper's drift cannot)."""

    name: str
    kick: Callable
    drift: Callable
    radial: Callable
    angular: tuple
    angular_all: Callable
    drift_bracket: bool


def merged_weights(stages: tuple[float, ...]) -> tuple[float, ...]:
    """(c_i + c_{i+1})/2 for each stage i (c_{m+1} = 0): the merged D..G half-steps of a fused step."""
    n = len(stages)
    return tuple(0.5 * (stages[i] + (stages[i + 1] if i + 1 < n else 0.0)) for i in range(n))


def schedule(stages: tuple[float, ...], fused: bool) -> tuple:
    """The operations of one step of the composition with S2 weights ``stages`` (module doc),
    grouped by stage: a tuple with one tuple of operations per S2 stage."""
    if fused:
        merged = merged_weights(stages)
        first = (("angular_all", 0.5 * stages[0]),)
        return tuple((first if i == 0 else ()) + (("core", c), ("angular_all", merged[i]))
                     for i, c in enumerate(stages))
    return tuple(tuple(("angular", j, 0.5 * c) for j in (3, 2, 1, 0)) + (("core", c),)
                 + tuple(("angular", j, 0.5 * c) for j in (0, 1, 2, 3)) for c in stages)


@ti.func
def guard(bmin: ti.f64, r: ti.f64) -> ti.f64:
    """min(bmin, r - 2), ignoring NaN: a drift that carries r inside the horizon inside a step
    marks the step as a plunge (status captured) even if later sub-flows blow up."""
    out = bmin
    if r - 2.0 < bmin:
        out = r - 2.0
    return out


def make_core(flows: FlowSet):
    """``core(y, v, p, s)``: C B A(s) B C with s/2 on the outer factors; returns the smaller
    of its brackets (C before and after, r - 2 after each drift, B's when it counts)."""

    @ti.func
    def core(y: ti.template(), v: ti.template(), p: ti.template(), s: ti.f64) -> ti.f64:
        hs = 0.5 * s
        b1 = flows.radial(y, v, p, hs)
        bd = flows.drift(y, v, p, hs)
        if ti.static(flows.drift_bracket):
            b1 = ti.min(b1, bd)
        b1 = guard(b1, y[0])
        flows.kick(y, v, p, s)
        bd = flows.drift(y, v, p, hs)
        if ti.static(flows.drift_bracket):
            b1 = ti.min(b1, bd)
        b1 = guard(b1, y[0])
        b2 = flows.radial(y, v, p, hs)
        return ti.min(b1, b2)
    return core


def make_step(flows: FlowSet, stages: tuple[float, ...], fused: bool):
    """``step(y, v, p, s) -> bracket``: one step of the composition over ``flows``."""
    program = schedule(tuple(stages), bool(fused))
    core = make_core(flows)

    @ti.func
    def step(y: ti.template(), v: ti.template(), p: ti.template(), s: ti.f64) -> ti.f64:
        bmin = ti.math.inf
        for i in ti.static(range(len(program))):
            for k in ti.static(range(len(program[i]))):
                op = ti.static(program[i][k])
                if ti.static(op[0] == "core"):
                    bmin = ti.min(bmin, core(y, v, p, ti.static(op[1]) * s))
                elif ti.static(op[0] == "angular"):
                    flows.angular[op[1]](y, v, p, ti.static(op[2]) * s)
                else:
                    flows.angular_all(y, v, p, ti.static(op[1]) * s)
        return bmin
    return step
