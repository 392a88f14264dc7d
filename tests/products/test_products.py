"""What a user looks at: rerun recordings, paper-style plots, reproduce, view."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from nonschw_ti.products.export import export_rrd
from nonschw_ti.products.recording import read_recording
from nonschw_ti.scan import parse_spec, read_dataset, run_scan

from conftest import FIG1, params_toml, recording_fingerprint

BASE = """
name = "{name}"
description = "test"
""" + params_toml(FIG1, r0=15.0) + """[integrator]
scheme = "S4"
step = 4.0
until = {until}
[indicator]
kind = "{kind}"
{extra}
"""

SPECS = {
    "scan1d": dict(kind="fli", until=2e5, extra='samples = 20\n[[axes]]\nname = "r0"\nvalues = [15.0, 50.0, 30.0]'),
    "map2d": dict(kind="fli", until=1e5, extra='[[axes]]\nname = "r0"\nstart = 14.0\nstop = 60.0\nnum = 5\n'
                                                '[[axes]]\nname = "pr0"\nstart = 0.0\nstop = 0.05\nnum = 3'),
    "map_tau": dict(kind="fli", until=0, extra='[[axes]]\nname = "Q"\nvalues = [6e-4, 1e-3]\n'
                                              '[[axes]]\nname = "k0"\nvalues = [1e-3, 2e-3]'),
    "sections": dict(kind="section", until=2e5, extra='[[axes]]\nname = "Q"\nvalues = [6e-4, 8e-4]\n'
                                                      '[section]\nr0 = [15.0, 50.0]'),
    "orbits": dict(kind="orbit", until=2e4, extra='samples = 50\n[integrator.variants]\n'),
}


def _spec(name):
    cfg = dict(SPECS[name])
    text = BASE.format(name=name, **cfg)
    if name == "map_tau":  # a run given in proper time with the Sundman-type transformation
        text = text.replace("step = 4.0\nuntil = 0\n", "step = 0.04\nalpha = 1.5\nuntil_tau = 1e5\n")
    if name == "orbits":
        text = text.replace("[integrator.variants]\n", "").replace(
            'until = 20000.0\n', 'until = 20000.0\nvariants = [{scheme = "S2", step = 1.0}, {scheme = "S4", step = 1.0}, '
                                 '{scheme = "S4", step = 4.0}]\n')
    return parse_spec(text)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    from nonschw_ti.products.writing import write_products

    out = tmp_path_factory.mktemp("runs")
    result = {}
    for name in SPECS:
        o = run_scan(_spec(name), out, show_progress=False)
        assert o.complete
        files = write_products(o.mcap)
        result[name] = (read_dataset(o.mcap), files)
    return result


def test_rrd_holds_map_values_sections_and_curves(runs):
    ds, files = runs["map2d"]
    rec = read_recording(files["rrd"])
    tensor = np.asarray(rec["/map/fli"]["Tensor:data"][0][0]["buffer"], dtype=np.float64)
    grid = ds.grid("fli").T[::-1]
    np.testing.assert_array_equal(tensor.reshape(grid.shape), grid)  # Tensor keeps float64
    assert "/map/image" in rec and "/map/axes" in rec and "/meta" in rec
    assert "r0 from 14" in rec["/map/axes"]["TextDocument:text"][0][0]

    ds, files = runs["sections"]
    rec = read_recording(files["rrd"])
    for pts in ds.sections.values():
        key = f"/sections/panel{int(pts['panel'])}/r0_{pts['r0']:g}"
        got = np.asarray([p[0] for p in rec[key]["Points2D:positions"]], dtype=np.float64)
        want = np.stack([pts["r"], pts["p_r"]], axis=-1)
        np.testing.assert_array_equal(got, want.astype(np.float32))  # Points2D positions are float32
        assert rec[key]["w"] == list(np.round(pts["w"]).astype(int))

    ds, files = runs["orbits"]
    rec = read_recording(files["rrd"])
    for smp in ds.samples.values():
        key = f"/curves/dJ/panel0/{smp['scheme']}_step{smp['step']:g}"
        got = np.asarray([v[0] for v in rec[key]["Scalars:scalars"]])
        np.testing.assert_array_equal(got, smp["dJ"])  # Scalars are float64
    ds, files = runs["scan1d"]
    rec = read_recording(files["rrd"])
    np.testing.assert_array_equal([v[0] for v in rec["/scan/fli"]["Scalars:scalars"]], ds.fli)
    assert "/curves/fli/panel0/r0_15" in rec


def test_export_rrd_equals_what_scan_wrote(runs, tmp_path):
    for name, (ds, files) in runs.items():
        again = export_rrd(ds.path, tmp_path / f"{name}.rrd")
        assert recording_fingerprint(again) == recording_fingerprint(files["rrd"]), name


def _artists(fig):
    ax = fig.axes[0]
    return ax, [ln for ln in ax.get_lines()]


def test_threshold_plot_has_threshold_marks_and_annotations(runs):
    from nonschw_ti.products.plots import threshold_plot

    ds, files = runs["scan1d"]
    fig = threshold_plot(ds)
    ax, lines = _artists(fig)
    dashed = [ln for ln in lines if ln.get_linestyle() == "--"]
    assert dashed and np.allclose(dashed[0].get_ydata(), ds.threshold)
    labels = [ln.get_label() for ln in lines]
    assert "chaotic" in labels and "regular" in labels
    chaotic = next(ln for ln in lines if ln.get_label() == "chaotic")
    assert len(chaotic.get_xdata()) == int(np.sum(ds.fli >= ds.threshold)) >= 1
    marks = [t.get_text() for child in ax.child_axes for t in child.get_xticklabels()]  # (the transitions, on top)
    assert marks and all(m.rstrip("*").endswith((" c", " r")) for m in marks) and not ax.texts
    assert ax.get_xlabel() == "r0  [M]" and "FLI" in ax.get_ylabel()
    for f in files["figures"]:
        assert os.path.getsize(f) > 5000


def test_map_plot_has_colorbar_labels_and_contour(runs):
    from nonschw_ti.products.plots import map_plot

    fig = map_plot(runs["map_tau"][0])
    label = fig.axes[1].get_ylabel()  # the span, then the colour scale (colors.fli_scale)
    assert label.startswith("FLI at tau = 100000, alpha = 1.5\n") and "clipped at 0 and 18" in label

    ds, _ = runs["map2d"]
    fig = map_plot(ds)
    ax = fig.axes[0]
    assert len(fig.axes) == 2  # the map and its colour bar
    assert ax.get_xlabel() == "r0  [M]" and ax.get_ylabel() == "p_r0"
    assert "FLI" in fig.axes[1].get_ylabel()
    mesh = ax.collections[0]
    np.testing.assert_array_equal(np.ma.filled(mesh.get_array(), np.nan).ravel(), ds.grid("fli").T.ravel())
    if np.nanmin(ds.fli) < ds.threshold < np.nanmax(ds.fli):
        assert len(ax.collections) >= 2  # the threshold contour


def test_sections_plot_panels_colours_and_legend(runs):
    from nonschw_ti.products.plots import sections_plot

    ds, _ = runs["sections"]
    fig = sections_plot(ds)
    assert len(fig.axes) == 2
    assert fig.axes[0].get_shared_x_axes().joined(fig.axes[0], fig.axes[1])
    for ax in fig.axes:
        lines = ax.get_lines()
        assert [ln.get_label() for ln in lines] == ["r0 = 15", "r0 = 50"]
        assert len({ln.get_color() for ln in lines}) == 2
        for ln in lines:
            assert len(ln.get_xdata()) > 5 and ln.get_marker() == "."
        assert "Q = " in ax.get_title() and ax.get_legend() is not None


def test_curves_plot_dj_tau_fli(runs):
    from nonschw_ti.products.plots import curves_plot

    ds, _ = runs["orbits"]
    fig = curves_plot(ds)
    titles = [ax.get_ylabel() for ax in fig.axes]
    assert titles == ["Delta J = |H + 1/2|", "tau (proper time)"]
    assert fig.axes[0].get_xscale() == "log" and fig.axes[0].get_yscale() == "log"
    assert len(fig.axes[0].get_lines()) == 3
    ds, _ = runs["scan1d"]
    fig = curves_plot(ds)
    ax = fig.axes[-1]
    assert ax.get_xlabel() == "log10 w"
    assert any(ln.get_linestyle() == "--" and np.allclose(ln.get_ydata(), 6.0) for ln in ax.get_lines())


def test_view_prints_the_command_without_a_screen(runs):
    ds, files = runs["scan1d"]
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    out = subprocess.run([sys.executable, "-m", "nonschw_ti", "view", str(ds.path)], capture_output=True, text=True,
                         env=env, timeout=120)
    assert out.returncode == 0 and files["rrd"] in out.stdout
    assert out.stdout.splitlines()[-1] == f"  rerun {files['rrd']}"  # (the program by its name, not its venv path)
    bad = subprocess.run([sys.executable, "-m", "nonschw_ti", "view", str(ds.path) + ".nope"], capture_output=True,
                         text=True, env=env, timeout=120)
    assert bad.returncode == 2 and "not a run folder" in bad.stderr


def test_view_hands_out_a_recording_only_if_it_shows_its_journal_whole(tmp_path):
    """``view J.mcap`` reuses J.rrd only when its recording id names J's data and it reads to its
    end: a recording of other data (however new its mtime), a cut one, or one of a journal
    changed since are made anew from the journal."""
    import pathlib
    import shutil

    from nonschw_ti.cli.stored import _view_targets
    from nonschw_ti.files import stored_recording_id
    from nonschw_ti.products.recording import recording_id, unreadable

    data = pathlib.Path(__file__).parent.parent / "data"
    run = tmp_path / "fig06a.mcap"
    shutil.copy(data / "fig06a.mcap", run)
    rrd = run.with_suffix(".rrd")
    assert _view_targets(run) == [rrd]
    made, when, fingerprint = rrd.read_bytes(), rrd.stat().st_mtime_ns, recording_fingerprint(rrd)
    assert stored_recording_id(rrd) == recording_id(read_dataset(run))
    assert _view_targets(run) == [rrd] and rrd.stat().st_mtime_ns == when  # up to date: reused as it is
    stale = [export_rrd(data / "map_Q_k0.mcap", tmp_path / "other.rrd").read_bytes(),  # other data
             made[:len(made) // 2]]  # cut: its first message (the id) is whole
    for bad in stale:
        rrd.write_bytes(bad)
        os.utime(rrd, ns=(when + 10**12, when + 10**12))  # newer than the journal
        assert _view_targets(run) == [rrd] and rrd.read_bytes() != bad
        assert unreadable(rrd) is None and recording_fingerprint(rrd) == fingerprint
    from nonschw_ti.errors import NonschwError

    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "fig06a.rrd").write_bytes(made[:len(made) // 2])
    for target in (cut, cut / "fig06a.rrd"):  # a recording given as such, or in a run folder: refused if cut
        with pytest.raises(NonschwError, match="does not read to its end"):
            _view_targets(target)
    shutil.copy(data / "v0.1" / "fig06a.mcap", run)  # the journal changed (other bits, same name)
    assert stored_recording_id(rrd) != recording_id(read_dataset(run))
    _view_targets(run)
    assert stored_recording_id(rrd) == recording_id(read_dataset(run))


@pytest.mark.slow
def test_reproduce_fig06a_quick_end_to_end(tmp_path):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    out = subprocess.run([sys.executable, "-m", "nonschw_ti", "reproduce", "fig06a", "--preset", "quick", "--out",
                          str(tmp_path), "--json"], capture_output=True, text=True, env=env, timeout=600)
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout)
    assert [r["figure"] for r in rows] == ["fig06a"]
    for suffix in (".mcap", ".rrd", ".png", ".pdf"):
        assert (tmp_path / f"fig06a{suffix}").stat().st_size > 1000
    assert rows[0]["orbits"] == read_dataset(tmp_path / "fig06a.mcap").n_orbits
    assert rows[0]["transitions"], "the quick fig06a scan brackets the order-chaos transition"
    # running it again reuses the complete journal: nothing is computed and its bytes stay as they are
    before = (tmp_path / "fig06a.mcap").read_bytes()
    again = subprocess.run([sys.executable, "-m", "nonschw_ti", "reproduce", "fig06a", "--out", str(tmp_path),
                            "--json"], capture_output=True, text=True, env=env, timeout=600)
    assert again.returncode == 0, again.stderr
    assert json.loads(again.stdout)[0]["tiles_run"] == 0 and rows[0]["tiles_run"] >= 1
    assert (tmp_path / "fig06a.mcap").read_bytes() == before
