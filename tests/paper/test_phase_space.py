"""The statements' phase-space maps (issue 25): the allowed region of a section, the Wilson
interval, the verdict rule on intervals."""
import math

import numpy as np
import pytest

from nonschw_ti.paper import phase_space
from nonschw_ti.systems.deformed_schwarzschild import Params, p_theta_squared

FIG1 = Params()
ROW = np.array([FIG1.E, FIG1.L, FIG1.Q, FIG1.k0, FIG1.k1, FIG1.k2, FIG1.k3])


def test_the_box_holds_the_allowed_region_of_the_section_and_no_more():
    r_lo, r_hi, p_max = phase_space.allowed_box(FIG1, 15.0)
    assert r_lo < 15.0 < 50.0 < r_hi  # (both orbits of Fig. 1)
    r = np.linspace(r_lo, r_hi, 4001)
    c = p_theta_squared(r, math.pi / 2, 0.0, ROW)
    assert c[0] < 0 and c[-1] < 0 and np.all(c[1:-1] > 0)  # the edges just outside, all inside allowed
    # no allowed point beyond |p_r| = p_max, and one just inside it
    assert np.all(p_theta_squared(r, math.pi / 2, 1.001 * p_max, ROW) < 0)
    assert np.any(p_theta_squared(r, math.pi / 2, 0.999 * p_max, ROW) > 0)
    with pytest.raises(Exception, match="not in the allowed region"):
        phase_space.allowed_box(FIG1, 1000.0)


def test_the_wilson_interval():
    lo, hi = phase_space.wilson(5, 10)
    assert (lo, hi) == pytest.approx((0.2366, 0.7634), abs=1e-4)  # the textbook value
    assert phase_space.wilson(0, 0) == (0.0, 1.0) and phase_space.wilson(0, 20)[0] == 0.0
    assert phase_space.wilson(3, 3)[1] == 1.0 and all(phase_space.wilson(0, n)[0] == 0.0 for n in range(1, 200))
    # it shrinks as 1/sqrt(n)
    w = [np.subtract(*phase_space.wilson(n // 2, n)[::-1]) for n in (100, 400)]
    assert w[0] / w[1] == pytest.approx(2.0, rel=0.02)


def _panels(*bounds):
    return [{"low": lo, "high": hi} for lo, hi in bounds]


def test_the_verdict_reads_steps_whose_intervals_do_not_overlap():
    rising = _panels((0.1, 0.2), (0.3, 0.4), (0.5, 0.6))
    assert phase_space.verdict("stronger", rising) == "consistent"
    assert phase_space.verdict("weaker", rising) == "not consistent"
    overlapping = _panels((0.1, 0.35), (0.3, 0.4), (0.5, 0.6))
    assert phase_space.verdict("stronger", overlapping) == "not resolved"
    # one resolved step against the trend decides, even where another overlaps
    assert phase_space.verdict("weaker", overlapping) == "not consistent"


def test_the_cells_span_the_box():
    v = phase_space.cell_centres(0.0, 1.0, 4)
    assert v == pytest.approx((0.125, 0.375, 0.625, 0.875))


def test_large_maps_are_refined_maps_of_the_same_cells():
    from nonschw_ti.paper.statements import reading_changes
    from nonschw_ti.scan import find_spec, load_spec

    spec = load_spec(find_spec("fig03"))
    assert phase_space.refine_table(32) is None and phase_space.refine_table(96) is None
    full, *_ = phase_space.panel_maps(spec, 128, reading_changes())
    dense, *_ = phase_space.panel_maps(spec, 32, reading_changes())
    assert full.refine.start == (32, 32) and full.refine.levels == 2 and dense.refine is None
    assert full.grid_shape == (128, 128) and full.params["L"] == spec.axes[0].values[0]
    # the sigma/2 twin ([convergence] half_step): a refined map's start grid, every cell of a dense one
    assert full.half_step == 1 and dense.half_step == 1
    assert np.array_equal(full.twin_orbits(), np.sort(full.refine.points(0).ravel()))
    assert np.array_equal(dense.twin_orbits(), np.arange(32 * 32))
    r = np.asarray(full.axes[0].values)
    assert r[0] > phase_space.allowed_box(Params(**{k: full.params[k] for k in ("E", "L", "Q", "k0", "k1", "k2",
                                                                                     "k3")}), 25.0)[0]


def test_a_refined_maps_sigma_half_twin_is_compared_on_its_start_grid(tmp_path, monkeypatch):
    from nonschw_ti.paper.statements import reading_changes
    from nonschw_ti.scan import find_spec, load_spec, read_dataset, run_scan
    from nonschw_ti.scan.spec_toml import derive

    monkeypatch.setattr(phase_space, "REFINE_FROM", 2)  # (an 8 x 8 map refined from 2 x 2, short orbits)
    reading = reading_changes()
    reading["integrator"]["until"] = 2e4
    spec = load_spec(find_spec("fig04b"))
    full, *_ = phase_space.panel_maps(spec, 8, reading)
    assert full.refine.start == (2, 2)
    ds = read_dataset(run_scan(full, tmp_path, threads=1, show_progress=False).mcap)
    cells = phase_space.twin_cells(ds)
    # the twin's cells are the refined map's level-0 points, every 4th along each axis
    expected = np.zeros(ds.grid_shape, bool)
    expected[::4, ::4] = True
    assert np.array_equal(cells.reshape(ds.grid_shape), expected)
    # the twin reads as an independent dense map of those cells at sigma/2 (the paper's own twin
    # before half_step), its robust reading (FLI and sup-FLI) too
    half = derive(full, "fig04b-half", "the start grid at sigma/2",
                  axes=[(a.name, a.values[::4]) for a in full.axes], integrator={"step": full.step / 2})
    ds_half = read_dataset(run_scan(half, tmp_path, threads=1, show_progress=False).mcap)
    assert np.array_equal(ds.twin[cells], ds_half.fli, equal_nan=True)
    assert np.array_equal(ds.twin_outputs["sup_fli"][cells], ds_half.sup_fli, equal_nan=True)
    assert list(ds.twin_reading()[cells]) == list(ds_half.reading())
    f = phase_space.panel_fraction(spec.axes[0].values[0], ds)
    on_twin, twin = phase_space._counts(ds, cells), phase_space._counts(ds_half)
    assert f["twin_cells"] == twin["cells"] and f["fraction_half_step"] == phase_space._fraction(twin)
    assert f["allowed"] + f["forbidden"] == 64
    assert on_twin["cells"] > 0 and f["fraction_twin_cells"] == on_twin["chaotic"] / on_twin["cells"]
    assert f["numerical"] == abs(f["fraction_twin_cells"] - f["fraction_half_step"])
    assert f["low"] <= f["fraction"] <= f["high"]
    plain = read_dataset(run_scan(derive(full, "fig04b-plain", "no twin", convergence=None), tmp_path, threads=1,
                                  show_progress=False).mcap)
    with pytest.raises(Exception, match="has no sigma/2 twin"):
        phase_space.twin_cells(plain)
