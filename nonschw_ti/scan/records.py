"""The record layer of a journal: every MCAP record checked before any message is trusted.

An MCAP file is the magic, then records (opcode u8, length u64, body), then, when finished, the
closing magic (MCAP spec, https://mcap.dev/spec). A journal's data section holds only a Header,
Chunks (one per committed tile), their MessageIndex records and, once finished, a DataEnd
carrying the CRC-32 of the whole data section; the summary (schemas, channels, statistics,
chunk indexes, summary offsets) and the Footer follow, the Footer carrying the CRC-32 of the
summary. ``walk`` reads the records and tells three cases apart:

- **finished**: closing magic, a DataEnd whose CRC matches the data section (0, "not computed",
  in journals written by version 0.1), a Footer whose CRC
  matches the summary; the caller then checks the decoded messages against the Statistics and
  the chunk indexes;
- **cut**: a crash (SIGKILL, power loss) ended the file. Everything before the last record must
  be complete, well-formed records of the data section; the last one may be incomplete, but the
  part of it that is there must be consistent (its opcode, and the lengths inside its body that
  are present must agree with its declared length). A cut during finalisation (a DataEnd with a
  matching CRC, then part of the summary) is a cut too;
- anything else is **corruption**: an unknown opcode, a record whose inner lengths disagree with
  its length, a summary record in the data section, a CRC mismatch, a finished file whose
  footer does not point at its summary.
"""
from __future__ import annotations

import dataclasses
import struct
import zlib

from ..files import MCAP_MAGIC

MAGIC = MCAP_MAGIC  # (files.MCAP_MAGIC: the one definition)
HEADER, FOOTER, CHUNK, MESSAGE_INDEX, CHUNK_INDEX, STATISTICS, SUMMARY_OFFSET, DATA_END = (
    0x01, 0x02, 0x06, 0x07, 0x08, 0x0B, 0x0E, 0x0F)
#: Opcodes a journal's summary section may hold (schema, channel, statistics, chunk index, summary offset).
SUMMARY_OPCODES = {0x03, 0x04, STATISTICS, CHUNK_INDEX, SUMMARY_OFFSET}
_CHUNK_FIXED = 8 + 8 + 8 + 4  # message start and end time, uncompressed size and CRC
#: The compressions a journal's chunks use.
COMPRESSIONS = (b"zstd", b"")


class RecordError(ValueError):
    """The records are not those of an intact (finished or cut) journal; the text says where."""


@dataclasses.dataclass
class Walk:
    """What ``walk`` found: the records of the data section [(opcode, start, end)], where the
    complete data records end, whether the file is finished or cut, and the summary's bounds."""

    records: list
    data_end: int
    finished: bool
    cut: bool
    summary_start: int = 0
    footer_at: int = 0
    library: str = ""

    @property
    def chunk_offsets(self) -> list[int]:
        return [start for op, start, _ in self.records if op == CHUNK]


def _string_end(data: bytes, at: int, limit: int) -> int | None:
    """End of an MCAP string (u32 length + bytes) starting at ``at``, or None if it runs past ``limit``."""
    if at + 4 > limit:
        return None
    (n,) = struct.unpack_from("<I", data, at)
    return at + 4 + n if at + 4 + n <= limit else None


def _body_consistent(op: int, data: bytes, body: int, length: int) -> bool:
    """Whether the lengths inside a data-section record's body (as far as the file holds it)
    agree with its declared length."""
    avail = min(len(data), body + length)
    end = body + length
    if op == HEADER:  # profile and library strings: where both lengths are there, they fix the end
        p = _string_end(data, body, avail)
        if p is None or p + 4 > avail:
            return avail < end  # a cut inside the header (it holds no data)
        return p + 4 + struct.unpack_from("<I", data, p)[0] == end
    if op == CHUNK:
        at = body + _CHUNK_FIXED
        if at + 4 > avail:
            return avail < end
        (n,) = struct.unpack_from("<I", data, at)
        if at + 4 + n <= avail and data[at + 4:at + 4 + n] not in COMPRESSIONS:
            return False
        at += 4 + n
        if at + 8 > avail:
            return avail < end and at + 8 <= end
        (m,) = struct.unpack_from("<Q", data, at)
        return at + 8 + m == end
    if op == MESSAGE_INDEX:
        if body + 6 > avail:
            return avail < end
        (n,) = struct.unpack_from("<I", data, body + 2)
        return body + 6 + n == end and n % 16 == 0
    if op == DATA_END:
        return length == 4
    return False


def _finished_layout(data: bytes) -> tuple[int, int, int] | None:
    """(footer offset, summary start, summary CRC) of a file that ends like a finished MCAP, else None."""
    footer_at = len(data) - len(MAGIC) - 29
    if len(data) < 2 * len(MAGIC) + 29 or not data.endswith(MAGIC) or data[footer_at] != FOOTER:
        return None
    (length,) = struct.unpack_from("<Q", data, footer_at + 1)
    if length != 20:
        return None
    summary_start, _offset_start, crc = struct.unpack_from("<QQI", data, footer_at + 9)
    return footer_at, summary_start, crc


