"""The reproduction report beyond the ten claims: derived specs, the qualitative statements, the
investigation of failing claims, borderline points in the plots, and the generated page."""
import json
import os
import pathlib
import subprocess
import sys
import types

import numpy as np
import pytest

from nonschw_ti.errors import NonschwError
from nonschw_ti.system.contract import get_system
from nonschw_ti.paper import claims, investigate, phase_space, report, statements
from nonschw_ti.products import plots
from nonschw_ti.scan import SpecError, find_spec, load_spec, parse_spec, read_dataset, run_scan
from nonschw_ti.scan.spec import Statement
from nonschw_ti.scan.spec_toml import derive

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"
ROOT = pathlib.Path(__file__).resolve().parents[2]
SECTION_FIGURES = ["fig02", "fig03", "fig05abc", "fig05def", "fig07abc", "fig07def", "fig09abc", "fig09def",
                   "fig11abc", "fig11def", "fig13abc", "fig13def"]


def test_the_qualitative_figures_carry_their_statements():
    assert sorted(p.stem for p in statements.statement_specs()) == sorted(SECTION_FIGURES + ["fig04a", "fig04b"])
    for path in statements.statement_specs():
        for st in load_spec(path).statements:
            assert st.trend in ("stronger", "weaker") and st.text


def test_statement_tables_are_checked():
    text = find_spec("fig03").read_text()
    with pytest.raises(SpecError, match=r"statements\[0\]\.trend = 'strongr'.*did you mean 'stronger'"):
        parse_spec(text.replace('trend = "weaker"', 'trend = "strongr"'))
    with pytest.raises(SpecError, match=r"unknown key 'statements\[0\]\.txt' \(did you mean 'text'\?\)"):
        parse_spec(text.replace('text = "Chaos is stronger', 'txt = "Chaos is stronger'))
    with pytest.raises(SpecError, match=r"statements\[0\]\.trend is missing"):
        parse_spec(text.replace('trend = "weaker"\n', ''))
    two_d = find_spec("map_Q_k0").read_text() + '\n[[statements]]\nfigure = "x"\ntext = "t"\ntrend = "weaker"\n'
    with pytest.raises(SpecError, match="1-D FLI or section scans"):
        parse_spec(two_d)


def test_a_derived_spec_is_the_same_scan_when_nothing_changes():
    for name in ("fig06a", "fig03", "fig01a"):
        spec = load_spec(find_spec(name), "quick")
        same = derive(spec, "copy", spec.description)
        a, b = spec.resolved(), same.resolved()
        for key in ("name", "preset"):
            a.pop(key), b.pop(key)
        assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True), name  # (r0 may be NaN)
        assert parse_spec(same.source).digest() == same.digest()


def test_derive_changes_only_what_it_is_told():
    spec = load_spec(find_spec("fig14a"), "quick")
    d = derive(spec, "t", "t", integrator={"alpha": 1.5, "step": 0.04, "until_tau": 2e6},
               indicator={"method": "tangent"}, params={"E": 0.9955}, axes=[("k3", (5.0, 6.0, 7.0))])
    assert (d.alpha, d.step, d.until, d.until_tau, d.method, d.params["E"]) == (1.5, 0.04, None, 2e6, "tangent", 0.9955)
    assert d.axes[0].values == (5.0, 6.0, 7.0) and d.params["k2"] == spec.params["k2"] and d.claims == ()
    with pytest.raises(ValueError, match="unknown table"):
        derive(spec, "t", "t", indicatr={})
    with pytest.raises(SpecError, match="integrator.step"):
        derive(spec, "t", "t", integrator={"step": 0.0})


def test_measuring_specs_integrate_the_drawn_orbits():
    spec = load_spec(find_spec("fig03"))
    params, r0, _, panel, _ = spec.orbit_table()
    measuring = statements.measuring_specs(spec)
    assert len(measuring) == 3
    for p, m in enumerate(measuring):
        mp, mr0, _, _, _ = m.orbit_table()
        np.testing.assert_array_equal(mp, params[panel == p])  # the panel's parameters, bit for bit
        np.testing.assert_array_equal(mr0, r0[panel == p])  # its section orbits' starts
        assert (m.kind, m.method, m.until, m.step, m.scheme, m.threshold) == ("fli", "two-particle", 2e6, 4.0, "S4", 6.0)
    (fig4,) = statements.measuring_specs(load_spec(find_spec("fig04a")))
    assert fig4.axes[0].values == (0.991, 0.9925, 0.9975) and fig4.until == 2e6 and fig4.samples is None


