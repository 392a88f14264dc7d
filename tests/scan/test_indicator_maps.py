"""Maps of any indicator: a spec's ``kind = "sali"`` (or ``"gali"``, ``"lyapunov_spectrum"``)
maps that method; its threshold, classification, transitions, plots and recording read the
method's own declared reading (SALI: chaotic at or below 1e-8), and the stored values are those
of ``integrate`` bit for bit."""
import numpy as np
import pytest

from nonschw_ti import integrate
from nonschw_ti.products import plots
from nonschw_ti.products.compare import compare_datasets, format_comparison
from nonschw_ti.scan import SpecError, parse_spec, read_dataset, run_scan

from conftest import FIG1, params_toml

R0 = (15.0, 30.0, 50.0)


def _spec(kind: str, extra: str = "", r0=R0) -> str:
    return f"""name = "map"
description = "a 1-D map over r0 (Fig. 1)"
{params_toml(FIG1, r0=15.0)}
[integrator]
scheme = "S4"
step = 4.0
until = 2e5
[indicator]
kind = "{kind}"
{extra}
[[axes]]
name = "r0"
values = {list(r0)}
[presets.quick]
"""


def test_kind_names_the_mapped_method_and_its_reading():
    sali = parse_spec(_spec("sali"))
    assert (sali.kind, sali.method, sali.threshold) == ("fli", "sali", 1e-8)
    assert sali.digest() == parse_spec(_spec("fli", 'method = "sali"')).digest()  # (one spec, two spellings)
    gali = parse_spec(_spec("gali", "threshold = 1e-10"))
    assert (gali.method, gali.threshold, gali.reads.name) == ("gali", 1e-10, "gali_2")
    spectrum = parse_spec(_spec("lyapunov_spectrum"))
    assert (spectrum.method, spectrum.threshold, spectrum.reads) == ("spectrum", None, None)
    score, threshold = sali.scores({"sali": np.array([1e-3, 1e-8, 1e-12, np.nan])})
    np.testing.assert_array_equal(score, [3.0, 8.0, 12.0, np.nan])
    assert threshold == 8.0  # (chaotic where score >= 8: SALI <= 1e-8)
    for extra, needle in (("threshold = -1.0", "must be > 0 (sali reads chaotic below it)"),
                          ('method = "tangent"', "maps method 'sali', but indicator.method = 'tangent'")):
        with pytest.raises(SpecError, match="^<spec>: .*" + needle.replace("(", r"\(").replace(")", r"\)")):
            parse_spec(_spec("sali", extra))


def test_a_sali_map_reads_sali_from_end_to_end(tmp_path):
    spec = parse_spec(_spec("sali"))
    outcome = run_scan(spec, tmp_path, show_progress=False)
    ds = read_dataset(outcome.mcap)
    direct = integrate(FIG1, list(R0), indicator="sali", step=4.0, until=2e5).outputs["sali"]
    np.testing.assert_array_equal(ds.arrays["sali"], direct)  # (bit for bit)
    assert ds.reads.name == "sali" and ds.threshold == 1e-8
    assert list(ds.classification()) == list(ds.reads.read(direct)) == ["regular", "regular", "chaotic"]
    assert list(ds.reading()) == list(ds.classification())  # (no sup-FLI reading for SALI maps)
    assert np.isnan(ds.fli).all() and "lyapunov_1" not in ds.arrays
    assert outcome.transitions == [{"axis": "r0", "between": [30.0, 50.0], "to": "chaotic"}]
    values, threshold, label = plots.quantity(ds)
    assert label == "-log10 SALI" and threshold == 8.0
    np.testing.assert_allclose(values, -np.log10(direct), rtol=0, atol=0)
    fig = plots.dataset_figure(ds)
    assert fig.axes[0].get_ylabel().startswith("-log10 SALI at w = 200000")
    xr = pytest.importorskip("xarray")
    x = ds.to_xarray()
    assert isinstance(x, xr.Dataset) and x["sali"].attrs["long_name"] == "smaller alignment index, least over the run"
    short = parse_spec(_spec("sali").replace("until = 2e5", "until = 5e4"))
    early = read_dataset(run_scan(short, tmp_path / "short", show_progress=False).mcap)
    c = compare_datasets(ds, early)  # (at w = 5e4 the chaotic orbit's SALI is still above 1e-8)
    assert [(row["orbit"], row["a"], row["b"]) for row in c.class_changed] == [(2, "chaotic", "regular")]
    assert c.class_changed[0]["sali_a"] == ds.arrays["sali"][2]
    text = format_comparison(ds, early, c, 0.0)
    assert "SALI A" in text and f"{ds.arrays['sali'][2]:11.4g}" in text


def test_a_spectrum_map_shows_lambda_1_and_reads_nothing(tmp_path):
    spec = parse_spec(_spec("lyapunov_spectrum", r0=(15.0, 50.0)))
    ds = read_dataset(run_scan(spec, tmp_path, show_progress=False).mcap)
    assert ds.reads is None and np.isnan(ds.threshold) and ds.shows.name == "lyapunov_1"
    assert list(ds.classification()) == ["n/a", "n/a"]
    assert ds.values[1] > 3 * ds.values[0] > 0  # (the chaotic orbit's lambda_1 is the larger)
    assert plots.dataset_figure(ds).axes[0].get_ylabel().startswith("lyapunov_1")
