"""``agree``: the class agreement of two maps of one grid read by any two indicators (each by its
own reading and threshold), its 2 x 2 table, Wilson interval and disagreeing cells checked against
the classes counted by hand; the figure for 1-D and 2-D maps; refusals in one line."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from nonschw_ti.errors import NonschwError
from nonschw_ti.products.agreement import agreement, agreement_figure, format_agreement
from nonschw_ti.scan import parse_spec, read_dataset, run_scan
from nonschw_ti.scan.dataset import wilson_interval

from conftest import fig6a_spec
from conftest import SMALL_MAP_SPEC as MAP_SPEC


def _map(tmp_path, name, threshold="0.05", method="two-particle"):
    text = (MAP_SPEC.format(name=name, refine="").replace("threshold = 0.5", f"threshold = {threshold}")
            .replace('"two-particle"', f'"{method}"'))
    return read_dataset(run_scan(parse_spec(text), tmp_path / name, show_progress=False).mcap)


def test_two_readings_of_a_map_agree_where_their_classes_do(tmp_path):
    a = _map(tmp_path, "a")  # the two-particle FLI read at 0.05
    b = _map(tmp_path, "b", threshold="0.1", method="tangent")  # the tangent FLI read at 0.1
    r = agreement(a, b)
    ca, cb = a.fli >= 0.05, b.fli >= 0.1
    assert r["of"] == 256 and r["agree"] == int(np.sum(ca == cb)) < 256
    assert [row["orbit"] for row in r["disagree"]] == [int(o) for o in np.flatnonzero(ca != cb)]
    assert r["table"]["chaotic/regular"] == int(np.sum(ca & ~cb)) and r["table"]["regular/chaotic"] == int(np.sum(~ca & cb))
    assert (r["low"], r["high"]) == wilson_interval(r["agree"], 256)
    row = r["disagree"][0]
    assert row["fli_a"] == a.fli[row["orbit"]] and row["fli_b"] == b.fli[row["orbit"]] and row["Q"] == a.Q[row["orbit"]]
    assert "cells disagree" in format_agreement(a, b, r)
    fig = agreement_figure(a, b, r)
    assert "same class on" in fig.axes[0].get_title()


def test_the_rem_and_the_fli_agree_on_a_1d_scan_and_the_command_line_says_so(tmp_path):
    base = fig6a_spec("2e5", num=6, name="fli").split("[presets.quick]")[0]
    rem = base.replace('name = "fli"', 'name = "rem"').replace(
        'kind = "fli"\nmethod = "two-particle"\nd0 = 1e-8\nthreshold = 6.0', 'kind = "rem"\nthreshold = 9.0')
    for name, text in (("fli", base), ("rem", rem)):
        (tmp_path / f"{name}.toml").write_text(text)
        run_scan(parse_spec(text), tmp_path, show_progress=False)
    a, b = read_dataset(tmp_path / "fli.mcap"), read_dataset(tmp_path / "rem.mcap")
    expected = int(np.sum((a.fli >= 6.0) == (b.arrays["rem"] >= 9.0)))
    env = {**os.environ, "TI_SKIP_VERSION_CHECK": "ON"}
    out = subprocess.run([sys.executable, "-m", "nonschw_ti", "agree", "fli.mcap", "rem.mcap", "--json", "--plot",
                          "agree.png"], capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert got["agree"] == expected and got["of"] == 6 and (tmp_path / "agree.png").stat().st_size > 0
    assert got["b"] == "rem (rem at or above 9 reads chaotic)"


def test_maps_that_cannot_be_read_together_are_refused(tmp_path):
    a = _map(tmp_path, "a")
    base = fig6a_spec("2e4", num=4).split("[presets.quick]")[0]
    other = read_dataset(run_scan(parse_spec(base), tmp_path / "other", show_progress=False).mcap)
    spectrum = read_dataset(run_scan(parse_spec(base.replace('"two-particle"', '"spectrum"')
                                                 .replace("threshold = 6.0\n", "")), tmp_path / "spec",
                                     show_progress=False).mcap)
    with pytest.raises(NonschwError, match="cover different grids"):
        agreement(a, other)
    with pytest.raises(NonschwError, match="spectrum, which has no reading"):
        agreement(other, spectrum)
