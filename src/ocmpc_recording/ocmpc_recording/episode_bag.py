"""Episodes as rosbag2 bags in MCAP storage, written and read with `rosbags` (no rosbag2 C++
needed): `ros2 bag info`, `ros2 bag play` and Foxglove open them.

Messages go in exactly as they came off the wire (serialized CDR), with the message definitions of
ROS 2 Jazzy, so nothing is converted on the way. Each topic records whether its publisher was
latched (transient local), so a replay offers it the same way and late subscribers (/tf_static,
goal) still get it. No rclpy here.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


class BagError(ValueError):
    """A bag that cannot be written or read; the message names the path."""


def message_definition(msgtype: str) -> str:
    """The ROS 2 message definition of `msgtype` with its dependencies ('====' separated, as
    MCAP's ros2msg schemas and Foxglove's WebSocket channels carry it), from Jazzy's."""
    return _TYPESTORE.generate_msgdef(msgtype, ros_version=2)[0]


def message_class(msgtype: str):
    """'sensor_msgs/msg/Image' -> the Python message class (to subscribe or publish it)."""
    package, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def _qos(latched: bool) -> Qos:
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, 1 if latched else 10, QosReliability.RELIABLE,
               QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


class EpisodeBagWriter:
    """Raw messages into a new bag folder `path` (one .mcap + metadata.yaml, written on close)."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path}: exists; a bag is never overwritten, choose another path")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}

    def add_topic(self, topic: str, msgtype: str, latched: bool = False) -> None:
        """`msgtype` as ROS spells it: 'sensor_msgs/msg/Image'."""
        if topic in self._connections:
            return
        if msgtype not in _TYPESTORE.fielddefs:
            raise BagError(f"{topic}: message type {msgtype} is not a ROS 2 Jazzy type")
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=_TYPESTORE, offered_qos_profiles=[_qos(latched)])
        self.counts[topic] = 0

    def write(self, topic: str, stamp_ns: int, raw: bytes) -> None:
        self._writer.write(self._connections[topic], int(stamp_ns), raw)
        self.counts[topic] += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


@dataclass(frozen=True)
class BagTopic:
    topic: str
    msgtype: str
    latched: bool
    count: int


@dataclass(frozen=True)
class BagMessage:
    topic: str
    stamp_ns: int  # when it was recorded
    raw: bytes


def bag_topics(path: Path | str) -> list[BagTopic]:
    """What a bag holds, topic by topic."""
    with _open(path) as reader:
        return [
            BagTopic(
                c.topic,
                c.msgtype,
                any(q.durability == QosDurability.TRANSIENT_LOCAL
                    for q in getattr(c.ext, "offered_qos_profiles", [])),
                c.msgcount,
            )
            for c in reader.connections
        ]


def bag_messages(path: Path | str, topics: set[str] | None = None) -> Iterator[BagMessage]:
    """The bag's messages in recording order (only `topics`, if given)."""
    with _open(path) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, stamp, raw in reader.messages(connections=conns):
            yield BagMessage(conn.topic, stamp, bytes(raw))


def _open(path: Path | str) -> Reader:
    path = Path(path)
    if not (path / "metadata.yaml").is_file():
        raise BagError(f"{path}: not a rosbag2 folder (no metadata.yaml; a recorder killed "
                       "before closing leaves none: `ros2 bag reindex` restores it)")
    try:
        return Reader(path)
    except Exception as exc:  # rosbags raises its own ReaderError and others
        raise BagError(f"{path}: cannot be read ({exc})") from exc
