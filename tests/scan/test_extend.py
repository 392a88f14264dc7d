"""``extend``: a finished map carried from its stored end states to a later time equals the map
run directly to that time, bit for bit (data digest, end states, ``compare``), for a 1-D scan and
a 2-D map, dense and refined, with and without alpha, for every indicator; an interrupted extend
resumes to the same bits; what cannot be carried is refused in one line and the old journal's
bytes stay as they were."""
import hashlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from nonschw_ti.products.compare import compare_files
from nonschw_ti.scan import journal, parse_spec, read_dataset, run_scan
from nonschw_ti.scan import run as scan_run
from nonschw_ti.scan.extend import end_states, extend_scan, extended_spec
from nonschw_ti.scan.run import ScanError

from conftest import fig6a_spec
from conftest import SMALL_MAP_SPEC as MAP_SPEC
from test_refine_complete import REFINE

TILE = 8


def _sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _same_as_direct(spec, tmp_path, *, tile_size=TILE, **later) -> tuple:
    """Run ``spec``, extend it to ``later`` and run the later spec directly; check they agree."""
    short = run_scan(spec, tmp_path / "short", tile_size=tile_size, show_progress=False)
    before = _sha(short.mcap)
    ext = extend_scan(short.mcap, tmp_path / "extended", tile_size=tile_size, show_progress=False, **later)
    direct = run_scan(extended_spec(spec, **later), tmp_path / "direct", tile_size=tile_size, show_progress=False)
    assert ext.complete and _sha(short.mcap) == before
    a, b = read_dataset(direct.mcap), read_dataset(ext.mcap)
    assert b.digest == a.digest
    ends = [end_states(p, journal.read_journal(p)) for p in (direct.mcap, ext.mcap)]
    for name in ("orbit", "state", "aux", "acc", "steps", "status", "max_dj", "final_dj"):
        assert np.array_equal(getattr(ends[0], name), getattr(ends[1], name), equal_nan=True), name
    _, _, comparison = compare_files(direct.mcap, ext.mcap, 0.0)
    assert comparison.identical
    assert b.meta["extended_from"] == str(short.mcap) and a.meta["extended_from"] == ""
    return read_dataset(short.mcap), a, b


def _fig6a(method="two-particle", until="2e4", alpha=None):
    text = fig6a_spec(until, num=12).split("[presets.quick]")[0].replace('"two-particle"', f'"{method}"')
    if method == "spectrum":  # (no reading: no threshold)
        text = text.replace("threshold = 6.0\n", "")
    if alpha is not None:
        text = text.replace(f"until = {until}", f"alpha = {alpha}\nuntil_tau = {until}")
    return parse_spec(text)


@pytest.mark.parametrize("method", ["two-particle", "tangent", "sali", "gali", "spectrum"])
def test_a_1d_scan_extended_equals_the_direct_run_for_each_indicator(method, tmp_path):
    short, direct, _ = _same_as_direct(_fig6a(method), tmp_path, tile_size=5, until=5e4)
    assert np.all(direct.steps[direct.status == 0] == 12500)  # (the orbits went on to the later end)
    assert np.all(short.steps[short.status == 0] == 5000)


@pytest.mark.parametrize("method", ["two-particle", "gali"])
def test_a_1d_scan_in_proper_time_with_alpha_extended_equals_the_direct_run(method, tmp_path):
    _same_as_direct(_fig6a(method, until="4e3", alpha=1.5), tmp_path, tile_size=5, until_tau=1.1e4)


def test_a_2d_map_with_alpha_extended_equals_the_direct_run(tmp_path):
    spec = parse_spec(MAP_SPEC.format(name="map", refine="").replace('"two-particle"', '"sali"'))
    _same_as_direct(spec, tmp_path, until_tau=2.5e3)


def test_a_refined_map_extended_chooses_its_levels_again_and_equals_the_direct_run(tmp_path):
    spec = parse_spec(MAP_SPEC.format(name="refined", refine=REFINE))
    short, direct, ext = _same_as_direct(spec, tmp_path, until_tau=3e3)
    # the later map refines other cells: some orbits it computes were not computed before (they run
    # from their starts), and some computed before it no longer needs
    assert (direct.computed & ~short.computed).any() and (short.computed & ~direct.computed).any()
    assert np.array_equal(ext.computed, direct.computed)


