"""The older spellings: one table, each row warns once where it is used and changes no result."""
import pathlib
import re
import warnings

import numpy as np
import pytest

from nonschw_ti import compat, propagate
from nonschw_ti.indicators import REGISTRY

from conftest import fig6a_batch

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture
def fresh(monkeypatch):
    monkeypatch.setattr(compat, "_warned", set())


def _warned(call):
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        out = call()
    return out, [w for w in seen if issubclass(w.category, DeprecationWarning)]


def test_stop_at_fli_warns_once_at_the_callers_line_and_stops_as_stop_at(fresh):
    y, p, st = fig6a_batch(4)
    new = propagate(y, p, 4.0, 5000, status=st, indicator="two-particle", stop_at=2.0)
    old, seen = _warned(lambda: propagate(y, p, 4.0, 5000, status=st, indicator="two-particle", stop_at_fli=2.0))
    np.testing.assert_array_equal(old.steps, new.steps)
    np.testing.assert_array_equal(old.outputs["fli"], new.outputs["fli"])
    assert len(seen) == 1 and "stop_at_fli" in str(seen[0].message) and "until 1.0" in str(seen[0].message)
    assert seen[0].filename == __file__  # (the user's line: Python's default filters show it there)
    _again, seen = _warned(lambda: propagate(y, p, 4.0, 10, status=st, indicator="two-particle", stop_at_fli=2.0))
    assert seen == []


def test_wide_deviation_vectors_are_cut_to_the_indicators_width(fresh):
    y, p, st = fig6a_batch(2)
    v = np.tile([1.0, 0.0, 0.0, 0.0], (2, 1))
    four = propagate(y, p, 4.0, 300, status=st, indicator="tangent", aux=v)
    five, seen = _warned(lambda: propagate(y, p, 4.0, 300, status=st, indicator="tangent",
                                           aux=np.concatenate([v, np.zeros((2, 1))], axis=1)))
    np.testing.assert_array_equal(five.outputs["fli"], four.outputs["fli"])
    assert len(seen) == 1 and "(N, 5)" in str(seen[0].message)


def test_an_indicator_whose_start_takes_no_system_warns(fresh, monkeypatch):
    import dataclasses

    row = REGISTRY["tangent"]
    monkeypatch.setitem(REGISTRY, "tangent", dataclasses.replace(row, start=lambda s, p, d0: row.start(s, p, d0)))
    y, p, st = fig6a_batch(2)
    res, seen = _warned(lambda: propagate(y, p, 4.0, 100, status=st, indicator="tangent"))
    assert np.all(res.ok) and len(seen) == 1 and "takes no system" in str(seen[0].message)


def test_every_shim_is_used_in_the_package_and_listed_in_the_docs():
    source = "\n".join(p.read_text() for p in (ROOT / "nonschw_ti").rglob("*.py"))
    used = set(re.findall(r'compat\.used\("([a-z_]+)"\)', source))
    assert used == set(compat.SHIMS)
    docs = (ROOT / "docs" / "api.md").read_text()
    for s in compat.SHIMS.values():
        assert re.search(rf"\| `{s.name}` \|.*\| {re.escape(s.since)} \| {re.escape(s.replaced)} \|.*"
                         rf"\| {re.escape(s.removal)} \|", docs), s.name
