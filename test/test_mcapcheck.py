"""MCAP checksums of our bags (issue 23: a reader verifies what MCAP can verify) and the
chunk-by-chunk read of a damaged one. The oracle for the checksums is rosbags' own MCAP
reader, which checks a chunk's CRC wherever it is set (and before sealing, never could)."""
from __future__ import annotations

import struct
import zlib

import pytest

from hydraulics_hil import mcapcheck
from hydraulics_hil.bag import BagError, BagWriter, read_raw

N = 4000            # messages of ~1 kB: four chunks of rosbags' 1 MiB
PERIOD_NS = 1_000_000


def payload(k: int) -> bytes:
    return k.to_bytes(4, "little") + bytes((k * 7 + i) % 251 for i in range(996))


def write_bag(path):
    with BagWriter(path) as writer:
        writer.add_topic("/x", "std_msgs/msg/ByteMultiArray")
        for k in range(N):
            writer.write("/x", 1_000_000_000 + k * PERIOD_NS, payload(k))
    return next(path.glob("*.mcap"))


def chunk_crc_fields(data: bytes) -> list[int]:
    """The uncompressed_crc field of every Chunk record (the MCAP spec's layout), found by
    walking the records: opcode, uint64 length, content."""
    at, crcs = 8, []
    while at + 9 <= len(data):
        opcode = data[at]
        (length,) = struct.unpack_from("<Q", data, at + 1)
        if opcode == 0x06:
            crcs.append(struct.unpack_from("<I", data, at + 9 + 24)[0])
        if opcode == 0x0F:
            return crcs + [("data_end", struct.unpack_from("<I", data, at + 9)[0], zlib.crc32(data[:at]))]
        at += 9 + length
    return crcs


def test_a_bag_carries_checksums_that_rosbags_verifies(tmp_path):
    """Every chunk has a non-zero CRC, the data-section CRC is that of the bytes before
    DataEnd, rosbags reads every message back in order, and one byte changed inside a
    message makes rosbags refuse the chunk: the checksum is read, not decoration."""
    mcap = write_bag(tmp_path / "bag")
    fields = chunk_crc_fields(mcap.read_bytes())
    chunks, data_end = fields[:-1], fields[-1]
    assert len(chunks) >= 3 and all(crc != 0 for crc in chunks), fields
    assert data_end[1] == data_end[2] != 0
    back = list(read_raw(tmp_path / "bag"))
    assert [raw for *_rest, raw in back] == [payload(k) for k in range(N)]
    data = bytearray(mcap.read_bytes())
    at = data.find(payload(2500))
    data[at + 500] ^= 0x01                                 # one bit, in the middle of message 2500
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagError, match=r"(?i)checksum.*--partial"):
        list(read_raw(tmp_path / "bag"))


def test_partial_keeps_every_intact_chunk_and_says_which_span_is_missing(tmp_path):
    """A damaged chunk in the middle: --partial returns every message of the other chunks,
    in order, none of the damaged one, and names its time span; a torn tail (the file cut
    inside its last chunk) keeps the chunks before the cut."""
    mcap = write_bag(tmp_path / "bag")
    data = bytearray(mcap.read_bytes())
    at = data.find(payload(2500))
    data[at + 500] ^= 0x01
    mcap.write_bytes(bytes(data))
    skipped: list = []
    back = list(read_raw(tmp_path / "bag", partial=True, skipped=skipped))
    kept = [int.from_bytes(raw[:4], "little") for *_rest, raw in back]
    assert kept == sorted(kept) and 2500 not in kept
    lost = sorted(set(range(N)) - set(kept))
    assert lost == list(range(lost[0], lost[-1] + 1)), "only one contiguous chunk may be lost"
    assert 500 < len(lost) < 1100   # one 1 MiB chunk of ~1 kB messages
    assert all(raw == payload(k) for k, (*_rest, raw) in zip(kept, back))
    assert len(skipped) == 1 and skipped[0][1] is None and "checksum mismatch" in skipped[0][2], skipped
    span = f"{(1_000_000_000 + lost[0] * PERIOD_NS) * 1e-9:.3f}-{(1_000_000_000 + lost[-1] * PERIOD_NS) * 1e-9:.3f} s"
    assert span in skipped[0][2], (span, skipped)
    # a torn tail: the file cut in its third chunk
    cut = bytes(data[:data.find(payload(2900))])
    (tmp_path / "torn").mkdir()
    (tmp_path / "torn" / mcap.name).write_bytes(cut)
    skipped = []
    back = list(read_raw(tmp_path / "torn", partial=True, skipped=skipped))
    kept = [int.from_bytes(raw[:4], "little") for *_rest, raw in back]
    assert kept == list(range(len(kept))) and 500 < len(kept) < 2500, len(kept)
    assert any("without its DataEnd" in why for _f, _n, why in skipped), skipped


def footer_fields(data: bytes) -> tuple[int, int, int]:
    """(summary_start, summary_crc, CRC-32 of the span the spec names: from the summary
    section's start through the Footer's summary_offset_start field). The Footer is the
    last record: opcode 0x02, length 20, before the closing magic."""
    at = len(data) - 8 - 9 - 20
    assert data[at] == 0x02 and struct.unpack_from("<Q", data, at + 1)[0] == 20
    start, _offsets, crc = struct.unpack_from("<QQI", data, at + 9)
    return start, crc, zlib.crc32(data[start:at + 9 + 16])


def test_the_summary_carries_its_checksum_and_a_damaged_one_is_refused(tmp_path):
    """The Footer's summary CRC is set (rosbags writes 0) and is the spec's; one byte
    changed in the summary section (where a reader finds the chunks): a plain read refuses
    the bag naming the summary, --partial reads every message in file order and says the
    summary was damaged."""
    mcap = write_bag(tmp_path / "bag")
    data = bytearray(mcap.read_bytes())
    start, crc, expected = footer_fields(bytes(data))
    assert start > 0 and crc == expected != 0
    assert mcapcheck.salvage(mcap).summary_crc_ok is True
    data[start + 12] ^= 0x01                # inside the summary's first record
    mcap.write_bytes(bytes(data))
    assert mcapcheck.summary_crc_ok(mcap) is False and mcapcheck.salvage(mcap).summary_crc_ok is False
    with pytest.raises(BagError, match="summary section's checksum fails.*--partial"):
        list(read_raw(tmp_path / "bag"))
    skipped: list = []
    back = list(read_raw(tmp_path / "bag", partial=True, skipped=skipped))
    assert [raw for *_rest, raw in back] == [payload(k) for k in range(N)]
    assert any("summary-section checksum mismatch" in why for _f, _n, why in skipped), skipped
