"""The command line as a user runs it: JSON output, one-line errors with exit code 2."""
import json
import os
import subprocess
import sys

import pytest

from nonschw_ti import __version__


def run(*args, timeout=300):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    return subprocess.run([sys.executable, "-m", "nonschw_ti", *args], capture_output=True, text=True,
                          timeout=timeout, env=env)


def test_version():
    out = run("--version")
    assert out.returncode == 0 and out.stdout.strip() == f"nonschw-ti {__version__}"


def test_orbit_json_reproduces_independent_values():
    out = run("orbit", "--E", "0.9965", "--L", "4", "--Q", "6e-4", "--k0", "1e-3", "--k1", "1e-2",
              "--k2", "0.1", "--k3", "1", "--r0", "15", "--scheme", "S4", "--step", "1", "--until", "1e4",
              "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert set(data) == {"status", "steps", "w", "max_dJ", "final_dJ", "final", "wall_s", "build_s"}
    assert set(data["final"]) == {"r", "theta", "p_r", "p_theta", "tau"}
    assert data["status"] == "ok" and data["steps"] == 10000 and data["w"] == 1e4
    # REFERENCE_VALUES.md (independent C implementation): r = 165.9535004086, tau = 10011.1291376647
    assert data["final"]["r"] == pytest.approx(165.9535004086, rel=1e-10)
    assert data["final"]["tau"] == pytest.approx(10011.1291376647, rel=1e-12)
    assert data["max_dJ"] == pytest.approx(7.93e-10, rel=0.01)


def test_orbit_samples_and_human_summary():
    out = run("orbit", "--until", "100", "--samples", "4", "--json")

    def no_nan(token):
        raise AssertionError(f"{token} is not JSON")
    data = json.loads(out.stdout, parse_constant=no_nan)  # strict JSON: no NaN / Infinity
    assert data["samples"]["w"] == [0.0, 25.0, 50.0, 75.0, 100.0]
    assert data["samples"]["r"][-1] == data["final"]["r"]
    out = run("orbit", "--until", "100", "--scheme", "S2", "--fused")
    assert out.returncode == 0 and "status   ok" in out.stdout and "S2 fused" in out.stdout


def test_captured_orbit_is_a_result_not_an_error():
    out = run("orbit", "--r0", "3", "--until", "100", "--json")
    assert out.returncode == 0 and json.loads(out.stdout)["status"] == "captured"


@pytest.mark.parametrize("args,needle", [
    (["--r0", "1000"], "r0 = 1000.0: forbidden initial condition"),
    (["--r0", "1.5"], "r0 = 1.5"),
    (["--k3", "-30"], "vanishes at r = 3.09"),
    (["--k0", "-2"], "1 + k0"),
    (["--scheme", "S3"], "unknown scheme 'S3'"),
    (["--step", "abc"], "--step: invalid number: 'abc'"),
    (["--step", "0"], "step = 0.0"),
    (["--E", "nan"], "--E: 'nan' is not a finite number"),
    (["--until", "-5"], "until = -5.0"),
    (["--samples", "0"], "--samples: 0 must be >= 1"),
    (["--threads", "0"], "--threads: 0 must be >= 1"),
    (["--arch", "tpu"], "unknown arch 'tpu'"),
    (["--bogus"], "unrecognized arguments: --bogus"),
    (["--thread", "1"], "nonschw-ti orbit: error: unrecognized arguments: --thread 1 (did you mean '--threads'?)"),
    (["--sampl", "3"], "unrecognized arguments: --sampl 3 (did you mean '--samples'?)"),  # (no abbreviations)
])
def test_bad_input_exits_2_with_one_line(args, needle):
    out = run("orbit", "--until", "10", *args)
    assert out.returncode == 2, (out.stdout, out.stderr)
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, out.stderr
    assert needle in lines[0] and "Traceback" not in out.stderr
    assert out.stdout == ""


def test_missing_cuda_is_a_clear_error():
    out = run("orbit", "--until", "10", "--arch", "cuda")
    if out.returncode == 0:
        pytest.skip("this machine has a CUDA device")
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == ["nonschw-ti orbit: error: arch 'cuda' is not available on this machine"]


def test_bench_json_reports_every_variant():
    out = run("bench", "--json", "--quick", "--orbits", "2,8", "--steps", "300", "--numpy-steps", "5")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    combos = {(r["variant"], r["threads"], r["orbits"]) for r in data["kernels"]}
    threads = {r["threads"] for r in data["kernels"]}
    variants = ("literal", "fused", "fli-two-particle", "fli-tangent", "sali", "gali", "spectrum")
    assert combos == {(v, t, n) for v in variants for t in threads for n in (2, 8)}
    assert all(r["orbit_steps_per_s"] > 0 for r in data["kernels"])
    assert data["numpy_reference"]["orbit_steps_per_s"] > 0


def test_fli_cli_classifies_fig1_orbits_with_both_methods():
    for method in ("two-particle", "tangent"):
        got = {}
        for r0 in ("15", "50"):
            out = run("fli", "--r0", r0, "--until", "2e6", "--method", method, "--json")
            assert out.returncode == 0, out.stderr
            data = json.loads(out.stdout)
            spectrum = {f"lyapunov_{i}" for i in range(1, 5)}
            others = {"sali", "gali_2", "gali_3", "gali_4", "rem", *spectrum}
            assert set(data) == {"fli", "lyapunov", "megno", "sup_fli", "status", "steps", "wall_s", "build_s", *others}
            assert all(data[k] is None for k in others)  # (null where the method has none)
            assert data["status"] == "ok" and data["steps"] == 500_000
            assert (data["megno"] is None) == (method == "two-particle")
            assert data["fli"] <= data["sup_fli"]
            got[r0] = data["fli"]
        assert got["15"] < 6 < got["50"], (method, got)


def test_fli_cli_reads_sali_for_fig1_orbits(tmp_path):
    for r0, verdict in (("15", "regular"), ("50", "chaotic")):
        out = run("fli", "--method", "sali", "--r0", r0)
        assert out.returncode == 0 and f"-> {verdict}" in out.stdout, out.stdout + out.stderr
    out = run("fli", "--method", "sali", "--r0", "50", "--until", "1e6", "--json")
    data = json.loads(out.stdout)
    assert data["sali"] < 1e-12 and data["fli"] is None and data["status"] == "ok"
    refused = run("fli", "--method", "sali", "--samples", "5", "--plot", str(tmp_path / "x.png"))
    assert refused.returncode == 2 and "has no FLI" in refused.stderr and len(refused.stderr.splitlines()) == 1


def test_fli_cli_samples_plot_and_errors(tmp_path):
    png = tmp_path / "fli.png"
    out = run("fli", "--r0", "50", "--until", "1e5", "--samples", "10", "--plot", str(png), "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["samples"]["w"][-1] == 1e5 and len(data["samples"]["fli"]) == 11
    assert png.stat().st_size > 1000 and data["plot"] == str(png)  # (it says what it wrote)
    words = run("fli", "--r0", "50", "--until", "1e4", "--samples", "10", "--plot", str(png))
    assert words.returncode == 0 and f"  plot written to {png}" in words.stdout.splitlines(), words.stdout
    for args, needle in ((["--method", "foo"], "invalid choice: 'foo'"), (["--d0", "0.5"], "d0 = 0.5"),
                         (["--r0", "1000"], "forbidden"), (["--plot", str(png)], "--plot needs --samples")):
        out = run("fli", "--until", "100", *args)
        assert out.returncode == 2 and needle in out.stderr and len(out.stderr.strip().splitlines()) == 1, out.stderr


def test_section_cli(tmp_path):
    png = tmp_path / "sec.png"
    out = run("section", "--r0", "15", "50", "1000", "--until", "2e5", "--json", "--points", "--plot", str(png))
    assert out.returncode == 0, out.stderr
    orbits = json.loads(out.stdout)["orbits"]
    assert [o["r0"] for o in orbits] == [15.0, 50.0, 1000.0]
    assert [o["status"] for o in orbits] == ["ok", "ok", "forbidden"]
    assert orbits[0]["n_points"] > 10 and orbits[0]["overflow"] == 0 and orbits[2]["n_points"] == 0
    assert set(orbits[0]["points"]) == {"r", "p_r", "w", "tau", "dJ"}
    assert len(orbits[0]["points"]["r"]) == orbits[0]["n_points"]
    assert png.stat().st_size > 1000 and json.loads(out.stdout)["plot"] == str(png)
    out = run("section", "--r0", "50", "--until", "2e5", "--capacity", "5", "--json")
    o = json.loads(out.stdout)["orbits"][0]
    assert o["n_points"] == 5 and o["overflow"] > 0
    out = run("section", "--r0", "1000", "--until", "10")
    assert out.returncode == 2 and "forbidden" in out.stderr
    out = run("section", "--until", "10", "--capacity", "0")
    assert out.returncode == 2 and "--capacity: 0 must be >= 1" in out.stderr


@pytest.mark.parametrize("text, value", [("-8e-4", -8e-4), ("-1E+3", -1e3), ("-.5", -0.5), ("-8", -8.0)])
def test_negative_numbers_in_any_notation_are_values_not_options(text, value):
    from nonschw_ti.cli import build_parser

    assert build_parser().parse_args(["orbit", "--Q", text]).Q == value
    assert build_parser().parse_args(["orbit", "--k0", text]).k0 == value
