"""The indicator contract: the registry drives the kernel, and a new indicator is one row.

The sup-FLI (``indicators.sup_fli``) was written through the contract; a test-defined observer
(the least FLI of the run) shows that a registry row alone reaches the results.
"""
import dataclasses

import numpy as np
import pytest

from nonschw_ti import fast_lyapunov_indicator, indicators, integrate, propagate
from nonschw_ti.errors import NonschwError
from nonschw_ti._taichi import ti
from nonschw_ti.indicators import REGISTRY, Hooks, Indicator, Output
from nonschw_ti.indicators.contract import masked

from conftest import FIG1


def test_registry_rows_are_complete():
    assert set(indicators.METHODS) == {"two-particle", "tangent", "sali", "gali", "spectrum", "rem"}
    for row in REGISTRY.values():
        assert row.outputs and row.summary and row.citation
        if row.driver is not None:  # (read from whole runs, the REM: no columns, no companion)
            assert row.role == "carrier" and not row.columns and row.aux_width == 0
            continue
        assert row.columns
        if row.role == "carrier":  # (a companion state, started by the row)
            assert row.start is not None and row.aux_width > 0
        else:
            assert set(row.requires) <= {"fli"}
    assert indicators.outputs_of("tangent") == ("fli", "lyapunov", "megno", "sup_fli")


@pytest.mark.parametrize("method", [m for m in indicators.METHODS if REGISTRY[m].has_fli])
def test_sup_fli_is_the_largest_fli_of_the_run(method):
    # with a history row at every step, the sup-FLI is the maximum of the recorded FLI (and of
    # FLI(0) = 0) exactly; it is never below the final FLI
    res = fast_lyapunov_indicator(FIG1, [15.0, 50.0], method=method, until=2e4, samples=5000)
    assert res.history_count.min() == 5001  # the start and every step
    fli_rows = res.history["fli"]
    np.testing.assert_array_equal(res.sup_fli, np.maximum(0.0, np.nanmax(fli_rows, axis=1)))
    assert np.all(res.sup_fli >= res.fli)


def test_log_pos_is_monotone_over_the_two_particle_ratios():
    # the two-particle carrier's sup-FLI is log_growth + log10(largest ratio since the last
    # pull-back), which equals the maximum of the per-step FLIs only if x -> log_pos(x) / ln 10 never
    # decreases: checked on sorted random ratios over [1, 10^7.5] (d0 = 1e-8 pulls back at 10^7) and
    # on runs of consecutive floats where the reduction changes branch (powers of 2 and sqrt(2) 2^e)
    from nonschw_ti.integrators.lanemath import log_pos_np
    from nonschw_ti.indicators.two_particle import LN10

    rng = np.random.default_rng(20221)
    x = np.sort(10.0 ** rng.uniform(0.0, 7.5, 2_000_000))
    assert np.all(np.diff(log_pos_np(x) / LN10) >= 0.0)
    for e in range(0, 26):
        for c in (2.0 ** e, np.sqrt(2.0) * 2.0 ** e):
            run = c + np.arange(-20_000, 20_000) * np.spacing(c)
            assert np.all(np.diff(log_pos_np(run) / LN10) >= 0.0), c
    assert log_pos_np(1.0) == 0.0  # after a pull-back the FLI is exactly the accumulated growth


def test_sup_fli_reads_a_regular_orbit_steadily():
    # Fig. 1's regular orbit: the instantaneous FLI swings with the phase (-0.08 at w = 1e6,
    # 2.58 at 2e6 in REFERENCE_VALUES, an independent C implementation); the sup does not fall
    early = fast_lyapunov_indicator(FIG1, 15.0, until=1e6)
    late = fast_lyapunov_indicator(FIG1, 15.0, until=2e6)
    assert early.fli[0] < 0.5 < late.fli[0]
    assert 1.0 < early.sup_fli[0] <= late.sup_fli[0] < 6.0


