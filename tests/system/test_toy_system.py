"""A system defined in this file alone (issue 41): one registry row, and then `fli`, a scan, an
export and the explorer work on it, with nothing of the package changed. The system is two
uncoupled harmonic oscillators (``test_systems.OSCILLATOR``, every orbit regular), given the
scan start a map needs: x0 and y0, on the energy E with p_x = 0 and p_y >= 0."""
import dataclasses
import math

import numpy as np
import pytest

from nonschw_ti import Status, api
from nonschw_ti.products.explore import Explorer
from nonschw_ti.products.export import export_journal
from nonschw_ti.scan import parse_spec, read_dataset, run_scan
from nonschw_ti.system import contract

from test_systems import OSCILLATOR, _oscillator_h

W, E = 1.5, 0.5


def _start(params, x0, y0):
    """States on H = E (params: w, E) with p_x = 0 and p_y >= 0 solved; FORBIDDEN off the energy."""
    p = np.atleast_2d(params)
    x0, y0 = np.broadcast_arrays(np.asarray(x0, float), np.asarray(y0, float))
    left = 2.0 * p[:, 1] - x0 ** 2 - (p[:, 0] * y0) ** 2
    state = np.stack([x0, y0, np.zeros_like(x0), np.sqrt(np.maximum(left, 0.0)), np.zeros_like(x0)], axis=-1)
    return state, np.where(left >= 0.0, Status.OK, Status.FORBIDDEN).astype(np.int32)


TOY = dataclasses.replace(OSCILLATOR, name="test-toy", start_names=("x0", "y0"), start=_start,
                          start_status=lambda s, p: np.where(np.abs(_oscillator_h(s, p) - np.atleast_2d(p)[:, 1])
                                                             < 1e-9, Status.OK, Status.FORBIDDEN).astype(np.int32))

SPEC = f"""
name = "toy_map"
description = "a 3 x 3 FLI map of the test's oscillators over their start"
system = "test-toy"

[params]
w = {W}
E = {E}
x0 = 0.1
y0 = 0.1

[integrator]
scheme = "S4"
step = 0.05
until = 50.0

[indicator]
kind = "fli"
method = "tangent"
threshold = 6.0

[[axes]]
name = "x0"
start = -0.6
stop = 0.6
num = 3

[[axes]]
name = "y0"
start = -0.3
stop = 0.3
num = 3
"""


@pytest.fixture
def toy():
    contract.register(TOY)
    try:
        yield TOY
    finally:
        contract.unregister(TOY.name)


def test_fli_a_scan_an_export_and_the_explorer_run_on_a_system_of_one_row(toy, tmp_path):
    xr = pytest.importorskip("xarray")
    state, status = _start([[W, E]], [0.3], [0.2])
    one = api.propagate(state, [[W, E]], 0.05, 1000, indicator="tangent", system="test-toy", threads=1)
    assert one.status[0] == 0 and one.outputs["fli"][0] < 2  # (regular: no exponential growth)
    assert one.state[0, 0] == pytest.approx(0.3 * math.cos(50.0), abs=1e-3)  # (x(t) = x0 cos t)

    res = run_scan(parse_spec(SPEC), tmp_path, show_progress=False)
    assert res.complete
    ds = read_dataset(res.mcap)
    assert ds.system.name == "test-toy" and ds.n_orbits == 9
    assert np.all(ds.status == 0) and np.all(ds.classification() == "regular")

    nc = export_journal(res.mcap, "netcdf", tmp_path / "toy.nc")
    with xr.open_dataset(nc) as back:
        np.testing.assert_array_equal(back["fli"].transpose("x0", "y0").values.reshape(-1), ds.fli)

    cell = Explorer(ds).orbit(4)  # (the middle cell, integrated again from its start)
    assert cell.same is True and cell.outputs["fli"] == ds.fli[4]
