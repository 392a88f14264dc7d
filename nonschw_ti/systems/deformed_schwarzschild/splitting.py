"""The paper's seven-operator splitting as a schedule for the composer (``integrators.composer``).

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
their tangent maps, or the alpha-flows of ``sundman``) into one Taichi function
(``integrators.composer.compose``); the NumPy reference (``reference.step``) walks the same
schedule, so the two cannot drift apart. Every step returns the smallest plunge bracket met
(the C brackets, r - 2 after each drift, and the B_alpha bases): <= 0 means the orbit was
captured inside the step.
"""

import dataclasses
from typing import Callable

from ..._taichi import ti
from ...integrators.composer import compose, merged_weights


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
def guard(bmin, r):
    """min(bmin, r - 2), ignoring NaN: a drift that carries r inside the horizon inside a step
    marks the step as a plunge (status captured) even if later sub-flows blow up. Branch-free
    (bmin and r may be W lanes)."""
    return ti.select(r - 2.0 < bmin, r - 2.0, bmin)


def make_core(flows: FlowSet):
    """``core(y, v, p, s)``: C B A(s) B C with s/2 on the outer factors; returns the smaller
    of its brackets (C before and after, r - 2 after each drift, B's when it counts)."""

    @ti.func
    def core(y: ti.template(), v: ti.template(), p: ti.template(), s):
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


def make_step(flows: FlowSet, stages: tuple[float, ...], fused: bool, unroll: bool = True):
    """``step(y, v, p, s) -> bracket``: one step of the composition over ``flows``: the stages
    unrolled (at most UNROLL_STAGES) or as a run-time loop over ``stage_table``'s weights; either
    way the same operations in the same order as the schedule, so the same bits as
    ``reference.step``."""
    core = make_core(flows)

    @ti.func
    def apply(kind: ti.template(), y: ti.template(), v: ti.template(), p: ti.template(), sub, bmin):
        out = bmin
        if ti.static(kind[0] == "core"):
            out = ti.min(bmin, core(y, v, p, sub))
        elif ti.static(kind[0] == "angular"):
            flows.angular[kind[1]](y, v, p, sub)
        else:
            flows.angular_all(y, v, p, sub)
        return out
    return compose(apply, schedule(tuple(stages), bool(fused)), unroll)
