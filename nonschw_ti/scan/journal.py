"""The MCAP journal of a scan: protobuf schemas built at run time, a crash-safe writer and a
reader that returns numpy arrays.

Topics (layout ``nonschw_ti.v2``, written since 0.4; every float is an exact float64, packed):

    /scan/meta       ScanMeta       the resolved spec, versions, commit, arch, threads, times, and
                                    the system: its name, its parameters', starts' and state's
                                    names and units, a section point's columns, its kernel options
    /scan/tile       ScanTile       per orbit of a tile: grid indices, the parameters, starts and
                                    axes as row-major blocks of the widths it gives, indicators,
                                    status codes, steps, w, the clock, max/final energy error
    /section/points  SectionPoints  one orbit's refined crossings, one row-major block of the
                                    columns it names (ScanMeta.section_names)
    /orbit/samples   OrbitSamples   one orbit's strided history, one row-major block of the
                                    columns it names (w, the clock, dJ, the state, FLI, MEGNO, ...)
    /scan/readings   Readings       per orbit of a map's tile with [convergence] (since 0.4): its
                                    reading at each checkpoint
    /scan/twin       HalfStep       per orbit of a map's tile with a sigma/2 twin (since 0.4): the
                                    twin's reading ([convergence] half_step), then, in messages of
                                    their own, the outputs it keeps beside (FLI maps: sup_fli)
    /scan/end        EndStates      per orbit of a map's tile (since 0.4): its state, companion,
                                    accumulators and counters at the end, to go on from
                                    (``nonschw-ti extend``; not part of the data digest)
    /scan/timing     TileTiming     wall time of a tile (not part of the dataset)

Journals of 0.1 to 0.3 have the layout ``nonschw_ti.v1`` (``journal_v1``: the paper's metric's
slots for every system); ``read_journal`` returns their messages as their v2 twins, so every
reader sees one layout and a v1 journal has the data digest of the v2 journal of the same run.

The schemas are ``FileDescriptorProto``s made in Python (no protoc step); the MCAP schema
records carry the serialized ``FileDescriptorSet``, so mcap-protobuf-support's
``DecoderFactory`` (and the rerun viewer) decode the messages without this package.

Crash safety: messages are buffered into one chunk per tile and the chunk is written and
fsynced when the tile is complete (``Journal.commit``). A file cut anywhere loses at most the
tile being written; ``read_journal(..., tolerate_truncation=True)`` returns every complete
chunk before the cut.
"""
from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import os
import pathlib
import stat
from typing import Iterable

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader
from mcap.writer import CompressionType, Writer
from mcap_protobuf.decoder import DecoderFactory
from mcap_protobuf.schema import register_schema

from .._version import __version__
from ..errors import NonschwError
from ..files import MCAP_MAGIC
from ..indicators.contract import FIRST_FREE_FIELD
from ..system.contract import get_system
from . import journal_v1, records
from .lock import is_locked
from .spec import system_name

PACKAGE = "nonschw_ti.v2"
#: The layouts a journal may have: v2 (written since 0.4) and v1 (0.1 to 0.3, read: ``journal_v1``).
PACKAGES = (journal_v1.PACKAGE, PACKAGE)
_F = descriptor_pb2.FieldDescriptorProto
_TYPES = {"double": _F.TYPE_DOUBLE, "int64": _F.TYPE_INT64, "int32": _F.TYPE_INT32,
          "string": _F.TYPE_STRING, "bool": _F.TYPE_BOOL}
_ORBIT = [("tile", "int64", False), ("orbit", "int64", False), ("panel", "int64", False), ("member", "int64", False)]

