"""rosbag2 bags through rosbags (no ROS needed): writing raw CDR messages as
received, and reading them back. Bags are version 9 with Jazzy type hashes, so
``ros2 bag info`` / ``ros2 bag play`` on a full install read them.

A *split* recording (:class:`SplitBagWriter`) is a directory of complete bags
``part_0000``, ``part_0001`` ...: each part is closed (index and metadata
written) when it reaches its duration or size, so a recorder killed with
SIGKILL loses at most the part it was writing. :func:`read_raw` reads a single
bag or a split recording alike."""
from __future__ import annotations

from pathlib import Path

from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from hydraulics_hil import mcapcheck

STORAGE = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}


class BagError(Exception):
    """A bag cannot be written or read; the message names the path and the reason."""


class BagWriter:
    """Write raw (CDR) messages to a new rosbag2 bag.

    Args:
        path: bag directory; it must not exist (a recording is never overwritten).
        storage: ``mcap`` (default) or ``sqlite3``.

    Raises:
        BagError: the path exists, or the storage is unknown.
    """

    def __init__(self, path: str | Path, storage: str = "mcap") -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path} exists: refusing to overwrite a recording (choose another name)")
        if storage not in STORAGE:
            raise BagError(f"storage must be one of {sorted(STORAGE)}, not {storage!r}")
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.writer = Writer(self.path, version=9, storage_plugin=STORAGE[storage])
        self.connections: dict[str, object] = {}
        self.count = 0

    def __enter__(self) -> BagWriter:
        self.writer.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Declare ``topic`` with its ROS type, e.g. ``sensor_msgs/msg/JointState``."""
        if msgtype not in self.typestore.types:
            raise BagError(f"{self.path}: type {msgtype} of {topic} is not a Jazzy standard type")
        self.connections[topic] = self.writer.add_connection(topic, msgtype, typestore=self.typestore)

    def write(self, topic: str, timestamp_ns: int, raw: bytes) -> None:
        self.writer.write(self.connections[topic], timestamp_ns, raw)
        self.count += 1

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
            # rosbags leaves every MCAP checksum zero: fill them in, so that a chunk whose
            # bytes change is refused on reading (rosbags checks a chunk CRC that is set)
            for file in sorted(self.path.glob("*.mcap")):
                mcapcheck.seal(file)


PART = "part_{:04d}"


class SplitBagWriter:
    """Write raw messages to a split recording: a directory of complete bags, a new
    part every ``max_duration_s`` (of message time) or ``max_bytes`` (of payload),
    whichever comes first (0 = no limit).

    Raises:
        BagError: as :class:`BagWriter`.
    """

    def __init__(self, path: str | Path, storage: str = "mcap", max_duration_s: float = 0.0,
                 max_bytes: int = 0) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path} exists: refusing to overwrite a recording (choose another name)")
        if storage not in STORAGE:
            raise BagError(f"storage must be one of {sorted(STORAGE)}, not {storage!r}")
        self.path.mkdir(parents=True)
        self.storage, self.max_ns, self.max_bytes = storage, int(max_duration_s * 1e9), int(max_bytes)
        self.topics: dict[str, str] = {}
        self.part: BagWriter | None = None
        self.parts = 0
        self.count = 0
        self._start_ns = 0
        self._bytes = 0

    def __enter__(self) -> SplitBagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def add_topic(self, topic: str, msgtype: str) -> None:
        self.topics[topic] = msgtype
        if self.part is not None:
            self.part.add_topic(topic, msgtype)

    def _roll(self, timestamp_ns: int) -> None:
        if self.part is not None:
            self.part.close()
        self.part = BagWriter(self.path / PART.format(self.parts), self.storage)
        self.part.writer.open()
        for topic, msgtype in self.topics.items():
            self.part.add_topic(topic, msgtype)
        self.parts += 1
        self._start_ns, self._bytes = timestamp_ns, 0

    def write(self, topic: str, timestamp_ns: int, raw: bytes) -> None:
        if (self.part is None or (self.max_ns and timestamp_ns - self._start_ns >= self.max_ns)
                or (self.max_bytes and self._bytes >= self.max_bytes)):
            self._roll(timestamp_ns)
        self.part.write(topic, timestamp_ns, raw)
        self._bytes += len(raw)
        self.count += 1

    def close(self) -> None:
        if self.part is None:   # nothing was written: still leave a readable (empty) bag
            self._roll(0)
        self.part.close()


def bag_parts(path: str | Path) -> list[Path]:
    """The bags of a recording: ``[path]`` for a single bag, the parts of a split one."""
    path = Path(path)
    if (path / "metadata.yaml").exists() or not path.is_dir():
        return [path]
    parts = sorted(p for p in path.iterdir() if p.is_dir() and p.name.startswith("part_"))
    return parts or [path]


def read_raw(path: str | Path, topics: list[str] | None = None, partial: bool = False, skipped: list | None = None):
    """Yield ``(topic, msgtype, timestamp_ns, raw)`` of a bag or a split recording, in
    time order.

    Args:
        partial: play what is readable: an MCAP part is read chunk by chunk
            (:func:`hydraulics_hil.mcapcheck.salvage`): the messages of every intact chunk
            are kept, and each chunk left out (its checksum fails, its records do not
            parse) goes to ``skipped`` as ``(file, None, reason with its time span)``; a
            part that cannot be read at all (a sqlite3 part, a file that is not MCAP) or
            the torn tail of one a killed recorder was writing is skipped from where the
            damage is, as ``(file, messages read, reason)``; nothing raises.

    Raises:
        BagError: the bag is missing or unreadable, or a chunk's checksum fails (without
            ``partial``); the message names the file and the position.
    """
    for part in bag_parts(path):
        if partial:
            files = sorted(Path(part).glob("*.mcap")) if Path(part).is_dir() else []
            if len(files) == 1:
                yield from _salvaged(part, files[0], topics, skipped)
                continue
        count = 0
        if not partial:
            files = sorted(Path(part).glob("*.mcap")) if Path(part).is_dir() else []
            if len(files) == 1 and mcapcheck.summary_crc_ok(files[0]) is False:
                raise BagError(f"cannot read bag {part}: the summary section's checksum fails (its chunk index "
                               f"is damaged; --partial reads the chunks in file order without it)")
        try:
            with Reader(part) as reader:
                connections = [c for c in reader.connections if topics is None or c.topic in topics]
                for connection, timestamp, raw in reader.messages(connections=connections):
                    count += 1
                    yield connection.topic, connection.msgtype, timestamp, bytes(raw)
        except Exception as error:  # rosbags raises several types; name the bag, the position, the reason
            where = f"{part}" + (f" after message {count}" if count else "")
            if not partial:
                raise BagError(f"cannot read bag {where}: {error}"
                               + (" (a split recording: parts before it are complete; read with partial)"
                                  if part != Path(path) else "")
                               + (" (--partial keeps the intact chunks)" if "checksum" in str(error) else "")) from error
            if skipped is not None:
                skipped.append((str(part), count, str(error)))


def _salvaged(part: Path, file: Path, topics: list[str] | None, skipped: list | None):
    """The messages of the intact chunks of one MCAP part, in time order (see read_raw)."""
    try:
        found = mcapcheck.salvage(file, topics)
    except (OSError, mcapcheck.McapDamage) as error:
        if skipped is not None:
            skipped.append((str(part), 0, str(error)))
        return
    found.messages.sort(key=lambda m: m[2])
    yield from found.messages
    if skipped is not None:
        for start, end, reason in found.lost_chunks:
            skipped.append((str(part), None, f"the chunk of {start:.3f}-{end:.3f} s left out: {reason}"))
        if found.data_crc_ok is False and not found.lost_chunks:
            skipped.append((str(part), None, "data-section checksum mismatch outside the chunks "
                                             "(their messages are intact)"))
        if found.summary_crc_ok is False:
            skipped.append((str(part), None, "summary-section checksum mismatch (the chunk index is damaged; "
                                             "the chunks were read in file order, without it)"))
        if found.torn_tail:
            skipped.append((str(part), len(found.messages),
                            "the file ends without its DataEnd record (a recorder stopped while writing it)"))