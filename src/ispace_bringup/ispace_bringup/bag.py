"""rosbag2 bags on the ``rosbags`` library: atomic writing, checked reading, QoS, info.

No rclpy node here: these helpers turn bag metadata into rclpy QoS profiles and message
classes, write a bag into a hidden sibling folder that is renamed into place only when it
is complete (so a failed or interrupted record never leaves a half-written bag at the
output path), and read a bag back with every record checked, so a truncated or corrupt bag
is refused with one :class:`BagError` before anything is published from it.

Bags are rosbag2 format version 9 (what Jazzy's ``ros2 bag`` writes), MCAP or SQLite 3
storage, with message definitions from the ROS 2 Jazzy type store.
"""

from __future__ import annotations

import importlib
import os
import re
import shutil
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from functools import cache
from pathlib import Path

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosbags.highlevel import AnyReader
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore

BAG_VERSION = 9  # rosbag2 metadata format written by Jazzy
STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
_STORAGE_SUFFIX = {'mcap': '.mcap', 'sqlite3': '.db3'}
_NS = 1_000_000_000


class BagError(Exception):
    """A bag that cannot be written or read (exists, truncated, corrupt, unknown type)."""


@cache
def typestore() -> Typestore:
    """The ROS 2 Jazzy type store (message definitions and type hashes)."""
    return get_typestore(Stores.ROS2_JAZZY)


def known_type(msgtype: str) -> bool:
    """Whether the type store has a definition for ``'pkg/msg/Type'``."""
    return msgtype in typestore().fielddefs


def import_message_class(msgtype: str) -> type:
    """The rclpy message class for ``'pkg/msg/Type'``.

    :raises BagError: when the Python package of the type is not installed.
    """
    parts = msgtype.split('/')
    if len(parts) != 3:
        raise BagError(f'not a ROS 2 message type name: {msgtype!r}')
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (ImportError, AttributeError) as exc:
        raise BagError(f'message type {msgtype!r} is not installed: {exc}') from exc


def absolute_topic(name: str) -> str:
    """``name`` with a leading slash (bag topics are fully qualified)."""
    return name if name.startswith('/') else '/' + name


# --- QoS: rclpy <-> rosbags (the enum values are the rmw ones on both sides) ---------------