#: message name -> [(field, type, repeated)], numbered 1, 2, ... in order; ScanTile's fields are
#: numbered apart (``_SCAN_TILE``) and the indicator outputs join it from their declarations.
SCHEMAS: dict[str, list[tuple[str, str, bool]]] = {
    # v1's fields (``journal_v1``), then the system's: its name, the names and units ('' where
    # none) of its parameters, starts and state, a section point's columns, and the values of its
    # kernel options (JSON; the metric's alpha and alpha_path)
    "ScanMeta": journal_v1.SCHEMAS["ScanMeta"] + [
        ("system", "string", False), ("param_names", "string", True), ("param_units", "string", True),
        ("start_names", "string", True), ("start_units", "string", True), ("state_names", "string", True),
        ("state_units", "string", True), ("section_names", "string", True), ("kernel_options_json", "string", False),
    ],
    # one orbit's refined crossings: its first start number, and the points as one row-major
    # block (crossings x len(columns)), the columns named as ScanMeta.section_names names them
    "SectionPoints": _ORBIT + [
        ("start", "double", False), ("status", "int32", False), ("crossings", "int64", False),
        ("columns", "string", True), ("values", "double", True),
    ],
    # one orbit's strided history: row-major (rows x len(columns)), the columns the history's
    # (w, the clock, dJ, the state, fli, megno, then the newer outputs with a history column)
    "OrbitSamples": _ORBIT + [
        ("start", "double", False), ("scheme", "string", False), ("step", "double", False), ("status", "int32", False),
        ("columns", "string", True), ("values", "double", True),
    ],
    # Since 0.4, per orbit of a map's tile, row-major: state (n x state_width), the indicator's
    # companion (n x aux_width: neighbour or deviation vectors) and accumulators (n x acc_width);
    # the counters that go on with them (``api.Carry``).
    "EndStates": [
        ("tile", "int64", False), ("orbit", "int64", True), ("state_width", "int64", False),
        ("state", "double", True), ("aux_width", "int64", False), ("aux", "double", True),
        ("acc_width", "int64", False), ("acc", "double", True), ("steps", "int64", True),
        ("status", "int32", True), ("max_dj", "double", True), ("final_dj", "double", True),
    ],
    # Since 0.4, per orbit of a map's tile with [convergence]: its reading (the output ``name``)
    # at each checkpoint time (``times``, the run's clock), row-major n x len(times).
    "Readings": [
        ("tile", "int64", False), ("orbit", "int64", True), ("name", "string", False), ("times", "double", True),
        ("values", "double", True),
    ],
    # Since 0.4, per orbit of a map's tile that has a sigma/2 twin ([convergence] half_step): the
    # twin's reading (the output ``name``) at the step ``step``.
    "HalfStep": [
        ("tile", "int64", False), ("orbit", "int64", True), ("name", "string", False), ("step", "double", False),
        ("values", "double", True),
    ],
    "TileTiming": [("tile", "int64", False), ("orbits", "int64", False), ("wall_s", "double", False),
                   ("finished", "string", False), ("kernel_s", "double", False), ("worker", "string", False)],
}
#: The ScanTile fields that are not indicator outputs, with their numbers (the outputs keep theirs:
#: fli 16, lyapunov 17, megno 18, sup_fli 26, new ones from 100; ``indicators.contract.Output``).
#: Per orbit, row-major: the system's parameters (n x param_width, as ScanMeta.param_names
#: names them), its two start numbers (n x start_width) and the scanned axes' values (n x
#: axis_width, in the order of ScanMeta.axis_names). (5-15 held the slots in v1.)
_SCAN_TILE: list[tuple[str, str, bool, int]] = [
    ("tile", "int64", False, 1), ("orbit", "int64", True, 2), ("panel", "int64", True, 3),
    ("member", "int64", True, 4), ("params", "double", True, 5), ("param_width", "int64", False, 6),
    ("starts", "double", True, 7), ("start_width", "int64", False, 8), ("axes", "double", True, 9),
    ("axis_width", "int64", False, 10), ("status", "int32", True, 19), ("steps", "int64", True, 20),
    ("w", "double", True, 21), ("tau", "double", True, 22), ("max_dj", "double", True, 23),
    ("final_dj", "double", True, 24), ("crossings", "int64", True, 25),
    ("level", "int64", False, 27),  # since 0.3: the level of a refined map (scan.refine); unset (0) otherwise
]
#: Each layout's messages: (schemas, ScanTile's own fields, whether OrbitSamples holds the newer
#: outputs' history columns as fields of their own, as v1 did).
_LAYOUTS = {PACKAGE: (SCHEMAS, _SCAN_TILE, False),
            journal_v1.PACKAGE: ({**SCHEMAS, **journal_v1.SCHEMAS}, journal_v1.SCAN_TILE, True)}
