"""What a user sees: a recording of each kind (sections, a 1-D FLI scan, a 2-D map, single-orbit
curves) served with rerun's web viewer (``view --web``'s ``WebViewer``), rendered by headless
Chromium (playwright) and checked on the screenshot's pixels.

Every check polls: the page is screenshot every second or so until the check passes (or 300 s, a hang guard for busy machines
pass), so a fast machine is not held up. The last screenshot of each recording is kept as an
artefact in ``$TMPDIR/nonschw-ti-browser/`` (outside the repository). The browser tests are
skipped, with one reason, where playwright or Chromium (/usr/bin/chromium) is missing (``.ci/run``
installs both); the tests of ``view --web`` itself (its URL, Ctrl-C, refusals) need neither.
"""
import contextlib
import io
import os
import pathlib
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request

import numpy as np
import pytest

from nonschw_ti.indicators import transitions
from nonschw_ti.products.export import export_rrd
from nonschw_ti.products.recording import PALETTE, build_recording
from nonschw_ti.products.viewer import WebViewer
from nonschw_ti.scan import find_spec, load_spec, parse_spec, read_dataset, run_scan

from conftest import FIG1, params_toml

CHROMIUM = pathlib.Path(os.environ.get("NONSCHW_CHROMIUM", "/usr/bin/chromium"))
DATA = pathlib.Path(__file__).resolve().parents[1] / "data"
ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox", "--headless", "--disable-gpu",
        "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run"]
WIDTH, HEIGHT = 1600, 900
#: The top bar and the time panel of rerun's viewer, and a view's title bar, in pixels.
TOP, BOTTOM, TITLE = 34, 40, 26
ARTEFACTS = pathlib.Path(tempfile.gettempdir()) / "nonschw-ti-browser"

BASE = """
name = "{name}"
description = "browser test"
""" + params_toml(FIG1, r0=15.0) + """[integrator]
scheme = "S4"
step = 4.0
until = {until}
[indicator]
kind = "{kind}"
{extra}
"""
SPECS = {  # small runs of each kind (a few seconds of compute on 2 cores)
    "sections": dict(kind="section", until=1e6, extra='[[axes]]\nname = "Q"\nvalues = [6e-4, 8e-4]\n'
                                                      '[section]\nr0 = [15.0, 50.0]'),
    "scan1d": dict(kind="fli", until=5e5, extra='[[axes]]\nname = "Q"\nstart = 5e-4\nstop = 1.2e-3\nnum = 12'),
    "orbit": dict(kind="orbit", until=2e4, extra="samples = 60"),
}


def _spec(name):
    text = BASE.format(name=name, **SPECS[name])
    if name == "scan1d":  # the orbits of Fig. 6a
        text = text.replace("E = 0.9965", "E = 0.9915").replace("k0 = 1e-3", "k0 = 1e-4").replace(
            "r0 = 15.0", "r0 = 70.0")
    if name == "orbit":
        text = text.replace("until = 20000.0\n", 'until = 20000.0\nvariants = [{scheme = "S2", step = 1.0}, '
                                                 '{scheme = "S4", step = 1.0}, {scheme = "S4", step = 4.0}]\n')
    return parse_spec(text)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """{kind: (dataset, .rrd)} for the four kinds (the map: map_Q_k0 --preset tiny)."""
    out = tmp_path_factory.mktemp("browser")
    specs = {name: _spec(name) for name in SPECS}
    specs["map"] = load_spec(find_spec("map_Q_k0"), preset="tiny")
    result = {}
    for kind, spec in specs.items():
        outcome = run_scan(spec, out, show_progress=False)
        ds = read_dataset(outcome.mcap)
        result[kind] = (ds, build_recording(ds, out / f"{kind}.rrd"))
    return result


