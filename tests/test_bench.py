"""The bench's peer (heyoka), compile-time and C-baseline parts: behaviour only, never timings."""
import dataclasses
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from nonschw_ti.bench import baseline, heyoka, peer, report
from nonschw_ti.bench import compile as bench_compile
from nonschw_ti.scan import compute_tile, find_spec, load_spec

#: fig06a --preset quick: orbit 0 is Q = 5e-4 (FLI ~1 at w = 2e6: regular), orbit 20 is
#: Q = 1e-3 (FLI ~40: chaotic), as our own full-length run reads them.
REGULAR, CHAOTIC = 0, 20
#: A short run: both separations are still in the linear regime, the chaotic one ~2 decades ahead.
SHORT_W = 1e5
#: |FLI ours - FLI heyoka| allowed at SHORT_W. Both integrate the same variational dynamics:
#: heyoka to ~1e-13 in H, our S4 at sigma = 4 to 1e-9..1e-7 at these two points, and the
#: measured FLI differences are <= 0.01 (they grow to 0.06 at w = 2e5 and to O(1) once the chaotic
#: neighbour has left the linear regime); 0.1 leaves a factor 10 for other platforms' rounding.
FLI_TOL = 0.1


@pytest.fixture(scope="module")
def spec():
    return load_spec(find_spec("fig06a"), "quick")


@pytest.fixture(scope="module")
def heyoka_batch(tmp_path_factory):
    """heyoka (skipped without the optional extra) and one 4-lane integrator at tol 1e-12, its
    disk cache in a temporary folder."""
    hy = pytest.importorskip("heyoka")
    hy.llvm_state.set_diskcache_path(str(tmp_path_factory.mktemp("heyoka-cache")))
    return hy, heyoka.make_integrator(hy, 1e-12, 4)


def test_heyoka_fli_agrees_with_ours_on_a_regular_and_a_chaotic_point(spec, heyoka_batch):
    hy, ta = heyoka_batch
    state, nb, params, ok = heyoka.fig06a_points(spec)
    idx = np.array([REGULAR, CHAOTIC, REGULAR, CHAOTIC])
    assert ok[idx].all()
    theirs = heyoka.run_batch(hy, ta, state[idx], nb[idx], params[idx], d0=spec.d0, until=SHORT_W)
    ours = compute_tile(dataclasses.replace(spec, until=SHORT_W), idx[:2])
    assert theirs["ok"].all() and (ours["status"] == 0).all()
    np.testing.assert_array_equal(theirs["fli"][:2], theirs["fli"][2:])  # lanes are independent
    np.testing.assert_allclose(theirs["fli"][:2], ours["fli"], atol=FLI_TOL)
    for fli in (theirs["fli"], ours["fli"]):
        assert fli[1] - fli[0] > 1.5  # the chaotic point is already well ahead of the regular one
    assert np.all(theirs["max_dj"] < 1e-11)  # tol 1e-12 keeps H = -1/2 to about that
    assert np.all(theirs["steps"] > 0)


def test_heyoka_equations_are_hamiltons_of_the_time_transformed_K(spec, heyoka_batch):
    """dy/dw of the heyoka system at a point equals (1 + h) times our NumPy grad H, rotated
    (the (H + 1/2) h' term vanishes on H = -1/2), for orbit and neighbour alike."""
    hy, _ = heyoka_batch
    from nonschw_ti.systems.deformed_schwarzschild import hamiltonian_gradient, h

    state, nb, params, _ = heyoka.fig06a_points(spec)
    i = CHAOTIC
    sysl = heyoka.equations(hy)
    f = hy.cfunc([rhs for _, rhs in sysl], vars=[v for v, _ in sysl])
    got = f(np.r_[state[i, :4], nb[i, :4]], pars=params[i])
    for y, part in ((state[i], got[:4]), (nb[i], got[4:])):
        g = hamiltonian_gradient(y, params[i])
        scale = 1.0 + h(y[0], *params[i, 3:7])
        expect = scale * np.array([g[2], g[3], -g[0], -g[1]])
        np.testing.assert_allclose(part, expect, rtol=1e-9, atol=1e-15)


