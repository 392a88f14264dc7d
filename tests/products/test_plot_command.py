"""`nonschw-ti plot`: a stored run's figure drawn again, any output of a map, its title, colours,
range and size chosen; the figure holds the journal's values and the spec's description."""
import os
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from nonschw_ti.products import plots
from nonschw_ti.scan import read_dataset

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"


def _cli(*args, cwd):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    proc = subprocess.run([sys.executable, "-m", "nonschw_ti", "plot", *map(str, args)], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=300)
    return proc.returncode, proc.stdout.strip(), proc.stderr.strip()


@pytest.fixture
def runs(tmp_path):
    for name in ("map_Q_k0", "fig06a", "fig01c"):
        shutil.copy(DATA / f"{name}.mcap", tmp_path)
    return tmp_path


def test_plot_writes_the_map_and_another_output_and_says_where(runs):
    code, out, err = _cli("map_Q_k0.mcap", cwd=runs)
    assert code == 0 and out == "map_Q_k0.png", err
    code, out, err = _cli("map_Q_k0.mcap", "--output", "lyapunov", "--cmap", "magma", "--size", "5,4", cwd=runs)
    assert code == 0 and out == "map_Q_k0_lyapunov.png", err
    image = Image.open(runs / out)
    assert image.size == (750, 600)  # (5 x 4 in at 150 dpi)
    ds = read_dataset(runs / "map_Q_k0.mcap")
    assert image.info["Software"] == "nonschw-ti" and image.info["Description"] == ds.spec["description"]


def test_the_drawn_output_is_the_journals_and_the_choices_are_applied():
    ds = read_dataset(DATA / "map_Q_k0.mcap")
    fig = plots.restyle(plots.output_figure(ds, "lyapunov"), title="lambda", cmap="magma", value_range=(0.0, 0.1),
                        size=(5.0, 4.0))
    ax = fig.axes[0]
    mesh = ax.collections[0]
    np.testing.assert_array_equal(np.ma.filled(mesh.get_array(), np.nan).reshape(6, 6), ds.grid("lyapunov").T)
    assert mesh.get_cmap().name == "magma" and mesh.get_clim() == (0.0, 0.1) and ax.get_title() == "lambda"
    assert tuple(fig.get_size_inches()) == (5.0, 4.0)
    plots._pyplot().close(fig)
    fig = plots.restyle(plots.dataset_figure(ds), value_range=(2.0, 12.0))  # the reading: its note follows
    assert "clipped at 2 and 12" in fig.axes[0].collections[0].colorbar.ax.get_ylabel()
    assert fig.axes[0].get_title().startswith("map_Q_k0 (tiny): 6 × 6 over (Q, k0)\n")
    plots._pyplot().close(fig)


@pytest.mark.parametrize("args, words", [
    (["map_Q_k0.mcap", "--output", "megno"], "holds no output 'megno'"),
    (["map_Q_k0.mcap", "--cmap", "viridiss"], "unknown colour map 'viridiss' (did you mean 'viridis'?)"),
    (["map_Q_k0.mcap", "--range", "5,1"], "--range 5,1 must be two finite values, low < high"),
    (["map_Q_k0.mcap", "--range", "1"], "'1' must read A,B"),
    (["map_Q_k0.mcap", "--size", "0.1,3"], "--size 0.1,3 must be two widths in inches"),
    (["fig01c.mcap", "--output", "fli"], "--output is for maps and 1-D scans; fig01c.mcap is a section run"),
    (["fig06a.mcap", "--cmap", "magma"], "--cmap is for maps"),
    (["map_Q_k0.mcap", "--out", "map.svg"], "must end in .png or .pdf"),
    (["notes.txt"], "not a journal (.mcap)"),
])
def test_bad_choices_are_refused_in_one_line_and_write_nothing(runs, args, words):
    before = set(os.listdir(runs))
    code, out, err = _cli(*args, cwd=runs)
    assert code == 2 and len(err.splitlines()) == 1 and words in err, err
    assert set(os.listdir(runs)) == before