@pytest.fixture(scope="module")
def browser():
    """Headless Chromium, or a skip (one reason for every test that needs it)."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("no browser test: playwright is not installed (pip install playwright)")
    if not os.access(CHROMIUM, os.X_OK):
        pytest.skip(f"no browser test: no Chromium at {CHROMIUM} (apt-get install chromium)")
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        yield b
        b.close()


def _free_port_pair() -> int:
    """A port p with p and p + 1 free (the web page and the recordings)."""
    for _ in range(50):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        if port < 65535:
            with socket.socket() as s:
                try:
                    s.bind(("127.0.0.1", port + 1))
                    return port
                except OSError:
                    continue
    raise RuntimeError("no two neighbouring free ports")


def _screenshot(page) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB")).astype(np.int16)


def _near(img: np.ndarray, colour, tol: int = 40) -> np.ndarray:
    return (np.abs(img - np.asarray(colour[:3], dtype=np.int16)) <= tol).all(axis=-1)


def _region(img: np.ndarray, x0: float, x1: float) -> np.ndarray:
    """The views' area between the fractions x0 and x1 of the width (below the title bars)."""
    w = img.shape[1]
    return img[TOP + TITLE:img.shape[0] - BOTTOM, int(x0 * w):int(x1 * w)]


def _spread(mask: np.ndarray) -> tuple[float, float]:
    """The extent (2nd to 98th percentile) of the True pixels along x and y, as fractions of the mask."""
    ys, xs = np.nonzero(mask)
    if xs.size < 20:
        return 0.0, 0.0
    return (float(np.ptp(np.percentile(xs, [2, 98]))) / mask.shape[1],
            float(np.ptp(np.percentile(ys, [2, 98]))) / mask.shape[0])


def _loaded(page, img: np.ndarray) -> str:
    """'' where the viewer runs (its canvas shown, no message over it) and draws something; else why not."""
    overlay = page.eval_on_selector("#center_text", "e => e.classList.contains('visible') ? e.innerText : ''")
    if overlay.strip():
        return f"the page shows a message instead of the viewer: {overlay.strip()[:200]!r}"
    if not page.eval_on_selector("#the_canvas_id", "e => e.classList.contains('visible')"):
        return "the viewer's canvas is not shown"
    if img.std() < 10 or len(np.unique(img.reshape(-1, 3)[::97], axis=0)) < 20:
        return "the canvas is blank (uniform)"
    return ""


def _section_problem(img, ds) -> str:
    """Panel (a) (the first 2/5 of the width): the chaotic orbit r0 = 50 (the second colour) covers
    a 2-D region, not a line."""
    mask = _near(_region(img, 0.0, 0.4), PALETTE[1])
    sx, sy = _spread(mask)
    if mask.sum() < 150 or sx < 0.2 or sy < 0.2:
        return f"the section points cover {sx:.2f} x {sy:.2f} of panel (a) ({mask.sum()} pixels)"
    return ""


def _scan_problem(img, ds) -> str:
    """FLI against Q: regular (blue) and chaotic (red) points spread along the axis, the frame
    and the threshold as long horizontal black lines, a green line per transition."""
    region = _region(img, 0.0, 0.66)
    blue, red = _near(region, (31, 119, 180)), _near(region, (214, 39, 40))
    xs = np.nonzero((blue | red).any(axis=0))[0]
    if blue.sum() < 30 or red.sum() < 30 or np.ptp(xs) < 0.4 * region.shape[1]:
        return f"FLI points: {blue.sum()} blue, {red.sum()} red pixels over {np.ptp(xs) if xs.size else 0} columns"
    long_rows = np.flatnonzero(_near(region, (0, 0, 0), 60).mean(axis=1) > 0.4)
    groups = np.count_nonzero(np.diff(long_rows) > 2) + 1 if long_rows.size else 0
    if groups < 3:
        return f"{groups} long horizontal black lines (the frame and the threshold make 3)"
    ax = ds.axes[0]
    if transitions(ax["name"], ax["values"], ds.fli, ds.status, ds.threshold):
        if not (_near(region, (44, 160, 44)).mean(axis=0) > 0.3).any():
            return "no green transition line"
    return ""


def _map_problem(img, ds) -> str:
    """The map image: one solid block of at least 150 x 150 pixels that are not the view's white
    background (the colour scale is white only near the threshold, at 247), a fifth of it or
    more coloured (blue to red), with the frame and the threshold contour drawn over it."""
    from scipy import ndimage

    region = _region(img, 0.0, 0.66)
    labels, n = ndimage.label(region.min(axis=-1) < 250)
    if n == 0:
        return "the view is empty"
    big = labels == 1 + int(np.argmax(np.bincount(labels.ravel())[1:]))
    ys, xs = np.nonzero(big)
    h, w = np.ptp(ys) + 1, np.ptp(xs) + 1
    solid = big.sum() / (h * w)
    coloured = (big & ((region.max(axis=-1) - region.min(axis=-1)) >= 40)).sum() / big.sum()
    if h < 150 or w < 150 or solid < 0.8 or coloured < 0.2:
        return f"the largest block is {w} x {h} pixels, {solid:.0%} solid, {coloured:.0%} coloured"
    return ""


