"""The paper's claims as data, judged by one rule (``paper.claims``), on stored and fresh scans."""
import json
import os
import pathlib
import subprocess
import sys
import types

import numpy as np
import pytest

from nonschw_ti.indicators import reading
from nonschw_ti.paper import claims, report
from nonschw_ti.scan import find_spec, load_spec, read_dataset
from nonschw_ti.scan.spec import Claim

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"
CLAIM_SPECS = claims.claim_specs()


def test_ten_figures_carry_their_claims():
    assert sorted(p.stem for p in CLAIM_SPECS) == ["fig06a", "fig06b", "fig08a", "fig08b", "fig10a", "fig10b",
                                                   "fig12a", "fig12b", "fig14a", "fig14b"]


@pytest.mark.parametrize("path", CLAIM_SPECS, ids=[p.stem for p in CLAIM_SPECS])
def test_every_range_brackets_its_claim_with_room(path):
    for preset in (None, "quick", "full"):
        spec = load_spec(path, preset)
        values = np.asarray(spec.axes[0].values)
        span = values.max() - values.min()
        for claim in spec.claims:
            assert claim.axis == spec.axes[0].name
            room = min(claim.value - values.min(), values.max() - claim.value)
            assert room >= 0.1 * span, (path.stem, preset, claim.value, room / span)


def _fake(values, fli, sup=None, threshold=6.0):
    values = np.asarray(values, dtype=np.float64)
    fli = np.asarray(fli, dtype=np.float64)
    sup = np.full_like(fli, np.nan) if sup is None else np.asarray(sup, dtype=np.float64)
    return types.SimpleNamespace(axes=[{"name": "Q", "values": list(values)}], fli=fli, sup_fli=sup,
                                 status=np.zeros(fli.size, np.int64), threshold=threshold, name="fake",
                                 meta={"preset": "test"}, reading=lambda: reading(fli, sup, threshold))


def test_the_rule_reads_direction_side_and_borderline():
    x = np.linspace(0.0, 1.0, 41)
    up = np.where(x > 0.5, 20.0, 2.0)  # regular below 0.5, chaotic above
    above_chaotic = Claim("t", "x > 0.5: chaos", "Q", 0.5, "above", "chaotic")
    below_regular = Claim("t", "x < 0.5: order", "Q", 0.5, "below", "regular")
    above_regular = Claim("t", "x > 0.5: order", "Q", 0.5, "above", "regular")
    far = Claim("t", "x > 0.2: chaos", "Q", 0.2, "above", "chaotic")
    assert claims.judge(above_chaotic, _fake(x, up))["verdict"] == "reproduced"
    assert claims.judge(below_regular, _fake(x, up))["verdict"] == "reproduced"
    assert claims.judge(above_regular, _fake(x, up))["verdict"] == "not reproduced"  # wrong state
    assert claims.judge(far, _fake(x, up))["verdict"] == "not reproduced"  # transition outside the window
    # points whose sup-FLI disagrees with the instantaneous FLI are borderline and count for neither
    sup = np.where(x > 0.5, 20.0, np.where(x > 0.3, 7.0, 2.0))
    row = claims.judge(below_regular, _fake(x, up, sup))
    assert row["evidence"]["claimed_side"]["borderline"] == 4 and row["verdict"] == "not reproduced"


def test_the_archived_fig06a_scan_reproduces_its_claim(tmp_path):
    # tests/data/fig06a.mcap (fig06a --preset quick): Q = 8.5e-4 reads FLI 5.90, just below the
    # threshold, while its sup-FLI is above it: borderline, so the transition is bracketed by its neighbours
    ds = read_dataset(DATA / "fig06a.mcap")
    (claim,) = load_spec(find_spec("fig06a")).claims
    row = claims.judge(claim, ds)
    q = np.asarray(ds.axes[0]["values"])
    assert ds.reading()[np.argmin(np.abs(q - 8.5e-4))] == "borderline"
    assert row["verdict"] == "reproduced" and row["found"] == pytest.approx([8.25e-4, 8.75e-4], rel=1e-12)
    # the version 0.1 journal (no sup-FLI) reads instantaneously: the bracket is 8.5e-4 .. 8.75e-4
    old = claims.judge(claim, read_dataset(DATA / "v0.1" / "fig06a.mcap"))
    assert old["verdict"] == "reproduced" and old["found"] == pytest.approx([8.5e-4, 8.75e-4], rel=1e-12)
    # the generated page is reproducible from the same data, byte for byte
    pages = []
    for k in range(2):
        docs = tmp_path / f"docs{k}"
        docs.mkdir()
        page = report.write_page([row], {ds.name: ds}, docs)
        pages.append((page.read_bytes(), (docs / "reproduction" / "fig6a.png").read_bytes()))
    assert pages[0] == pages[1]
    assert b"| [6a](#fig6a) |" in pages[0][0] and b"**reproduced**" in pages[0][0]


@pytest.mark.slow
def test_claims_command_lists_all_ten_with_verdicts_and_evidence(tmp_path):
    env = dict(os.environ, TI_SKIP_VERSION_CHECK="ON")
    ten = ",".join(["6a", "6b", "8a", "8b", "10a", "10b", "12a", "12b", "14a", "14b"])
    proc = subprocess.run([sys.executable, "-m", "nonschw_ti", "claims", "--preset", "quick", "--figures", ten, "--json", "--out",
                           str(tmp_path / "runs"), "--docs", str(tmp_path / "docs")], capture_output=True, text=True,
                          env=env, timeout=1200)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout)
    assert [c["figure"] for c in out["claims"]] == ["6a", "6b", "8a", "8b", "10a", "10b", "12a", "12b", "14a", "14b"]
    for c in out["claims"]:
        assert c["verdict"] in ("reproduced", "not reproduced")
        assert {"text", "axis", "paper_value", "to", "found", "evidence"} <= set(c)
        assert c["evidence"]["claimed_side"]["points"] >= 2
    page = (tmp_path / "docs" / "reproduction.md").read_text()
    assert page.count("**reproduced**") + page.count("**not reproduced**") == 2 * 10  # table and sections
