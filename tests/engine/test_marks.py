"""Readings along the way (``propagate(marks=)``): every indicator output at each mark equals, bit
for bit, the run stopped at that mark (step counts, or proper times with ``until_tau``), for every
indicator, with and without alpha, with the stop at the threshold and from a carried run; the
marks change nothing of the run itself, nor does a lane count; an orbit that ends before a mark
(captured, stopped) reads there as it ended; bad marks are refused in one line."""

import numpy as np
import pytest

from nonschw_ti.api import propagate
from nonschw_ti.errors import NonschwError

from test_carry import CASES, _batch, _outputs, _same

INDICATORS = {k: v for k, v in CASES.items() if v.get("indicator")}


def _at(res, marks, direct) -> None:
    for c, mark in enumerate(marks):
        run = direct(mark)
        assert res.at_marks.keys() == run.outputs.keys()
        for name, values in run.outputs.items():
            assert np.array_equal(res.at_marks[name][:, c], values, equal_nan=True), (mark, name)


@pytest.mark.parametrize("case", list(INDICATORS), ids=list(INDICATORS))
def test_each_mark_reads_as_the_run_stopped_there(case):
    options = dict(INDICATORS[case])
    state, params, status = _batch()
    step = 0.04 if options.get("alpha") else 4.0
    marks = [1, 700, 701, 2222]  # (one step, many, two marks one step apart, uneven)
    plain = propagate(state, params, step, 3000, status=status, **options)
    res = propagate(state, params, step, 3000, status=status, marks=marks, **options)
    assert _same(_outputs(plain), _outputs(res)) and plain.at_marks is None
    _at(res, marks, lambda m: propagate(state, params, step, m, status=status, **options))
    lanes = propagate(state, params, step, 3000, status=status, marks=marks, lanes=4, **options)
    assert all(np.array_equal(lanes.at_marks[k], res.at_marks[k], equal_nan=True) for k in res.at_marks)


@pytest.mark.parametrize("indicator", ["two-particle", "gali"])
def test_marks_in_proper_time_and_with_the_stop_read_as_those_runs(indicator):
    state, params, status = _batch()
    options = dict(indicator=indicator, stop_at=0.3 if indicator == "two-particle" else 0.005)
    marks = [50.0, 2000.0, 2000.5, 9000.0]  # (the last after most orbits have stopped)
    res = propagate(state, params, 4.0, 10**6, status=status, until_tau=1e4, marks=marks, **options)
    plain = propagate(state, params, 4.0, 10**6, status=status, until_tau=1e4, **options)
    assert _same(_outputs(plain), _outputs(res))
    tau = res.state[:, 4]
    assert np.any(tau < 9000.0) and np.any(tau >= 1e4)  # (orbits stopped before the last mark, and not)
    _at(res, marks, lambda m: propagate(state, params, 4.0, 10**6, status=status, until_tau=m, **options))


def test_a_carried_run_keeps_its_later_marks_as_one_run_does():
    state, params, status = _batch()
    first = propagate(state, params, 4.0, 900, status=status, indicator="two-particle")
    on = propagate(first.state, params, 4.0, 3000, status=first.status, aux=first.aux, carry=first.carry(),
                   indicator="two-particle", marks=[1500, 2500])
    whole = propagate(state, params, 4.0, 3000, status=status, indicator="two-particle", marks=[1500, 2500])
    assert all(np.array_equal(on.at_marks[k], whole.at_marks[k], equal_nan=True) for k in whole.at_marks)


@pytest.mark.parametrize("marks, message", [([3.0, 2.0], "rising"), ([], "at least one"), ([np.nan], "finite"),
                                            ([-1.0], ">= 0"), ([2.5], "whole number")])
def test_bad_marks_are_refused(marks, message):
    state, params, status = _batch()
    with pytest.raises(NonschwError, match=message):
        propagate(state, params, 4.0, 10, status=status, indicator="tangent", marks=marks)


def test_the_rem_takes_no_marks():
    state, params, status = _batch()
    with pytest.raises(NonschwError, match="readings along the way"):
        propagate(state, params, 4.0, 10, status=status, indicator="rem", marks=[5])
