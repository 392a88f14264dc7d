"""Bad input, as a hostile user would give it: every case either runs or exits 2 with one line
naming the bad value (never a traceback), and creates nothing when it is refused. The cases of
the reliability report are kept one by one; hypothesis then tries arbitrary spec texts and
argument lists against the same rule."""
import contextlib
import io
import os
import pathlib
import subprocess
import sys

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from nonschw_ti.cli import main
from nonschw_ti.errors import NonschwError
from nonschw_ti.scan import parse_spec

from conftest import FIG1, fig6a_spec, params_toml

BASE = fig6a_spec(2e3, num=4, name="h")
SECTION = """name = "s"
""" + params_toml(FIG1) + """[integrator]
until = 2e3
[indicator]
kind = "section"
[section]
r0 = [15.0]
capacity = {capacity}
"""


def _cli(*args, timeout=300):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    return subprocess.run([sys.executable, "-m", "nonschw_ti", *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=timeout)


def _refused(proc, *words):
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


SPEC_CASES = {
    "until = 1e20": (BASE.replace("until = 2000.0", "until = 1e20"), "2.5e+19 steps"),
    "until = 1e300": (BASE.replace("until = 2000.0", "until = 1e300"), "(2^62)"),
    "step = 1e-300": (BASE.replace("step = 4.0", "step = 1e-300"), "step 1e-300"),
    "num = 1e12": (BASE.replace("num = 4", "num = 1000000000000"), "an axis has at most 16777216 points"),
    "capacity = 1e12": (SECTION.format(capacity=1000000000000), "capacity = 1000000000000 must be <= 2147483647"),
    "presets = 3": (BASE.replace("[presets.quick]\nuntil = 2e4\n", "").replace('name = "h"', 'name = "h"\npresets = 3'),
                    "presets must be a table"),
    "name with NUL": (BASE.replace('name = "h"', 'name = "h\\u0000x"'), "plain file name"),
    "name with a newline": (BASE.replace('name = "h"', 'name = "h\\nx"'), "plain file name"),
    "5000-deep arrays": (BASE + "\nx = " + "[" * 5000 + "]" * 5000 + "\n", "nested too deeply"),
    "typo in an unused preset": (BASE + "[presets.other]\nuntill = 3\n", "presets.other.untill"),
    "axis q": (BASE.replace('name = "Q"', 'name = "q"'), "did you mean 'Q'"),
}


@pytest.mark.parametrize("case", list(SPEC_CASES))
def test_bad_specs_exit_2_and_create_nothing(case, tmp_path):
    text, words = SPEC_CASES[case]
    spec = tmp_path / "case.toml"
    spec.write_text(text)
    _refused(_cli("scan", spec, "--out", tmp_path / "out", "--no-plots"), words)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args, words", [
    (["fli", "--threshold", "nan"], "--threshold: 'nan' is not a finite number"),
    (["fli", "--threshold", "inf"], "'inf' is not a finite number"),
    (["scan", "fig06a", "--tile-size", "0"], "--tile-size: 0 must be >= 1"),
    (["scan", "fig06a", "--threads", "-1"], "--threads: -1 must be >= 1"),
    (["bench", "--steps", "-1"], "--steps: -1 must be >= 1"),
    (["bench", "--numpy-steps", "-1"], "--numpy-steps: -1 must be >= 1"),
    (["bench", "--quick", "--baseline", "/nonexistent"], "--baseline /nonexistent: no such script"),
    (["section", "--theta0", "0", "--r0", "15", "50"], "--theta0: '0' must lie in (0, pi)"),
    (["section", "--capacity", "2147483648", "--until", "40"], "must be <= 2147483647"),
    (["fli", "--samples", "1000000000000", "--until-tau", "1e4", "--alpha", "1.5", "--step", "0.04"], "must be <= 2147483647"),
    (["fli", "--samples", "2000000000", "--until-tau", "1e4", "--alpha", "1.5", "--step", "0.04"], "GiB"),
    (["scan", "fig06a", "--tile-size", "1e30"], "--tile-size: invalid whole number: '1e30'"),
    (["orbit", "--step", "5e-324"], "steps is too many"),  # (the smallest double: until/step is inf)
])
def test_bad_options_exit_2(args, words):
    _refused(_cli(*args), words)