TOPICS = {"/scan/meta": "ScanMeta", "/scan/tile": "ScanTile", "/section/points": "SectionPoints",
          "/orbit/samples": "OrbitSamples", "/scan/readings": "Readings", "/scan/twin": "HalfStep",
          "/scan/end": "EndStates", "/scan/timing": "TileTiming"}
DATA_TOPICS = ("/scan/tile", "/section/points", "/orbit/samples", "/scan/readings", "/scan/twin")
#: Every topic whose messages belong to one tile (committed with it, recovered with it on --resume).
TILE_TOPICS = DATA_TOPICS + ("/scan/end", "/scan/timing")
#: The library name a journal's MCAP header carries (with the package version).
LIBRARY = "nonschw-ti"


def _numbered(package: str) -> dict[str, list[tuple[str, str, bool, int]]]:
    """Every message's fields of a layout with their numbers: ScanTile's own and its outputs'
    (sorted), the others' in order."""
    from ..indicators import declared_outputs

    schemas, scan_tile, sample_outputs = _LAYOUTS[package]
    outputs = declared_outputs().values()
    tile = scan_tile + [(o.name, "double", True, o.field) for o in outputs]
    names, numbers = [f[0] for f in tile], [f[3] for f in tile]
    if len(set(names)) != len(names) or len(set(numbers)) != len(numbers):
        clash = sorted({n for n in names if names.count(n) > 1} | {str(n) for n in numbers if numbers.count(n) > 1})
        raise NonschwError(f"an indicator output cannot be stored in the journal: {', '.join(clash)} is a field "
                           f"of ScanTile already (indicators.contract.Output)")
    out = {name: [(f, t, r, i) for i, (f, t, r) in enumerate(fields, start=1)] for name, fields in schemas.items()}
    out["ScanTile"] = sorted(tile, key=lambda f: f[3])
    if sample_outputs:
        out["OrbitSamples"] += [(o.name, "double", True, o.field) for o in outputs
                                if o.history and o.name not in journal_v1.SAMPLE_FIELDS]
    return out


_MADE: dict = {}


def _made(package: str = PACKAGE) -> tuple[dict, dict]:
    """(numbered fields, protobuf classes) of a layout for the indicators registered now, made
    (and their outputs checked) once per registry: this runs for every message read or written."""
    from ..indicators import REGISTRY

    key = (package, tuple((name, id(row)) for name, row in REGISTRY.items()))
    if key not in _MADE:
        numbered = _numbered(package)
        fd = descriptor_pb2.FileDescriptorProto(name=package.replace(".", "/") + "/scan.proto", package=package,
                                                syntax="proto3")
        for msg_name, fields in numbered.items():
            m = fd.message_type.add(name=msg_name)
            for fname, ftype, repeated, number in fields:
                m.field.add(name=fname, number=number, type=_TYPES[ftype],
                            label=_F.LABEL_REPEATED if repeated else _F.LABEL_OPTIONAL)
        pool = descriptor_pool.DescriptorPool()
        pool.Add(fd)
        classes = {name: message_factory.GetMessageClass(pool.FindMessageTypeByName(f"{package}.{name}"))
                   for name in numbered}
        _MADE[key] = (numbered, classes, tuple(REGISTRY.values()))  # (the rows kept: their ids stay theirs)
    return _MADE[key][:2]