def test_a_plunging_lane_gives_nan_and_leaves_the_others_alone(spec, heyoka_batch):
    hy, ta = heyoka_batch
    state, nb, params, _ = heyoka.fig06a_points(spec)
    idx = np.array([REGULAR, CHAOTIC, REGULAR, CHAOTIC])
    y, n = state[idx].copy(), nb[idx].copy()
    y[2, 0] = n[2, 0] = 2.05  # just outside the horizon, falling in
    y[2, 2] = n[2, 2] = -0.5
    out = heyoka.run_batch(hy, ta, y, n, params[idx], d0=spec.d0, until=5e3)
    ref = heyoka.run_batch(hy, ta, state[idx], nb[idx], params[idx], d0=spec.d0, until=5e3)
    assert out["ok"].tolist() == [True, True, False, True]
    assert np.isnan(out["fli"][2])
    np.testing.assert_array_equal(out["fli"][[0, 1, 3]], ref["fli"][[0, 1, 3]])


def test_multiprocess_run_matches_the_in_process_batch(spec, heyoka_batch):
    """5 points = 2 batches on 2 processes (spawned, each compiling from the disk cache) give
    the FLIs of the same points run here in one process."""
    hy, ta = heyoka_batch
    state, nb, params, _ = heyoka.fig06a_points(spec)
    idx = np.array([0, 7, 14, 21, 28])
    out = heyoka.two_particle_fli(state[idx], nb[idx], params[idx], d0=spec.d0, until=3e3, tol=1e-12,
                                  processes=2, batch=4)  # (the fixture's width: not this CPU's recommended one)
    assert out["processes"] == 2 and out["batch_size"] == 4 and out["tol"] == 1e-12
    assert out["ok"].all() and out["fli"].shape == (5,)
    here = [heyoka.run_batch(hy, ta, state[j], nb[j], params[j], d0=spec.d0, until=3e3)["fli"]
            for j in (idx[:4], idx[[4, 4, 4, 4]])]
    np.testing.assert_allclose(out["fli"], np.r_[here[0], here[1][:1]], rtol=1e-12, atol=1e-12)
    assert out["wall_s"] > 0 and out["compile_cold_s"] > 0 and out["compile_warm_s"] > 0


def test_missing_heyoka_is_one_skip_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "heyoka", None)  # `import heyoka` now raises ImportError
    assert heyoka.import_heyoka() is None
    p = peer.peer_comparison("heyoka", threads=1)
    assert p == {"name": "heyoka", "installed": False,
                 "line": "peer heyoka: not installed (pip install 'heyoka>=7' (the 'peer' extra; in a checkout "
                         "of nonschw-ti: pip install '.[peer]'))"}
    assert peer.format_peer(p) == [p["line"]]
    result = {"version": "x", "taichi": "1.7.4", "numpy": np.__version__, "sigma": 4.0, "kernels": [],
              "machine": {"cpu": "cpu", "cores": 1}, "numpy_reference": {"orbits": 1, "steps": 1,
                                                                        "orbit_steps_per_s": 1.0}, "peer": p}
    table = report.format_table(result).splitlines()
    assert [line for line in table if "heyoka" in line] == [p["line"]]
    json.dumps(result)  # and the --json output carries it under "peer"


def test_baseline_ratios_against_all_three_c_figures_with_a_null_simd(tmp_path):
    script = tmp_path / "run.sh"
    script.write_text('echo "building..."\necho \'{"orbits": 16, "steps": 100000, '
                      '"literal_s4_orbit_steps_per_s": 2.0e6, "fused_s4_orbit_steps_per_s": 2.5e6, '
                      '"simd_literal_s4_orbit_steps_per_s": null}\'\n')
    c = baseline.c_baseline(str(script))
    assert c["simd_literal_s4_orbit_steps_per_s"] is None
    ratios = baseline.c_ratio_table({"literal": 3.0e6, "fused": 4.0e6}, c, 64)
    assert ratios == {"orbits": 64, "literal": {"literal": 1.5, "fused": 1.2, "simd_literal": None},
                      "fused": {"literal": 2.0, "fused": 1.6, "simd_literal": None}}
    lines = baseline.format_c_ratios({"c_baseline": c, "c_ratios": ratios})
    assert "simd_literal n/a" in lines[0]
    assert re.search(r"literal .* 1\.50x +1\.20x +n/a$", lines[2]) and re.search(r"fused .* 2\.00x +1\.60x +n/a$", lines[3])
    with_simd = baseline.c_ratio_table({"literal": 3.0e6}, {**c, "simd_literal_s4_orbit_steps_per_s": 6.0e6}, 64)
    assert with_simd["literal"]["simd_literal"] == 0.5
    bad = tmp_path / "bad.sh"
    bad.write_text("echo no json here\n")
    with pytest.raises(RuntimeError, match="no JSON line"):
        baseline.c_baseline(str(bad))