def _panel(value, chaotic, classified, mean_fli):
    return {"value": value, "orbits": 7, "classified": classified, "chaotic": chaotic, "borderline": 7 - classified,
            "fraction_chaotic": chaotic / classified, "mean_fli": mean_fli, "mean_lyapunov": mean_fli * 1e-6}


def test_the_statement_rule():
    spec = load_spec(find_spec("fig03"))
    weaker = Statement("3", "weaker along L", "weaker")
    stronger = Statement("3", "stronger along L", "stronger")
    falling = [_panel(3.85, 3, 7, 9.0), _panel(4.0, 2, 7, 7.0), _panel(4.4, 2, 7, 5.0)]
    assert statements.judge_statement(weaker, spec, falling)["verdict"] == "consistent"
    assert statements.judge_statement(stronger, spec, falling)["verdict"] == "not consistent"
    # a fraction that moves against the trend anywhere breaks it, even if the ends agree
    zigzag = [_panel(3.85, 3, 7, 9.0), _panel(4.0, 1, 7, 7.0), _panel(4.4, 2, 7, 5.0)]
    assert statements.judge_statement(weaker, spec, zigzag)["verdict"] == "not consistent"
    # equal fractions need the mean FLI to move the stated way
    flat = [_panel(3.85, 2, 7, 6.0), _panel(4.0, 2, 7, 6.0), _panel(4.4, 2, 7, 6.5)]
    assert statements.judge_statement(weaker, spec, flat)["verdict"] == "not consistent"
    assert statements.judge_statement(stronger, spec, flat)["verdict"] == "consistent"


def test_panel_figures_count_the_robust_reading(tmp_path):
    # fig04a re-read, shortened to w = 4e4 so that it runs in a second; the counts follow reading()
    (m,) = statements.measuring_specs(load_spec(find_spec("fig04a")))
    short = derive(m, "fig04a-short", "short", integrator={"until": 4e4})
    ds = read_dataset(run_scan(short, tmp_path, show_progress=False).mcap)
    rows = statements.panel_figures(load_spec(find_spec("fig04a")), [ds])
    read = ds.reading()
    assert [r["chaotic"] for r in rows] == [int(x == "chaotic") for x in read]
    assert [r["mean_fli"] for r in rows] == pytest.approx(list(ds.fli), rel=0, abs=0)
    assert [r["mean_lyapunov"] for r in rows] == pytest.approx(list(np.log(10) * ds.fli / 4e4), rel=1e-12)


def test_window_variants_and_allowed_starts():
    spec = load_spec(find_spec("fig08b"))
    (claim,) = spec.claims
    keys = [k for k, _, _ in investigate._variants(spec)]
    assert keys[:8] == list(investigate.CONVERGENCE)
    assert "r0-30" not in keys and {"r0-10", "r0-50", "r0-70", "E-0.9935", "E-0.9945", "L-4.5", "L-4.7"} <= set(keys)
    w = investigate.window_values(spec, claim, 11)
    span = np.ptp(spec.axes[0].values)
    assert w[0] == pytest.approx(claim.value - 0.1 * span) and w[-1] == pytest.approx(claim.value + 0.1 * span)
    assert investigate.allowed_everywhere(spec)
    far = derive(spec, "t", "t", params={"r0": 1000.0})  # E < 1: a bound orbit cannot start that far out
    assert not investigate.allowed_everywhere(far)
    some = derive(spec, "t", "t", axes=[("r0", (30.0, 1000.0))])
    assert not investigate.allowed_everywhere(some)


def _tiny_claim_spec(tmp_path) -> pathlib.Path:
    text = find_spec("fig06a").read_text().replace("until = 2e6", "until = 2e4")
    path = tmp_path / "tiny.toml"
    path.write_text(text.replace('name = "fig06a"', 'name = "tiny"'))
    return path