def history_order(names) -> list[str]:
    """A history's columns in the order a journal holds them: those every history has as given
    (w, the clock, dJ, the state, fli, megno), then the newer outputs' by field number."""
    from ..indicators import declared_outputs

    outputs = declared_outputs()

    def newer(c: str) -> bool:
        return c in outputs and outputs[c].field >= FIRST_FREE_FIELD

    return [c for c in names if not newer(c)] + sorted((c for c in names if newer(c)), key=lambda c: outputs[c].field)


def schemas(package: str = PACKAGE) -> dict[str, list[tuple[str, str, bool, int]]]:
    """{message: [(field, type, repeated, number)]} of a layout (default: the one written) for
    the indicators registered now (an indicator registered later joins the journals written
    after it)."""
    return _made(package)[0]


def messages(package: str = PACKAGE) -> dict:
    """{message: its protobuf class} of a layout for the indicators registered now (``schemas``)."""
    return _made(package)[1]


def package_of(msg) -> str:
    """The layout (protobuf package) of a message: ``PACKAGE`` or ``journal_v1.PACKAGE``."""
    return type(msg).DESCRIPTOR.full_name.rpartition(".")[0]


def new_message(schema: str, /, **fields):
    """A message of ``schema`` (the layout written) with fields set from numpy arrays, lists or scalars."""
    msg = messages()[schema]()
    spec = {f: (t, rep) for f, t, rep, _ in schemas()[schema]}
    for key, value in fields.items():
        ftype, repeated = spec[key]
        if repeated:
            arr = np.asarray(value)
            if ftype == "double":
                getattr(msg, key).extend(arr.astype(np.float64).tolist())
            elif ftype in ("int64", "int32"):
                getattr(msg, key).extend(arr.astype(np.int64).tolist())
            else:
                getattr(msg, key).extend([str(v) for v in value])
        elif value is not None:
            setattr(msg, key, value)
    return msg


def message_arrays(msg) -> dict:
    """A decoded message (of either layout) as a dict: repeated fields as numpy arrays (float64 /
    int64). A field that the journal's own (older) schema lacks reads as empty."""
    out = {}
    known = {f.name for f in msg.DESCRIPTOR.fields}
    for fname, ftype, repeated, _ in schemas(package_of(msg))[type(msg).DESCRIPTOR.name]:
        value = getattr(msg, fname) if fname in known else ([] if repeated else None)
        if repeated and ftype == "double":
            out[fname] = np.array(value, dtype=np.float64)
        elif repeated and ftype in ("int64", "int32"):
            out[fname] = np.array(value, dtype=np.int64)
        elif repeated:
            out[fname] = list(value)
        else:
            out[fname] = value
    return out


def system_fields(system, options: dict) -> dict:
    """ScanMeta's fields of the system a scan's orbits belong to (``System``), with the values of
    its kernel options ``options`` ({name: value})."""
    q = system.quantities or {}

    def units(names) -> list[str]:
        return [str((q.get(n) or ("", None))[1] or "") for n in names]

    return dict(system=system.name, param_names=list(system.param_names), param_units=units(system.param_names),
                start_names=list(system.start_names), start_units=units(system.start_names),
                state_names=list(system.state_names), state_units=units(system.state_names),
                section_names=list(system.section_names),
                kernel_options_json=json.dumps(options, sort_keys=True, separators=(",", ":")))


