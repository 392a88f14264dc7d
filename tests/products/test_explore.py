"""The explorer's orbits: cells of a stored map integrated again with the scan's own settings are
the journal's orbits bit for bit, with their sections and histories logged beside the map; the
command's refusals are one line (exit 2)."""
import os
import subprocess
import sys

import numpy as np
import pytest

from nonschw_ti.products.explore import Explorer
from nonschw_ti.products.recording import read_recording
from nonschw_ti.scan import find_spec, load_spec, read_dataset, run_scan
from nonschw_ti.scan.spec_toml import derive


@pytest.fixture(scope="module")
def tiny_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("explore")
    return read_dataset(run_scan(load_spec(find_spec("map_Q_k0"), "tiny"), out, show_progress=False).mcap)


def _cli(*args):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    p = subprocess.run([sys.executable, "-m", "nonschw_ti", *map(str, args)], capture_output=True, text=True, env=env,
                       timeout=600)
    return p.returncode, p.stdout, p.stderr


def _cells(ds):
    """A regular and a chaotic cell of the map (by its reading)."""
    read = ds.classification()
    return int(np.flatnonzero(read == "regular")[0]), int(np.flatnonzero(read == "chaotic")[0])


def test_every_cell_integrated_again_is_the_journals_orbit_bit_for_bit(tiny_map):
    explorer = Explorer(tiny_map)
    for cell in np.flatnonzero(tiny_map.status == 0):
        o = explorer.orbit(int(cell))
        assert o.same is True and o.outputs["fli"] == tiny_map.fli[cell] and o.outputs["sup_fli"] == tiny_map.sup_fli[cell]
        assert o.history["fli"][-1] == o.outputs["fli"] and np.max(o.history["fli"]) <= o.outputs["sup_fli"]
    assert explorer.orbit(int(cell)) is o  # (a cell asked again is not run again)


def _roughness(sec) -> float:
    """How far a section's points are from one closed curve around their centre: ordered by
    their angle about it (each coordinate scaled by its spread), the median jump of the radius
    from one point to the next, over the median radius (a closed curve: small; a scatter: ~0.5)."""
    x = (sec["r"] - sec["r"].mean()) / np.ptp(sec["r"])
    y = (sec["p_r"] - sec["p_r"].mean()) / np.ptp(sec["p_r"])
    radius = np.hypot(x, y)[np.argsort(np.arctan2(y, x))]
    return float(np.median(np.abs(np.diff(radius))) / np.median(radius))


def test_a_chaotic_cell_fills_an_area_of_its_section_a_regular_one_a_curve(tiny_map):
    """The least chaotic regular cell (the smallest FLI of those with 40 crossings or more) draws
    one closed curve; every chaotic cell a scatter."""
    explorer = Explorer(tiny_map)
    read = tiny_map.classification()
    orbits = {int(c): explorer.orbit(int(c)) for c in np.flatnonzero(tiny_map.status == 0)}
    regular = min((c for c, o in orbits.items() if read[c] == "regular" and o.section["r"].size >= 40),
                  key=lambda c: tiny_map.fli[c])
    chaotic = [c for c in orbits if read[c] == "chaotic"]
    assert chaotic and _roughness(orbits[regular].section) < 0.05
    assert min(_roughness(orbits[c].section) for c in chaotic) > 0.1


def test_the_command_writes_the_cells_beside_the_map(tiny_map, tmp_path):
    regular, chaotic = _cells(tiny_map)
    q, k0 = (float(tiny_map.arrays[a][chaotic]) for a in ("Q", "k0"))
    code, out, err = _cli("explore", tiny_map.path, "--cell", regular, f"--at={q},{k0}", "--out", tmp_path / "x.rrd")
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith(f"cell {regular} (Q = ") and "bit for bit as in the journal" in lines[0]
    assert lines[1].startswith(f"cell {chaotic} (") and lines[2] == str(tmp_path / "x.rrd")
    rec = read_recording(tmp_path / "x.rrd")
    assert {f"/explore/section/plot/cell{regular}", f"/explore/fli/cell{chaotic}", "/explore/fli/threshold",
            "/map/explored", "/map/image"} <= set(rec)
    table = rec["/explore/cells"]["TextDocument:text"][0][0]
    assert table.count("| yes |") == 2
    fli = np.asarray(rec[f"/explore/fli/cell{chaotic}"]["Scalars:scalars"], dtype=np.float64).ravel()
    assert fli[-1] == tiny_map.fli[chaotic]


def test_a_refined_maps_filled_cell_says_it_has_no_orbit_of_its_own(tmp_path):
    spec = load_spec(find_spec("map_Q_k0"), "tiny")
    axes = [(a.name, np.linspace(a.values[0], a.values[-1], 12)) for a in spec.axes]
    refined = derive(spec, "refined12", "refined", axes=axes, refine={"start": [3, 3], "near": 0.05, "guard": 0})
    ds = read_dataset(run_scan(refined, tmp_path, show_progress=False).mcap)
    filled = np.flatnonzero(ds.filled)
    assert filled.size
    o = Explorer(ds).orbit(int(filled[0]))
    assert o.same is None and o.stored == {}


