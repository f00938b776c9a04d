"""Checksums of the MCAP files of our bags, and a chunk-by-chunk salvage of a damaged one.

rosbags (the bag library) writes MCAP with every checksum field zero ("not computed")
and, reading, checks a chunk's CRC only where it is not zero, failing the whole file at
the first bad chunk. So:

- :func:`seal` fills in, after rosbags closed a file, each chunk's ``uncompressed_crc``
  (CRC-32 of the chunk's records), the DataEnd record's ``data_section_crc`` (CRC-32
  of every byte before the DataEnd record, the magic included) and the Footer's
  ``summary_crc`` (CRC-32 from the start of the summary section through the Footer's
  ``summary_offset_start`` field): rosbags' reader then refuses a chunk whose bytes
  changed, and a damaged summary (its chunk index: where the reader looks) is known;
- :func:`salvage` reads a damaged file chunk by chunk: the messages of every chunk whose
  CRC holds (or that has none) are kept, a chunk whose CRC fails or whose records do not
  parse is left out whole and reported with its time span, and a torn tail (a recorder
  killed mid-write) ends the read.

Record layout from the MCAP specification (https://mcap.dev/spec): magic
``\\x89MCAP0\\r\\n``; each record an opcode (uint8), a length (uint64 LE) and its content;
Chunk (0x06): message_start_time, message_end_time, uncompressed_size (uint64),
uncompressed_crc (uint32), compression (uint32-prefixed string), records (uint64-prefixed);
Channel (0x04): id (uint16), schema_id (uint16), topic (string), ...; Schema (0x03): id
(uint16), name (string), ...; Message (0x05): channel_id (uint16), sequence (uint32),
log_time, publish_time (uint64), data; DataEnd (0x0F): data_section_crc (uint32);
Footer (0x02, the last record, before the closing magic): summary_start,
summary_offset_start (uint64), summary_crc (uint32).
No ROS import: a file in, numbers out.
"""
from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

MAGIC = b"\x89MCAP0\r\n"
OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_DATA_END = 0x02, 0x03, 0x04, 0x05, 0x06, 0x0F
FOOTER_CONTENT = 8 + 8 + 4         # summary_start, summary_offset_start, summary_crc
_CHUNK_CRC_AT = 8 + 8 + 8          # within a chunk's content: after the two times and the size


class McapDamage(Exception):
    """A file that is not an MCAP file of the kind rosbags writes (bad magic, a record
    running past the end where that cannot be a torn tail)."""


def _records(data: bytes | memoryview, start: int, end: int) -> Iterator[tuple[int, int, int, int]]:
    """``(opcode, record start, content start, content end)`` of the records in
    ``data[start:end]``; stops at a record that runs past ``end`` (a torn tail)."""
    at = start
    while at + 9 <= end:
        opcode = data[at]
        (length,) = struct.unpack_from("<Q", data, at + 1)
        content = at + 9
        if content + length > end:
            return
        yield opcode, at, content, content + length
        at = content + length


def _string(data, at: int) -> tuple[str, int]:
    (size,) = struct.unpack_from("<I", data, at)
    return bytes(data[at + 4:at + 4 + size]).decode("utf-8"), at + 4 + size


@dataclass
class Chunk:
    start_ns: int
    end_ns: int
    crc: int
    compression: str
    records: bytes
    ok: bool = True
    reason: str = ""


def _chunk(data, content: int, end: int) -> Chunk:
    start_ns, end_ns, size, crc = struct.unpack_from("<QQQI", data, content)
    compression, at = _string(data, content + 28)
    (records_len,) = struct.unpack_from("<Q", data, at)
    records = bytes(data[at + 8:at + 8 + records_len])
    if at + 8 + records_len > end:
        raise McapDamage("a chunk's records run past its record")
    chunk = Chunk(start_ns, end_ns, crc, compression, records)
    if compression:
        chunk.ok, chunk.reason = False, f"compressed chunk ({compression!r}): not read here"
    elif len(records) != size:
        chunk.ok, chunk.reason = False, f"chunk size {len(records)} B, its header says {size} B"
    elif crc and zlib.crc32(records) != crc:
        chunk.ok, chunk.reason = False, "chunk checksum mismatch"
    return chunk


def seal(path: str | Path) -> int:
    """Fill in the chunk CRCs and the data-section CRC of an MCAP file rosbags wrote
    (uncompressed chunks; a compressed one keeps CRC 0). Returns the number of chunks
    sealed. Raises McapDamage for a file that is not such an MCAP file."""
    path = Path(path)
    data = bytearray(path.read_bytes())
    if not data.startswith(MAGIC):
        raise McapDamage(f"{path}: not an MCAP file")
    patches: list[tuple[int, int]] = []    # (offset, CRC): 4-byte fields written in place
    sealed = 0
    for opcode, at, content, end in _records(data, len(MAGIC), len(data)):
        if opcode == OP_CHUNK:
            chunk = _chunk(data, content, end)
            if not chunk.compression:
                patches.append((content + _CHUNK_CRC_AT, zlib.crc32(chunk.records)))
                struct.pack_into("<I", data, content + _CHUNK_CRC_AT, patches[-1][1])
                sealed += 1
        elif opcode == OP_DATA_END:
            patches.append((content, zlib.crc32(data[:at])))   # (over the chunks as sealed above)
            break
    summary = _summary_span(data)
    if summary is not None:
        patches.append((summary[1], zlib.crc32(data[summary[0]:summary[1]])))
    with open(path, "r+b") as stream:   # the file's size and layout do not change
        for offset, crc in patches:
            stream.seek(offset)
            stream.write(struct.pack("<I", crc))
    return sealed


