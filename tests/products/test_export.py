"""xarray, netCDF and Zarr: stored scans and orbit results convert with named dimensions and
bit-identical float64 values; ``nonschw-ti export`` refuses what it must and replaces only its
own products; the map colour scale is one, shared by the figure and the recording."""
import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

import xarray as xr  # the test extra installs xarray, h5netcdf and zarr: a missing one fails here

from nonschw_ti import NonschwError, Params, Section, Status, integrate  # noqa: E402
from nonschw_ti.cli import main  # noqa: E402
from nonschw_ti.products import colors, plots  # noqa: E402
from nonschw_ti.products.export import export_journal  # noqa: E402
from nonschw_ti.products.recording import read_recording  # noqa: E402
from nonschw_ti.scan import find_spec, load_spec, parse_spec, read_dataset, run_scan  # noqa: E402
from nonschw_ti.xarray_io import PRODUCER, is_our_netcdf, is_our_zarr  # noqa: E402

from conftest import FIG1, params_toml, snapshot  # noqa: E402

SECTION_SPEC = """
name = "sections_x"
description = "two section orbits in two panels, for the export tests"
""" + params_toml(FIG1, r0=15.0) + """[integrator]
scheme = "S4"
step = 4.0
until = 1e5
[indicator]
kind = "section"
samples = 12
[[axes]]
name = "Q"
values = [6e-4, 8e-4]
[section]
r0 = [15.0, 50.0]
"""


@pytest.fixture(scope="module")
def journals(tmp_path_factory):
    """The journals of map_Q_k0 --preset tiny (6 x 6) and of a small section scan."""
    out = tmp_path_factory.mktemp("export")
    fli = run_scan(load_spec(find_spec("map_Q_k0"), "tiny"), out, show_progress=False)
    sec = run_scan(parse_spec(SECTION_SPEC), out, show_progress=False)
    assert fli.complete and sec.complete
    return {"map": fli.mcap, "section": sec.mcap}


