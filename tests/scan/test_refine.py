"""Refined maps (``scan.refine``): the selection on known pictures, the same orbits and bits as
the dense map, resume from any cut, the full-resolution dataset, compare, the products."""
import os
import subprocess
import sys

import numpy as np
import pytest

from nonschw_ti import Status
from nonschw_ti.products import compare
from nonschw_ti.products.colors import status_grey
from nonschw_ti.scan import SpecError, parse_spec, read_dataset, run_scan
from nonschw_ti.scan import journal as storage
from nonschw_ti.scan.refine import CHAOTIC, ENDED, REGULAR, Refine, Refiner, cell_class, fill_sources, flags

#: A 16 x 16 (Q, k0) map at tau = 3e4, threshold 2: a chaotic corner with a ragged edge.
MAP = """
name = "{name}"
description = "refinement test map"
[params]
E = 0.9915
L = 4.0
Q = 0.0008
k0 = 0.0001
k1 = 0.01
k2 = 0.1
k3 = 1.0
r0 = 70.0
[integrator]
scheme = "S4"
step = 0.04
alpha = 1.5
until_tau = 3e4
[indicator]
kind = "fli"
method = "two-particle"
d0 = 1e-8
threshold = 2.0
{stop}
[[axes]]
name = "Q"
start = 0.0004
stop = 0.0014
num = 16
[[axes]]
name = "k0"
start = -0.01
stop = 0.008
num = 16
{refine}
"""
REFINE = "[refine]\nstart = [4, 4]\n"
TILE = 10


def map_spec(name="refined", refine=REFINE, stop=""):
    return MAP.format(name=name, refine=refine, stop=stop)


@pytest.fixture(scope="module")
def dense(tmp_path_factory):
    d = tmp_path_factory.mktemp("dense")
    out = run_scan(parse_spec(map_spec("dense", refine="")), d, tile_size=TILE, show_progress=False)
    return read_dataset(out.mcap)


@pytest.fixture(scope="module")
def refined(tmp_path_factory):
    d = tmp_path_factory.mktemp("refined")
    out = run_scan(parse_spec(map_spec()), d, tile_size=TILE, show_progress=False)
    assert out.complete and out.levels == 2 and out.orbits == 256
    assert out.orbits_computed == int(read_dataset(out.mcap).computed.sum()) < 256
    return read_dataset(out.mcap)


# --- the selection, on pictures whose answer is known ---------------------------------------