def _least_fli_row() -> Indicator:
    def make_hooks(ctx):
        col = ctx.offset

        @ti.func
        def observe(acc: ti.template(), fli, k):  # (branch-free: the values may be W lanes)
            acc[col] = ti.select((k == 1) | (fli < acc[col]), fli, acc[col])

        @ti.func
        def history(acc: ti.template(), k, s):
            return ti.Vector([acc[col]])
        return Hooks(observe=observe, history=history)

    return Indicator(name="least-fli", role="observer", columns=("least_fli",),
                     outputs=(Output("least_fli", "least FLI after the first step", "1", 900, since="0.3",
                                     history=True),),
                     requires=("fli",), make_hooks=make_hooks,
                     finish=lambda acc, steps, sigma, ok: {"least_fli": masked(acc["least_fli"], ok)},
                     summary="the least FLI after the first step (a test row)", citation="this test")


def test_a_registry_row_alone_adds_an_indicator(monkeypatch):
    monkeypatch.setitem(REGISTRY, "least-fli", _least_fli_row())
    assert "least_fli" in indicators.outputs_of("two-particle")
    res = integrate(FIG1, [15.0, 50.0], indicator="two-particle", step=4.0, until=2e4, samples=5000)
    rows = res.history["fli"][:, 1:]  # after the first step
    np.testing.assert_array_equal(res.outputs["least_fli"], np.nanmin(rows, axis=1))
    # its history column: the least FLI so far, at every row (a row every step here)
    m = int(res.history_count.min())
    np.testing.assert_array_equal(res.history["least_fli"][:, 1:m], np.fmin.accumulate(rows[:, :m - 1], axis=1))
    # and the other outputs are untouched by the extra observer
    plain = integrate(FIG1, [15.0, 50.0], indicator="two-particle", step=4.0, until=2e4)
    monkeypatch.delitem(REGISTRY, "least-fli")
    np.testing.assert_array_equal(res.fli, plain.fli)
    assert "least_fli" not in integrate(FIG1, 15.0, indicator="tangent", until=400.0, step=4.0).outputs