def _same(a, b) -> bool:
    """Equal values and dtype, NaN in the same places (floats bit for bit, NaN aside)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")


def _assert_same_dataset(x, y):
    assert set(x.variables) == set(y.variables)
    for name in x.variables:
        assert x[name].dims == y[name].dims, name
        assert _same(x[name].values, y[name].values), name
    assert x.attrs["spec_toml"] == y.attrs["spec_toml"] and y.attrs["producer"] == PRODUCER


def test_map_converts_on_named_dimensions_with_the_journal_values(journals):
    ds = read_dataset(journals["map"])
    x = ds.to_xarray()
    assert dict(x.sizes) == {"Q": 6, "k0": 6} and x.fli.dims == ("k0", "Q")  # (the second axis first: see below)
    assert _same(x.Q.values, np.asarray(ds.axes[0]["values"])) and _same(x.k0.values, np.asarray(ds.axes[1]["values"]))
    q, k0 = np.meshgrid(x.Q.values, x.k0.values, indexing="ij")
    assert _same(q, ds.grid("Q")) and _same(k0, ds.grid("k0"))  # the coordinates are the journalled columns
    for name in ("fli", "lyapunov", "megno", "status", "steps", "w", "tau", "max_dj", "final_dj", "crossings",
                 "r0", "pr0", "E", "L", "k1", "k2", "k3"):
        assert _same(x[name].values, ds.grid(name).T), name
        assert _same(x[name].sel(Q=x.Q[1], k0=x.k0[4]).values, ds.grid(name)[1, 4]), name  # (by name: either order)
    import matplotlib

    matplotlib.use("Agg")
    mesh = x.fli.plot()  # xarray's own plot: the first spec axis on x, as plots.map_plot draws it
    assert mesh.axes.get_xlabel().startswith("Q") and "k0" in mesh.axes.get_ylabel()
    matplotlib.pyplot.close("all")
    integ = ds.spec["integrator"]
    assert (x.attrs["alpha"], x.attrs["sigma"], x.attrs["tau_end"]) == (integ["alpha"], integ["step"], integ["until_tau"])
    assert np.isnan(x.attrs["w_end"])  # (the map runs to a proper time)
    assert x.fli.dtype == np.float64 and x.fli.attrs["units"] == "1"
    assert (x.tau.attrs["units"], x.tau.attrs["geometric_units"]) == ("1", "M") and "in M (G = c = 1)" in x.tau.attrs["long_name"]
    import cf_units  # (UDUNITS-2, as CF checkers use it; in the test extra)
    for var in x.variables.values():
        if "units" in var.attrs:
            cf_units.Unit(var.attrs["units"])  # (raises for a unit UDUNITS does not know)
    assert "Q" not in x.data_vars and "panel" not in x.variables
    codes = [int(c) for c in x.status.attrs["flag_values"]]
    meanings = x.status.attrs["flag_meanings"].split()
    assert dict(zip(codes, meanings))[int(Status.CAPTURED)] == Status.CAPTURED.label and -1 in codes
    assert x.attrs["spec_toml"] == ds.meta["spec_toml"] and x.attrs["spec_digest"] == ds.meta["spec_digest"]
    assert x.attrs["journal_digest"] == ds.digest and x.attrs["taichi_version"] == ds.meta["taichi_version"]


def test_map_round_trips_through_netcdf_and_zarr_bit_for_bit(journals, tmp_path):
    x = read_dataset(journals["map"]).to_xarray()
    nc = export_journal(journals["map"], "netcdf", tmp_path / "map.nc")
    store = export_journal(journals["map"], "zarr", tmp_path / "map.zarr")
    with xr.open_dataset(nc) as a:
        _assert_same_dataset(x, a.load())
    with xr.open_zarr(store) as b:
        _assert_same_dataset(x, b.load())
    assert is_our_netcdf(nc) and is_our_zarr(store)


def test_the_files_open_without_the_package(journals, tmp_path):
    nc = export_journal(journals["map"], "netcdf", tmp_path / "plain.nc")
    store = export_journal(journals["map"], "zarr", tmp_path / "plain.zarr")
    code = ("import sys, xarray as xr; a = xr.open_dataset(sys.argv[1]); b = xr.open_zarr(sys.argv[2]); "
            "assert 'nonschw_ti' not in sys.modules; print(a.fli.dims, float(a.fli.sum()), float(b.fli.sum()))")
    out = subprocess.run([sys.executable, "-c", code, str(nc), str(store)], capture_output=True, text=True,
                         timeout=120, check=True).stdout
    assert out.startswith("('k0', 'Q')")


def test_a_section_scan_converts_on_an_orbit_dimension(journals, tmp_path):
    ds = read_dataset(journals["section"])
    x = ds.to_xarray()
    assert x.fli.dims == ("orbit",) and x.sizes["orbit"] == 4
    assert "Q" in x.coords and "panel" in x.coords and _same(x.Q.values, ds.Q)
    for o, pts in ds.sections.items():
        n = int(x.section_count[o])
        assert n == pts["r"].size > 0
        for key in ("r", "p_r", "w", "tau", "dJ", "theta", "p_theta"):
            row = x[f"section_{key}"].values[o]
            assert _same(row[:n], pts[key]) and np.isnan(row[n:]).all()
    for o, smp in ds.samples.items():
        n = int(x.sample_count[o])
        assert _same(x.sample_dJ.values[o, :n], smp["dJ"])
    with xr.open_dataset(export_journal(journals["section"], "netcdf", tmp_path / "s.nc")) as back:
        _assert_same_dataset(x, back.load())


def test_an_orbit_result_converts():
    res = integrate(Params(), r0=[15.0, 50.0], step=4.0, until=2e4, samples=10, section=Section(capacity=64),
                    indicator="tangent")
    x = res.to_xarray()
    assert x.sizes["orbit"] == 2 and x.fli.dims == ("orbit",)
    assert _same(x.fli.values, res.fli) and _same(x.megno.values, res.megno) and _same(x.sup_fli.values, res.sup_fli)
    assert _same(x.r.values, res.final("r")) and _same(x.E.values, res.params[:, 0])
    assert _same(x.max_dj.values, res.max_dJ) and _same(x.status.values, res.status.astype(np.int64))
    for i in range(2):
        m, pts = int(res.history_count[i]), res.section.points(i)
        assert _same(x.sample_w.values[i, :m], res.history["w"][i, :m])
        assert _same(x.section_r.values[i, :pts["r"].size], pts["r"])
    assert x.attrs["scheme"] == "S4" and x.attrs["indicator"] == "tangent"


def _cli(capsys, *argv):
    code = main(list(map(str, argv)))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_export_writes_beside_the_journal_and_replaces_only_its_own(journals, capsys, tmp_path):
    journal = tmp_path / "copy.mcap"
    journal.write_bytes(journals["map"].read_bytes())
    for fmt, suffix in (("netcdf", ".nc"), ("zarr", ".zarr"), ("rrd", ".rrd")):
        code, out, err = _cli(capsys, "export", journal, "--format", fmt)
        assert code == 0 and out.strip() == str(journal.with_suffix(suffix)), err
        code, out, err = _cli(capsys, "export", journal, "--format", fmt)  # our own product: replaced
        assert code == 0, err
    foreign = tmp_path / "foreign.nc"
    foreign.write_text("not ours")
    code, _, err = _cli(capsys, "export", journal, "--out", foreign)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--overwrite" in err
    assert foreign.read_text() == "not ours"
    code, _, err = _cli(capsys, "export", journal, "--out", foreign, "--overwrite")
    assert code == 0 and is_our_netcdf(foreign)


@pytest.mark.parametrize("case", ["onto the input", "over a foreign file", "into a missing folder",
                                  "below a file", "a plain folder as zarr", "a foreign zarr store",
                                  "a journal that is not one"])
def test_export_refusals_exit_2_with_one_line_and_touch_nothing(journals, capsys, tmp_path, case):
    journal = tmp_path / "run.mcap"
    journal.write_bytes(journals["map"].read_bytes())
    target, fmt, extra = None, "netcdf", []
    if case == "onto the input":
        target = journal
    elif case == "over a foreign file":
        target = tmp_path / "notes.nc"
        target.write_text("keep me")
    elif case == "into a missing folder":
        target = tmp_path / "missing" / "x.nc"
    elif case == "below a file":
        (tmp_path / "afile").write_text("x")
        target = tmp_path / "afile" / "x.zarr"
        fmt = "zarr"
    elif case == "a plain folder as zarr":
        target, fmt, extra = tmp_path / "photos", "zarr", ["--overwrite"]  # never, even with --overwrite
        target.mkdir()
        (target / "a.jpg").write_bytes(b"\xff\xd8")
    elif case == "a foreign zarr store":
        target, fmt = tmp_path / "other.zarr", "zarr"
        target.mkdir()
        (target / "zarr.json").write_text(json.dumps({"zarr_format": 3, "node_type": "group", "attributes": {}}))
    else:
        bad = tmp_path / "bad.mcap"
        bad.write_text("no journal")
        journal, target = bad, tmp_path / "bad.nc"
    before = snapshot(target) if target.exists() else None
    journal_bytes = journal.read_bytes()
    code, out, err = _cli(capsys, "export", journal, "--format", fmt, "--out", target, *extra)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("nonschw-ti export: error: ")
    assert journal.read_bytes() == journal_bytes
    assert (snapshot(target) if target.exists() else None) == before
    assert not list(tmp_path.glob(".*.part-*"))


def test_export_rrd_is_export_format_rrd(journals, capsys, tmp_path):
    code, out, _ = _cli(capsys, "export-rrd", journals["map"], "--out", tmp_path / "a.rrd")
    assert code == 0
    code, out, _ = _cli(capsys, "export", journals["map"], "--format", "rrd", "--out", tmp_path / "b.rrd")
    assert code == 0
    a, b = read_recording(tmp_path / "a.rrd"), read_recording(tmp_path / "b.rrd")
    assert json.dumps(a, sort_keys=True, default=str) == json.dumps(b, sort_keys=True, default=str)


def test_map_colours_saturate_near_the_threshold_in_figure_and_recording(journals, tmp_path):
    ds = read_dataset(journals["map"])
    scale = colors.fli_scale(ds.threshold)
    assert (scale.vmin, scale.centre, scale.vmax) == (0.0, 6.0, 18.0)
    assert scale.fractions([0.0, 6.0, 18.0, 190.0]).tolist() == [0.0, 0.5, 1.0, 1.0]  # clipped far above
    assert np.allclose(scale.norm()(np.array([0.0, 3.0, 6.0, 12.0, 18.0])), scale.fractions([0, 3, 6, 12, 18]))
    fig = plots.map_plot(ds)
    cbar = fig.axes[1]
    assert "clipped at 0 and 18" in cbar.get_ylabel()
    assert fig.axes[0].collections[0].norm.vmax == 18.0
    rec = read_recording(export_journal(journals["map"], "rrd", tmp_path / "m.rrd"))
    image = np.asarray(rec["/map/image"]["Image:buffer"][0][0], dtype=np.uint8)
    img = ds.grid("fli").T[::-1]
    assert np.array_equal(image.reshape(img.shape + (3,)), scale.rgb(img))
    assert "0 .. 18" in rec["/map/axes"]["TextDocument:text"][0][0]
    plots._pyplot().close(fig)


def test_without_xarray_the_message_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "xarray", None)
    res = integrate(Params(), r0=15.0, step=4.0, until=400)
    with pytest.raises(NonschwError) as info:
        res.to_xarray()
    assert str(info.value) == ("xarray is not installed: pip install 'xarray>=2024.1' 'h5netcdf>=1.3' 'h5py>=3.10' "
                               "'zarr>=2.17' (the 'xarray' extra; in a checkout of nonschw-ti: pip install '.[xarray]')")


def test_a_zarr_store_holding_an_input_or_a_users_file_is_never_replaced(journals, tmp_path):
    import shutil

    from nonschw_ti.files import OutputError

    store = export_journal(journals["map"], "zarr", tmp_path / "ours.zarr")
    (store / "NOTES.txt").write_text("mine")
    with pytest.raises(OutputError, match="holds NOTES.txt"):
        export_journal(journals["map"], "zarr", store, overwrite=True)
    assert (store / "NOTES.txt").read_text() == "mine"
    (store / "NOTES.txt").unlink()
    inside = store / "map.mcap"  # the journal kept inside the store it is exported to
    shutil.copy(journals["map"], inside)
    with pytest.raises(OutputError, match="holds the input"):
        export_journal(inside, "zarr", store, overwrite=True)
    assert inside.exists()
    inside.unlink()
    attrs_only = tmp_path / "data"  # a folder of the user's that happens to hold a .zattrs
    attrs_only.mkdir()
    (attrs_only / ".zattrs").write_text("{}")
    (attrs_only / "results.csv").write_text("1,2")
    with pytest.raises(OutputError, match="not a Zarr store"):
        export_journal(journals["map"], "zarr", attrs_only, overwrite=True)
    assert (attrs_only / "results.csv").exists()


def test_zarr_exports_from_the_command_line_never_delete_the_users_files(journals, tmp_path, capsys):
    """The hostile report's cases as a user types them, with and without --overwrite: the journal
    inside the folder exported to, a note of the user's inside our own store."""
    import shutil

    folder = tmp_path / "results"
    folder.mkdir()
    inside = folder / "map.mcap"
    shutil.copy(journals["map"], inside)
    before = inside.read_bytes()
    for more in ([], ["--overwrite"]):
        code, _, err = _cli(capsys, "export", inside, "--format", "zarr", "--out", folder, *more)
        assert code == 2 and len(err.strip().splitlines()) == 1 and inside.read_bytes() == before, err
    store = tmp_path / "ours.zarr"
    assert _cli(capsys, "export", journals["map"], "--format", "zarr", "--out", store)[0] == 0
    (store / "NOTES.txt").write_text("mine")
    kept = snapshot(store)
    for more in ([], ["--overwrite"]):
        code, _, err = _cli(capsys, "export", journals["map"], "--format", "zarr", "--out", store, *more)
        assert code == 2 and len(err.strip().splitlines()) == 1, err
        assert snapshot(store) == kept
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ours.zarr", "results"]
    assert sorted(p.name for p in folder.iterdir()) == ["map.mcap"]