def _summary_span(data) -> tuple[int, int] | None:
    """(start, end) of the bytes the Footer's ``summary_crc`` covers (the summary section
    through the Footer's ``summary_offset_start``; ``end`` is where the CRC field is), or
    None: no footer at the end, or no summary section."""
    at = len(data) - len(MAGIC) - 9 - FOOTER_CONTENT
    if at < len(MAGIC) or data[at] != OP_FOOTER or struct.unpack_from("<Q", data, at + 1)[0] != FOOTER_CONTENT \
            or bytes(data[len(data) - len(MAGIC):]) != MAGIC:
        return None
    (start,) = struct.unpack_from("<Q", data, at + 9)
    end = at + 9 + 16
    return (start, end) if 0 < start < at else None


def summary_crc_ok(path: str | Path) -> bool | None:
    """Whether the Footer's ``summary_crc`` holds, reading only the file's tail (the summary
    section is small: schemas, channels, chunk index, statistics); None: no footer, no
    summary section, or a CRC of zero (not computed)."""
    with open(path, "rb") as stream:
        stream.seek(0, 2)
        size = stream.tell()
        tail = len(MAGIC) + 9 + FOOTER_CONTENT
        if size < len(MAGIC) + tail:
            return None
        stream.seek(size - tail)
        footer = stream.read(tail)
        if footer[0] != OP_FOOTER or footer[-len(MAGIC):] != MAGIC:
            return None
        start, _offsets, crc = struct.unpack_from("<QQI", footer, 9)
        if crc == 0 or not 0 < start < size - tail:
            return None
        stream.seek(start)
        return zlib.crc32(stream.read(size - tail + 9 + 16 - start)) == crc


@dataclass
class Salvage:
    """What :func:`salvage` read: the messages kept (topic, msgtype, log time [ns], CDR
    bytes), and each chunk left out as (start [s], end [s], reason)."""
    messages: list[tuple[str, str, int, bytes]] = field(default_factory=list)
    lost_chunks: list[tuple[float, float, str]] = field(default_factory=list)
    torn_tail: bool = False
    data_crc_ok: bool | None = None     # None: no DataEnd record, or its CRC is zero
    summary_crc_ok: bool | None = None  # None: no footer or summary section, or its CRC is zero


def salvage(path: str | Path, topics: list[str] | None = None) -> Salvage:
    """Read every intact chunk of an MCAP file (see the module's docstring)."""
    path = Path(path)
    data = memoryview(path.read_bytes())
    if not bytes(data[:len(MAGIC)]) == MAGIC:
        raise McapDamage(f"{path}: not an MCAP file")
    out = Salvage()
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, int]] = {}
    end_of_records = len(MAGIC)

    def records_of(buffer, start: int, end: int, kept: list) -> None:
        for opcode, _at, content, stop in _records(buffer, start, end):
            if opcode == OP_SCHEMA:
                (schema_id,) = struct.unpack_from("<H", buffer, content)
                schemas[schema_id], _ = _string(buffer, content + 2)
            elif opcode == OP_CHANNEL:
                channel_id, schema_id = struct.unpack_from("<HH", buffer, content)
                topic, _ = _string(buffer, content + 4)
                channels[channel_id] = (topic, schema_id)
            elif opcode == OP_MESSAGE:
                channel_id, _sequence, log_time, _publish = struct.unpack_from("<HIQQ", buffer, content)
                topic, schema_id = channels[channel_id]     # KeyError: a message of no known channel
                if topics is None or topic in topics:
                    kept.append((topic, schemas.get(schema_id, ""), log_time, bytes(buffer[content + 22:stop])))

    for opcode, at, content, end in _records(data, len(MAGIC), len(data)):
        end_of_records = end
        if opcode == OP_CHUNK:
            try:
                chunk = _chunk(data, content, end)
            except (McapDamage, struct.error, UnicodeDecodeError) as error:
                out.lost_chunks.append((float("nan"), float("nan"), f"chunk header unreadable: {error}"))
                continue
            if chunk.ok:
                kept: list = []
                try:
                    records_of(chunk.records, 0, len(chunk.records), kept)
                except (KeyError, struct.error, UnicodeDecodeError) as error:
                    chunk.ok, chunk.reason = False, f"records do not parse ({type(error).__name__}: {error})"
                else:
                    out.messages += sorted(kept, key=lambda m: m[2])
            if not chunk.ok:
                out.lost_chunks.append((chunk.start_ns * 1e-9, chunk.end_ns * 1e-9, chunk.reason))
        elif opcode in (OP_SCHEMA, OP_CHANNEL):
            try:
                records_of(data, at, end, [])
            except (struct.error, UnicodeDecodeError):
                pass
        elif opcode == OP_DATA_END:
            (crc,) = struct.unpack_from("<I", data, content)
            out.data_crc_ok = None if crc == 0 else zlib.crc32(data[:at]) == crc
            break
    else:
        out.torn_tail = True   # no DataEnd record: the writer never closed the file
    summary = _summary_span(data)
    if summary is not None:
        (crc,) = struct.unpack_from("<I", data, summary[1])
        out.summary_crc_ok = None if crc == 0 else zlib.crc32(data[summary[0]:summary[1]]) == crc
    return out
