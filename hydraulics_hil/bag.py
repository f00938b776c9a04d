"""rosbag2 bags through rosbags (no ROS needed): writing raw CDR messages as
received, and reading them back. Bags are version 9 with Jazzy type hashes, so
``ros2 bag info`` / ``ros2 bag play`` on a full install read them."""
from __future__ import annotations

from pathlib import Path

from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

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


def read_raw(path: str | Path, topics: list[str] | None = None):
    """Yield ``(topic, msgtype, timestamp_ns, raw)`` of a bag, in time order.

    Raises:
        BagError: the bag is missing or unreadable (the message names the file).
    """
    try:
        with Reader(Path(path)) as reader:
            connections = [c for c in reader.connections if topics is None or c.topic in topics]
            for connection, timestamp, raw in reader.messages(connections=connections):
                yield connection.topic, connection.msgtype, timestamp, bytes(raw)
    except Exception as error:  # rosbags raises several types; name the bag and the reason
        raise BagError(f"cannot read bag {path}: {error}") from error
