"""The products written by a helper process: the same products as in-process, refusals before
anything is written, the in-process fallback, and no helper left running."""
import subprocess

import numpy as np
import pytest

from nonschw_ti.errors import NonschwError
from nonschw_ti.products import workers
from nonschw_ti.products.recording import read_recording
from nonschw_ti.scan import parse_spec, run_scan

from conftest import fig6a_spec


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    d = tmp_path_factory.mktemp("stored")
    out = run_scan(parse_spec(fig6a_spec(2e4, name="writers", num=6)), d, show_progress=False)
    return out.mcap


def _png_pixels(path):
    import matplotlib.image

    return matplotlib.image.imread(path)


def test_helpers_write_what_the_command_itself_writes(stored, tmp_path):
    from nonschw_ti.products.writing import write_products

    here = tmp_path / "here"
    here.mkdir()
    (here / stored.name).write_bytes(stored.read_bytes())
    mine = write_products(here / stored.name)
    with workers.Writers() as writers:
        proc = writers.proc
        theirs = writers.write(stored)
    assert proc is not None and proc.poll() == 0
    assert sorted(theirs) == sorted(mine) == ["figures", "rrd"]
    np.testing.assert_array_equal(_png_pixels(theirs["figures"][0]), _png_pixels(mine["figures"][0]))
    assert stored.with_suffix(".pdf").stat().st_size > 1000
    a, b = read_recording(theirs["rrd"]), read_recording(mine["rrd"])
    assert a == b and a


def test_a_refused_output_writes_nothing(stored, tmp_path):
    foreign = stored.with_name("writers.png")
    saved = foreign.read_bytes() if foreign.exists() else None
    rrd = stored.with_suffix(".rrd")
    rrd.unlink(missing_ok=True)
    foreign.write_bytes(b"someone else's picture")
    try:
        with workers.Writers() as writers:
            with pytest.raises(NonschwError, match="not written by nonschw-ti"):
                writers.write(stored)
        assert not rrd.exists()  # checked before anything was written
    finally:
        foreign.unlink()
        if saved is not None:
            foreign.write_bytes(saved)


def test_without_a_helper_the_products_are_written_here(stored):
    stored.with_suffix(".rrd").unlink(missing_ok=True)
    with workers.Writers(helper=False) as writers:
        assert writers.proc is None
        out = writers.write(stored, plots=False)
    assert sorted(out) == ["rrd"] and stored.with_suffix(".rrd").stat().st_size > 0


def test_a_helper_that_dies_is_replaced_and_an_unasked_helper_is_ended(stored):
    with workers.Writers() as writers:
        writers.proc.kill()
        writers.proc.wait()
        out = writers.write(stored)
    assert len(out["figures"]) == 2 and out["rrd"]
    unasked = workers.Writers()
    proc = unasked.proc
    unasked.close()
    assert proc is not None and proc.poll() is not None


def test_the_helper_exits_when_nothing_is_asked():
    proc = subprocess.run([workers.sys.executable, "-m", "nonschw_ti.products.workers"], input="",
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and proc.stdout == ""


def test_products_and_the_command_line_are_written_and_parsed_without_taichi(stored, tmp_path):
    """The helper reads the journal and writes the products without importing Taichi (0.3 s of a
    core the run needs), and the command line parses a scan without it (the helper is started
    before the command imports Taichi)."""
    copy = tmp_path / stored.name
    copy.write_bytes(stored.read_bytes())
    code = ("import sys\n"
            "from nonschw_ti.products.writing import write_products\n"
            f"out = write_products({str(copy)!r})\n"
            "from nonschw_ti import cli\n"
            "cli.build_parser().parse_args(['scan', 'fig06a', '--preset', 'quick'])\n"
            "print(sorted(out), 'taichi' in sys.modules)\n")
    proc = subprocess.run([workers.sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["['figures',", "'rrd']", "False"]