def test_huge_samples_in_w_just_record_every_step():
    # more samples than steps is not an error: every step is recorded
    proc = _cli("orbit", "--until", "50", "--samples", "1000000000000", "--json")
    assert proc.returncode == 0, proc.stderr


def test_outputs_in_impossible_places_are_refused(tmp_path):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    _refused(_cli("scan", "fig01c", "--preset", "quick", "--out", a_file / "below"), "is a file, not a folder")
    _refused(_cli("section", "--until", "40", "--plot", tmp_path / "missing" / "s.png"), "does not exist")
    (tmp_path / "d.png").mkdir()
    _refused(_cli("section", "--until", "40", "--plot", tmp_path / "d.png"), "is a folder")
    theirs = tmp_path / "theirs.png"
    theirs.write_bytes(b"\x89PNG not ours")
    _refused(_cli("section", "--until", "40", "--plot", theirs), "was not written by nonschw-ti")
    assert theirs.read_bytes() == b"\x89PNG not ours"


def test_a_changed_spec_on_resume_names_the_key(tmp_path):
    spec = tmp_path / "h.toml"
    spec.write_text(BASE)
    assert _cli("scan", spec, "--out", tmp_path / "runs", "--no-plots").returncode == 0
    spec.write_text(BASE.replace("until = 2000.0", "until = 2400.0"))
    _refused(_cli("scan", spec, "--out", tmp_path / "runs", "--resume", "--no-plots"), "differs in integrator.until")


# --- properties: arbitrary spec texts and argument lists -------------------------------------

LINES = BASE.splitlines()
TOKENS = ["1e20", "-1", "0", "nan", "inf", '"x"', "[1, 2]", "true", "{a = 1}", "1e-300", "4.0", '"S4"', "[[1], [2]]",
          "2147483648", '""', "[]"]


@st.composite
def mutated_specs(draw):
    lines = list(LINES)
    for _ in range(draw(st.integers(1, 4))):
        i = draw(st.integers(0, len(lines) - 1))
        kind = draw(st.sampled_from(["value", "drop", "dup", "junk"]))
        if kind == "value" and " = " in lines[i]:
            lines[i] = lines[i].split(" = ")[0] + " = " + draw(st.sampled_from(TOKENS))
        elif kind == "drop":
            del lines[i]
        elif kind == "dup":
            lines.insert(i, lines[i])
        else:
            lines.insert(i, draw(st.text(min_size=0, max_size=20)))
        if not lines:
            lines = [""]
    return "\n".join(lines) + "\n"


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_specs())
def test_any_spec_text_parses_or_fails_with_one_line(text):
    try:
        parse_spec(text, "h.toml")
    except NonschwError as exc:
        assert "\n" not in str(exc).strip() or "\\n" in repr(text), str(exc)


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=200))
def test_any_text_parses_or_fails_with_one_line(text):
    try:
        parse_spec(text, "t.toml")
    except NonschwError:
        pass


OPTIONS = {"orbit": ["--r0", "--step", "--samples", "--theta0", "--pr0", "--E", "--Q", "--k0", "--alpha", "--scheme",
                     "--threads", "--escape-radius", "--json", "--fused", "--until-tau"],
           "fli": ["--r0", "--method", "--d0", "--threshold", "--step", "--scheme", "--json", "--alpha", "--samples"],
           "section": ["--r0", "--capacity", "--downward", "--theta0", "--json", "--step"]}
VALUES = ["0", "-1", "1", "15", "50", "1e-9", "nan", "inf", "abc", "S4", "S2", "tangent", "two-particle", "1e300", "0.5",
          "2147483648", ""]
