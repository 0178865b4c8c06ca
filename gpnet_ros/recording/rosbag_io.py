"""rosbag2 bags (MCAP storage) written and read with ``rosbags`` (pure Python, no ROS needed).

A bag is a folder holding ``metadata.yaml`` and one ``.mcap`` file, exactly as ``ros2 bag record
-s mcap`` leaves it, so ``ros2 bag info`` / ``ros2 bag play`` on a system ROS and Foxglove open it.
Messages are stored as the CDR bytes they crossed DDS with; each topic's schema is the full
message definition (``ros2msg``, dependencies included), which is what Foxglove and other
readers decode with.

Message definitions come from rosbags' Jazzy type store; types it lacks (gpnet_msgs) are read
from the ``share/<package>/msg/<Type>.msg`` files of the ament prefixes (AMENT_PREFIX_PATH), as
rosidl installs them.
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

_TYPE_RE = re.compile(r"^([A-Za-z0-9_]+)/msg/([A-Za-z0-9_]+)$")


class BagError(RuntimeError):
    """A bag that cannot be written or read (the message says why)."""


@dataclass(frozen=True)
class TopicInfo:
    """One recorded topic: ``msgtype`` as ``pkg/msg/Name``; ``rihs01`` as ``RIHS01_<hex>``
    (the publisher's type hash); ``qos`` the publishers' offered profiles (rosbag2 stores them
    so ``ros2 bag play`` can offer the same)."""

    name: str
    msgtype: str
    rihs01: str = ""
    qos: tuple[Qos, ...] = ()


@dataclass(frozen=True)
class BagMessage:
    """One message read back: receive time ``stamp_ns`` (ns since the epoch), CDR bytes."""

    topic: str
    msgtype: str
    stamp_ns: int
    data: bytes


def _ament_prefixes() -> list[Path]:
    return [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def _msg_file(msgtype: str, prefixes: list[Path]) -> Path | None:
    m = _TYPE_RE.match(msgtype)
    if not m:
        return None
    for prefix in prefixes:
        path = prefix / "share" / m.group(1) / "msg" / f"{m.group(2)}.msg"
        if path.is_file():
            return path
    return None


def typestore_for(msgtypes: list[str], prefixes: list[Path] | None = None) -> Typestore:
    """Jazzy's type store plus every type of ``msgtypes`` (and what they contain) that it lacks,
    read from the ament prefixes' ``.msg`` files. Raises BagError for a type found nowhere."""
    store = get_typestore(Stores.ROS2_JAZZY)
    prefixes = _ament_prefixes() if prefixes is None else prefixes
    todo = [t for t in msgtypes if t not in store.fielddefs]
    while todo:
        msgtype = todo.pop()
        if msgtype in store.fielddefs:
            continue
        path = _msg_file(msgtype, prefixes)
        if path is None:
            raise BagError(f"no definition of message type '{msgtype}': not a Jazzy type and no "
                           f"share/<package>/msg/<Type>.msg under AMENT_PREFIX_PATH")
        types = get_types_from_msg(path.read_text(), msgtype)
        missing = [t for t in _referenced(types) if t not in store.fielddefs and t not in types]
        if missing:
            todo += [msgtype, *missing]  # register the dependencies first
            continue
        store.register(types)
    return store


def _referenced(types: dict) -> list[str]:
    """Message types the field definitions of ``types`` refer to."""
    out: list[str] = []

    def walk(desc) -> None:
        kind, rest = desc
        if getattr(kind, "name", "") == "NAME":
            out.append(rest)
        elif isinstance(rest, tuple) and rest and isinstance(rest[0], tuple):
            walk(rest[0])

    for _consts, fields in types.values():
        for _name, desc in fields:
            walk(desc)
    return out


class BagWriter:
    """Writes one rosbag2 bag (MCAP, format version 9). ``add_topic`` before ``write``; ``close``
    writes the summary and metadata.yaml (a bag cut off before ``close`` still holds every
    message written, readable by MCAP readers, but ``ros2 bag`` needs ``ros2 bag reindex``)."""

    def __init__(self, path: Path, topics: list[TopicInfo] | None = None) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path} exists already; a bag is never overwritten")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        for t in topics or []:
            self.add_topic(t)

    def add_topic(self, topic: TopicInfo) -> None:
        """Register a topic (once; a second call for the same name is ignored)."""
        if topic.name in self._connections:
            return
        store = typestore_for([topic.msgtype])
        msgdef, _ = store.generate_msgdef(topic.msgtype, ros_version=2)
        rihs01 = topic.rihs01 or store.hash_rihs01(topic.msgtype)
        self._connections[topic.name] = self._writer.add_connection(
            topic.name, topic.msgtype, msgdef=msgdef, rihs01=rihs01, offered_qos_profiles=list(topic.qos))
        self.counts[topic.name] = 0

    @property
    def topics(self) -> list[str]:
        return list(self._connections)

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Append one CDR-serialized message of a registered topic, received at ``stamp_ns``."""
        conn = self._connections.get(topic)
        if conn is None:
            raise BagError(f"topic '{topic}' was not added to {self.path}")
        self._writer.write(conn, int(stamp_ns), data)
        self.counts[topic] += 1

    def close(self) -> None:
        if self._writer.storage is not None:
            self._writer.close()

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass
class BagContents:
    """What a bag holds: topic -> (msgtype, message count), the time span in ns."""

    topics: dict[str, tuple[str, int]] = field(default_factory=dict)
    start_ns: int = 0
    end_ns: int = 0


def bag_contents(path: Path) -> BagContents:
    """The topics, counts and time span of a bag (BagError if it is not a readable bag)."""
    with _open_reader(path) as reader:
        return BagContents({c.topic: (c.msgtype, c.msgcount) for c in reader.connections},
                           reader.start_time, reader.end_time)


def read_messages(path: Path, topics: list[str] | None = None) -> Iterator[BagMessage]:
    """The bag's messages in receive-time order, optionally only those of ``topics``."""
    with _open_reader(path) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        if not conns:  # rosbags reads every connection when given none
            return
        for conn, stamp, data in reader.messages(connections=conns):
            yield BagMessage(conn.topic, conn.msgtype, int(stamp), bytes(data))


def _open_reader(path: Path) -> Reader:
    path = Path(path)
    if not (path / "metadata.yaml").is_file():
        raise BagError(f"{path} is not a rosbag2 bag (no metadata.yaml); was the recorder stopped cleanly?")
    try:
        return Reader(path)
    except Exception as exc:  # rosbags raises its own ReaderError and yaml/OS errors
        raise BagError(f"{path}: {exc}") from exc


def qos_profile(reliable: bool, transient_local: bool, depth: int = 10) -> Qos:
    """A rosbag2 QoS record: keep-last ``depth``, reliable or best effort, volatile or transient local."""
    return Qos(QosHistory.KEEP_LAST, depth,
               QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)
