"""The journal's layouts: v2 (written) holds a system under its own names and widths; the v1
journals of 0.1 to 0.3 (the regression archive) read as their v2 twins, value for value and
digest for digest.

The v1 twins of fresh runs are made here by the inverse of the slot table, written apart from
``journal_v1.upgrade`` (which reads them), so that the two are checked against each other.
"""
import json
import pathlib

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.schema import register_schema

from nonschw_ti.scan import journal, journal_v1, parse_spec, read_dataset, run_scan
from nonschw_ti.scan.journal import JournalError

DATA = pathlib.Path(__file__).resolve().parents[1] / "data"
ARCHIVE = sorted(DATA.glob("*.mcap")) + [DATA / "v0.1" / "fig06a.mcap"]

HH = """
name = "hh_layout"
description = "Henon-Heiles sections and samples at E = 1/8"
system = "henon-heiles"

[params]
E = 0.125

[integrator]
scheme = "S4"
step = 0.05
until = 200.0

[indicator]
kind = "section"
samples = 20

[section]
y0 = [-0.2, 0.1]
capacity = 200
"""


def _same(a, b) -> None:
    """Two datasets hold the same values under the same names, and the same data digest."""
    assert a.digest == b.digest
    assert sorted(a.arrays) == sorted(b.arrays)
    for k in a.arrays:
        np.testing.assert_array_equal(a.arrays[k], b.arrays[k], err_msg=k)
    for mine, theirs in ((a.sections, b.sections), (a.samples, b.samples)):
        assert sorted(mine) == sorted(theirs)
        for o in mine:
            assert sorted(mine[o]) == sorted(theirs[o])
            for k, v in mine[o].items():
                np.testing.assert_array_equal(np.asarray(v), np.asarray(theirs[o][k]), err_msg=f"{o} {k}")
    assert a.spec == b.spec and a.present.tolist() == b.present.tolist()


def _rewritten(path: pathlib.Path, out: pathlib.Path) -> pathlib.Path:
    """The journal at ``path`` written again by the journal writer from what the reader returns."""
    with open(out, "wb") as fh:
        j = journal.Journal(fh)
        for topic, msg, t in journal.read_journal(path).messages:
            j.write(topic, msg, t)
        j.commit()
        j.finish()
    return out


@pytest.mark.parametrize("path", ARCHIVE, ids=[str(p.relative_to(DATA)) for p in ARCHIVE])
def test_the_archive_is_v1_and_its_v2_twin_holds_the_same_values(path, tmp_path):
    contents = journal.read_journal(path)
    assert contents.layout == journal_v1.PACKAGE
    assert {journal.package_of(m) for _, m, _ in contents.messages} == {journal.PACKAGE}
    twin = _rewritten(path, tmp_path / path.name)
    assert journal.read_journal(twin).layout == journal.PACKAGE
    _same(read_dataset(path), read_dataset(twin))
    meta = read_dataset(twin).meta
    assert meta["system"] == "deformed-schwarzschild" and meta["param_names"] == ["E", "L", "Q", "k0", "k1", "k2", "k3"]
    assert meta["param_units"][:3] == ["1", "M", "1/M"] and meta["start_names"] == ["r0", "pr0"]


def _v1_message(topic: str, msg, system, axes: list):
    """The v1 message of a v2 one: the slot table applied by hand (zeros in the unused parameter
    slots, as v1 wrote them)."""
    d = journal.message_arrays(msg)
    name = journal.TOPICS[topic]
    cls = journal.messages(journal_v1.PACKAGE)[name]
    fields = {k: v for k, v in d.items() if k in {f.name for f in cls.DESCRIPTOR.fields}}
    if name == "ScanTile":
        n = d["orbit"].size
        params = d["params"].reshape(n, d["param_width"])
        starts = d["starts"].reshape(n, d["start_width"])
        for j, slot in enumerate(journal_v1.PARAM_SLOTS):
            fields[slot] = params[:, j] if j < params.shape[1] else np.zeros(n)
        fields.update(r0=starts[:, 0], pr0=starts[:, 1])
        named = {**dict(zip(system.param_names, params.T)), **dict(zip(system.start_names, starts.T))}
        for j, slot in enumerate(("axis0", "axis1")):
            fields[slot] = named[axes[j]] if j < len(axes) else np.zeros(0)
    elif name in ("SectionPoints", "OrbitSamples"):
        columns = list(d["columns"])
        rows = d["values"].reshape(-1, len(columns))
        slot = {**dict(zip(system.section_names, journal_v1.SECTION_FIELDS.values()))} if name == "SectionPoints" \
            else {**dict(zip(system.state_names, journal_v1.STATE_SLOTS)), "dJ": "dj"}
        fields.update({slot.get(c, c): rows[:, j] for j, c in enumerate(columns)}, r0=d["start"])
    m = cls()
    for k, v in fields.items():
        if v is None:
            continue
        if isinstance(v, (np.ndarray, list)):
            getattr(m, k).extend(np.asarray(v).tolist() if isinstance(v, np.ndarray) else v)
        else:
            setattr(m, k, v)
    return m


def _write_v1(path: pathlib.Path, out: pathlib.Path) -> pathlib.Path:
    """A v1 journal of the same run as the v2 journal at ``path`` (as 0.3 wrote it: one chunk per tile)."""
    ds = read_dataset(path)
    axes = [a["name"] for a in ds.spec["axes"]]
    classes = journal.messages(journal_v1.PACKAGE)
    with open(out, "wb") as fh:
        w = Writer(fh, chunk_size=1 << 40, compression=CompressionType.ZSTD)
        w.start(profile="protobuf", library="nonschw-ti 0.3.0")
        channels = {topic: w.register_channel(topic=topic, message_encoding="protobuf",
                                              schema_id=register_schema(w, classes[name]))
                    for topic, name in journal.TOPICS.items()}
        for k, (topic, msg, t) in enumerate(journal.read_journal(path).messages):
            data = _v1_message(topic, msg, ds.system, axes).SerializeToString(deterministic=True)
            w.add_message(channels[topic], log_time=t, data=data, publish_time=t, sequence=k + 1)
        w.finish()
    return out