def test_investigating_a_claim_rescans_its_window_once_per_variant(tmp_path, monkeypatch):
    monkeypatch.setattr(investigate, "POINTS", {"quick": 3})
    every = investigate._variants
    monkeypatch.setattr(investigate, "_variants", lambda spec: [v for v in every(spec) if v[0] in
                                                                ("shipped", "sigma-half", "tangent", "rem", "sali")]
                        + [("r0-1000", "r0 = 1000", {"params": {"r0": 1000.0}})])
    path = _tiny_claim_spec(tmp_path)
    (claim,) = load_spec(path).claims
    row = investigate.investigate_claim(path, claim, "quick", tmp_path / "runs", show_progress=False)
    assert [v["variant"] for v in row["variants"]] == ["shipped", "sigma-half", "tangent", "rem", "sali", "r0-1000"]
    assert row["variants"][-1]["skipped"].startswith("a start is not allowed")
    base, half = row["_datasets"]["shipped"], row["_datasets"]["sigma-half"]
    # the shipped variant is the spec itself at the window's points: the same FLI as a direct run
    spec = load_spec(path, "quick")
    direct = derive(spec, "direct", "d", axes=[("Q", tuple(investigate.window_values(spec, claim, 3)))])
    ds = read_dataset(run_scan(direct, tmp_path / "direct", show_progress=False).mcap)
    np.testing.assert_array_equal(base.fli, ds.fli)
    expected = list(np.asarray(base.axes[0]["values"])[(base.fli >= 6) != (half.fli >= 6)])
    assert row["sigma_borderline"] == expected
    assert row["summary"].startswith("the claim reproduces under") and "of 5 numerical settings" in row["summary"]
    # the shipped scan keeps its readings at w/8 ... w: which window points changed in the last doubling
    u = row["variants"][0]["unsettled"]
    assert base.checkpoint_times.tolist() == [2500.0, 5000.0, 1e4, 2e4] and u["window_points"] == 3
    assert u["in_window"] == int(base.unsettled().sum()) and u["claimed_side"] <= u["in_window"]
    # the second readings: each variant's own indicator and threshold, its trend read by its score
    rem, sali = row["_datasets"]["rem"], row["_datasets"]["sali"]
    assert (rem.reads.name, rem.threshold, sali.reads.name, sali.threshold) == ("rem", 12.0, "sali", 1e-8)
    score = -np.log10(sali.arrays["sali"])
    claimed = (np.asarray(sali.axes[0]["values"]) - claim.value) * (1 if claim.side == "above" else -1) > 0
    assert row["variants"][4]["claimed"]["mean_fli"] == pytest.approx(float(np.mean(score[claimed])), rel=1e-12)


def test_borderline_points_are_drawn_in_threshold_plots_and_maps(monkeypatch):
    ds = read_dataset(DATA / "fig06a.mcap")
    assert (ds.reading() == "borderline").any()
    fig = plots.threshold_plot(ds)
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any(t.startswith("borderline") for t in labels) and "sup-FLI" in labels
    plots._pyplot().close(fig)
    grid = read_dataset(DATA / "map_Q_k0.mcap")
    fig = plots.map_plot(grid)
    assert fig.axes[0].get_legend() is None  # the archived map has no borderline point
    plots._pyplot().close(fig)
    # mark two orbits borderline: the crosses sit on their grid points (orbit o = (i, j) in C order)
    read = grid.reading().copy()
    read[[1, 2 * grid.grid_shape[1] + 3]] = "borderline"
    monkeypatch.setattr(plots, "_reading", lambda ds: read)
    fig = plots.map_plot(grid)
    ax = fig.axes[0]
    (line,) = [ln for ln in ax.get_lines() if ln.get_label().startswith("borderline")]
    q, k0 = grid.axes[0]["values"], grid.axes[1]["values"]
    assert sorted(zip(line.get_xdata(), line.get_ydata())) == sorted([(q[0], k0[1]), (q[2], k0[3])])
    assert line.get_label() == "borderline (2)"
    plots._pyplot().close(fig)


def _fake_investigation():
    x = np.linspace(7e-4, 1e-3, 5)
    fli = np.array([2.0, 3.0, 9.0, 10.0, 12.0])
    ds = types.SimpleNamespace(axes=[{"name": "Q", "values": list(x)}], fli=fli, system=get_system())
    side = {"claimed": {"points": 2, "chaotic": 2, "classified": 2, "mean_fli": 11.0},
            "other": {"points": 2, "chaotic": 0, "classified": 2, "mean_fli": 2.5}, "trend_reading": "holds"}
    variants = [{"variant": "shipped", "label": "as shipped", "verdict": "reproduced", "found": [8e-4, 8.5e-4], **side},
                {"variant": "r0-10", "label": "r0 = 10", "skipped": "a start is not allowed in the window"}]
    return {"figure": "6a", "text": "t", "axis": "Q", "paper_value": 8.5e-4, "window": [7e-4, 1e-3],
            "variants": variants, "sigma_borderline": [], "verdict_with_sigma_borderline": "reproduced",
            "summary": investigate.summary(variants), "_datasets": {"shipped": ds}}


