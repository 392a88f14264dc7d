"""``[convergence]``: a map keeps its reading at checkpoint times without changing a bit of its
results; each reading equals the map run directly to that time; per cell the earliest checkpoint
from which the class stays (``settled_since``) and per map the fraction that changed in the last
doubling with its Wilson interval agree with classes read from independent runs; the sigma/2
twin (``half_step``) equals the map run at sigma/2 on its sub-grid and its class agreement is
counted; refined maps, ``extend`` (the readings up to the old end carried), xarray/netCDF and the
command line carry them; a bad table is refused in one line."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from nonschw_ti.scan import parse_spec, read_dataset, run_scan
from nonschw_ti.scan.dataset import wilson_interval
from nonschw_ti.scan.extend import extend_scan
from nonschw_ti.scan.spec import SpecError

from conftest import fig6a_spec
from conftest import SMALL_MAP_SPEC as MAP_SPEC
from test_refine_complete import REFINE


def _fig6a(until="8e4", convergence=""):
    return fig6a_spec(until, num=12).split("[presets.quick]")[0] + convergence


def _run(text, folder, **kw):
    return read_dataset(run_scan(parse_spec(text), folder, show_progress=False, **kw).mcap)


def _same_arrays(a, b) -> bool:
    return a.arrays.keys() == b.arrays.keys() and all(
        np.array_equal(a.arrays[k], b.arrays[k], equal_nan=True) for k in a.arrays)


def test_checkpoints_change_no_result_and_each_reading_is_the_run_to_that_time(tmp_path):
    plain = _run(_fig6a(), tmp_path / "plain", tile_size=5)
    ds = _run(_fig6a(convergence="[convergence]\ncheckpoints = 3\n"), tmp_path / "ck", tile_size=5)
    assert np.array_equal(ds.checkpoint_times, [1e4, 2e4, 4e4, 8e4]) and ds.readings.shape == (12, 4)
    assert _same_arrays(plain, ds)
    for j, t in enumerate(ds.checkpoint_times[:-1]):
        direct = _run(_fig6a(until=repr(float(t))), tmp_path / f"t{j}", tile_size=5)
        assert np.array_equal(ds.readings[:, j], direct.fli), t
    assert np.array_equal(ds.readings[:, -1], ds.fli)
    assert plain.readings is None and plain.checkpoint_times is None


@pytest.mark.parametrize("method", ["two-particle", "sali"])
def test_checkpoints_in_proper_time_with_alpha_read_as_the_runs_to_those_times(method, tmp_path):
    text = MAP_SPEC.format(name="tau", refine="").replace('"two-particle"', f'"{method}"')
    ds = _run(text + "[convergence]\ncheckpoints = [250.0, 600.0]\n", tmp_path / "ck")
    assert _same_arrays(_run(text, tmp_path / "plain"), ds)
    name = ds.reads.name
    for j, t in enumerate((250.0, 600.0)):
        direct = _run(text.replace("until_tau = 1e3", f"until_tau = {t!r}"), tmp_path / f"t{j}")
        assert np.array_equal(ds.readings[:, j], direct.arrays[name], equal_nan=True), t


def test_settled_since_and_the_unsettled_fraction_agree_with_independent_runs(tmp_path):
    """Cells of the 16 x 16 map read at FLI 0.05 change class between tau = 125 and 1000: the
    classes read from runs to each checkpoint time give each cell's settled_since and the last
    doubling's changes."""
    text = MAP_SPEC.format(name="settle", refine="").replace("threshold = 0.5", "threshold = 0.05")
    ds = _run(text + "[convergence]\ncheckpoints = 3\n", tmp_path / "ck")
    classes = np.stack([_run(text.replace("until_tau = 1e3", f"until_tau = {float(t)!r}"), tmp_path / f"t{t:g}")
                        .classification() for t in ds.checkpoint_times[:-1]] + [ds.classification()], axis=1)
    assert np.array_equal(ds.classes_at(), classes)
    expected = np.full(ds.n_orbits, np.nan)
    for o in range(ds.n_orbits):
        if classes[o, -1] != "n/a":
            j = len(ds.checkpoint_times) - 1
            while j > 0 and classes[o, j - 1] == classes[o, -1]:
                j -= 1
            expected[o] = ds.checkpoint_times[j]
    assert np.array_equal(ds.settled_since, expected, equal_nan=True)
    changed = (classes[:, -1] != classes[:, -2]) & (classes[:, -1] != "n/a") & (classes[:, -2] != "n/a")
    both = (classes[:, -1] != "n/a") & (classes[:, -2] != "n/a")
    u = ds.unsettled_fraction()
    assert u["changed"] == changed.sum() > 0 and u["of"] == both.sum()
    assert u["low"] < u["fraction"] < u["high"] and u["between"] == [500.0, 1000.0]
    assert (ds.settled_since > ds.checkpoint_times[0]).sum() > 0