def _time_from_duration(d: Duration) -> QosTime:
    return QosTime(d.nanoseconds // _NS, d.nanoseconds % _NS)


def _duration_from_time(t: QosTime) -> Duration:
    return Duration(nanoseconds=t.sec * _NS + t.nsec)


def qos_to_bag(profile: QoSProfile) -> Qos:
    """The bag's form of an rclpy QoS profile (e.g. a publisher's offered profile)."""
    return Qos(
        history=QosHistory(int(profile.history)),
        depth=int(profile.depth),
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=_time_from_duration(profile.deadline),
        lifespan=_time_from_duration(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=_time_from_duration(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def qos_from_bag(qos: Qos) -> QoSProfile:
    """The rclpy profile of a recorded one (history UNKNOWN, as publishers report it, is kept
    as KEEP_LAST with the depth :func:`playback_qos` would choose).
    """
    history = HistoryPolicy(qos.history.value) if qos.history.value in (1, 2) else (
        HistoryPolicy.KEEP_LAST)
    return QoSProfile(
        history=history,
        depth=qos.depth if qos.depth > 0 else 1,
        reliability=ReliabilityPolicy(qos.reliability.value),
        durability=DurabilityPolicy(qos.durability.value),
        deadline=_duration_from_time(qos.deadline),
        lifespan=_duration_from_time(qos.lifespan),
        liveliness=LivelinessPolicy(qos.liveliness.value),
        liveliness_lease_duration=_duration_from_time(qos.liveliness_lease_duration),
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions,
    )


def _all(profiles: Sequence[Qos | QoSProfile], attr: str, value: int) -> bool:
    return bool(profiles) and all(int(getattr(p, attr).value) == value for p in profiles)


def _keep_last(depth: int, reliable: bool, latched: bool) -> QoSProfile:
    """A keep-last profile of ``depth``: reliable or best effort, transient local or volatile."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched else
                    DurabilityPolicy.VOLATILE),
    )


def subscription_qos(offered: Sequence[Qos | QoSProfile], depth: int = 100) -> QoSProfile:
    """The profile a recorder subscribes with, compatible with every offered profile.

    Like ``ros2 bag record``: reliable only if every publisher is, transient local only if
    every publisher is (so latched grids and fields arrive at once); the deep history absorbs
    bursts while the bag is written.
    """
    reliable = _all(offered, 'reliability', ReliabilityPolicy.RELIABLE.value)
    latched = _all(offered, 'durability', DurabilityPolicy.TRANSIENT_LOCAL.value)
    return _keep_last(depth, reliable, latched)


def playback_qos(recorded: Sequence[Qos]) -> QoSProfile:
    """The profile a player publishes a recorded topic with.

    Reliability and durability are the recorded ones (the strictest every recorded publisher
    offered, as ``ros2 bag play`` does); deadline, lifespan and liveliness are left at the
    defaults. Publishers report no history depth, so a latched topic keeps the last message
    (depth 1, the latched pattern) and any other topic keeps 10.
    """
    reliable = _all(recorded, 'reliability', QosReliability.RELIABLE.value)
    latched = _all(recorded, 'durability', QosDurability.TRANSIENT_LOCAL.value)
    depths = [q.depth for q in recorded if q.history.value in (1, 2) and q.depth > 0]
    depth = max(depths) if depths else (1 if latched else 10)
    return _keep_last(depth, reliable, latched)


def is_latched(recorded: Sequence[Qos]) -> bool:
    """Whether every recorded publisher of a topic offered transient local durability."""
    return _all(recorded, 'durability', QosDurability.TRANSIENT_LOCAL.value)


# --- Writing ---------------------------------------------------------------------------------

class BagWriter:
    """A rosbag2 (version 9) written into a hidden sibling folder, renamed into place on close.

    ``close()`` finalises the bag and moves it to ``output``; ``abort()`` (or any failure in
    ``close()``) deletes the partial bag, so ``output`` is either absent or complete.
    A process killed with SIGKILL leaves only the hidden ``.<name>.partial-<pid>`` folder.

    :param output: the bag folder to create; it must not exist.
    :param storage: ``'mcap'`` (default, as Jazzy) or ``'sqlite3'``.
    :raises BagError: when ``output`` exists or the folder cannot be created.
    """

    def __init__(self, output: Path | str, storage: str = 'mcap') -> None:
        self.output = Path(output)
        if storage not in STORAGES:
            raise BagError(f'unknown storage {storage!r}: choose one of {sorted(STORAGES)}')
        self.storage = storage
        if self.output.exists() or self.output.is_symlink():
            raise BagError(f'{self.output} exists already: not overwriting it')
        if not self.output.name or self.output.name in ('.', '..'):
            raise BagError(f'{str(output)!r} is not a bag folder name')
        self._partial = self.output.parent / f'.{self.output.name}.partial-{os.getpid()}'
        try:
            self.output.parent.mkdir(parents=True, exist_ok=True)
            self._partial.mkdir()
            self._writer: Writer | None = Writer(
                self._partial / self.output.name, version=BAG_VERSION,
                storage_plugin=STORAGES[storage])
            self._writer.open()
        except Exception as exc:
            shutil.rmtree(self._partial, ignore_errors=True)
            raise BagError(f'cannot create bag {self.output}: {exc}') from exc
        self._connections: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}

    @property
    def is_open(self) -> bool:
        return self._writer is not None

    @property
    def topics(self) -> dict[str, str]:
        """Topic -> message type of the topics added so far."""
        return {t: c.msgtype for t, c in self._connections.items()}

    def add_topic(self, topic: str, msgtype: str,
                  offered: Sequence[Qos | QoSProfile] = ()) -> None:
        """Add a topic with its type and its publishers' offered QoS profiles.

        :raises BagError: when the type store has no definition of ``msgtype``, the topic
            was added already or the bag is closed.
        """
        if self._writer is None:
            raise BagError(f'bag {self.output} is closed')
        if topic in self._connections:
            raise BagError(f'topic {topic} is in the bag already')
        if not known_type(msgtype):
            raise BagError(f'no message definition for {msgtype!r} in the Jazzy type store')
        profiles = [q if isinstance(q, Qos) else qos_to_bag(q) for q in offered]
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=typestore(), serialization_format='cdr',
            offered_qos_profiles=profiles)
        self.counts[topic] = 0

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Write one serialised (CDR) message received at ``timestamp_ns``."""
        if self._writer is None:
            raise BagError(f'bag {self.output} is closed')
        self._writer.write(self._connections[topic], timestamp_ns, data)
        self.counts[topic] += 1

    def close(self) -> Path:
        """Finalise the bag and move it to ``output``.

        :returns: ``output``.
        :raises BagError: (after deleting the partial bag) when finalising fails or
            ``output`` appeared meanwhile.
        """
        if self._writer is None:
            raise BagError(f'bag {self.output} is closed')
        writer, self._writer = self._writer, None
        try:
            writer.close()
            if self.output.exists():
                raise BagError(f'{self.output} appeared while recording: not overwriting it')
            (self._partial / self.output.name).rename(self.output)
        except BagError:
            shutil.rmtree(self._partial, ignore_errors=True)
            raise
        except Exception as exc:
            shutil.rmtree(self._partial, ignore_errors=True)
            raise BagError(f'cannot finalise bag {self.output}: {exc}') from exc
        shutil.rmtree(self._partial, ignore_errors=True)
        return self.output

    def abort(self) -> None:
        """Drop the bag: nothing is left at ``output`` or in the partial folder."""
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                writer.abort()
            except Exception:
                pass
        shutil.rmtree(self._partial, ignore_errors=True)


# --- Reading ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class TopicSummary:
    """One topic of a bag."""

    name: str
    msgtype: str
    count: int
    serialization_format: str
    offered_qos: tuple[Qos, ...]


@dataclass(frozen=True)
class BagInfo:
    """What ``ispace bag info`` prints; times in [ns] since the epoch (ROS time)."""

    path: Path
    storage: str
    files: tuple[str, ...]
    size: int  # [bytes] of the storage files
    ros_distro: str
    message_count: int
    start_ns: int
    end_ns: int
    topics: tuple[TopicSummary, ...]

    @property
    def duration_ns(self) -> int:
        return max(0, self.end_ns - self.start_ns) if self.message_count else 0


def _storage_files(path: Path) -> list[Path]:
    return sorted(p for p in path.iterdir() if p.suffix in ('.mcap', '.db3'))


def _open_reader(path: Path) -> AnyReader:
    path = Path(path)
    if not path.exists():
        raise BagError(f'bag {path} does not exist')
    if not path.is_dir():
        raise BagError(f'{path} is not a bag folder (expected a folder with metadata.yaml)')
    if not (path / 'metadata.yaml').is_file():
        raise BagError(f'bag {path} has no metadata.yaml (an unfinished or foreign bag?)')
    reader = AnyReader([path], default_typestore=typestore())
    try:
        reader.open()
    except Exception as exc:
        raise BagError(f'cannot read bag {path} (truncated, corrupt or not a rosbag2): {exc}'
                       ) from exc
    return reader


def _check_all(reader: AnyReader, path: Path) -> dict[int, int]:
    """Read and deserialise every message; compare counts with the metadata."""
    counted: dict[int, int] = {c.id: 0 for c in reader.connections}
    try:
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            counted[conn.id] += 1
    except Exception as exc:
        raise BagError(f'bag {path} is corrupt or truncated: {type(exc).__name__}: {exc}'
                       ) from exc
    for conn in reader.connections:
        if counted[conn.id] != conn.msgcount:
            raise BagError(f'bag {path} is truncated: {conn.topic} has {counted[conn.id]} '
                           f'messages, its metadata says {conn.msgcount}')
    return counted


def read_info(path: Path | str, check: bool = True) -> BagInfo:
    """The summary of a bag.

    :param check: also read and deserialise every message and compare the counts with the
        metadata (a bag that passes can be replayed in full).
    :raises BagError: when the bag is missing, truncated or corrupt.
    """
    path = Path(path)
    reader = _open_reader(path)
    try:
        if check:
            _check_all(reader, path)
        storage_reader = reader.readers[0]
        files = _storage_files(path)
        topics: dict[str, TopicSummary] = {}
        for conn in sorted(reader.connections, key=lambda c: c.topic):
            qos = tuple(getattr(conn.ext, 'offered_qos_profiles', ()))
            fmt = getattr(conn.ext, 'serialization_format', 'cdr')
            old = topics.get(conn.topic)
            count = conn.msgcount + (old.count if old else 0)
            topics[conn.topic] = TopicSummary(conn.topic, conn.msgtype, count, fmt, qos)
        storage = {'.mcap': 'mcap', '.db3': 'sqlite3'}.get(files[0].suffix, '?') if files else '?'
        return BagInfo(
            path=path, storage=storage, files=tuple(f.name for f in files),
            size=sum(f.stat().st_size for f in files),
            ros_distro=str(getattr(storage_reader, 'ros_distro', '') or ''),
            message_count=reader.message_count,
            start_ns=reader.start_time if reader.message_count else 0,
            # rosbags' end_time is one past the last message; ros2 bag info shows the last
            end_ns=reader.end_time - 1 if reader.message_count else 0,
            topics=tuple(topics.values()))
    except BagError:
        raise
    except Exception as exc:
        raise BagError(f'cannot read bag {path}: {type(exc).__name__}: {exc}') from exc
    finally:
        reader.close()


def check_bag(path: Path | str) -> BagInfo:
    """:func:`read_info` with every message checked (the default)."""
    return read_info(path, check=True)


class BagMessages:
    """The messages of a checked bag in time order, re-readable (for looping).

    :param topics: keep only these topics (bag names); ``None`` keeps all.
    :param exclude: drop the topics any of these regular expressions matches (re.search).
    :raises BagError: when the bag is missing, truncated or corrupt.
    """

    def __init__(self, path: Path | str, topics: Iterable[str] | None = None,
                 exclude: Sequence[str] = (), check: bool = True) -> None:
        self.path = Path(path)
        self.info = read_info(self.path, check=check)
        chosen = choose_topics([t.name for t in self.info.topics], topics, exclude)
        self.topics = tuple(t for t in self.info.topics if t.name in chosen)

    def messages(self, start_ns: int | None = None) -> Iterator[tuple[str, int, bytes]]:
        """(topic, timestamp [ns], raw CDR bytes) at or after ``start_ns``.

        :raises BagError: when a record cannot be read.
        """
        names = {t.name for t in self.topics}
        reader = _open_reader(self.path)
        try:
            conns = [c for c in reader.connections if c.topic in names]
            if not conns:
                return
            for conn, t, raw in reader.messages(connections=conns, start=start_ns):
                yield conn.topic, t, bytes(raw)
        except BagError:
            raise
        except Exception as exc:
            raise BagError(f'bag {self.path}: cannot read a message: {exc}') from exc
        finally:
            reader.close()


def compile_patterns(patterns: Sequence[str]) -> list[re.Pattern[str]]:
    """The regular expressions of ``--exclude``.

    :raises BagError: naming a pattern that does not compile.
    """
    out = []
    for p in patterns:
        try:
            out.append(re.compile(p))
        except re.error as exc:
            raise BagError(f'bad regular expression {p!r}: {exc}') from exc
    return out


def choose_topics(names: Iterable[str], topics: Iterable[str] | None,
                  exclude: Sequence[str]) -> list[str]:
    """The names kept by ``--topics`` (exact, made absolute; ``None``: all) and ``--exclude``
    (regular expressions, matched anywhere in the name).
    """
    wanted = None if topics is None else {absolute_topic(t) for t in topics}
    patterns = compile_patterns(exclude)
    return [n for n in names
            if (wanted is None or n in wanted) and not any(p.search(n) for p in patterns)]


def _stamp(ns: int) -> str:
    when = datetime.fromtimestamp(ns / _NS, tz=timezone.utc)
    return f'{when:%b %d %Y %H:%M:%S}.{ns % _NS:09d} UTC ({ns // _NS}.{ns % _NS:09d})'


def _size(n: int) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if n < 1024 or unit == 'GiB':
            return f'{n:.1f} {unit}' if unit != 'B' else f'{n} B'
        n /= 1024
    return f'{n} B'  # pragma: no cover


def format_info(info: BagInfo) -> str:
    """The ``ros2 bag info`` style text of a bag."""
    d = info.duration_ns
    lines = [
        f'Files:             {", ".join(info.files)}',
        f'Bag size:          {_size(info.size)}',
        f'Storage id:        {info.storage}',
        f'ROS Distro:        {info.ros_distro}',
        f'Duration:          {d // _NS}.{d % _NS:09d}s',
        f'Start:             {_stamp(info.start_ns) if info.message_count else "-"}',
        f'End:               {_stamp(info.end_ns) if info.message_count else "-"}',
        f'Messages:          {info.message_count}',
        f'Topic information:{"" if info.topics else " (none)"}',
    ]
    width = max((len(t.name) for t in info.topics), default=0)
    twidth = max((len(t.msgtype) for t in info.topics), default=0)
    for t in info.topics:
        qos = ('transient local' if is_latched(t.offered_qos) else 'volatile') + (
            ', reliable' if _all(t.offered_qos, 'reliability', 1) else ', best effort')
        lines.append(f'  Topic: {t.name:{width}s} | Type: {t.msgtype:{twidth}s} | '
                     f'Count: {t.count} | Serialization Format: {t.serialization_format} | '
                     f'QoS: {qos}')
    return '\n'.join(lines)