def test_the_page_is_reproducible_and_carries_every_part(tmp_path):
    ds = read_dataset(DATA / "fig06a.mcap")
    (claim,) = load_spec(find_spec("fig06a")).claims
    row = claims.judge(claim, ds)
    fractions = [{"value": v, "fraction": f, "low": lo, "high": hi, "cells": 40, "chaotic": round(40 * f), "numerical": 0.01,
                  "mean_lyapunov_chaotic": 1e-5} for v, f, lo, hi in ((3.85, 0.5, 0.35, 0.65), (4.0, 0.1, 0.03, 0.24))]
    st = {"figure": "3", "text": "weaker along L", "axis": "L", "trend": "weaker", "verdict": "consistent",
          "seven_orbit_verdict": "not consistent", "spec": "fig03", "fractions": fractions,
          "panels": [_panel(3.85, 3, 7, 9.0), _panel(4.0, 2, 6, 7.0)]}
    a_map = read_dataset(DATA / "map_Q_k0.mcap")  # (a stand-in for the panels' phase-space maps)
    measured = {"fig03": {"maps": [a_map, a_map], "sections": None}}
    pages = []
    for k in range(2):
        docs = tmp_path / f"docs{k}"
        docs.mkdir()
        page = report.write_page([row], {ds.name: ds}, docs, statement_rows=[st], investigations=[_fake_investigation()],
                                 measured=measured)
        pictures = sorted((docs / "reproduction").iterdir())
        pages.append((page.read_bytes(), [p.name for p in pictures], [p.read_bytes() for p in pictures]))
    assert pages[0] == pages[1]
    text = pages[0][0].decode()
    assert pages[0][1] == ["fig6a.png", "phase3.png", "statement3.png", "why6a.png"]
    assert "| [6a](#fig6a) |" in text and "## Qualitative statements" in text and "**consistent**" in text
    assert "## Why some claims do not reproduce" in text and "(skipped: a start is not allowed" in text
    assert "L = 3.85: 0.50 [0.35, 0.65] (40; 0.01)" in text and "| 3/7, 2/6 | not consistent |" in text


def test_unknown_figures_are_refused_with_the_known_ones():
    with pytest.raises(NonschwError, match=r"no claim or statement for figure '8c'.*known: 6a, 6b"):
        report.check_figures(["6a", "8c"])
    assert report.check_figures(["6a", "3"]) == {"6a", "3"} and report.check_figures(None) is None


def test_claims_command_measures_a_statement(tmp_path):
    """... and writes its page under --out, not into the docs/ of the folder it runs in."""
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON", PYTHONPATH=str(ROOT))
    (tmp_path / "docs").mkdir()
    proc = subprocess.run([sys.executable, "-m", "nonschw_ti", "claims", "--figures", "4b", "--json", "--out", "runs",
                           "--phase-space", "4"], capture_output=True, text=True, env=env, timeout=900, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout)
    assert out["page"] == "runs/reproduction.md" and (tmp_path / "runs" / "reproduction.md").is_file()
    assert not any((tmp_path / "docs").iterdir())
    assert out["claims"] == [] and [s["figure"] for s in out["statements"]] == ["4b"]
    (st,) = out["statements"]
    assert [p["value"] for p in st["panels"]] == [3.85, 4.0, 4.4] and st["seven_orbit_verdict"] in ("consistent",
                                                                                                  "not consistent")
    # each panel's phase-space map (4 x 4 over its allowed section) and its sigma/2 twin were run; the
    # fraction lies in its interval, forbidden cells are not counted, and the verdict follows the rule
    fr = st["fractions"]
    assert [f["value"] for f in fr] == [3.85, 4.0, 4.4] and out["phase_space_rule"] == phase_space.RULE
    for f in fr:
        assert f["cells"] + f["borderline"] + f["ended"] <= f["allowed"] and f["allowed"] + f["forbidden"] == 16
        assert f["low"] <= f["fraction"] <= f["high"] and f["numerical"] == abs(f["fraction"] - f["fraction_half_step"])
        assert f["fraction_twin_cells"] == f["fraction"] and f["twin_cells"] <= f["allowed"]  # (dense: the same cells)
    assert st["verdict"] == phase_space.verdict(st["trend"], fr)
    assert (tmp_path / "runs" / "fig04b-panel0-map4-twin.mcap").is_file()  # (the map keeps its sigma/2 twin)
    assert not (tmp_path / "runs" / "fig04b-panel0-map4-half.mcap").exists()
    bad = subprocess.run([sys.executable, "-m", "nonschw_ti", "claims", "--figures", "4c", "--docs", ""],
                         capture_output=True, text=True, env=env, timeout=300)
    assert bad.returncode == 2 and "'4c'" in bad.stderr and "Traceback" not in bad.stderr