def test_the_wilson_interval_takes_its_published_values():
    # Wilson (1927); e.g. Brown, Cai & DasGupta (2001): 0 of 10 -> [0, 0.2775], 5 of 10 -> [0.2366, 0.7634]
    assert wilson_interval(0, 10) == (0.0, pytest.approx(0.2775, abs=1e-4))
    assert wilson_interval(5, 10) == (pytest.approx(0.2366, abs=1e-4), pytest.approx(0.7634, abs=1e-4))
    assert wilson_interval(10, 10)[1] == 1.0 and all(np.isnan(wilson_interval(0, 0)))


def test_a_refined_map_keeps_readings_and_counts_only_its_computed_orbits(tmp_path):
    text = MAP_SPEC.format(name="refined", refine=REFINE)
    plain = _run(text, tmp_path / "plain", tile_size=8)
    ds = _run(text + "[convergence]\ncheckpoints = 2\n", tmp_path / "ck", tile_size=8)
    assert _same_arrays(plain, ds) and np.array_equal(plain.computed, ds.computed)
    assert np.array_equal(ds.readings[:, -1], ds.fli, equal_nan=True)  # (filled cells show their source's)
    u = ds.unsettled_fraction()
    assert u["of"] <= ds.computed.sum() < ds.n_orbits