@pytest.mark.parametrize("args, message", [
    (("--cell", "99999"), "cell 99999 is not in"),
    ((), "give the cells to explore"),
    (("--at", "1,2,3"), "give one value per axis"),
    (("--at", "x"), "give the axis values as numbers"),
])
def test_refusals_are_one_line(tiny_map, tmp_path, args, message):
    code, out, err = _cli("explore", tiny_map.path, *args, "--out", tmp_path / "x.rrd")
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "x.rrd").exists()


def test_a_section_run_is_refused(tmp_path):
    spec = load_spec(find_spec("fig01c"), "quick")
    quick = derive(spec, "fig01c_short", "short", integrator={"until": 2e4})
    ds = read_dataset(run_scan(quick, tmp_path, show_progress=False).mcap)
    code, _, err = _cli("explore", ds.path, "--cell", 0)
    assert code == 2 and "explore reads maps and 1-D scans" in err
    assert not any(p.name.endswith("-explore.rrd") for p in tmp_path.iterdir())


def test_the_notebook_widget_integrates_the_cell_its_viewer_selects(tiny_map):
    """The widget's message path as the notebook's comm delivers it: the viewer's selection event
    (rerun's JSON) for a click on a cell of the map integrates that cell in the kernel."""
    pytest.importorskip("rerun_notebook")
    import json

    from nonschw_ti.products.explore import explore_widget

    viewer = explore_widget(tiny_map)
    regular, chaotic = _cells(tiny_map)
    n0, n1 = tiny_map.grid_shape
    for cell in (chaotic, regular, chaotic):
        i, j = np.unravel_index(cell, tiny_map.grid_shape)
        item = {"type": "entity", "entity_path": "/map/image", "view_name": "map",
                "position": [i + 0.3, (n1 - 1 - j + 0.6) * n0 / n1, None]}
        event = {"application_id": "nonschw-ti", "recording_id": "r", "segment_id": None,
                 "type": "selection_change", "items": [item]}
        viewer._viewer._msg_callbacks(viewer._viewer, json.dumps(event), [])
    assert list(viewer.explorer.cells) == [chaotic, regular]  # (a cell selected again is not run again)
    assert all(o.same for o in viewer.explorer.cells.values())
    assert viewer.explorer.cells[chaotic].outputs["fli"] == tiny_map.fli[chaotic]


def test_a_viewer_is_sent_the_map_once_then_only_the_cells(tiny_map, tmp_path):
    """An interactive viewer's updates (the web page's, the notebook widget's: ``Explorer.log``):
    the first holds the map and its click targets, each later one only the explored cells (the
    histories of the cell it shows first) and the layout; together they hold all that the
    written recording does."""
    from nonschw_ti.products.recording import stream_image

    explorer, images = Explorer(tiny_map), []

    def show(fresh=(), status=""):
        images.append(stream_image(tiny_map, lambda rec: explorer.log(rec, fresh, status)))

    show(status="select a cell")
    regular, chaotic = _cells(tiny_map)
    for cell in (regular, chaotic, regular):
        explorer.select(cell, show)
    read = []
    for k, image in enumerate(images):
        (tmp_path / f"update{k}.rrd").write_bytes(image)
        read.append(read_recording(tmp_path / f"update{k}.rrd"))
    assert len(read) == 6 and {"/meta", "/map/image", "/map/fli", "/map/cells"} <= set(read[0])
    for later in read[1:]:
        assert "/explore/cells" in later
        assert not [e for e in later if e == "/meta" or e.startswith("/map/") and e != "/map/explored"], later
    curves = [{e for e in r if e.startswith("/explore/fli/cell")} for r in read]
    assert curves == [set(), set(), {f"/explore/fli/cell{regular}", f"/explore/fli/cell{regular}_sup"}, set(),
                      {f"/explore/fli/cell{chaotic}", f"/explore/fli/cell{chaotic}_sup"}, set()]
    written = read_recording(explorer.write(tmp_path / "explored.rrd"))
    assert set().union(*read) == set(written) | {"/map/cells"}


def test_a_point_selected_on_a_1d_scan_is_that_orbit(tmp_path):
    """A 1-D scan's plot draws each class of points as one entity: instance k of the chaotic
    points is the k-th chaotic orbit along the axis."""
    from rerun._event import EntitySelectionItem, SelectionChangeEvent

    from nonschw_ti.products.explore import selected_cell

    spec = load_spec(find_spec("fig06a"), "quick")
    short = derive(spec, "fig06a_short", "short", integrator={"until": 2e5})
    ds = read_dataset(run_scan(short, tmp_path, show_progress=False).mcap)
    chaotic = np.flatnonzero(ds.classification() == "chaotic")
    regular = np.flatnonzero(ds.classification() == "regular")
    assert chaotic.size >= 2 and regular.size >= 2

    def event(entity, k):
        return SelectionChangeEvent(application_id="nonschw-ti", recording_id="r", segment_id=None,
                                    items=[EntitySelectionItem(entity_path=entity, instance_id=k, view_name="scan")])

    assert selected_cell(ds, event("/scan/plot/chaotic", 1)) == chaotic[1]
    assert selected_cell(ds, event("/scan/plot/regular", 0)) == regular[0]
    assert selected_cell(ds, event("/scan/plot/chaotic", 10**6)) is None
    o = Explorer(ds).orbit(int(chaotic[1]))
    assert o.same and o.outputs["fli"] == ds.fli[chaotic[1]]
