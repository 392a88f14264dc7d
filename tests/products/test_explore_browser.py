"""``explore --web`` as a user meets it: the page in headless Chromium, two cells of
``map_Q_k0 --preset tiny`` selected by mouse clicks on the map (the viewer's own event path: the
viewer reports the selection, the page posts it back, the command integrates the cell), and the
screenshot checked: both sections in their colours, the chaotic one scattered over an area and
the regular one a closed curve, both FLI curves with the threshold line. Ctrl-C ends the command
(exit 130) and leaves no process of its group behind.
"""
import os
import queue
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from nonschw_ti.products.recording import PALETTE
from nonschw_ti.scan import find_spec, load_spec, read_dataset, run_scan

from test_browser import ARGS, ARTEFACTS, CHROMIUM, HEIGHT, WIDTH, _free_port_pair, _near, _screenshot

pytest.importorskip("rerun_notebook", reason="explore --web needs the 'explore' extra (rerun-notebook)")


@pytest.fixture(scope="module")
def tiny_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("explore_web")
    return read_dataset(run_scan(load_spec(find_spec("map_Q_k0"), "tiny"), out, show_progress=False).mcap)


def _cells(ds):
    """(regular, chaotic): the regular cell whose section is the largest clear closed curve (the
    data's own roughness, ``test_explore._roughness``, below 0.02; at least 40 crossings; the
    most crossings times the area they span), and the chaotic cell of the largest FLI."""
    from nonschw_ti.products.explore import Explorer
    from test_explore import _roughness as data_roughness

    read, fli, explorer = ds.classification(), ds.fli, Explorer(ds)

    def size(cell):
        sec = explorer.orbit(cell).section
        clear = sec["r"].size >= 40 and data_roughness(sec) < 0.02
        return sec["r"].size * np.ptp(sec["r"]) * np.ptp(sec["p_r"]) if clear else 0.0

    regular = max((int(c) for c in np.flatnonzero(read == "regular")), key=size)
    chaotic = np.flatnonzero(read == "chaotic")
    return regular, int(chaotic[np.argmax(fli[chaotic])])


def _map_box(img):
    """The map image's pixel box (x0, x1, y0, y1) in the screenshot: in the left view, the widest
    run of columns holding strongly coloured pixels (the colour bar is the narrower run)."""
    left = img[:, : int(0.4 * img.shape[1])]
    coloured = (left.max(axis=-1) - left.min(axis=-1)) > 60
    cols = coloured.sum(axis=0) > 20
    runs, start = [], None
    for x, on in enumerate(np.append(cols, False)):
        if on and start is None:
            start = x
        elif not on and start is not None:
            runs.append((start, x))
            start = None
    x0, x1 = max(runs, key=lambda r: r[1] - r[0])
    rows = np.flatnonzero(coloured[:, x0:x1].sum(axis=1) > 0.5 * (x1 - x0))
    return x0, x1, int(rows.min()), int(rows.max()) + 1


def _shot(page):
    """A screenshot, asked again while the page is too busy to take one (a loading viewer on a
    busy machine); the callers' loops bound the whole wait."""
    from playwright.sync_api import TimeoutError as PageTimeout

    try:
        return _screenshot(page)
    except PageTimeout:
        return None


def _click_point(box, ds, cell):
    n0, n1 = ds.grid_shape
    i, j = np.unravel_index(cell, ds.grid_shape)
    x0, x1, y0, y1 = box
    return x0 + (i + 0.5) / n0 * (x1 - x0), y1 - (j + 0.5) / n1 * (y1 - y0)


def _roughness(mask) -> tuple[int, float]:
    """(dots, roughness) of a colour's pixels: the separate dots they make, and how far the dots
    are from one closed curve: ordered by their angle about their centre (each axis scaled by
    its spread), the median jump of the radius from one dot to the next over the median radius
    (``test_explore._roughness`` of the picture)."""
    from scipy import ndimage

    labels, dots = ndimage.label(mask)
    if dots < 3:
        return dots, float("nan")
    ys, xs = np.array(ndimage.center_of_mass(mask, labels, range(1, dots + 1))).T
    x, y = (xs - xs.mean()) / np.ptp(xs), (ys - ys.mean()) / np.ptp(ys)
    radius = np.hypot(x, y)[np.argsort(np.arctan2(y, x))]
    return dots, float(np.median(np.abs(np.diff(radius))) / np.median(radius))


