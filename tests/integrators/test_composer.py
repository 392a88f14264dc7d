"""The composer: the metric's schedule of every scheme is the composition it claims to be."""
import math

import numpy as np
import pytest

from nonschw_ti import SCHEMES, initial_states, propagate
from nonschw_ti.systems.deformed_schwarzschild import reference
from nonschw_ti.systems.deformed_schwarzschild.splitting import schedule

from conftest import FIG1

FIG1_STATE = initial_states(np.tile(FIG1.as_row(), (2, 1)), [15.0, 50.0])
FLOWS = ("angular0", "angular1", "angular2", "angular3", "core")


def _total_weights(program) -> dict:
    """Summed weight of each operation over one step (core's weight is its kick's)."""
    total = dict.fromkeys(FLOWS, 0.0)
    for stage in program:
        for op in stage:
            if op[0] == "core":
                total["core"] += op[1]
            elif op[0] == "angular":
                total[f"angular{op[1]}"] += op[2]
            else:
                for j in range(4):
                    total[f"angular{j}"] += op[1]
    return total


@pytest.mark.parametrize("fused", [False, True], ids=["literal", "fused"])
@pytest.mark.parametrize("name", list(SCHEMES))
def test_every_flow_gets_the_whole_step(name, fused):
    # a consistent splitting advances every part of H by exactly sigma per step
    for flow, weight in _total_weights(schedule(SCHEMES[name].stages, fused)).items():
        assert math.isclose(weight, 1.0, rel_tol=0, abs_tol=1e-14), (flow, weight)


def test_literal_s2_is_the_seven_operator_palindrome():
    (stage,) = schedule((1.0,), fused=False)
    names = [("DEFG"[op[1]] if op[0] == "angular" else "CBABC") for op in stage]
    assert "".join(names) == "GFEDCBABCDEFG"
    assert [op[-1] for op in stage] == [0.5] * 4 + [1.0] + [0.5] * 4


@pytest.mark.parametrize("name", list(SCHEMES))
def test_fused_schedule_merges_neighbouring_half_steps(name):
    stages = SCHEMES[name].stages
    program = schedule(stages, fused=True)
    cores = [op[1] for stage in program for op in stage if op[0] == "core"]
    assert cores == list(stages)
    between = [op[1] for stage in program for op in stage if op[0] == "angular_all"]
    assert len(between) == len(stages) + 1
    assert between[0] == 0.5 * stages[0] and between[-1] == 0.5 * stages[-1]


@pytest.mark.parametrize("fused", [False, True], ids=["literal", "fused"])
def test_reference_and_kernel_walk_the_same_schedule(fused):
    # bit for bit: the NumPy reference and the Taichi kernel interpret one schedule
    state, status = FIG1_STATE
    y, st, steps, _ = reference.propagate(state, np.tile(FIG1.as_row(), (2, 1)), 1.0, 50, scheme="S6-KahanLi", fused=fused)
    res = propagate(state, FIG1.as_row(), 1.0, 50, scheme="S6-KahanLi", fused=fused, status=status)
    np.testing.assert_array_equal(res.state, y)