def _check_summary(data: bytes, footer_at: int, summary_start: int, crc: int) -> None:
    if not (len(MAGIC) < summary_start <= footer_at):
        raise RecordError(f"the footer points at byte {summary_start}, outside the file's summary")
    if crc == 0 or zlib.crc32(data[summary_start:footer_at + 9 + 16]) != crc:
        raise RecordError("the summary section's CRC does not match (corrupted summary or footer)")
    pos = summary_start
    while pos < footer_at:
        op, (length,) = data[pos], struct.unpack_from("<Q", data, pos + 1)
        if op not in SUMMARY_OPCODES or pos + 9 + length > footer_at:
            raise RecordError(f"bad record (opcode 0x{op:02x}) in the summary at byte {pos}")
        pos += 9 + length
    if pos != footer_at:
        raise RecordError("the summary does not end at the footer")


def walk(data: bytes) -> Walk:
    """Check the records of a journal's bytes (module doc); raises ``RecordError``."""
    if not data.startswith(MAGIC):
        raise RecordError("no MCAP magic at the start")
    finished_layout = _finished_layout(data)
    limit = finished_layout[1] if finished_layout else len(data)
    pos, records, library = len(MAGIC), [], ""
    while pos < limit:
        if pos + 9 > len(data):  # a cut inside a record's opcode or length
            after_data_end = bool(records) and records[-1][0] == DATA_END and data[pos] in SUMMARY_OPCODES
            if (data[pos] not in (HEADER, CHUNK, MESSAGE_INDEX, DATA_END) and not after_data_end) or finished_layout:
                raise RecordError(f"bad record start at byte {pos}")
            return Walk(records, pos, finished=False, cut=True, library=library)
        op, (length,) = data[pos], struct.unpack_from("<Q", data, pos + 1)
        if op not in (HEADER, CHUNK, MESSAGE_INDEX, DATA_END) or (op == HEADER) != (pos == len(MAGIC)):
            if not records or records[-1][0] != DATA_END or op not in SUMMARY_OPCODES or finished_layout:
                raise RecordError(f"unexpected record (opcode 0x{op:02x}) in the data section at byte {pos}")
            return Walk(records, pos, finished=False, cut=True, library=library)  # cut while finishing
        if not _body_consistent(op, data, pos + 9, length):
            raise RecordError(f"record (opcode 0x{op:02x}) at byte {pos} has inconsistent lengths")
        end = pos + 9 + length
        if end > limit:
            if finished_layout or end <= len(data):
                raise RecordError(f"record (opcode 0x{op:02x}) at byte {pos} runs past the data section")
            return Walk(records, pos, finished=False, cut=True, library=library)  # the cut record
        if op == HEADER:
            p = _string_end(data, pos + 9, end)
            library = data[p + 4:end].decode("utf-8", "replace")
        records.append((op, pos, end))
        if op == DATA_END:
            (data_crc,) = struct.unpack_from("<I", data, pos + 9)
            if data_crc != 0 and zlib.crc32(data[:pos]) != data_crc:  # 0: not computed (journals of 0.1)
                raise RecordError("the data section's CRC does not match (corrupted data)")
        pos = end
    if not records or records[-1][0] != DATA_END:
        if finished_layout:
            raise RecordError("a finished file whose data section does not end with its DataEnd record")
        return Walk(records, pos, finished=False, cut=True, library=library)
    if not finished_layout:
        return Walk(records, pos, finished=False, cut=True, library=library)
    footer_at, summary_start, crc = finished_layout
    _check_summary(data, footer_at, summary_start, crc)
    return Walk(records, pos, finished=True, cut=False, summary_start=summary_start, footer_at=footer_at,
                library=library)


@dataclasses.dataclass
class SummaryFacts:
    """What a finished file's summary says its data section holds."""

    message_count: int
    chunk_count: int
    channel_message_counts: dict
    chunks: set  # {(chunk start offset, chunk length)} from the chunk indexes


def summary_facts(data: bytes, found: Walk) -> SummaryFacts:
    """The Statistics and chunk indexes of a finished file (``walk`` checked the summary's CRC)."""
    pos, stats, chunks = found.summary_start, None, set()
    while pos < found.footer_at:
        op, (length,) = data[pos], struct.unpack_from("<Q", data, pos + 1)
        body = pos + 9
        if op == STATISTICS:
            message_count, = struct.unpack_from("<Q", data, body)
            chunk_count, = struct.unpack_from("<I", data, body + 8 + 2 + 4 + 4 + 4)
            at = body + 8 + 2 + 4 * 4 + 16
            (n,) = struct.unpack_from("<I", data, at)
            counts = {}
            for k in range(at + 4, at + 4 + n, 10):
                channel, count = struct.unpack_from("<HQ", data, k)
                counts[channel] = count
            stats = (message_count, chunk_count, counts)
        elif op == CHUNK_INDEX:
            start, length_ = struct.unpack_from("<QQ", data, body + 16)
            chunks.add((start, length_))
        pos = body + length
    if stats is None:
        raise RecordError("the summary holds no Statistics record")
    return SummaryFacts(stats[0], stats[1], stats[2], chunks)