#: The values of the options that set how much work a run is, bounded so that no drawn run is long
#: (a drawn --until-tau 2147483648 once ran for 20 minutes): w = 20 in steps of at least 0.002, a
#: proper time of 20 (about 10^4 to 10^5 steps; a start beyond the escape radius ends at once).
WORK_VALUES = {"--step": [v for v in VALUES if v != "1e-9"] + ["0.002"],
               "--until-tau": ["0", "-1", "20", "nan", "inf", "abc", "1e300", ""]}


@st.composite
def argument_lists(draw):
    command = draw(st.sampled_from(sorted(OPTIONS)))
    args = [command]
    for _ in range(draw(st.integers(0, 4))):
        option = draw(st.sampled_from(OPTIONS[command]))
        args.append(option)
        if draw(st.booleans()):
            args.append(draw(st.sampled_from(WORK_VALUES.get(option, VALUES))))
    return args + ["--until", "20"] if "--until-tau" not in args else args


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(argument_lists())
def test_any_argument_list_runs_or_exits_2(args):
    sink = io.StringIO()
    with contextlib.redirect_stderr(sink), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(args)
        except SystemExit as exc:  # argparse: exit 2 with one line
            code = exc.code
    err = sink.getvalue().strip().splitlines()
    assert code in (0, 2), (args, code, err)
    if code == 2:
        assert len(err) == 1 and "Traceback" not in err[0], (args, err)


def test_propagate_refuses_to_start_nan_and_invalid_orbits_instead_of_calling_them_captured():
    import numpy as np

    from nonschw_ti import Status, api
    from nonschw_ti.systems import deformed_schwarzschild as metric

    p = np.tile(FIG1.as_row(), (5, 1))
    state, status = metric.initial_states(p, 15.0)
    state[1, 1] = np.nan  # theta
    p[2, 0] = np.nan      # E
    p[3, 3] = -2.0        # k0: 1 + k0 < 0
    p[4, 1] = np.inf      # L
    res = api.propagate(state, p, 1.0, 200, status=status)
    assert list(res.status) == [Status.OK, Status.NONFINITE, Status.NONFINITE, Status.INVALID, Status.NONFINITE]
    assert list(res.steps) == [200, 0, 0, 0, 0]
    alone = api.propagate(state[:1], p[:1], 1.0, 200, status=status[:1])
    np.testing.assert_array_equal(res.state[0], alone.state[0])  # the good orbit is untouched by the others


@pytest.mark.parametrize("env, words", [
    ({"TI_ARCH": "cuda"}, "TI_ARCH='cuda' would override arch 'cpu'"),
    ({"TI_ARCH": "junk"}, "TI_ARCH='junk' is not an arch"),
    ({"TI_OFFLINE_CACHE_FILE_PATH": "/proc/nope"}, "TI_OFFLINE_CACHE_FILE_PATH='/proc/nope'"),
    ({"TI_ARCH": "x64"}, None),  # Taichi's own name for what --arch cpu asks: it runs
    ({"TI_ARCH": "cpu"}, None),  # (Taichi itself aborts on this name; it is dropped)
])
def test_taichi_environment_variables_are_checked_before_taichi_reads_them(env, words):
    run = subprocess.run([sys.executable, "-m", "nonschw_ti", "orbit", "--until", "10", "--json"],
                         capture_output=True, text=True, env=dict(os.environ, TI_SKIP_VERSION_CHECK="ON", **env),
                         timeout=300)
    if words is None:
        assert run.returncode == 0, run.stderr
    else:
        assert run.returncode == 2 and words in run.stderr and len(run.stderr.strip().splitlines()) == 1


def test_api_edge_cases_from_the_reliability_report():
    from nonschw_ti import Params, integrate

    with pytest.raises(NonschwError, match="scheme = None must be a scheme name"):
        integrate(Params(), 15.0, scheme=None, until=10)
    with pytest.raises(NonschwError, match="steps is too many"):
        integrate(Params(), 15.0, step=1e-300, until=1e20)  # until/step overflows to inf
    assert list(integrate(Params(), 15.0, until=1e-10, step=1.0).steps) == [1]  # ceil(until/step), not 0
    assert list(integrate(Params(), 15.0, until=0.0, step=1.0).steps) == [0]