def _disc(n, radius, threshold=6.0):
    """A chaotic disc (FLI 9) in a regular field (FLI 2) on an n x n grid."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    chaotic = (i - n / 2) ** 2 + (j - n / 2) ** 2 < radius ** 2
    return np.where(chaotic, 9.0, 2.0), chaotic


def _run_refiner(refine, truth_fli, truth_status=None, threshold=6.0):
    """Drive a Refiner over a known fine picture; returns (refiner, orbits computed per level)."""
    truth_status = np.zeros(truth_fli.size, np.int64) if truth_status is None else truth_status.ravel()
    r = Refiner(refine, threshold)
    per_level = []
    for level in range(refine.levels + 1):
        o = r.orbits_for(level)
        per_level.append(o)
        fli = np.where(truth_status[o] == 0, truth_fli.ravel()[o], np.nan)
        r.add(o, level, fli, fli, truth_status[o])
    return r, per_level


def test_level_points_nest_and_cover_the_grid():
    ref = Refine(start=(3, 5), levels=3)
    assert ref.fine_shape == (24, 40) and ref.stride(0) == 8 and ref.stride(3) == 1
    for level in range(3):
        coarse, fine = set(ref.points(level).ravel()), set(ref.points(level + 1).ravel())
        assert coarse < fine  # a cell's first child holds its parent's point
    assert sorted(ref.points(3).ravel()) == list(range(24 * 40))
    first = ref.points(1)[1, 2]
    assert np.unravel_index(first, ref.fine_shape) == (4, 8)


def test_refinement_follows_the_boundary_and_fills_the_rest_exactly():
    ref = Refine(start=(8, 8), levels=3, near=0.5, guard=1)
    truth, chaotic = _disc(64, 20.0)
    r, per_level = _run_refiner(ref, truth)
    assert per_level[0].size == 64
    computed = r.level >= 0
    assert 0.1 < computed.mean() < 0.6  # the inside and outside of the disc are left alone
    src = fill_sources(ref, r.level, ref.levels, ref.levels).ravel()
    picture = truth.ravel()[src] >= 6.0
    assert np.array_equal(picture, chaotic.ravel())  # a smooth boundary is resolved cell for cell
    # every computed cell next to the boundary was computed, not filled
    edge = flags(Refine(start=(64, 64), levels=0, near=0.5, guard=0), truth, truth, np.zeros((64, 64), np.int64), 6.0)
    assert computed[edge.ravel()].all()


def test_an_island_inside_one_start_cell_is_missed_as_documented():
    ref = Refine(start=(4, 4), levels=3, guard=1)
    truth = np.full((32, 32), 2.0)
    truth[19:21, 19:21] = 9.0  # 2 x 2 cells inside start cell (2, 2), not on its point (16, 16)
    r, per_level = _run_refiner(ref, truth)
    assert all(p.size == 0 for p in per_level[1:])
    src = fill_sources(ref, r.level, 3, 3).ravel()
    assert not (truth.ravel()[src] >= 6).any()
    truth[16, 16] = 9.0  # on the start point: found, and refined around it
    r, per_level = _run_refiner(ref, truth)
    src = fill_sources(ref, r.level, 3, 3).ravel()
    assert np.array_equal(truth.ravel()[src] >= 6, truth.ravel() >= 6)


def test_a_change_of_status_is_a_boundary_and_near_threshold_cells_are_refined():
    ref = Refine(start=(4, 4), levels=2, near=0.5, guard=0)
    truth = np.full((16, 16), 2.0)
    status = np.zeros((16, 16), np.int64)
    status[:, 8:] = int(Status.CAPTURED)
    r, per_level = _run_refiner(ref, truth, status)
    cols = np.unravel_index(np.concatenate(per_level[1:]), (16, 16))[1]
    assert per_level[1].size and set(cols) <= set(range(4, 12))  # only around the captured edge
    cls = cell_class(np.array([2.0, 9.0, np.nan]), np.array([0, 0, int(Status.CAPTURED)]), 6.0)
    assert list(cls) == [REGULAR, CHAOTIC, ENDED + int(Status.CAPTURED)]
    near = flags(ref, np.array([[5.7, 2.0], [2.0, 2.0]]), np.full((2, 2), np.nan), np.zeros((2, 2), np.int64), 6.0)
    assert near.tolist() == [[True, False], [False, False]]
    border = flags(ref, np.array([[2.0, 2.0]]), np.array([[7.0, 2.0]]), np.zeros((1, 2), np.int64), 6.0)
    assert border.tolist() == [[True, False]]
    # with refine.unsettled: a cell whose class changed since the last checkpoint (``before``),
    # however far from the threshold it ends; an unknown earlier score flags nothing
    moved = flags(ref, np.array([[9.0, 9.0, 9.0]]), np.full((1, 3), np.nan), np.zeros((1, 3), np.int64), 6.0,
                  before=np.array([[2.0, 9.0, np.nan]]))
    assert moved.tolist() == [[True, False, False]]


def test_one_dimensional_refinement():
    ref = Refine(start=(8,), levels=4)
    x = np.arange(128)
    truth = np.where(x >= 77, 9.0, 2.0)
    r, per_level = _run_refiner(ref, truth)
    assert sum(p.size for p in per_level) < 40
    src = fill_sources(ref, r.level, 4, 4)
    assert np.array_equal(truth[src] >= 6, truth >= 6)


# --- the spec ---------------------------------------------------------------------------------

@pytest.mark.parametrize("table, words", [
    ("[refine]\nstart = [5, 4]\n", "num = 16 is not refine.start = 5 times a power of 2"),
    ("[refine]\nstart = [4]\n", "refine.start must list one count per axis (2)"),
    ("[refine]\nstart = [4, 8]\n", "the same number of doublings"),
    ("[refine]\nstart = [4, 4]\nnear = -1\n", "refine.near = -1.0 must be > 0"),
    ("[refine]\nstart = [4, 4]\nguard = 1.5\n", "refine.guard = 1.5 must be an integer"),
    ("[refine]\nstart = [4, 4]\nstrat = 2\n", "unknown key 'refine.strat'"),
    ("[refine]\nstart = [0, 4]\n", "refine.start[0] = 0 must be >= 1"),
    ("[refine]\nstart = [4, 4]\nunsettled = 1\n", "refine.unsettled = 1 must be true or false"),
    ("[refine]\nstart = [4, 4]\nunsettled = true\n", "add [convergence] checkpoints = K"),
])
def test_bad_refine_tables_are_refused_with_one_line(table, words):
    with pytest.raises(SpecError) as caught:
        parse_spec(map_spec(refine=table))
    assert words in str(caught.value) and "\n" not in str(caught.value)


def test_bad_refine_exits_2_with_one_line(tmp_path):
    spec = tmp_path / "bad.toml"
    spec.write_text(map_spec(refine="[refine]\nstart = [3, 3]\n"))
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    p = subprocess.run([sys.executable, "-m", "nonschw_ti", "scan", str(spec), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "start = 3" in p.stderr
    assert not (tmp_path / "o").exists()


def test_refine_is_part_of_the_digest_and_of_the_differing_keys():
    from nonschw_ti.scan.spec import differing_keys

    a, b = parse_spec(map_spec()), parse_spec(map_spec(refine=REFINE + "near = 1.0\n"))
    dense = parse_spec(map_spec(refine=""))
    assert len({a.digest(), b.digest(), dense.digest()}) == 3
    assert differing_keys(a, b) == ["refine.near"] and differing_keys(a, dense) == ["refine"]


# --- same orbits, same bits ------------------------------------------------------------------

def test_computed_cells_are_the_dense_maps_orbits_bit_for_bit(refined, dense):
    c = refined.computed
    assert 0 < c.sum() < 256 and c.reshape(16, 16)[::4, ::4].all()  # the start grid is all computed
    for key in refined.arrays:
        np.testing.assert_array_equal(refined.arrays[key][c], dense.arrays[key][c], err_msg=key)
    for key in ("Q", "k0", "panel", "member", "E", "r0"):  # every cell keeps its own coordinates
        np.testing.assert_array_equal(refined.arrays[key], dense.arrays[key], err_msg=key)
    assert (refined.classification() == dense.classification()).mean() >= 0.97


def test_a_filled_cell_shows_its_finest_computed_ancestor(refined):
    ref = refined.refine
    assert ref == Refine(start=(4, 4), levels=2, near=0.5, guard=1)
    assert refined.present.all() and refined.complete and refined.filled.sum() == 256 - refined.computed.sum()
    level = refined.level.reshape(16, 16)
    fli = refined.fli.reshape(16, 16)
    comp = refined.computed.reshape(16, 16)
    for i, j in zip(*np.nonzero(~comp)):
        for lev in (1, 0):  # the finest ancestor point that was computed
            s = 1 << (2 - lev)
            a, b = i // s * s, j // s * s
            if comp[a, b]:
                assert fli[i, j] == fli[a, b] and level[i, j] == level[a, b]
                break
        else:
            pytest.fail(f"cell {(i, j)} has no computed ancestor")
    assert set(np.unique(level)) <= {0, 1, 2}


def test_the_journal_records_each_tiles_level(refined):
    levels = {}
    for topic, msg, _ in storage.read_journal(refined.path).messages:
        if topic == "/scan/tile":
            levels[int(msg.tile)] = int(msg.level)
    assert list(levels) == list(range(len(levels))) and levels[0] == 0
    assert sorted(levels.values()) == list(levels.values()) and max(levels.values()) == 2
    assert refined.meta["n_tiles"] == len(levels)


# --- journal and resume ----------------------------------------------------------------------

def test_a_run_cut_anywhere_resumes_to_the_same_bytes_of_data(tmp_path, refined):
    data = refined.path.read_bytes()
    spec = parse_spec(map_spec())
    seen = set()
    for cut in np.linspace(1500, len(data) - 1, 9).astype(int):
        d = tmp_path / f"cut{cut}"
        d.mkdir()
        (d / "refined.mcap").write_bytes(data[:cut])
        try:
            before = len(read_dataset(d / "refined.mcap").tiles)
        except storage.JournalError:
            before = 0
        out = run_scan(spec, d, resume=True, tile_size=TILE, show_progress=False)  # (the journal's own once it has one)
        seen.add(before)
        assert out.complete and out.tiles_recovered == before
        again = read_dataset(d / "refined.mcap")
        assert again.digest == refined.digest
        np.testing.assert_array_equal(again.computed, refined.computed)
    assert len(seen) >= 5  # cuts inside several levels


def test_a_finished_refined_map_reruns_without_writing(tmp_path):
    spec = parse_spec(map_spec())
    run_scan(spec, tmp_path, tile_size=TILE, show_progress=False)
    path = tmp_path / "refined.mcap"
    before = (path.read_bytes(), path.stat().st_mtime_ns)
    out = run_scan(spec, tmp_path, tile_size=TILE, show_progress=False)
    assert out.tiles_run == 0 and out.complete
    assert (path.read_bytes(), path.stat().st_mtime_ns) == before


def test_resume_after_a_changed_refine_names_the_key(tmp_path, refined):
    (tmp_path / "refined.mcap").write_bytes(refined.path.read_bytes()[:len(refined.path.read_bytes()) // 2])
    with pytest.raises(Exception, match="refine.guard"):
        run_scan(parse_spec(map_spec(refine=REFINE + "guard = 2\n")), tmp_path, resume=True, show_progress=False)


def test_a_journal_whose_tiles_disagree_with_the_refinement_is_refused(tmp_path, refined):
    """A refined journal resumed as another refinement of the same spec digest cannot happen
    through the spec, so forge one: tile 1 claims other orbits."""
    from nonschw_ti.scan.run import ScanError, _RefinedStages

    msgs = storage.read_journal(refined.path).messages
    tiles = {}
    for topic, msg, t in msgs:
        if topic == "/scan/tile":
            tiles.setdefault(int(msg.tile), []).append((topic, msg, t))
    forged = tiles[1][0][1]  # (a fresh decoded message of this test's own reading)
    forged.orbit[0] = 255
    tiles[1] = [("/scan/tile", forged, 2)]
    stages = _RefinedStages(parse_spec(map_spec()), TILE, sorted(tiles.items()), tmp_path / "x.mcap")
    with pytest.raises(ScanError, match="tile 1 holds other orbits"):
        for _ in stages:
            pass


# --- downstream ------------------------------------------------------------------------------

def test_xarray_and_netcdf_carry_the_full_grid_with_computed_and_level(tmp_path, refined):
    xr = pytest.importorskip("xarray")
    x = refined.to_xarray()
    assert dict(x.sizes) == {"Q": 16, "k0": 16}
    assert x["computed"].dtype == bool and int(x["computed"].sum()) == int(refined.computed.sum())
    np.testing.assert_array_equal(x["level"].transpose("Q", "k0").values.ravel(), refined.level)  # (by name)
    assert x.attrs["fli_reading"] == "final" and list(x.attrs["refine_start"]) == [4, 4]
    from nonschw_ti.products.export import export_journal

    nc = export_journal(refined.path, "netcdf", tmp_path / "r.nc")
    store = export_journal(refined.path, "zarr", tmp_path / "r.zarr")
    for back in (xr.open_dataset(nc), xr.open_zarr(store)):
        with back:
            for name in ("computed", "level", "fli", "status"):
                np.testing.assert_array_equal(back[name].values, x[name].values, err_msg=name)
            assert back.attrs["cells_computed"] == int(refined.computed.sum())


def test_compare_refined_against_dense_compares_the_computed_cells(refined, dense):
    c = compare.compare_datasets(refined, dense)
    assert c.within_tolerance and c.same_bits and not c.identical
    assert c.filled["a"] == 256 - int(refined.computed.sum()) and c.filled["b"] == 0
    wrong = (refined.classification() != dense.classification()) & refined.filled
    assert len(c.filled["class_changed"]) == int(wrong.sum())
    text = compare.format_comparison(refined, dense, c, 0.0)
    assert "identical (bit for bit) on the cells both computed" in text and "filled cells" in text


def test_compare_refuses_two_readings_unless_asked(tmp_path, dense):
    stopped = run_scan(parse_spec(map_spec("stopped", refine="", stop="stop_at_threshold = true")), tmp_path,
                       tile_size=64, show_progress=False)
    first = read_dataset(stopped.mcap)
    assert first.reading_name == "first passage" and dense.reading_name == "final"
    with pytest.raises(Exception, match="first passage FLI.*final FLI.*--readings-differ"):
        compare.compare_datasets(first, dense)
    c = compare.compare_datasets(first, dense, readings_differ=True)
    assert "READINGS DIFFER" in compare.format_comparison(first, dense, c, 0.0)
    # first passage: chaotic wherever the final reading is, and the orbit stopped there
    chaotic = dense.classification() == "chaotic"
    assert (first.classification()[chaotic] == "chaotic").all()
    assert (first.steps[chaotic] < dense.steps[chaotic]).all()
    # the figure draws the stopped orbits at the top of the scale (their FLI is the threshold) and says so
    from nonschw_ti.products import plots
    from nonschw_ti.products.colors import fli_scale

    shown, stopped = plots.first_passage_picture(first, first.grid("fli"), fli_scale(first.threshold))
    assert stopped == int((first.classification() == "chaotic").sum()) > 0
    assert (shown[first.grid("fli") >= first.threshold] == fli_scale(first.threshold).vmax).all()
    fig = plots.map_plot(first)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert f"chaotic: stopped at FLI 2 ({stopped})" in labels and "first passage" in fig.axes[0].get_title()


def test_the_map_figure_and_recording_mark_the_filled_cells(tmp_path, refined):
    from nonschw_ti.products import plots
    from nonschw_ti.products.recording import build_recording, read_recording

    fig = plots.map_plot(refined)
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    share = 100.0 * refined.filled.mean()
    assert any(lab == f"filled from a coarser cell ({share:.0f} %)" for lab in labels)
    assert "final reading" in ax.get_title()
    rec = read_recording(build_recording(refined, tmp_path / "r.rrd"))
    assert "/map/filled" in rec


def test_ended_cells_have_a_grey_per_status_and_no_contour():
    from nonschw_ti.products.colors import fli_scale
    from nonschw_ti.products.recording import threshold_edges

    rgb = fli_scale(6.0).rgb(np.array([np.nan, np.nan, 2.0]),
                             np.array([int(Status.CAPTURED), int(Status.ESCAPED), 0]))
    assert tuple(rgb[0]) == tuple(round(c * 255) for c in status_grey("captured")[:3])
    assert tuple(rgb[1]) != tuple(rgb[0])
    img = np.array([[2.0, np.nan, 9.0]])
    assert threshold_edges(img >= 6, np.isfinite(img)).size == 0  # no line through the grey cell


def test_the_map_bench_comparison_lists_every_differing_cell(refined, dense):
    from nonschw_ti.bench.maps import compare_maps

    r = compare_maps(refined, dense)
    differ = refined.classification() != dense.classification()
    assert r["same_class"] == pytest.approx(1.0 - differ.mean())
    assert [row["cell"] for row in r["differing"]] == list(np.flatnonzero(differ))
    for row in r["differing"]:
        assert row["fli_dense"] == dense.fli[row["cell"]] and row["computed"] is False  # computed cells agree


@pytest.mark.parametrize("args, words", [(["--atlas"], "--atlas goes with --map"),
                                         (["--map"], "bench --map needs --out DIR"),
                                         (["--out", "x"], "--out goes with --map")])
def test_bench_map_flags_are_checked(args, words):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    p = subprocess.run([sys.executable, "-m", "nonschw_ti", "bench", *args], capture_output=True, text=True,
                       env=env, timeout=300)
    assert p.returncode == 2 and words in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_a_one_axis_refined_scan_keeps_the_dense_bits_and_reads_its_own_points(tmp_path):
    from nonschw_ti.products import plots
    from nonschw_ti.paper.claims import judge
    from nonschw_ti.scan.spec import Claim

    line = map_spec("line", refine="").split("[[axes]]\nname = \"k0\"")[0]
    line = line.replace("num = 16", "num = 64").replace("k0 = 0.0001", "k0 = -0.0095")
    dense = read_dataset(run_scan(parse_spec(line.replace('"line"', '"dense_line"')), tmp_path / "d",
                                  show_progress=False).mcap)
    out = run_scan(parse_spec(line + "[refine]\nstart = [8]\n"), tmp_path / "r", show_progress=False)
    ref = read_dataset(out.mcap)
    assert out.levels == 3 and 8 < ref.computed.sum() < 64
    for key in ("fli", "sup_fli", "steps", "status"):
        np.testing.assert_array_equal(ref.arrays[key][ref.computed], dense.arrays[key][ref.computed])
    q = np.asarray(ref.axes[0]["values"])
    between = [tuple(t["between"]) for t in out.transitions]
    assert all(a in set(q[ref.computed]) and b in set(q[ref.computed]) for a, b in between)
    assert out.transitions  # the chaotic end of the line is found
    fig = plots.threshold_plot(ref)
    assert f"{int(ref.computed.sum())} of 64 points computed" in fig.axes[0].get_title()
    claim = Claim(figure="t", text="t", axis="Q", value=float(np.mean(out.transitions[0]["between"])),
                  side="above" if out.transitions[0]["to"] == "chaotic" else "below", state="chaotic")
    verdict = judge(claim, ref)
    assert verdict["evidence"]["n_points"] == int(ref.computed.sum())


def test_the_map_legend_names_the_grey_cells_by_status(dense):
    import copy

    from nonschw_ti.products import plots

    ds = copy.deepcopy(dense)
    ds.arrays["status"][:20] = int(Status.CAPTURED)  # a captured corner (their FLI is NaN, as the kernels give)
    ds.arrays["status"][20:23] = int(Status.ESCAPED)
    ds.arrays["fli"][:23] = np.nan
    ax = plots.map_plot(ds).axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "captured (20)" in labels and "escaped (3)" in labels