class Journal:
    """Append-only MCAP writer: one chunk per ``commit`` (a finished tile), fsynced."""

    def __init__(self, fileobj):
        self._file = fileobj
        self._writer = Writer(fileobj, chunk_size=1 << 40, compression=CompressionType.ZSTD, enable_crcs=True,
                              enable_data_crcs=True)
        self._writer.start(profile="protobuf", library=f"{LIBRARY} {__version__}")
        self._channels = {}
        for topic, name in TOPICS.items():
            schema_id = register_schema(self._writer, messages()[name])
            self._channels[topic] = self._writer.register_channel(topic=topic, message_encoding="protobuf",
                                                                  schema_id=schema_id)
        self._sequence = 0
        self.commit()

    def write(self, topic: str, message, log_time: int) -> None:
        if type(message).DESCRIPTOR.full_name != f"{PACKAGE}.{TOPICS[topic]}":
            raise ValueError(f"topic {topic} takes {PACKAGE}.{TOPICS[topic]}, not {type(message).DESCRIPTOR.full_name}")
        self._sequence += 1
        self._writer.add_message(self._channels[topic], log_time=int(log_time),
                                 data=message.SerializeToString(deterministic=True),
                                 publish_time=int(log_time), sequence=self._sequence)

    def commit(self) -> None:
        """Close the current chunk, write it out and fsync: everything so far survives a crash."""
        self._writer.flush()
        self._file.flush()
        os.fsync(self._file.fileno())

    def finish(self) -> None:
        """Write the summary and index sections and the footer (a finalised MCAP file)."""
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())


@dataclasses.dataclass
class JournalContents:
    messages: list  # [(topic, decoded message, log_time)], in the layout written (v1 upgraded)
    truncated: bool
    layout: str = PACKAGE  # the layout of the file (``PACKAGES``)


class JournalError(NonschwError):
    """A file that is not a readable scan journal (not MCAP, corrupted, foreign schema)."""


def _decode(path, data: bytes, until_end: bool) -> tuple[list, dict]:
    """Decode every message of ``data`` (records already checked): [(topic, message, log_time)]
    and the message count per channel id. ``until_end``: the bytes are a cut prefix, whose end
    is the end of the last complete record."""
    messages, per_channel = [], {}
    reader = NonSeekingReader(io.BytesIO(data), validate_crcs=True, decoder_factories=[DecoderFactory()])
    try:
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            if channel.topic not in TOPICS or schema.name.rpartition(".")[0] not in PACKAGES:
                raise JournalError(f"{path}: not a nonschw-ti scan journal (topic {channel.topic!r})")
            messages.append((channel.topic, decoded, message.log_time))
            per_channel[channel.id] = per_channel.get(channel.id, 0) + 1
    except JournalError:
        raise
    except EndOfFile:
        if not until_end:
            raise JournalError(f"{path}: corrupted MCAP data after {len(messages)} messages (EndOfFile)") from None
    except Exception as exc:  # noqa: BLE001 - mcap raises struct.error, CRC, zstd and protobuf errors
        raise JournalError(f"{path}: corrupted MCAP data after {len(messages)} messages "
                           f"({type(exc).__name__})") from None
    return messages, per_channel


def _check_against_summary(path, data: bytes, found: records.Walk, messages: list, per_channel: dict) -> None:
    """A finished journal's data must be exactly what its summary says: message counts per
    channel, the number of chunks and where each one lies."""
    facts = records.summary_facts(data, found)
    chunks = {(start, end - start) for op, start, end in found.records if op == records.CHUNK}
    if (facts.message_count != len(messages) or facts.channel_message_counts != per_channel
            or facts.chunk_count != len(chunks) or facts.chunks != chunks):
        raise JournalError(f"{path}: corrupted journal: its data ({len(messages)} messages in {len(chunks)} chunks) "
                           f"disagrees with its summary ({facts.message_count} in {facts.chunk_count})")


