"""Going on from where a run stopped (``propagate(carry=)``): a run cut into pieces at any step
counts (or proper times) and carried on from each piece's end state, companion, accumulators and
counters equals one run to the end, bit for bit, for every indicator, with and without alpha; an
orbit that ended (captured, escaped) stays as it was; a carry of the wrong shape is refused."""

import numpy as np
import pytest

from nonschw_ti.api import Carry, propagate
from nonschw_ti.errors import NonschwError
from nonschw_ti.systems.deformed_schwarzschild import Params, initial_states
from nonschw_ti.system import Status

FIG6A = Params(E=0.9915, L=4.0, Q=8e-4, k0=1e-4, k1=1e-2, k2=0.1, k3=1.0)


def _batch(n: int = 7):
    """Q over Fig. 6a's range at r0 = 70 and 15, and one orbit at r0 = 3 that plunges early."""
    params = np.tile(FIG6A.as_row(), (n, 1))
    params[:, 2] = np.linspace(5e-4, 1.2e-3, n)
    r0 = np.where(np.arange(n) % 2 == 0, 15.0, 70.0)
    r0[3] = 3.0
    state, status = initial_states(params, r0)
    return state, params, status


def _outputs(res) -> list:
    return [res.state, res.steps, res.status, res.max_dJ, res.final_dJ, res.aux, res.acc,
            *(res.outputs[k] for k in sorted(res.outputs))]


def _same(a: list, b: list) -> bool:
    return all((x is None and y is None) or np.array_equal(x, y, equal_nan=True) for x, y in zip(a, b))


CASES = {
    "two-particle": dict(indicator="two-particle"),
    "tangent": dict(indicator="tangent"),
    "sali": dict(indicator="sali"),
    "gali": dict(indicator="gali"),
    "spectrum": dict(indicator="spectrum"),
    "plain": dict(),
    "two-particle alpha 3/2": dict(indicator="two-particle", alpha=1.5),
    "gali alpha 3/2": dict(indicator="gali", alpha=1.5),
}


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_pieces_equal_one_run(case):
    options = dict(CASES[case])
    state, params, status = _batch()
    step = 0.04 if options.get("alpha") else 4.0
    total = 3000
    whole = propagate(state, params, step, total, status=status, **options)
    res, done = None, 0
    for cut in (1, 700, 701, 2222, total):  # pieces of one step, of many, uneven
        if res is None:
            res = propagate(state, params, step, cut, status=status, **options)
        else:
            res = propagate(res.state, params, step, cut, status=res.status, aux=res.aux, carry=res.carry(),
                            **options)
        assert np.all(res.steps[res.status == Status.OK] == cut)
        done = cut
    assert done == total
    assert res.status[3] != Status.OK  # the plunging orbit ended in the first pieces and stayed so
    assert _same(_outputs(res), _outputs(whole))


def test_pieces_in_proper_time_equal_one_run():
    state, params, status = _batch()
    options = dict(indicator="two-particle", alpha=1.5)
    whole = propagate(state, params, 0.04, 10**6, status=status, until_tau=3000.0, **options)
    res = propagate(state, params, 0.04, 10**6, status=status, until_tau=1000.0, **options)
    assert np.all(res.state[res.status == Status.OK, 4] >= 1000.0)
    res = propagate(res.state, params, 0.04, 10**6, status=res.status, aux=res.aux, carry=res.carry(),
                    until_tau=3000.0, **options)
    assert _same(_outputs(res), _outputs(whole))


def test_a_carry_of_another_indicator_is_refused():
    state, params, status = _batch(4)
    res = propagate(state, params, 4.0, 10, status=status, indicator="two-particle")
    with pytest.raises(NonschwError, match="carry.acc has shape"):
        propagate(res.state, params, 4.0, 20, status=res.status, aux=res.aux[:, :4], carry=res.carry(),
                  indicator="tangent")
    with pytest.raises(NonschwError, match="holds no accumulators"):
        propagate(res.state, params, 4.0, 20, status=res.status, aux=res.aux,
                  carry=Carry(acc=None, steps=res.steps, max_dj=res.max_dJ, final_dj=res.final_dJ),
                  indicator="two-particle")
