"""Scan specs of another system (``system = "henon-heiles"``) through scan, export, view and
compare: a SALI map of the (y, p_y) section at E = 1/8 and a section scan, checked against the
physics (the energy's reach on the section, SALI of scipy's DOP853 on the variational equations,
section points on x = 0 and on the energy), bit-identical across tilings, with the system's
names in every product; bad specs refused in one line."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from nonschw_ti import Status
from nonschw_ti.errors import NonschwError
from nonschw_ti.scan import parse_spec, read_dataset, run_scan
from nonschw_ti.scan.spec_toml import find_spec, load_spec
from nonschw_ti.systems import henon_heiles as hh

E = 0.125
SECTION = f"""
name = "hh_section"
description = "Henon-Heiles sections at E = 1/8"
system = "henon-heiles"

[params]
E = {E}

[integrator]
scheme = "S4"
step = 0.05
until = 1000.0

[indicator]
kind = "section"

[section]
y0 = [-0.2, 0.0, 0.1]
capacity = 1000
"""


def _cli(*args, timeout=300):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    proc = subprocess.run([sys.executable, "-m", "nonschw_ti", *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=timeout)
    return proc.returncode, proc.stdout, proc.stderr


@pytest.fixture(scope="module")
def sali_map(tmp_path_factory):
    """The shipped map's tiny preset (8 x 8, t = 500), in two tilings."""
    spec = load_spec(find_spec("henon_heiles_sali"), "tiny")
    runs = [run_scan(spec, tmp_path_factory.mktemp(f"map{size}"), tile_size=size, threads=threads, show_progress=False)
            for size, threads in ((64, 2), (5, 1))]
    return spec, [read_dataset(r.mcap) for r in runs]


def test_the_map_speaks_the_systems_names(sali_map):
    spec, (ds, _) = sali_map
    assert spec.system == "henon-heiles" and [a.name for a in spec.axes] == ["y0", "py0"]
    assert {"E", "y0", "py0", "sali"} <= set(ds.arrays) and not {"L", "Q", "k0", "r0", "pr0"} & set(ds.arrays)
    assert ds.system.name == "henon-heiles" and np.all(ds.arrays["E"] == E)
    y0, py0 = np.meshgrid(spec.axes[0].values, spec.axes[1].values, indexing="ij")
    assert np.array_equal(ds.grid("y0"), y0) and np.array_equal(ds.grid("py0"), py0)


def test_forbidden_cells_are_those_the_energy_does_not_reach(sali_map):
    _, (ds, _) = sali_map
    y0, py0 = ds.arrays["y0"], ds.arrays["py0"]
    reach = 2.0 * (E - hh.potential(0.0, y0)) - py0**2 >= 0.0
    assert np.array_equal(ds.status == Status.FORBIDDEN, ~reach)
    assert np.all(ds.status[reach] == Status.OK) and 0 < reach.sum() < reach.size