def test_two_cells_selected_on_the_map_show_their_orbits(tiny_map, tmp_path):
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("no browser test: playwright is not installed (pip install playwright)")
    if not os.access(CHROMIUM, os.X_OK):
        pytest.skip(f"no browser test: no Chromium at {CHROMIUM} (apt-get install chromium)")
    regular, chaotic = _cells(tiny_map)
    port = _free_port_pair()
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    proc = subprocess.Popen([sys.executable, "-m", "nonschw_ti", "explore", str(tiny_map.path), "--web",
                             "--port", str(port)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=env, start_new_session=True)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout], daemon=True).start()

    def next_line(timeout=300):  # (a hang guard, not a speed limit)
        try:
            return lines.get(timeout=timeout)
        except queue.Empty:
            raise AssertionError("the command said nothing for 300 s") from None

    try:
        head = [next_line() for _ in range(3)]
        assert head[1].strip().startswith(f"http://localhost:{port}/?token="), head
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
            page = browser.new_page(viewport={"width": WIDTH, "height": HEIGHT})
            page.goto(head[1].strip())
            box, t0 = None, time.time()
            while box is None:  # (the viewer loads its WebAssembly, then the map)
                assert time.time() - t0 < 300, "the map never appeared"
                time.sleep(1.0)
                img = _shot(page)
                try:
                    box = None if img is None else _map_box(img)
                except ValueError:  # (nothing drawn yet)
                    box = None
                if box is not None and box[1] - box[0] < 100:
                    box = None
            for cell in (regular, chaotic):
                page.mouse.click(*_click_point(box, tiny_map, cell))
                line = ""
                while not line.startswith(f"cell {cell} ("):
                    line = next_line()
                assert "bit for bit as in the journal" in line, line
            problem, t0 = "not looked at", time.time()
            while problem and time.time() - t0 < 300:  # (a hang guard, not a speed limit)
                time.sleep(1.0)
                img = _shot(page)
                problem = "no screenshot" if img is None else _problem(img)
            ARTEFACTS.mkdir(exist_ok=True)
            page.screenshot(path=str(ARTEFACTS / "explore.png"))  # (kept: what the user would have seen)
            browser.close()
            assert not problem, f"{problem} (screenshot: {ARTEFACTS / 'explore.png'})"
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        proc.communicate(timeout=60)
    assert proc.returncode == 130
    with pytest.raises(ProcessLookupError):
        os.killpg(proc.pid, 0)  # (nothing of the command's group is left)


def _problem(img) -> str:
    """'' when the explore views show both orbits as they should, else what is wrong."""
    h, w = img.shape[:2]
    section = img[int(0.08 * h):int(0.37 * h), int(0.45 * w):int(0.655 * w)]  # (the frame, not its legend)
    first, second = _near(section, PALETTE[0], 30), _near(section, PALETTE[1], 30)
    if first.sum() < 80 or second.sum() < 40:
        return f"the sections show {first.sum()} and {second.sum()} pixels of the two colours"
    dots, rough = _roughness(first)
    if not (dots >= 20 and rough < 0.1):
        return f"the regular cell's section is not one closed curve ({dots} dots, roughness {rough:.2f})"
    dots, rough = _roughness(second)
    ys, xs = np.nonzero(second)
    if not (dots >= 15 and rough > 0.15 and np.ptp(xs) > 0.4 * second.shape[1] and np.ptp(ys) > 0.4 * second.shape[0]):
        return f"the chaotic cell's section does not fill an area ({dots} dots, roughness {rough:.2f})"
    curves = img[int(0.41 * h):int(0.63 * h), int(0.40 * w):int(0.80 * w)]
    lines = [(_near(curves, c, 40).sum()) for c in (PALETTE[0], PALETTE[1])]
    black = _near(curves, (0, 0, 0), 120).sum(axis=1)  # (a thin line, anti-aliased to dark grey)
    if min(lines) < 50 or black.max() < 0.5 * curves.shape[1]:
        return f"the FLI view shows {lines} pixels of the two curves and a black line of {black.max()} pixels"
    return ""