def read_journal(path, *, tolerate_truncation: bool = True) -> JournalContents:
    """Every message of an MCAP journal in file order, decoded, after the records are checked
    (``scan.records``).

    A file cut short by a crash yields the messages of every complete chunk before the cut and
    ``truncated=True`` (with ``tolerate_truncation=False``: ``JournalError``); a file that is not
    MCAP, not ours, or damaged anywhere (a cut is only a clean end of a prefix of valid records)
    raises ``JournalError``. A finished journal is checked against its summary.
    """
    path = os.fspath(path)
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):  # a FIFO would block open(), a device never end
            raise JournalError(f"{path}: is not a regular file")
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise JournalError(f"{path}: cannot be opened ({exc.strerror})") from None
    if data[:5] != MCAP_MAGIC[:5]:
        raise JournalError(f"{path}: not an MCAP file")
    try:
        found = records.walk(data)
    except records.RecordError as exc:
        raise JournalError(f"{path}: corrupted journal: {exc}") from None
    if found.library and not found.library.startswith(LIBRARY):
        raise JournalError(f"{path}: an MCAP file written by {found.library!r}, not a nonschw-ti scan journal")
    if found.cut and not tolerate_truncation:
        if is_locked(pathlib.Path(path)):
            raise JournalError(f"{path}: is being written by a running scan; wait for it to finish")
        raise JournalError(f"{path}: the file is truncated (a run that crashed? try --resume)")
    messages, per_channel = _decode(path, data[:found.data_end] if found.cut else data, until_end=found.cut)
    if found.finished:
        _check_against_summary(path, data, found, messages, per_channel)
    messages, layout = _upgraded(path, messages)
    return JournalContents(messages, truncated=found.cut, layout=layout)


def _upgraded(path, decoded: list) -> tuple[list, str]:
    """The messages in the layout written now, and the file's layout: a v1 journal's messages
    become their v2 twins (``journal_v1.upgrade``, by the system its stored spec names)."""
    layouts = {package_of(m) for _, m, _ in decoded}
    if layouts <= {PACKAGE}:
        return decoded, PACKAGE
    if len(layouts) > 1:
        raise JournalError(f"{path}: corrupted journal: it holds messages of two layouts ({', '.join(sorted(layouts))})")
    metas = [m for t, m, _ in decoded if t == "/scan/meta"]
    if not metas:
        return decoded, journal_v1.PACKAGE  # (no system to read them by: the readers refuse a journal without meta)
    try:
        spec = json.loads(metas[0].spec_json)
        name, n_axes = system_name(spec), len(spec["axes"])
        alpha = float((spec.get("integrator") or {}).get("alpha") or 0.0)
    except (ValueError, TypeError, KeyError, AttributeError):
        raise JournalError(f"{path}: corrupted journal: its stored spec is not a resolved spec") from None
    try:
        system = get_system(name)
    except NonschwError:
        raise JournalError(f"{path}: made for the system {name!r}, which is not registered here "
                           "(register it first: nonschw_ti.system.contract.register)") from None
    options = dict(system.kernel_options)
    if "alpha" in options:
        options["alpha"] = alpha
    extra = system_fields(system, options)
    out = []
    for topic, msg, log_time in decoded:
        schema = TOPICS[topic]
        if schema not in journal_v1.CHANGED:
            out.append((topic, messages()[schema].FromString(msg.SerializeToString()), log_time))
            continue
        try:
            fields = journal_v1.upgrade(schema, message_arrays(msg), system, n_axes, history_order)
        except journal_v1.LayoutError as exc:
            raise JournalError(f"{path}: corrupted journal: {exc}") from None
        out.append((topic, new_message(schema, **fields, **(extra if schema == "ScanMeta" else {})), log_time))
    return out, journal_v1.PACKAGE


def data_digest(messages: Iterable) -> str:
    """SHA-256 over the data messages (tiles, section points, samples), ordered by topic,
    tile and orbit: equal digests mean bit-identical datasets."""
    rows = []
    for topic, msg, _ in messages:
        if topic in DATA_TOPICS:
            orbit = getattr(msg, "orbit", 0)
            orbit = orbit if isinstance(orbit, int) else (orbit[0] if len(orbit) else -1)
            rows.append((topic, int(msg.tile), int(orbit), msg.SerializeToString(deterministic=True)))
    h = hashlib.sha256()
    for row in sorted(rows):
        h.update(row[0].encode())
        h.update(row[3])
    return h.hexdigest()