@pytest.fixture(scope="module")
def hh(tmp_path_factory):
    return run_scan(parse_spec(HH), tmp_path_factory.mktemp("hh_layout"), tile_size=1, show_progress=False).mcap


def test_a_v1_journal_of_another_system_reads_as_its_v2_twin(hh, tmp_path):
    old = _write_v1(hh, tmp_path / "hh_v1.mcap")
    assert journal.read_journal(old).layout == journal_v1.PACKAGE
    assert journal.read_journal(hh).layout == journal.PACKAGE
    a, b = read_dataset(hh), read_dataset(old)
    _same(a, b)
    # the system's names, not the metric's slots
    assert {"E", "y0", "py0"} <= set(a.arrays) and not {"L", "Q", "r0", "pr0"} & set(a.arrays)
    assert sorted(a.params) == ["E"] and list(a.starts) == ["y0", "py0"] and a.clock == "t"
    np.testing.assert_array_equal(a.y0, [-0.2, 0.1])
    assert list(a.sections[0])[:7] == list(a.system.section_names) == ["y", "p_y", "w", "t", "dJ", "x", "p_x"]
    assert list(a.samples[1])[:9] == ["w", "t", "dJ", "x", "y", "p_x", "p_y", "fli", "megno"]
    assert a.samples[1]["y0"] == 0.1 and a.samples[1]["y"][0] == 0.1


def test_a_v2_journal_decodes_without_the_package_under_the_systems_names(hh):
    found: dict = {}
    with open(hh, "rb") as fh:
        for schema, channel, _m, msg in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            assert schema.name.startswith("nonschw_ti.v2.")
            found.setdefault(channel.topic, []).append(msg)
    meta = found["/scan/meta"][-1]
    assert meta.system == "henon-heiles" and list(meta.param_names) == ["E"] and list(meta.start_names) == ["y0", "py0"]
    assert list(meta.state_names) == ["x", "y", "p_x", "p_y", "t"] and json.loads(meta.kernel_options_json) == {}
    tile = found["/scan/tile"][0]
    assert tile.param_width == 1 and list(tile.params) == [0.125] and tile.start_width == 2 and tile.axis_width == 0
    points = found["/section/points"][0]
    rows = np.array(points.values).reshape(-1, len(points.columns))
    assert list(points.columns) == list(meta.section_names) and rows.shape[0] == points.crossings > 10
    np.testing.assert_allclose(rows[:, list(points.columns).index("x")], 0.0, atol=1e-9)  # on the plane x = 0


def test_a_journal_of_two_layouts_is_refused(hh, tmp_path):
    old = _write_v1(hh, tmp_path / "hh_v1.mcap")
    mixed = tmp_path / "mixed.mcap"
    classes = journal.messages(journal_v1.PACKAGE)
    with open(mixed, "wb") as fh:
        w = Writer(fh, chunk_size=1 << 40, compression=CompressionType.ZSTD)
        w.start(profile="protobuf", library="nonschw-ti 0.4.0")
        v1 = {t: w.register_channel(topic=t, message_encoding="protobuf", schema_id=register_schema(w, classes[n]))
              for t, n in journal.TOPICS.items() if t == "/scan/meta"}
        v2 = {t: w.register_channel(topic=t, message_encoding="protobuf",
                                    schema_id=register_schema(w, journal.messages()[n]))
              for t, n in journal.TOPICS.items() if t != "/scan/meta"}
        with open(old, "rb") as src:
            old_meta = next(m for _s, c, m in make_reader(src).iter_messages() if c.topic == "/scan/meta")
        w.add_message(v1["/scan/meta"], log_time=0, data=old_meta.data, publish_time=0)
        for topic, msg, t in journal.read_journal(hh).messages:
            if topic != "/scan/meta":
                w.add_message(v2[topic], log_time=t, data=msg.SerializeToString(), publish_time=t)
        w.finish()
    with pytest.raises(JournalError, match="two layouts"):
        journal.read_journal(mixed)


def test_a_cut_v1_journal_resumes_as_v2_to_the_archives_digest(tmp_path):
    # the tiles kept from the v1 file are written on as their v2 twins; the run ends where the
    # archive's did, bit for bit (in the archive's environment; elsewhere by its recomputed twin)
    from nonschw_ti.scan import records, spec_from_meta

    archive = DATA / "map_Q_k0.mcap"
    stored = read_dataset(archive)
    data = archive.read_bytes()
    chunks = records.walk(data).chunk_offsets
    cut = tmp_path / "map_Q_k0.mcap"
    cut.write_bytes(data[:chunks[3] + 40])  # tiles 0 and 1 complete, tile 2 cut
    assert journal.read_journal(cut).truncated and journal.read_journal(cut).layout == journal_v1.PACKAGE
    spec = spec_from_meta(stored.meta)
    whole = read_dataset(run_scan(spec, tmp_path / "whole", tile_size=8, show_progress=False).mcap)
    out = run_scan(spec, tmp_path, tile_size=8, resume=True, show_progress=False)
    resumed = read_dataset(out.mcap)
    assert journal.read_journal(out.mcap).layout == journal.PACKAGE and resumed.complete
    _same(resumed, whole)
    assert resumed.meta["resumed"] == 1 and sorted(stored.tiles) == resumed.tiles