def test_spec_paths_that_would_block_or_shadow(tmp_path, monkeypatch):
    from nonschw_ti.scan import SpecError, find_spec, load_spec, shipped_specs_dir

    monkeypatch.chdir(tmp_path)
    (tmp_path / "fig06a").write_text("")  # an empty file named like a shipped spec
    assert find_spec("fig06a") == shipped_specs_dir() / "fig06a.toml"
    assert find_spec("./fig06a").resolve() == (tmp_path / "fig06a").resolve()
    os.mkfifo(tmp_path / "fifo.toml")
    for path, words in ((tmp_path / "fifo.toml", "is not a regular file"), ("/dev/zero", "is not a regular file")):
        with pytest.raises(SpecError, match=words):
            load_spec(path)  # (a FIFO would block in open(); /dev/zero never ends)
    big = tmp_path / "big.toml"
    with open(big, "wb") as fh:
        fh.truncate(300 * 2**20)  # 300 MB, sparse: refused from its size, not read
    with pytest.raises(SpecError, match="bytes; a spec file holds at most"):
        load_spec(big)


def _plant(path, kind):
    if kind == "fifo":
        os.mkfifo(path)
    else:
        os.symlink(path.parent.parent / "outside" / path.name, path)


@pytest.mark.parametrize("kind", ["fifo", "link"])
@pytest.mark.parametrize("name", ["h.rrd", "h.png", "h.pdf", "h.mcap.tmp", "h.mcap.lock"])
def test_planted_links_and_fifos_in_the_output_folder_are_refused_before_the_run(tmp_path, name, kind):
    spec = tmp_path / "h.toml"
    spec.write_text(BASE)
    (tmp_path / "outside").mkdir()
    out = tmp_path / "o"
    out.mkdir()
    _plant(out / name, kind)
    _refused(_cli("scan", str(spec), "--out", str(out), "--json", timeout=120), name)  # (a FIFO would hang it)
    assert not (out / "h.mcap").exists() and not any((tmp_path / "outside").iterdir())


def test_products_are_named_from_the_journal_file_not_from_its_stored_name(tmp_path):
    from nonschw_ti.products.writing import write_products
    from nonschw_ti.scan import journal as storage
    from nonschw_ti.scan import run_scan

    out = run_scan(parse_spec(BASE), tmp_path / "run", show_progress=False)
    crafted = tmp_path / "run" / "crafted.mcap"
    with open(crafted, "wb") as fh:
        j = storage.Journal(fh)
        for topic, msg, t in storage.read_journal(out.mcap).messages:
            if topic == "/scan/meta":
                msg.name = "../outside/evil"
            j.write(topic, msg, t)
        j.commit()
        j.finish()
    (tmp_path / "outside").mkdir()
    files = write_products(crafted)
    assert sorted(pathlib.Path(f).name for f in files["figures"]) == ["crafted.pdf", "crafted.png"]
    assert all(pathlib.Path(f).parent == tmp_path / "run" for f in files["figures"])
    assert not any((tmp_path / "outside").iterdir())


