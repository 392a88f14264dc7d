"""The kernel driver's options: one frozen record, whose defaults are the API's."""
import dataclasses
import inspect

import numpy as np

from nonschw_ti import api
from nonschw_ti.engine.driver import RunOptions, drive

from conftest import fig6a_batch


def test_propagates_keywords_are_the_run_options_with_their_defaults():
    sig = inspect.signature(api.propagate)
    keywords = {n: p.default for n, p in sig.parameters.items() if p.kind is p.KEYWORD_ONLY}
    assert keywords == {f.name: f.default for f in dataclasses.fields(RunOptions)}
    assert [n for n, p in sig.parameters.items() if p.kind is not p.KEYWORD_ONLY] == ["state", "params", "sigma",
                                                                                       "n_steps"]


def test_a_run_of_the_options_record_is_the_apis_run():
    y, p, st = fig6a_batch(3)
    options = RunOptions(indicator="tangent", status=st, lanes=2)
    a = drive(y, p, 4.0, 200, options)
    b = api.propagate(y, p, 4.0, 200, indicator="tangent", status=st, lanes=2)
    np.testing.assert_array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.outputs["fli"], b.outputs["fli"])
    assert dataclasses.replace(options, lanes=4).lanes == 4 and options.lanes == 2  # (frozen: replaced, not changed)