def test_a_refined_map_refines_where_the_class_has_not_settled(tmp_path):
    # at threshold -0.4 a fifth of the 16 x 16 cells change class between tau = 500 and 1000;
    # near = 0.05 and no guard ring, so that the unsettled cells are what adds orbits
    base = MAP_SPEC.replace("threshold = 0.5", "threshold = -0.4")
    table, ck = "[refine]\nstart = [4, 4]\nnear = 0.05\nguard = 0\n", "[convergence]\ncheckpoints = 2\n"
    plain = _run(base.format(name="u", refine=table) + ck, tmp_path / "plain", tile_size=8)
    text = base.format(name="u", refine=table + "unsettled = true\n") + ck
    ds = _run(text, tmp_path / "unsettled", tile_size=8)
    assert np.all(ds.computed >= plain.computed) and ds.computed.sum() > plain.computed.sum()
    # every computed orbit below the finest level whose class changed has its cell's children computed
    moved = np.flatnonzero(ds.computed & ds.unsettled() & (ds.level < 2))
    assert moved.size > 0
    for o in moved:
        (i, j), s = np.unravel_index(o, (16, 16)), 1 << (1 - int(ds.level[o]))
        assert all(ds.computed[np.ravel_multi_index((i + a * s, j + b * s), (16, 16))] for a in (0, 1) for b in (0, 1))
    # resumed from a journal cut after its first level: the same data (readings recovered with the tiles)
    cut = tmp_path / "cut"
    cut.mkdir()
    data = ds.path.read_bytes()
    (cut / "u.mcap").write_bytes(data[:len(data) // 2])
    again = run_scan(parse_spec(text), cut, resume=True, tile_size=8, show_progress=False)
    assert again.complete and again.tiles_recovered > 0
    assert read_dataset(again.mcap).digest == ds.digest


def test_extend_carries_the_readings_up_to_the_old_end(tmp_path):
    old = run_scan(parse_spec(_fig6a("4e4", "[convergence]\ncheckpoints = 3\n")), tmp_path / "old",
                   show_progress=False, tile_size=5)
    ext = read_dataset(extend_scan(old.mcap, tmp_path / "ext", until=8e4, show_progress=False, tile_size=5).mcap)
    direct = _run(_fig6a("8e4", "[convergence]\ncheckpoints = 4\n"), tmp_path / "direct", tile_size=5)
    assert np.array_equal(ext.checkpoint_times, [5e3, 1e4, 2e4, 4e4, 8e4])
    assert ext.digest == direct.digest and np.array_equal(ext.readings, direct.readings)
    assert np.array_equal(ext.readings[:, :4], read_dataset(old.mcap).readings)


def test_xarray_and_netcdf_hold_the_readings_over_a_checkpoint_dimension(tmp_path):
    pytest.importorskip("xarray")
    import xarray

    text = MAP_SPEC.format(name="xr", refine="").replace('"two-particle"', '"sali"')
    ds = _run(text + "[convergence]\ncheckpoints = 2\nhalf_step = 4\n", tmp_path / "ck")
    x = ds.to_xarray()
    assert np.array_equal(x["sali_half_step"].transpose("Q", "k0").values.ravel(), ds.twin, equal_nan=True)
    assert x.attrs["step_agreement"] == ds.step_agreement()["fraction"] and x.attrs["half_step"] == 0.02
    assert x["sali_at"].dims == ("k0", "Q", "checkpoint")
    assert np.array_equal(x["checkpoint"].values, [250.0, 500.0, 1000.0])
    assert np.array_equal(x["sali_at"].transpose("Q", "k0", "checkpoint").values.reshape(256, 3), ds.readings,
                          equal_nan=True)
    assert x.attrs["unsettled_fraction"] == ds.unsettled_fraction()["fraction"]
    x.to_netcdf(tmp_path / "map.nc", engine="h5netcdf")
    with xarray.open_dataset(tmp_path / "map.nc", engine="h5netcdf") as back:
        assert np.array_equal(back["sali_at"].values, x["sali_at"].values, equal_nan=True)
        assert np.array_equal(back["settled_since"].values, x["settled_since"].values, equal_nan=True)


@pytest.mark.parametrize("table, message", [
    ("checkpoints = 0", "must be >= 1"),
    ("checkpoints = 17", "must be <= 16"),
    ("checkpoints = [2e4, 1e4]", "must increase and end before until = 80000"),
    ("checkpoints = [1e4, 8e4]", "must increase and end before"),
    ("checkpoints = [1.0, 2.0]", "fall on the same step"),
    ("checkpoints = []", "lists 0 times"),
    ("every = 3", "unknown key"),
    ("", "needs checkpoints"),
])
def test_a_bad_convergence_table_is_refused(table, message):
    with pytest.raises(SpecError, match=message):
        parse_spec(_fig6a(convergence=f"[convergence]\n{table}\n"))


def test_a_convergence_table_is_refused_where_there_is_no_reading():
    spectrum = _fig6a(convergence="[convergence]\ncheckpoints = 2\n").replace('"two-particle"', '"spectrum"')
    with pytest.raises(SpecError, match="keeps the readings of a map"):
        parse_spec(spectrum.replace("threshold = 6.0\n", ""))
    with pytest.raises(SpecError, match="indicator.samples"):
        parse_spec(_fig6a(convergence="[convergence]\ncheckpoints = 2\n").replace("threshold = 6.0", "threshold = 6.0\nsamples = 10"))


@pytest.mark.parametrize("clock", ["w", "tau"])
def test_checkpoints_with_the_stop_at_the_threshold_read_as_the_stopped_runs_to_those_times(clock, tmp_path):
    # an orbit that reached the threshold has stopped there (first passage): it runs no further piece
    if clock == "w":
        text, times, end = _fig6a().replace("threshold = 6.0", "threshold = 3.0\nstop_at_threshold = true"), (1e4, 3e4), 'until = 8e4'
    else:
        text = MAP_SPEC.format(name="tau", refine="").replace("threshold = 0.5", "threshold = 0.1\nstop_at_threshold = true")
        times, end = (250.0, 600.0), "until_tau = 1e3"
    ds = _run(text + f"[convergence]\ncheckpoints = {list(times)}\n", tmp_path / "ck")
    plain = _run(text, tmp_path / "plain")
    assert _same_arrays(plain, ds)
    stopped = ds.steps < ds.steps.max()
    assert 0 < stopped.sum() < ds.n_orbits  # (some orbits stop before the end, others run to it)
    for j, t in enumerate(times):
        direct = _run(text.replace(end, end.split(" = ")[0] + f" = {t!r}"), tmp_path / f"t{j}")
        assert np.array_equal(ds.readings[:, j], direct.arrays[ds.reads.name], equal_nan=True), t
    # once chaotic by the stop, a cell stays chaotic at every later checkpoint
    classes = ds.classes_at()
    for j in range(len(times)):
        assert not np.any((classes[:, j] == "chaotic") & (classes[:, j + 1] != "chaotic"))


def test_the_command_line_reports_the_unsettled_fraction(tmp_path):
    (tmp_path / "map.toml").write_text(MAP_SPEC.format(name="cli", refine="")
                                       + "[convergence]\ncheckpoints = 3\nhalf_step = 4\n")
    env = {**os.environ, "TI_SKIP_VERSION_CHECK": "ON"}
    args = [sys.executable, "-m", "nonschw_ti", "scan", "map.toml", "--no-plots"]
    text = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path, env=env, timeout=600)
    assert text.returncode == 0, text.stderr
    line = next(x for x in text.stdout.splitlines() if x.startswith("  settled"))
    got = json.loads(subprocess.run(args + ["--json"], capture_output=True, text=True, cwd=tmp_path, env=env,
                                    timeout=600).stdout)["unsettled"]
    assert f"{got['changed']} of {got['of']} orbits changed class from 500 to 1000" in line
    assert got == read_dataset(tmp_path / "runs" / "cli.mcap").unsettled_fraction()
    twin = next(x for x in text.stdout.splitlines() if x.startswith("  sigma/2"))
    assert "16 of 16 twin orbits read the same class at step 0.02: 100.0 %" in twin


def _twin_map(threshold="0.05", half_step="2", refine=""):
    return (MAP_SPEC.format(name="twin", refine=refine).replace("threshold = 0.5", f"threshold = {threshold}")
            .replace("step = 0.04", "step = 0.16"))


def test_the_half_step_twin_is_the_map_at_sigma_over_2_on_its_subgrid(tmp_path):
    """Every 2nd cell per axis has its twin at sigma/2, equal bit for bit to the map run at sigma/2;
    the map itself does not change; the agreement counts the cells whose classes match, with the
    threshold put between the two readings of the cell where they differ most, so that it differs."""
    text = _twin_map()
    plain = _run(text, tmp_path / "plain")
    half = _run(text.replace("step = 0.16", "step = 0.08"), tmp_path / "half")
    sub = np.zeros((16, 16), dtype=bool)
    sub[::2, ::2] = True
    sub = sub.ravel()
    gap = np.where(sub, np.abs(plain.fli - half.fli), -1.0)
    o = int(np.argmax(gap))
    threshold = repr(float(0.5 * (plain.fli[o] + half.fli[o])))
    text = _twin_map(threshold)
    ds = _run(text + "[convergence]\nhalf_step = 2\n", tmp_path / "twin")
    assert _same_arrays(_run(text, tmp_path / "plain2"), ds) and ds.twin_step == 0.08
    assert np.array_equal(ds.twin[sub], half.fli[sub]) and np.isnan(ds.twin[~sub]).all()
    a = ds.step_agreement()
    at_sigma, at_half = ds.fli >= float(threshold), half.fli >= float(threshold)
    assert o in a["disagree"] and a["disagree"] == [int(i) for i in np.flatnonzero(sub & (at_sigma != at_half))]
    assert a["of"] == 64 and a["agree"] == 64 - len(a["disagree"]) and a["low"] < a["fraction"] < 1.0


def test_a_refined_maps_twin_is_its_start_grid(tmp_path):
    ds = _run(_twin_map(refine=REFINE) + "[convergence]\nhalf_step = true\n", tmp_path / "twin", tile_size=8)
    start = np.zeros((16, 16), dtype=bool)
    start[::4, ::4] = True
    assert np.array_equal(~np.isnan(ds.twin), start.ravel()) and ds.step_agreement()["of"] == 16
    with pytest.raises(SpecError, match="its start grid; give half_step = true"):
        parse_spec(_twin_map(refine=REFINE) + "[convergence]\nhalf_step = 2\n")


def test_extend_runs_the_twin_again_and_equals_the_direct_run(tmp_path):
    text = _twin_map() + "[convergence]\nhalf_step = 2\ncheckpoints = 1\n"
    old = run_scan(parse_spec(text.replace("until_tau = 1e3", "until_tau = 500.0")), tmp_path / "old",
                   show_progress=False)
    ext = read_dataset(extend_scan(old.mcap, tmp_path / "ext", until_tau=1e3, show_progress=False).mcap)
    direct = _run(text.replace("checkpoints = 1", "checkpoints = [250.0, 500.0]"), tmp_path / "direct")
    assert ext.digest == direct.digest and ext.step_agreement() == direct.step_agreement()