def _sali_dop853(y0, py0, until):
    """SALI(t) of scipy's DOP853 on Hamilton's and the variational equations (independent of
    the kernels), with the same start vectors, renormalised every unit of time; its least value."""
    state, ok = hh.start_on_section([y0], [py0], E)
    assert ok[0]

    def rhs(t, u):
        x, y, px, py = u[:4]
        hess = np.array([[1 + 2 * y, 2 * x], [2 * x, 1 - 2 * y]])
        out = [px, py, -(x + 2 * x * y), -(y + x * x - y * y)]
        for k in (4, 8):
            dq, dp = u[k:k + 2], u[k + 2:k + 4]
            out += [*dp, *(-hess @ dq)]
        return out

    u = np.concatenate([state[0, :4], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
    least = np.sqrt(2.0)
    for t in range(int(until)):
        u = solve_ivp(rhs, (t, t + 1.0), u, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
        v1, v2 = u[4:8] / np.linalg.norm(u[4:8]), u[8:12] / np.linalg.norm(u[8:12])
        u[4:8], u[8:12] = v1, v2
        least = min(least, np.linalg.norm(v1 + v2), np.linalg.norm(v1 - v2))
        if least < 1e-8:
            break
    return least


def test_the_maps_reading_agrees_with_dop853_on_the_variational_equations(sali_map):
    spec, (ds, _) = sali_map
    read = ds.classification()
    chaotic = np.flatnonzero(read == "chaotic")
    regular = np.flatnonzero((read == "regular") & (ds.values > 1e-4))
    assert chaotic.size and regular.size
    for cell in (chaotic[np.argmin(ds.steps[chaotic])], regular[np.argmax(ds.values[regular])]):
        least = _sali_dop853(ds.arrays["y0"][cell], ds.arrays["py0"][cell], spec.until)
        assert (least < 1e-8) == (read[cell] == "chaotic"), (cell, least, ds.values[cell])


def test_tilings_and_threads_give_the_same_bits_and_compare_says_so(sali_map):
    _, (a, b) = sali_map
    assert a.tiles != b.tiles and a.complete and b.complete
    for name in ("sali", "status", "steps", "w", "max_dj", "y0", "py0", "E"):
        assert np.array_equal(a.arrays[name], b.arrays[name], equal_nan=True), name
    code, out, err = _cli("compare", a.path, b.path)
    assert code == 0 and "identical (bit for bit)" in out, err


def test_export_names_the_grid_by_the_system(sali_map, tmp_path):
    xr = pytest.importorskip("xarray")
    _, (ds, _) = sali_map
    code, _, err = _cli("export", ds.path, "--out", tmp_path / "map.nc")
    assert code == 0, err
    with xr.open_dataset(tmp_path / "map.nc", engine="h5netcdf") as x:
        assert set(x.sali.dims) == {"y0", "py0"} and "L" not in x and "E" in x
        assert np.array_equal(x.sali.transpose("y0", "py0").values, ds.grid("sali"), equal_nan=True)
        assert x.y0.attrs["long_name"].startswith("initial y") and x.E.attrs["long_name"] == "energy H"


def test_view_exports_the_recording_beside_the_journal(sali_map, tmp_path):
    pytest.importorskip("rerun")
    from nonschw_ti.products.recording import read_recording

    _, (ds, _) = sali_map
    journal = tmp_path / ds.path.name
    journal.write_bytes(ds.path.read_bytes())
    code, out, err = _cli("view", journal, "--print-only")
    assert code == 0, err
    rrd = journal.with_suffix(".rrd")
    assert rrd.is_file() and str(rrd) in out
    rec = read_recording(rrd)
    assert {"y0", "p_y0"} <= set(rec["/map/labels"]["Points2D:labels"][0])
    shown = np.asarray(rec["/map/sali"]["Tensor:data"][0][0]["buffer"], dtype=np.float64).reshape(8, 8)
    assert np.array_equal(shown, ds.grid("sali").T[::-1], equal_nan=True)  # (p_y0 upwards)
    forbidden = int(np.sum(ds.status == Status.FORBIDDEN))  # (the greys are the cells without a SALI)
    assert f"ended orbits: forbidden {forbidden} (" in rec["/map/axes"]["TextDocument:text"][0][0]


@pytest.fixture(scope="module")
def sections(tmp_path_factory):
    out = run_scan(parse_spec(SECTION), tmp_path_factory.mktemp("hh_sections"), show_progress=False)
    return read_dataset(out.mcap)


def test_section_points_lie_on_x_0_and_on_the_energy(sections):
    assert sections.complete and set(sections.sections) == {0, 1, 2}
    for orbit, pts in sections.sections.items():
        assert {"y", "p_y", "x", "p_x", "t", "y0"} <= set(pts) and pts["y"].size > 50
        assert pts["y0"] == [-0.2, 0.0, 0.1][orbit]
        state = np.stack([pts["x"], pts["y"], pts["p_x"], pts["p_y"]], axis=-1)
        assert np.max(np.abs(pts["x"])) < 1e-9 and np.all(pts["p_x"] > 0)
        assert np.max(np.abs(hh.hamiltonian(state, None) - E)) < 1e-7
        assert np.all(np.diff(pts["t"]) > 0)


def test_a_regular_orbits_section_is_a_closed_curve_a_chaotic_ones_is_not(sections):
    """y0 = 0.1 lies in the island around the stable fixed point on the y axis: its points keep
    their distance band from the island's centre; y0 = -0.2 wanders over the chaotic sea."""
    def spread(pts):
        return float(np.ptp(pts["p_y"]))
    inner, chaotic = sections.sections[2], sections.sections[0]
    assert spread(inner) < 0.2 < spread(chaotic)
    assert np.min(chaotic["y"]) < -0.3 and np.max(chaotic["y"]) > 0.4


def test_the_section_scan_exports_and_plots_with_the_systems_coordinates(sections, tmp_path):
    xr = pytest.importorskip("xarray")
    from nonschw_ti.products import plots

    x = sections.to_xarray()
    assert {"section_y", "section_p_y", "section_x", "section_t"} <= set(x) and "section_r" not in x
    fig = plots.sections_plot(sections)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "y" and ax.get_ylabel() == "$p_{y}$" and "$x$ = 0, $p_{x}$ > 0" in fig._suptitle.get_text()
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["y0 = -0.2", "y0 = 0", "y0 = 0.1"]
    assert isinstance(x, xr.Dataset)


@pytest.mark.parametrize("change, message", [
    (('system = "henon-heiles"', 'system = "henon-heils"'), "unknown system 'henon-heils' (did you mean"),
    (("E = 0.125", "E = 0.125\nL = 4.0"), "unknown key 'params.L'"),
    (("E = 0.125", "E = 0.2"), "must be < 1/6"),
    (('step = 0.05', 'step = 0.05\nalpha = 1.5'), "has no time transformation"),
    (('until = 1000.0', 'until_tau = 1000.0'), "has no time transformation"),
    (("y0 = [", "r0 = ["), "unknown key 'section.r0' (did you mean 'y0'?)"),
])
def test_bad_specs_of_another_system_are_refused_in_one_line(tmp_path, change, message):
    spec = tmp_path / "bad.toml"
    spec.write_text(SECTION.replace(*change))
    code, out, err = _cli("scan", spec, "--out", tmp_path / "out")
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_a_start_is_refused_at_or_below_zero_only_where_the_system_says_so():
    # the black holes' r0 is a radius (System.positive_starts); Henon-Heiles' y0 may be negative
    assert parse_spec(SECTION).section_r0[0][0] == -0.2
    text = load_spec(find_spec("fig01c")).source.replace("r0 = [15.0, 50.0]", "r0 = [-15.0, 50.0]")
    with pytest.raises(NonschwError, match=r"section.r0\[0\] = -15.0 must be > 0"):
        parse_spec(text)
    assert hh.SYSTEM.positive_starts == ()


def test_the_metrics_specs_keep_their_digests_and_write_no_system_key():
    spec = load_spec(find_spec("fig06a"))
    assert spec.system == "deformed-schwarzschild" and "system" not in spec.resolved()
    assert spec.digest().startswith("4e668e1a87a7")  # (its digest before systems had specs)
    assert parse_spec(SECTION).resolved()["system"] == "henon-heiles"


def test_derive_writes_the_system_and_reads_back_the_same_spec():
    from nonschw_ti.scan.spec_toml import derive

    spec = parse_spec(SECTION)
    again = derive(spec, "hh_again", spec.description)
    assert again.system == "henon-heiles" and again.section_r0 == spec.section_r0
    def without_name(s):  # (as JSON: the start y0 is NaN, given by the sections)
        return json.dumps({k: v for k, v in s.resolved().items() if k != "name"}, sort_keys=True)

    assert without_name(again) == without_name(spec)


def test_an_orbit_result_of_another_system_converts_under_its_names():
    pytest.importorskip("xarray")
    from nonschw_ti import api
    from nonschw_ti.indicators import Section
    from nonschw_ti.xarray_io import result_to_xarray

    state, _ = hh.start_on_section([0.1], [0.0], E)
    res = api.propagate(state, [[E]], 0.05, 2000, system="henon-heiles", section=Section(capacity=64), samples=10)
    x = result_to_xarray(res)
    assert {"E", "x0", "y0", "p_x0", "p_y0", "t0", "x", "p_y", "section_y", "sample_t", "sample_p_x"} <= set(x)
    assert not {"L", "r0", "section_r", "sample_tau"} & set(x)
    assert float(x.y0[0]) == 0.1 and x.E.attrs["long_name"] == "energy H"
    assert np.array_equal(x.section_y.values[0, :int(x.section_count[0])], res.section.points(0)["y"])


def test_the_v1_slots_are_the_kernels_columns():
    # the v1 journals' slot table (read only) names the columns as the kernels and the metric do
    from nonschw_ti.engine.history import HISTORY_COLS
    from nonschw_ti.indicators.section import POINT_COLS
    from nonschw_ti.scan.journal_v1 import PARAM_SLOTS, SAMPLE_FIELDS, SECTION_FIELDS, START_SLOTS, STATE_SLOTS
    from nonschw_ti.systems.deformed_schwarzschild import PARAM_NAMES, STATE_NAMES, SYSTEM

    assert tuple(SECTION_FIELDS) == POINT_COLS == SYSTEM.section_names and STATE_SLOTS == STATE_NAMES
    assert tuple(SAMPLE_FIELDS) == HISTORY_COLS and PARAM_SLOTS == PARAM_NAMES and START_SLOTS == SYSTEM.start_names