def test_an_interrupted_extend_resumes_to_the_same_bits(tmp_path, monkeypatch):
    spec = _fig6a()
    short = run_scan(spec, tmp_path / "short", tile_size=3, show_progress=False)
    direct = run_scan(extended_spec(spec, until=4e4), tmp_path / "direct", tile_size=3, show_progress=False)
    real, calls = scan_run.compute_tile, []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("a failing tile")
        return real(*args, **kwargs)

    monkeypatch.setattr(scan_run, "compute_tile", failing)
    with pytest.raises(RuntimeError):
        extend_scan(short.mcap, tmp_path / "ext", until=4e4, tile_size=3, show_progress=False)
    monkeypatch.setattr(scan_run, "compute_tile", real)
    with pytest.raises(ScanError, match="not a journal of|already|resume|exists|overwrite"):
        extend_scan(short.mcap, tmp_path / "ext", until=4e4, tile_size=3, show_progress=False)
    out = extend_scan(short.mcap, tmp_path / "ext", until=4e4, tile_size=3, show_progress=False, resume=True)
    assert out.tiles_recovered == 2 and out.complete
    assert read_dataset(out.mcap).digest == read_dataset(direct.mcap).digest


def _stripped(src, dst) -> None:
    """A copy of journal ``src`` without its end states (as journals before 0.4 were)."""
    contents = journal.read_journal(src)
    with open(dst, "wb") as fh:
        out = journal.Journal(fh)
        for topic, msg, log_time in contents.messages:
            if topic != "/scan/end":
                out.write(topic, msg, log_time)
        out.commit()
        out.finish()


def test_what_cannot_be_carried_is_refused_and_the_old_journal_is_unchanged(tmp_path):
    spec = _fig6a()
    short = run_scan(spec, tmp_path / "short", tile_size=5, show_progress=False).mcap
    before = _sha(short)
    old = tmp_path / "old.mcap"
    _stripped(short, old)
    cut = tmp_path / "cut" / "resume_test.mcap"
    cut.parent.mkdir()
    cut.write_bytes(short.read_bytes()[: len(short.read_bytes()) * 2 // 3])
    section = parse_spec(fig6a_spec("2e4", num=2).replace('kind = "fli"', 'kind = "section"')
                         .replace("[[axes]]", "[section]\nr0 = [[70.0], [60.0]]\n[[axes]]"))
    cases = [
        (dict(path=short, until=2e4), "not later than"),
        (dict(path=short, until=1e4), "not later than"),
        (dict(path=short, until=2e4 + 1e-9), "not later than"),  # (the same whole number of steps)
        (dict(path=short, until_tau=4e4), "ran to until = 20000; give the later time in the same clock: --until"),
        (dict(path=short), "give the later end time"),
        (dict(path=short, until=4e4, out_dir=tmp_path / "short"), "would be .* itself"),
        (dict(path=old, until=4e4), "holds no end states for 12 of its 12 orbits"),
        (dict(path=cut, until=4e4), "not a complete journal"),
    ]
    for kwargs, message in cases:
        kwargs.setdefault("out_dir", tmp_path / "new")
        with pytest.raises(ScanError, match=message):
            extend_scan(kwargs.pop("path"), show_progress=False, **kwargs)
    for bad, message in [(section, "extend carries maps"),
                         (parse_spec(fig6a_spec("2e4").replace("threshold = 6.0", "threshold = 6.0\nstop_at_threshold = true")),
                          "stop at the threshold")]:
        with pytest.raises(ScanError, match=message):
            extended_spec(bad, until=4e4)
    assert _sha(short) == before and not (tmp_path / "new").exists()


def _cli(*args, cwd):
    env = {**os.environ, "TI_SKIP_VERSION_CHECK": "ON"}
    return subprocess.run([sys.executable, "-m", "nonschw_ti", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=600)


def test_the_command_line_extends_beside_the_journal_and_refuses_in_one_line(tmp_path):
    (tmp_path / "spec.toml").write_text(fig6a_spec("2e4", num=6, name="cli"))
    assert _cli("scan", "spec.toml", "--json", "--no-plots", cwd=tmp_path).returncode == 0
    (tmp_path / "later.toml").write_text(fig6a_spec("6e4", num=6, name="cli"))
    assert _cli("scan", "later.toml", "--json", "--no-plots", "--out", "direct", cwd=tmp_path).returncode == 0
    run = _cli("extend", "runs/cli.mcap", "--until", "6e4", "--json", "--no-plots", cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout)
    assert result["mcap"] == os.path.join("runs", "cli-to-w60000", "cli.mcap") and result["complete"]
    same = _cli("compare", "direct/cli.mcap", result["mcap"], cwd=tmp_path)
    assert same.returncode == 0 and "identical (bit for bit)" in same.stdout
    refused = _cli("extend", "runs/cli.mcap", "--until", "1e4", cwd=tmp_path)
    assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1, refused.stderr
    assert "not later than" in refused.stderr
