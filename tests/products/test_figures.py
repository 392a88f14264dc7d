"""Paper-ready figures (issue 25, item 4): the threshold plot names what it marks in its legend
(the threshold, the measured transitions, and in a claim's figure the paper's value), writes no
annotation over the data, labels its axes with units and a x10^n offset, takes its title from the
spec's description; the "paper" style writes single-column PDFs with TrueType fonts embedded."""
import pathlib
import re
import shutil

import pytest

from nonschw_ti.errors import NonschwError
from nonschw_ti.paper import claims
from nonschw_ti.products import plots
from nonschw_ti.scan import find_spec, load_spec, read_dataset

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="module")
def fig06a():
    return read_dataset(DATA / "fig06a.mcap")


def test_the_threshold_plot_labels_what_it_marks_and_covers_no_data(fig06a):
    fig = plots.threshold_plot(fig06a)
    fig.canvas.draw()
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "measured transition" in labels and "threshold 6" in labels
    assert not ax.texts  # (no annotation inside the axes)
    (top,) = ax.child_axes  # the transitions' values, on a top axis outside the data
    marks = [t.get_text() for t in top.get_xticklabels()]
    assert marks and all(re.fullmatch(r"0\.000\d+ [cr]\*?", m) for m in marks), marks
    assert ax.get_xlabel() == "Q = qB  [1/M]"
    assert re.search(r"\\times\\mathdefault\{10\^\{[-\u2212]3\}\}", ax.xaxis.get_offset_text().get_text())
    assert ax.get_title() == "fig06a (quick): 29 values of Q"  # (short and true: name, preset, grid)
    assert "w = 2e6" in ax.get_ylabel()
    plots._pyplot().close(fig)


def test_a_claims_figure_draws_the_paper_value_as_its_own_line(fig06a):
    row = claims.judge(load_spec(find_spec("fig06a")).claims[0], fig06a)
    fig = claims.claim_figure(fig06a, row)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any(t.startswith("paper: Q above 0.00085") for t in labels) and "measured transition" in labels
    plots._pyplot().close(fig)


def _pdf(path: pathlib.Path) -> tuple[float, bytes]:
    data = path.read_bytes()
    box = re.search(rb"/MediaBox \[ *0 0 ([\d.]+) ([\d.]+) *\]", data)
    return float(box.group(1)), data


def test_the_paper_style_writes_single_column_pdfs_with_embedded_truetype_fonts(fig06a, tmp_path):
    for style in ("screen", "paper"):
        (tmp_path / style).mkdir()
        shutil.copy(DATA / "fig06a.mcap", tmp_path / style / "fig06a.mcap")
        png, pdf = plots.export_figures(read_dataset(tmp_path / style / "fig06a.mcap"), style=style)
        width, data = _pdf(pdf)
        if style == "paper":
            assert width == pytest.approx(72 * plots.PAPER_WIDTH) and b"/FontFile2" in data and b"/Type3" not in data
        else:
            assert width == pytest.approx(72 * 6.0)
    with pytest.raises(NonschwError, match="unknown figure style 'poster'"):
        with plots.styled("poster"):
            pass