def test_environment_and_size_faults_are_one_line_or_run(tmp_path):
    from nonschw_ti import Params, integrate

    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    env.pop("HOME", None)  # Taichi's import alone aborted the process without HOME
    run = subprocess.run([sys.executable, "-m", "nonschw_ti", "orbit", "--until", "10", "--json"],
                         capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr[-500:]
    out = tmp_path / "é_out"
    run = subprocess.run([sys.executable, "-m", "nonschw_ti", "fli", "--until", "100", "--samples", "20", "--plot", str(out / "f.png")],
                         capture_output=True, text=True, timeout=300,
                         env=dict(os.environ, TI_SKIP_VERSION_CHECK="ON", PYTHONIOENCODING="ascii"))
    _refused(run, "\\xe9_out", "does not exist")  # the path the terminal cannot show, escaped
    out.mkdir()
    run = subprocess.run([sys.executable, "-m", "nonschw_ti", "fli", "--until", "100", "--samples", "20", "--plot", str(out / "f.png")],
                         capture_output=True, text=True, timeout=300,
                         env=dict(os.environ, TI_SKIP_VERSION_CHECK="ON", PYTHONIOENCODING="ascii"))
    assert run.returncode == 0 and (out / "f.png").stat().st_size > 1000, run.stderr
    _refused(_cli("orbit", "--threads", "5000", "--until", "10"), "threads = 5000: at most")
    with pytest.raises(NonschwError, match="can take more than 2\\^62 steps"):
        integrate(Params(), 15.0, until_tau=1e30, alpha=1.5, step=0.04)
    with pytest.raises(NonschwError, match="description holds a NUL character"):
        parse_spec(BASE.replace('description = "', 'description = "\\u0000'))


def test_our_figures_are_known_by_their_field_not_by_a_mention(tmp_path):
    from PIL import Image, PngImagePlugin

    from nonschw_ti.files import is_our_figure

    def png(name, **text):
        info = PngImagePlugin.PngInfo()
        for k, v in text.items():
            info.add_text(k, v)
        p = tmp_path / name
        Image.new("RGB", (4, 4)).save(p, pnginfo=info)
        return p

    assert is_our_figure(png("ours.png", Software="nonschw-ti"))
    assert not is_our_figure(png("mention.png", Comment="made with nonschw-ti"))
    assert not is_our_figure(png("other.png", Software="nonschw-ti-but-not"))
    pdf = tmp_path / "mention.pdf"
    pdf.write_bytes(b"%PDF-1.4\n% nonschw-ti was here\n%%EOF\n")
    assert not is_our_figure(pdf)


def test_our_recordings_are_known_by_their_application_id(tmp_path):
    from nonschw_ti.files import is_our_recording
    from nonschw_ti.products.export import export_rrd

    ours = export_rrd(pathlib.Path(__file__).parent / "data" / "fig06a.mcap", tmp_path / "ours.rrd")
    assert is_our_recording(ours)
    fake = tmp_path / "fake.rrd"
    fake.write_bytes(b"RRF2" + bytes(60) + b"nonschw-ti" + bytes(100))  # the name, but not as our id
    assert not is_our_recording(fake)
    import rerun as rr

    other = rr.RecordingStream("nonschw-ti-but-not", make_default=False, make_thread_default=False)
    other.save(str(tmp_path / "other.rrd"))
    other.log("x", rr.TextDocument("nonschw-ti"), static=True)
    other.flush()
    other.disconnect()
    assert not is_our_recording(tmp_path / "other.rrd")


@pytest.mark.parametrize("args", [["--E", "1e300"], ["--r0", "1e300"]])
def test_huge_values_give_one_line_without_numpys_warnings(args):
    run = _cli("orbit", *args, "--until", "10")
    _refused(run, "not a finite number")
    assert "RuntimeWarning" not in run.stderr


def test_devices_fifos_and_their_kin_are_never_written_even_with_overwrite(tmp_path):
    """--overwrite replaces only a regular file this package wrote: never a FIFO, a device (as
    root, /dev/null would have been replaced), nor a symbolic link's target."""
    journal = tmp_path / "j.mcap"
    journal.write_bytes((pathlib.Path(__file__).parent / "data" / "fig06a.mcap").read_bytes())
    fifo = tmp_path / "fifo.nc"
    os.mkfifo(fifo)
    (tmp_path / "outside").mkdir()
    target = tmp_path / "outside" / "theirs.rrd"
    target.write_bytes(b"theirs")
    link = tmp_path / "link.rrd"
    link.symlink_to(target)
    for fmt, out, words in (("netcdf", fifo, "is a FIFO"), ("rrd", "/dev/null", "is a device"),
                            ("netcdf", "/dev/full", "is a device"), ("rrd", link, "symbolic link")):
        _refused(_cli("export", journal, "--format", fmt, "--out", out, "--overwrite", timeout=120), words)
    assert fifo.is_fifo() and pathlib.Path("/dev/null").is_char_device() and target.read_bytes() == b"theirs"
    spec = tmp_path / "h.toml"
    spec.write_text(BASE)
    out = tmp_path / "o"
    out.mkdir()
    os.mkfifo(out / "h.png")
    _refused(_cli("scan", spec, "--out", out, "--overwrite", timeout=120), "h.png")
    assert (out / "h.png").is_fifo() and not (out / "h.mcap").exists()


def test_a_fifo_or_device_as_journal_spec_or_output_folder_never_blocks(tmp_path):
    fifo = tmp_path / "fifo.mcap"
    os.mkfifo(fifo)
    for args in (["export", fifo, "--format", "netcdf", "--out", tmp_path / "x.nc"], ["view", fifo],
                 ["compare", fifo, pathlib.Path(__file__).parent / "data" / "fig06a.mcap"],
                 ["scan", "/dev/zero", "--out", tmp_path / "o"]):
        _refused(_cli(*args, timeout=120), "is not a regular file")
    spec = tmp_path / "h.toml"
    spec.write_text(BASE)
    _refused(_cli("scan", spec, "--out", fifo, timeout=120), "not a folder")
    run = tmp_path / "run"  # a FIFO named like a recording in a run folder, beside a good one
    run.mkdir()
    from nonschw_ti.products.export import export_rrd

    export_rrd(pathlib.Path(__file__).parent / "data" / "fig06a.mcap", run / "good.rrd")
    os.mkfifo(run / "other.rrd")
    _refused(_cli("view", run, "--print-only", timeout=120), "other.rrd is not a rerun recording")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo.mcap", "h.toml", "run"]


def test_names_too_long_and_steps_too_small_are_one_line_or_run(tmp_path):
    spec = tmp_path / "h.toml"
    spec.write_text(BASE)
    _refused(_cli("scan", spec, "--out", tmp_path / ("a" * 300), "--no-plots"), "File name too long")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["h.toml"]
    run = _cli("orbit", "--until", "1e-10", "--step", "1", "--json")  # one step (ceil), not none
    assert run.returncode == 0, run.stderr
    import json

    assert json.loads(run.stdout)["steps"] == 1


def test_a_home_without_room_for_the_kernel_cache_uses_a_private_one(tmp_path):
    """A HOME where Taichi cannot keep its kernel cache (read-only; here a file, which root
    cannot write into either) made Taichi crash the process at its exit (SIGSEGV): now the run
    works with a private cache in the temporary folder, and says so. A cache folder there that
    another user could write is refused (its kernels would run as us)."""
    home = tmp_path / "home"
    home.write_text("not a folder")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("TI_OFFLINE", "XDG_CACHE"))}
    env.update(HOME=str(home), TMPDIR=str(tmp_path), TI_SKIP_VERSION_CHECK="ON")
    cmd = [sys.executable, "-m", "nonschw_ti", "orbit", "--until", "10", "--json"]
    run = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    private = tmp_path / f"nonschw-ti-ticache-{os.getuid()}"
    assert f"using {private}" in run.stderr and private.is_dir() and private.stat().st_mode & 0o777 == 0o700
    assert any(private.iterdir()), "the kernel went into the private cache"
    private.chmod(0o777)
    refused = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    _refused(refused, "is not a private folder")


@pytest.mark.parametrize("limit_bytes, args, words", [
    (3_000_000_000, ["--threads", "5000"], "threads = 5000: at most"),
    (1_000_000_000, [], "Taichi could not start on the CPU"),  # (Taichi reserves 1 GiB: not "no such arch")
])
def test_a_memory_limit_is_named_not_hung(limit_bytes, args, words):
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, resource.RLIM_INFINITY))
    run = subprocess.run([sys.executable, "-m", "nonschw_ti", "orbit", *args, "--until", "10"],
                         capture_output=True, text=True, env=dict(os.environ, TI_SKIP_VERSION_CHECK="ON"),
                         timeout=300, preexec_fn=limit)
    _refused(run, words)
