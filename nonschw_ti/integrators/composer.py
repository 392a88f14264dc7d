"""The composer: a scheme's S2 stages turned into one step, for every system and path.

A symmetric composition S(sigma) = S2(c_1 sigma) ... S2(c_m sigma) is written down once, as a
*schedule*: per stage, a tuple of operations with constant weights, the sub-step of an
operation being weight * sigma. ``compose(apply, schedule, unroll)`` turns a schedule into one
Taichi function, given ``apply`` (one operation of a kind over its sub-step): the stages
unrolled, selected by a run-time index or read from a weight table, the same operations in the
same order either way.

A system split into parts that are each solved exactly, H = H_1 + ... + H_n, needs only the
parts: ``split_schedule`` writes each stage c as the leapfrog

    S2(c s) = F_1(c s/2) ... F_{n-1}(c s/2) F_n(c s) F_{n-1}(c s/2) ... F_1(c s/2)

and ``make_split_step(parts, stages, fused)`` composes it (fused: the two half-steps of F_1
between neighbouring stages merged into one of weight (c_i + c_{i+1})/2, ``merged_weights``).
The paper's metric writes its own schedule of seven operators over the same ``compose``
(``systems.deformed_schwarzschild.splitting``). Every step returns the smallest bracket its
parts met: <= 0 marks a step that the system's ``classify`` reads as ended (a plunge).
"""

from .._taichi import ti
from .lanemath import full_like


def merged_weights(stages: tuple[float, ...]) -> tuple[float, ...]:
    """(c_i + c_{i+1})/2 for each stage i (c_{m+1} = 0): the merged D..G half-steps of a fused step."""
    n = len(stages)
    return tuple(0.5 * (stages[i] + (stages[i + 1] if i + 1 < n else 0.0)) for i in range(n))


#: Schemes of at most this many stages are unrolled (S2, S4: about 15 % faster per step at four
#: lanes); longer ones loop over their stage table (S8-KahanLi at four lanes: 2.4 s to compile
#: instead of about 2 minutes, and faster too: the unrolled code outgrows the instruction cache).
UNROLL_STAGES = 3
SELECT_STAGES = 3


def stage_table(program: tuple) -> tuple[tuple, tuple, tuple]:
    """(lead, kinds, weights): a schedule as its leading operations (the first D..G half-step of a
    fused step), the operation kinds every stage repeats (("angular", j), ("core",), ...) and each
    stage's weights: the stages run as a loop over the rows of one table, so the code (and its
    compile time) does not grow with the number of stages."""
    stages = [list(ops) for ops in program]
    lead = ()
    if len(stages[0]) > len(stages[-1]):
        lead, stages[0] = tuple(stages[0][:1]), stages[0][1:]
    kinds = tuple(op[:-1] for op in stages[0])
    if any(tuple(op[:-1] for op in ops) != kinds for ops in stages):  # pragma: no cover - by construction
        raise ValueError("the stages of a schedule must repeat the same operations")
    return lead, kinds, tuple(tuple(op[-1] for op in ops) for ops in stages)


def split_schedule(n_parts: int, stages: tuple[float, ...], fused: bool) -> tuple:
    """The schedule of a symmetric composition over a splitting H = H_1 + ... + H_n into parts
    that are each exactly solvable: per stage c, the leapfrog

        S2(c s) = F_1(c s/2) ... F_{n-1}(c s/2) F_n(c s) F_{n-1}(c s/2) ... F_1(c s/2)

    as operations ("part", j, weight). Fused: the two half-steps of F_1 between neighbouring
    stages merged into one of weight (c_i + c_{i+1})/2, as the metric's schedule merges D..G."""
    if n_parts < 2:
        raise ValueError(f"a splitting has at least two parts, not {n_parts}")
    up = lambda c, first: tuple(("part", j, 0.5 * c) for j in range(first, n_parts - 1))
    down = lambda c, last: tuple(("part", j, 0.5 * c) for j in range(n_parts - 2, last - 1, -1))
    middle = lambda c: (("part", n_parts - 1, c),)
    if not fused:
        return tuple(up(c, 0) + middle(c) + down(c, 0) for c in stages)
    merged = merged_weights(stages)
    return tuple(((("part", 0, 0.5 * stages[0]),) if i == 0 else ()) + up(c, 1) + middle(c) + down(c, 1)
                 + (("part", 0, merged[i]),) for i, c in enumerate(stages))


def make_split_step(parts: tuple, stages: tuple[float, ...], fused: bool, unroll: bool = True):
    """``step(y, v, p, s) -> bracket`` for a system given as a splitting: ``parts`` the exact
    flows f(y, v, p, s) -> bracket of its parts, in the order of ``split_schedule`` (the
    brackets' smallest is returned: <= 0 marks a step its ``classify`` reads as ended)."""
    parts = tuple(parts)

    @ti.func
    def apply(kind: ti.template(), y: ti.template(), v: ti.template(), p: ti.template(), sub, bmin):
        return ti.min(bmin, parts[kind[1]](y, v, p, sub))
    return compose(apply, split_schedule(len(parts), tuple(stages), bool(fused)), unroll)


def compose(apply, program: tuple, unroll: bool = True):
    """One step as a ti.func from a schedule and ``apply(kind, y, v, p, sub, bmin) -> bmin`` (one
    operation of that kind over the sub-step ``sub``): the stages unrolled (at most UNROLL_STAGES),
    selected by a run-time stage index (at most SELECT_STAGES) or read from a weight table."""
    lead, kinds, weights = stage_table(program)
    n_stages, n_ops = len(weights), len(kinds)

    @ti.func
    def step(y: ti.template(), v: ti.template(), p: ti.template(), s):
        bmin = full_like(y[0], ti.math.inf)
        for k in ti.static(range(len(lead))):
            bmin = apply(ti.static(lead[k][:-1]), y, v, p, ti.static(lead[k][-1]) * s, bmin)
        if ti.static(unroll and n_stages <= UNROLL_STAGES):
            for i in ti.static(range(n_stages)):
                for k in ti.static(range(n_ops)):
                    bmin = apply(ti.static(kinds[k]), y, v, p, ti.static(weights[i][k]) * s, bmin)
        elif ti.static(n_stages <= SELECT_STAGES):
            for i in range(n_stages):
                for k in ti.static(range(n_ops)):
                    w = ti.static(weights[0][k]) * s
                    for j in ti.static(range(1, n_stages)):
                        if ti.static(weights[j][k] != weights[0][k]):
                            w = ti.select(i == j, ti.static(weights[j][k]) * s, w)
                    bmin = apply(ti.static(kinds[k]), y, v, p, w, bmin)
        else:
            table = ti.Matrix(weights, dt=ti.f64)
            for i in range(n_stages):
                for k in ti.static(range(n_ops)):
                    bmin = apply(ti.static(kinds[k]), y, v, p, table[i, k] * s, bmin)
        return bmin
    return step
