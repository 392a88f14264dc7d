"""A map from Python in one call (``scan_map``, ``fli_map``): the same map as its spec file gives,
the Dataset the journal's, the keywords checked in one line, nothing left behind."""
import os
import pathlib
import re
import tempfile

import numpy as np
import pytest

from nonschw_ti import fli_map, scan_map
from nonschw_ti.errors import NonschwError
from nonschw_ti.scan import load_spec, read_dataset, run_scan
from nonschw_ti.scan.maps import map_spec_text

xr = pytest.importorskip("xarray")
DATA = pathlib.Path(__file__).resolve().parents[1] / "data"
#: map_Q_k0's tiny preset as keywords (scans/map_Q_k0.toml)
MAP = dict(E=0.9915, L=4.0, Q=np.linspace(4e-4, 1.4e-3, 6), k0=np.linspace(-0.01, 0.008, 6), k1=0.01, k2=0.1,
           k3=1.0, r0=70.0, step=0.04, alpha=1.5, until_tau=2e5)


def _ours() -> set:
    return {p for p in os.listdir(tempfile.gettempdir()) if p.startswith("nonschw-map-")}


def test_a_map_in_one_call_is_the_spec_files_map_and_its_journals_dataset(tmp_path):
    before = _ours()
    x = fli_map(**MAP, progress=False)
    assert _ours() == before  # (its temporary journal is gone)
    assert x.fli.dims == ("k0", "Q") and x.fli.shape == (6, 6)
    spec = load_spec(pathlib.Path(__file__).resolve().parents[2] / "scans" / "map_Q_k0.toml", "tiny")
    by_file = read_dataset(run_scan(spec, tmp_path / "file", show_progress=False).mcap)
    np.testing.assert_array_equal(x.fli.values, by_file.to_xarray().fli.values)  # the same bits
    np.testing.assert_array_equal(x.Q.values, MAP["Q"])
    kept = scan_map(**MAP, method="two-particle", out=tmp_path / "kept", name="mine", progress=False)
    xr.testing.assert_identical(kept, read_dataset(tmp_path / "kept" / "mine.mcap").to_xarray())


def test_any_indicator_and_any_system():
    y = scan_map(system="henon-heiles", E=0.125, y0=np.linspace(-0.3, 0.3, 4), py0=[-0.1, 0.1], method="sali",
                 step=0.05, until=100.0, progress=False)
    assert y.sali.dims == ("py0", "y0") and y.sali.shape == (2, 4)
    assert np.all((y.sali.values[y.status.values == 0] > 0) & (y.sali.values[y.status.values == 0] <= np.sqrt(2)))


@pytest.mark.parametrize("keywords, words", [
    (dict(MAP, Qq=1.0), "has no parameter or start 'Qq' (did you mean 'Q'?)"),
    (dict(MAP, Q=8e-4, k0=1e-4), "a map needs an axis"),
    (dict(MAP, k1=np.array([[0.01]])), "an axis is a 1-D array"),
    (dict(MAP, k1="0.01"), "must be a number or an array of numbers"),
    (dict(MAP, k1=[0.01, 0.02]), "3 axes given; a scan has at most 2"),
    (dict(MAP, step=-0.0), "integrator.step"),
])
def test_bad_keywords_are_refused_in_one_line(keywords, words):
    with pytest.raises(NonschwError, match=re.escape(words)) as e:
        fli_map(**keywords, progress=False)
    assert "\n" not in str(e.value)


def test_fli_map_takes_an_fli_method_and_the_text_is_a_spec():
    with pytest.raises(NonschwError, match="fli_map takes an FLI method"):
        fli_map(**MAP, method="sali")
    text = map_spec_text(**MAP)
    assert "[[axes]]" in text and 'name = "Q"' in text and "until_tau = 200000.0" in text