def test_alpha_variant_spec_is_fig06a_with_the_time_transformation(spec):
    sund = peer.fig06a_alpha_spec()
    assert (sund.alpha, sund.step, sund.until, sund.until_tau) == (1.5, 0.04, None, 2e6)
    assert sund.axes == spec.axes and sund.params == spec.params and sund.d0 == spec.d0
    assert sund.scheme == spec.scheme and sund.method == spec.method and sund.threshold == spec.threshold


def test_compare_fli_counts_far_disagreements():
    q = np.array([1.0, 2.0, 3.0, 4.0])
    out = peer.compare_fli([1.0, 5.5, 9.0, 8.0], [1.2, 6.5, 2.0, 9.0], 6.0, q)
    assert out["n_differ"] == 2 and out["differ_both_far"] == 1
    assert [d["Q"] for d in out["differ"]] == [2.0, 3.0]
    assert [d["both_far"] for d in out["differ"]] == [False, True]


def _tiny_scan_spec(tmp_path):
    """fig06a with 3 orbits to w = 400: a scan of a second or so."""
    text = find_spec("fig06a").read_text()
    text = re.sub(r"(?m)^until = .*$", "until = 400.0", text)
    text = re.sub(r"(?ms)(^\[presets\.quick\]\s*\nnum = )\[\d+\]", r"\g<1>[3]", text)
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    return path


def _scan(spec_path, out_dir, cache_dir):
    env = dict(os.environ, **{bench_compile.CACHE_ENV: str(cache_dir)})
    out = subprocess.run([sys.executable, "-m", "nonschw_ti", "scan", str(spec_path), "--preset", "quick", "--out",
                          str(out_dir), "--threads", "1", "--no-plots", "--overwrite", "--json"],
                         capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_a_second_scan_in_a_fresh_process_loads_its_kernels_from_the_cache(tmp_path):
    """Run the same small scan twice, each in a fresh process, with one Taichi offline cache:
    the first writes the compiled kernel there, the second writes nothing (no recompile)."""
    spec_path, cache = _tiny_scan_spec(tmp_path), tmp_path / "ticache"
    first = _scan(spec_path, tmp_path / "a", cache)
    after_first = bench_compile.cache_snapshot(cache)
    assert first["orbits"] == 3 and any(name.endswith(".tic") for name in after_first)
    second = _scan(spec_path, tmp_path / "b", cache)
    assert bench_compile.cache_snapshot(cache) == after_first  # same files, sizes and mtimes
    assert second["orbits"] == 3 and second["status_counts"] == first["status_counts"]


def test_compile_table_reports_cold_and_warm_from_one_cache():
    (row,) = bench_compile.compile_table(["literal"])
    assert row["variant"] == "literal" and row["cache_files"] >= 1 and row["cache_bytes"] > 0
    assert row["recompiled_warm"] is False
    assert all(row[k] >= 0 for k in ("cold_s", "warm_s", "init_s", "launch_s"))
    assert bench_compile.format_compile([row])[2].startswith("literal")


def test_the_trust_bench_measures_checkpoints_and_extend_and_checks_the_bits(tmp_path):
    """``bench --trust`` on a small map (4 orbits to w = 2e4): every run made, the extra
    orbit-steps those from T to 2T, the extended journal bit-identical to the direct run; the
    ratios are reported against their targets (never asserted: timings)."""
    from conftest import fig6a_spec
    from nonschw_ti.bench import trust

    spec_path = tmp_path / "small.toml"
    spec_path.write_text(fig6a_spec("2e4", num=4, name="small").split("[presets.quick]")[0])
    result = trust.run_trust_bench(str(spec_path), None, rounds=2)
    assert result["until"] == 2e4 and result["later"] == 4e4 and result["orbits"] == 4
    assert result["orbit_steps_extra"] == result["orbit_steps_direct"] // 2 == 4 * 5000
    assert result["identical"] and result["targets"][3]["met"] and result["tau_checked"]["orbits"] == 4
    assert result["checked"]["orbits"] == 4 and result["extended"]["complete"]
    assert len(result["plain"]["rounds_kernel_s"]) == 2 and result["plain"]["kernel_s"] == min(result["plain"]["rounds_kernel_s"])
    limits = (trust.CHECKPOINTS_TARGET, trust.CHECKPOINTS_TARGET, trust.EXTEND_TARGET)
    assert all(t["met"] == (t["value"] <= limit) for t, limit in zip(result["targets"][:3], limits))
    text = trust.format_trust_bench(result)
    assert "extend 20000 -> 40000" in text and "bit-identical to it" in text