def _curves_problem(img, ds) -> str:
    """log10 Delta J against w (the upper view): a line in each variant's colour; tau against w
    (the lower view): coloured line pixels (the lines overlap, their colours mix)."""
    region = _region(img, 0.0, 0.66)
    upper, lower = region[:region.shape[0] // 2], region[region.shape[0] // 2:]
    counts = [int(_near(upper, c, 60).sum()) for c in PALETTE[:3]]
    tau = int(((lower.max(axis=-1) - lower.min(axis=-1)) >= 40).sum())
    if min(counts) < 100 or tau < 300:
        return f"Delta J curve pixels per variant: {counts}; tau curve pixels: {tau}"
    return ""


CHECKS = {"sections": _section_problem, "scan1d": _scan_problem, "map": _map_problem, "orbit": _curves_problem}


def _show(browser, rrd, check, ds, name, timeout=300.0) -> tuple[float, str]:
    """Serve ``rrd``, load it and poll screenshots until ``check`` passes; (seconds, problem)."""
    ARTEFACTS.mkdir(exist_ok=True)
    with WebViewer([rrd], port=_free_port_pair()) as viewer:
        page = browser.new_page(viewport={"width": WIDTH, "height": HEIGHT})
        try:
            t0 = time.monotonic()
            page.goto(viewer.url.replace("localhost", "127.0.0.1"))
            problem = "not loaded"
            while time.monotonic() - t0 < timeout:
                page.wait_for_timeout(1000)
                img = _screenshot(page)
                problem = _loaded(page, img) or check(img, ds)
                if not problem:
                    break
            from PIL import Image

            Image.fromarray(img.astype(np.uint8)).save(ARTEFACTS / f"{name}.png")
            return time.monotonic() - t0, problem
        finally:
            page.close()


@pytest.mark.parametrize("kind", list(CHECKS))
def test_the_web_viewer_shows_the_recording(browser, recordings, kind):
    ds, rrd = recordings[kind]
    seconds, problem = _show(browser, rrd, CHECKS[kind], ds, kind)
    assert not problem, f"{kind}: {problem} after {seconds:.0f} s (screenshot: {ARTEFACTS / (kind + '.png')})"


def _view_web(tmp_path):
    """(recording, port, process) of a ``view --web`` started on the fig06a recording."""
    rrd = export_rrd(DATA / "fig06a.mcap", tmp_path / "fig06a.rrd")
    port = _free_port_pair()
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    proc = subprocess.Popen([sys.executable, "-m", "nonschw_ti", "view", str(rrd), "--web", "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    return rrd, port, proc


def test_view_web_serves_prints_the_url_and_stops_on_ctrl_c(tmp_path):
    rrd, port, proc = _view_web(tmp_path)
    try:
        lines = [proc.stdout.readline() for _ in range(2)]
        url = lines[1].strip()
        assert str(rrd) in lines[0] and re.fullmatch(rf"http://localhost:{port}/[\w-]{{32}}/\?url=\S+", url), lines
        recording = f"http%3A%2F%2Flocalhost%3A{port}%2F[\\w-]{{32}}%2Frecordings%2Ffig06a.rrd"
        assert re.search(rf"\?url={recording}$", url), url  # the recording, on the page's own port
        page = urllib.request.urlopen(url.replace("localhost", "127.0.0.1"), timeout=10).read().decode()
        assert "Rerun" in page
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)  # a hang guard, not a speed limit (the suite loads the cores)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert err.strip().splitlines() == ["nonschw-ti view: interrupted; the web viewer is stopped"]
    with socket.socket() as s:  # rerun is gone: nothing listens any more
        assert s.connect_ex(("127.0.0.1", port)) != 0, f"port {port} still open"


def _listens(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


def test_view_web_killed_with_sigkill_takes_its_viewer_with_it(tmp_path):
    """The viewer is a child that dies with its parent (PR_SET_PDEATHSIG), whatever kills it."""
    _rrd, port, proc = _view_web(tmp_path)
    try:
        [proc.stdout.readline() for _ in range(2)]  # serving
        proc.kill()
        proc.wait(timeout=30)
        deadline = time.monotonic() + 120  # a hang guard, not a speed limit (a busy machine)
        while _listens(port):
            assert time.monotonic() < deadline, "rerun still serves after its parent was killed"
            time.sleep(0.2)
    finally:
        if proc.poll() is None:
            proc.kill()
        subprocess.run(["pkill", "-f", f"--web-viewer-port {port}"], check=False)  # (only if the test failed)


def test_view_web_refuses_a_bad_port_and_a_junk_recording(tmp_path):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    rrd = export_rrd(DATA / "fig06a.mcap", tmp_path / "fig06a.rrd")
    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"not a recording")
    for args, message in (([str(rrd), "--port", "0"], "--port 0"), ([str(junk)], "is not a rerun recording")):
        out = subprocess.run([sys.executable, "-m", "nonschw_ti", "view", *args, "--web"], capture_output=True,
                             text=True, env=env, timeout=60)
        assert out.returncode == 2 and message in out.stderr and len(out.stderr.strip().splitlines()) == 1, out


@pytest.mark.parametrize("bind, words", [("8.8.8.8", "this machine has no such address"),
                                         ("nosuchhost.invalid", "is not an address of this machine")])
def test_view_web_names_a_bind_address_the_machine_lacks(tmp_path, bind, words):
    rrd = export_rrd(DATA / "fig06a.mcap", tmp_path / "fig06a.rrd")
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    run = subprocess.run([sys.executable, "-m", "nonschw_ti", "view", str(rrd), "--web", "--bind", bind, "--port",
                          str(_free_port_pair())], capture_output=True, text=True, env=env, timeout=120)
    assert run.returncode == 2 and words in run.stderr and len(run.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("bind, family, host", [("localhost", socket.AF_INET, "127.0.0.1"),
                                                ("::1", socket.AF_INET6, "::1"),
                                                ("127.0.0.2", socket.AF_INET, "127.0.0.2")])
def test_view_web_on_a_loopback_name_or_ipv6_starts_serves_and_stops(tmp_path, bind, family, host):
    """--bind localhost failed inside rerun, --bind ::1 reported "did not start" though rerun
    listened: both start, print their address, serve the page there, and stop on Ctrl-C."""
    with socket.socket(family) as s:
        try:
            s.bind((host, 0))
        except OSError:
            pytest.skip(f"this machine has no {host} loopback")
    rrd = export_rrd(DATA / "fig06a.mcap", tmp_path / "fig06a.rrd")
    port = _free_port_pair()
    proc = subprocess.Popen([sys.executable, "-m", "nonschw_ti", "view", str(rrd), "--web", "--bind", bind, "--port",
                             str(port)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, TI_SKIP_VERSION_CHECK="ON"))
    try:
        lines = [proc.stdout.readline() for _ in range(2)]
        assert str(rrd) in lines[0] and f":{port}/" in lines[1], (lines, proc.stderr.read() if proc.poll() else "")
        if host == "127.0.0.2":  # an address that localhost does not reach: the printed one is it
            assert lines[1].strip().startswith(f"http://127.0.0.2:{port}/"), lines
        url = lines[1].strip().replace("localhost", f"[{host}]" if family == socket.AF_INET6 else host)
        assert "Rerun" in urllib.request.urlopen(url, timeout=10).read().decode()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)  # a hang guard, not a speed limit
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    with socket.socket(family) as s:
        assert s.connect_ex((host, port)) != 0, "rerun still listens"


def _rerun_processes() -> dict:
    """{pid: command line} of the rerun processes running now."""
    found = {}
    for entry in pathlib.Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            except OSError:
                continue
            if "rerun" in cmd and ("--web-viewer" in cmd or "--serve-web" in cmd):
                found[int(entry.name)] = cmd
    return found


@pytest.fixture(autouse=True)
def no_viewer_left_behind():
    """After each test here, no rerun viewer that it started is still running (one left at 74 %
    CPU for 28 minutes in the hostile report). One that is gets killed, and the test fails."""
    before = set(_rerun_processes()) if pathlib.Path("/proc").is_dir() else None
    yield
    if before is None:
        return
    deadline = time.monotonic() + 60  # (a dying viewer may take a moment on a loaded machine)
    while True:
        left = {pid: cmd for pid, cmd in _rerun_processes().items() if pid not in before}
        if not left or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    for pid in left:
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
    assert not left, f"rerun viewers left running: {left}"