def test_a_zarr_replacement_that_fails_keeps_the_old_store(journals, tmp_path, monkeypatch):
    import os

    from nonschw_ti import xarray_io

    store = export_journal(journals["map"], "zarr", tmp_path / "ours.zarr")
    before = sorted(p.relative_to(store) for p in store.rglob("*"))
    real, calls = os.replace, []

    def failing(src, dst):
        calls.append(dst)
        if len(calls) == 2:  # the new store moving in
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(xarray_io.os, "replace", failing)
    with pytest.raises(OSError):
        export_journal(journals["map"], "zarr", store)
    monkeypatch.setattr(xarray_io.os, "replace", real)
    assert sorted(p.relative_to(store) for p in store.rglob("*")) == before and is_our_zarr(store)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left


def test_a_format_is_one_registered_row(journals, tmp_path):
    # a format of this test alone: the map's FLI as text, one value per cell, through the same
    # entry point, suffix detection and destination checks as the shipped ones
    from nonschw_ti import files
    from nonschw_ti.products import export

    row = export.Exporter(
        "fli-text", ".flitxt", "the FLI as text",
        check=lambda path, inputs, overwrite: files.check_output(path, inputs=inputs, overwrite=overwrite,
                                                                 ours=lambda p: False),
        write=lambda ds, path: (np.savetxt(path, ds.fli), path)[1])
    export.register_exporter(row)
    try:
        assert export.FORMATS["fli-text"] == ".flitxt"
        written = export_journal(journals["map"], None, tmp_path / "map.flitxt")
        np.testing.assert_array_equal(np.loadtxt(written), read_dataset(journals["map"]).fli)
        with pytest.raises(files.OutputError):  # (not ours: never replaced without --overwrite)
            export_journal(journals["map"], "fli-text", written)
        with pytest.raises(NonschwError, match="registered already"):
            export.register_exporter(dataclasses.replace(row, suffix=".other"))
    finally:
        export.EXPORTERS.pop("fli-text", None)
        export.FORMATS.pop("fli-text", None)
    with pytest.raises(files.OutputError, match="netcdf, zarr or rrd"):
        export_journal(journals["map"], None, tmp_path / "map.flitxt")
