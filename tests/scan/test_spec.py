"""Scan spec parsing: every shipped spec loads; bad specs fail with one clear line."""

import numpy as np
import pytest

from conftest import fig6a_spec
from nonschw_ti.scan import SpecError, load_spec, parse_spec, shipped_specs_dir

SPECS = sorted(shipped_specs_dir().glob("*.toml"))

GOOD = fig6a_spec("2e6", name="t", num=141, quick_until="2e5", quick_num="num = [29]\n")


@pytest.mark.parametrize("path", SPECS, ids=[p.stem for p in SPECS])
def test_every_shipped_spec_loads_with_every_preset(path):
    spec = load_spec(path)
    assert spec.name == path.stem
    assert spec.description
    assert "quick" in spec.presets
    for preset in spec.presets:
        s = load_spec(path, preset)
        assert s.n_orbits >= 1
        params, r0, pr0, panel, member = s.orbit_table()
        assert params.shape == (s.n_orbits, 7) and r0.shape == (s.n_orbits,)
        assert np.all(np.isfinite(params)) and np.all(np.isfinite(r0))


def test_shipped_specs_cover_every_paper_figure():
    names = {p.stem for p in SPECS}
    for fig in range(1, 15):
        assert any(n.startswith(f"fig{fig:02d}") for n in names), fig
    maps = [load_spec(p, "full") for p in SPECS if load_spec(p).kind == "fli" and len(load_spec(p).axes) == 2
            and load_spec(p).system == "deformed-schwarzschild"]
    assert len(maps) >= 3
    assert all(m.grid_shape == (256, 256) for m in maps)
    benchmark = load_spec(shipped_specs_dir() / "henon_heiles_sali.toml", "full")  # (Gerlach & Skokos 2011's grid)
    assert benchmark.system == "henon-heiles" and benchmark.grid_shape == (400, 400) and benchmark.method == "sali"
    assert {tuple(a.name for a in m.axes) for m in maps} >= {("Q", "k0"), ("k1", "k2"), ("r0", "pr0")}


def test_good_spec_and_preset():
    spec = parse_spec(GOOD)
    assert spec.grid_shape == (141,) and spec.until == 2e6
    quick = parse_spec(GOOD, preset="quick")
    assert quick.grid_shape == (29,) and quick.until == 2e5
    assert quick.axes[0].values[0] == 5e-4 and quick.axes[0].values[-1] == 1.2e-3
    assert spec.digest() != quick.digest() and spec.digest() == parse_spec(GOOD).digest()


@pytest.mark.parametrize("change,needle", [
    (("step = 4.0", "stepp = 4.0"), "unknown key 'integrator.stepp' (did you mean 'step'?)"),
    (("[indicator]", "[indikator]"), "unknown key 'indikator' (did you mean 'indicator'?)"),
    (("step = 4.0", "step = \"four\""), "integrator.step = 'four' must be a number"),
    (("num = 141", "num = 0"), "num = 0 leaves the axis empty"),
    (("start = 5e-4\nstop = 1.2e-3\nnum = 141", "values = []"), "values is empty"),
    (("num = 141", "num = 141\n[[axes]]\nname = \"k0\"\nvalues = [1]\n[[axes]]\nname = \"k1\"\nvalues = [1]\n"
                   "[[axes]]\nname = \"k2\"\nvalues = [1]"), "4 axes given; a scan has at most 2"),
    (("k3 = 1.0", "k3 = -30.0"), "invalid deformation"),
    (("name = \"Q\"", "name = \"q\""), "axes[0].name = 'q' is not one of"),
    (("kind = \"fli\"", "kind = \"fly\""), "indicator.kind = 'fly' is not one of fli, section, orbit, two-particle, "
                                          "tangent, sali, gali, spectrum, rem (did you mean 'fli'?)"),
    (("method = \"two-particle\"", "method = \"salli\""), "indicator.method = 'salli' is not one of two-particle, "
                                                         "tangent, sali, gali, spectrum, rem (did you mean 'sali'?)"),
    (("kind = \"fli\"", "kind = \"sali\""), "indicator.kind = 'sali' maps method 'sali', but indicator.method = "
                                           "'two-particle'"),
    (("method = \"two-particle\"", "method = \"spectrum\""), "indicator.method = 'spectrum' has no reading"),
    (("method = \"two-particle\"", "method = \"spectrum\"\nstop_at_threshold = true"), "has no reading"),
    (("scheme = \"S4\"", "scheme = \"S5\""), "unknown scheme 'S5'"),
    (("until = 2e6", "until = -1"), "integrator.until = -1.0 must be > 0"),
    (("num = [29]", "num = [29, 3]"), "must list one count per axis"),
    (("E = 0.9915", "E = 0.9915\nE = 1"), "not valid TOML"),
])
def test_bad_specs_fail_with_one_line(change, needle):
    text = GOOD.replace(*change)
    assert text != GOOD
    preset = "quick" if "num = [29, 3]" in text else None
    with pytest.raises(SpecError) as info:
        parse_spec(text, "bad.toml", preset)
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("bad.toml: ") and needle in msg, msg