def test_a_registered_output_reaches_every_store_without_another_edit(monkeypatch, tmp_path, capsys):
    """A test-defined observer with a new output, registered here alone, is stored by a scan and
    read back by read_dataset, to_xarray, the netCDF file, compare and the CLI's JSON."""
    import json

    xr = pytest.importorskip("xarray")
    from nonschw_ti import cli
    from nonschw_ti.products.compare import compare_files
    from nonschw_ti.scan import parse_spec, read_dataset, run_scan

    from conftest import fig6a_spec

    monkeypatch.setitem(REGISTRY, "least-fli", None)  # (a placeholder: monkeypatch removes the entry afterwards)
    indicators.register(_least_fli_row())
    text = fig6a_spec(2e4, name="least", num=5).replace("threshold = 6.0", "threshold = 6.0\nsamples = 4")
    out = run_scan(parse_spec(text), tmp_path, show_progress=False)
    ds = read_dataset(out.mcap)
    least, fli = ds.arrays["least_fli"], ds.arrays["fli"]
    ok = np.isfinite(fli)
    assert ok.any() and np.all(least[ok] <= fli[ok]) and np.all(np.isfinite(least[ok]))
    o = int(np.flatnonzero(ok)[0])  # (its history column is in the journal's samples too)
    so_far, sampled = ds.samples[o]["least_fli"][1:], ds.samples[o]["fli"][1:]  # (rows far apart: the least
    assert np.all(so_far <= np.fmin.accumulate(sampled)) and np.all(np.diff(so_far) <= 0)  # between them too)
    assert so_far[-1] == least[o]
    data = ds.to_xarray()
    assert data["least_fli"].attrs["long_name"] == "least FLI after the first step"
    assert "sample_least_fli" in data and data["sample_least_fli"].attrs["long_name"].endswith("first step")
    np.testing.assert_array_equal(data["least_fli"].values.ravel(), least)
    nc = tmp_path / "least.nc"
    from nonschw_ti import xarray_io

    xarray_io.write_netcdf(data, nc)
    with xr.open_dataset(nc) as back:
        np.testing.assert_array_equal(back["least_fli"].values.ravel(), least)
    rows = {r["quantity"]: r for r in compare_files(out.mcap, out.mcap, 0.0)[2].rows}
    assert rows["least_fli"]["n_differ"] == 0
    assert cli.main(["fli", "--until", "2000", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert printed["least_fli"] is not None and printed["least_fli"] <= printed["fli"]


def test_an_output_that_cannot_be_stored_is_refused_at_registration(monkeypatch):
    monkeypatch.setitem(REGISTRY, "least-fli", None)
    row = _least_fli_row()
    taken = dataclasses.replace(row, outputs=(Output("least_fli", "least FLI", "1", 26),))  # (sup_fli's field)
    with pytest.raises(NonschwError, match="field 26"):
        indicators.register(taken)
    other = dataclasses.replace(row, outputs=(Output("fli", "another FLI", "1", 901),))  # (fli, declared otherwise)
    with pytest.raises(NonschwError, match="declared differently"):
        indicators.register(other)
    with pytest.raises(ValueError, match="taken"):
        Output("least_fli", "least FLI", "1", 30)  # (below 100: ScanTile's own fields)


def test_unknown_method_names_the_nearest():
    with pytest.raises(Exception, match="did you mean 'tangent'"):
        indicators.carrier("tangnet")


def _k_vector_row(k: int) -> Indicator:
    """A test carrier of ``k`` deviation vectors that renormalises each as the tangent FLI does
    and accumulates its log growth: vector i's FLI is output ``fli_i``."""
    from nonschw_ti.indicators.contract import deviation_advance
    from nonschw_ti.integrators.lanemath import log_pos
    from nonschw_ti.indicators.tangent_map import LN10

    def make_hooks(ctx):
        first = ctx.offset

        @ti.func
        def update(y: ti.template(), aux: ti.template(), acc: ti.template(), step, d0: ti.f64):
            for i in ti.static(range(k)):
                q = ti.static(4 * i)
                nrm = ti.sqrt(aux[q] * aux[q] + aux[q + 1] * aux[q + 1] + aux[q + 2] * aux[q + 2]
                              + aux[q + 3] * aux[q + 3])
                for c in ti.static(range(4)):
                    aux[q + c] = aux[q + c] / nrm
                acc[first + i] = acc[first + i] + log_pos(nrm)
            return 0
        return Hooks(advance=deviation_advance(ctx, 4 * k), update=update)

    def start(state, params, d0):
        return np.tile(np.eye(4)[[0, 1, 2, 3, 0, 3][:k]].ravel(), (state.shape[0], 1)), np.ones(state.shape[0], bool)

    return Indicator(name=f"k{k}", role="carrier", columns=tuple(f"log_{i}" for i in range(k)),
                     outputs=tuple(Output(f"fli_{i}", f"FLI of vector {i}", "1", 910 + i) for i in range(k)),
                     make_hooks=make_hooks, start=start, aux_width=4 * k,
                     finish=lambda acc, steps, sigma, ok: {f"fli_{i}": masked(acc[f"log_{i}"] / LN10, ok)
                                                           for i in range(k)},
                     summary="k vectors renormalised as the tangent FLI's (a test row)", citation="this test")


@pytest.mark.parametrize("alpha", [0.0, 1.5])
def test_six_vectors_share_one_jacobian_and_each_moves_as_it_would_alone(monkeypatch, alpha):
    """K = 6 deviation vectors (more than the phase space's 4: dependent ones move as well) under
    one Jacobian per sub-flow, in lanes, with and without the alpha flows: each vector's FLI is
    bit for bit the tangent FLI of a run started from that vector alone."""
    monkeypatch.setitem(REGISTRY, "k6", None)
    indicators.register(_k_vector_row(6))
    opts = dict(step=4.0, until=4e4) if alpha == 0.0 else dict(step=0.04, until_tau=4e4, alpha=alpha)
    r0 = [15.0, 30.0, 50.0, 70.0]
    together = integrate(FIG1, r0, indicator="k6", lanes=2, **opts)
    assert (together.status == 0).all()
    start = np.eye(4)[[0, 1, 2, 3, 0, 3]]
    for i, v in enumerate(start):
        state = together.initial
        alone = propagate(state, together.params, together.sigma, together.steps, indicator="tangent",
                          aux=np.tile(v, (len(r0), 1)), lanes=1, alpha=alpha,
                          until_tau=opts.get("until_tau"))
        np.testing.assert_array_equal(together.outputs[f"fli_{i}"], alone.fli)