def test_unknown_preset_and_missing_file(tmp_path):
    with pytest.raises(SpecError, match="unknown preset 'quik' \\(did you mean 'quick'\\?\\)"):
        parse_spec(GOOD, "x.toml", "quik")
    with pytest.raises(SpecError, match="no such spec file"):
        load_spec(tmp_path / "none.toml")
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(SpecError, match="cannot be read|not valid TOML"):
        load_spec(tmp_path / "bin.toml")


def test_section_spec_orbit_table():
    text = GOOD.replace('kind = "fli"', 'kind = "section"').replace(
        'start = 5e-4\nstop = 1.2e-3\nnum = 141', 'values = [5e-4, 8e-4, 1e-3]') + "[section]\nr0 = [20.0, 40.0]\n"
    text = text.replace("num = [29]", "r0 = [30.0]")
    spec = parse_spec(text)
    params, r0, _, panel, member = spec.orbit_table()
    assert spec.n_orbits == 6 and list(r0) == [20, 40] * 3 and list(panel) == [0, 0, 1, 1, 2, 2]
    assert list(params[:, 2]) == [5e-4, 5e-4, 8e-4, 8e-4, 1e-3, 1e-3]
    assert parse_spec(text, preset="quick").section_r0 == ((30.0,),) * 3
    per_panel = text.replace("r0 = [20.0, 40.0]", "r0 = [[20.0, 40.0], [21.0, 41.0], [22.0, 42.0]]")
    _, r0, _, _, _ = parse_spec(per_panel).orbit_table()
    assert list(r0) == [20, 40, 21, 41, 22, 42]
    with pytest.raises(SpecError, match="gives 2 lists of orbits for 3 panels"):
        parse_spec(text.replace("r0 = [20.0, 40.0]", "r0 = [[20.0], [21.0]]"))


def test_alpha_and_until_tau():
    # (every preset is checked too: the quick preset must also give its span in proper time)
    text = GOOD.replace("until = 2e6", "until_tau = 2e6\nalpha = 1.5").replace("until = 2e5", "until_tau = 2e5")
    spec = parse_spec(text)
    with pytest.raises(SpecError, match="presets|exactly one of until"):
        parse_spec(GOOD.replace("until = 2e6", "until_tau = 2e6\nalpha = 1.5"))
    assert spec.until is None and spec.until_tau == 2e6 and spec.alpha == 1.5
    assert spec.digest() != parse_spec(GOOD).digest()
    assert parse_spec(GOOD).resolved()["integrator"].keys() == {"scheme", "step", "until", "fused", "variants"}
    with pytest.raises(SpecError, match="exactly one of until"):
        parse_spec(GOOD.replace("until = 2e6", "until = 2e6\nuntil_tau = 1e6"))
    with pytest.raises(SpecError, match="exactly one of until"):
        parse_spec(GOOD.replace("until = 2e6", "").replace("until = 2e5", ""))
    with pytest.raises(SpecError, match="alpha = 9.0 must lie in"):
        parse_spec(GOOD.replace("until = 2e6", "until = 2e6\nalpha = 9"))


def test_dense_maps_use_alpha_three_halves_and_proper_time():
    for name in ("map_Q_k0", "map_k1_k2", "map_r0_pr0"):
        spec = load_spec(shipped_specs_dir() / f"{name}.toml", "full")
        assert spec.alpha == 1.5 and spec.until_tau == 2e6 and spec.until is None
        assert "alpha = 3/2" in spec.description
    for path in SPECS:
        if path.stem.startswith("fig"):
            assert load_spec(path).alpha == 0.0 and load_spec(path).until_tau is None
