"""Reading a rosbag2 back: the summary, the checked messages, ``ispace bag info``'s text.

Every record is read and deserialised before a bag is trusted (:func:`read_info` with
``check``), so a truncated or corrupt bag is refused with one :class:`BagError` before
anything is published from it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.interfaces import Qos

from ispace_bag.bag import BagError, choose_topics, typestore
from ispace_bag.qos import is_latched, is_reliable

_NS = 1_000_000_000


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
        """[ns] from the first message to the last (0 for an empty bag)."""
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


@contextmanager
def _reading(path: Path, failure: Callable[[Exception], str]) -> Iterator[AnyReader]:
    """An open reader of ``path``; an error other than BagError becomes ``failure(error)``."""
    reader = _open_reader(path)
    try:
        yield reader
    except BagError:
        raise
    except Exception as exc:
        raise BagError(failure(exc)) from exc
    finally:
        reader.close()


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


def read_info(path: Path | str, *, check: bool = True) -> BagInfo:
    """The summary of a bag.

    :param check: also read and deserialise every message and compare the counts with the
        metadata (a bag that passes can be replayed in full).
    :raises BagError: when the bag is missing, truncated or corrupt.
    """
    path = Path(path)
    with _reading(path, lambda e: f'cannot read bag {path}: {type(e).__name__}: {e}') as reader:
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


class BagMessages:
    """The messages of a checked bag in time order, re-readable (for looping).

    :param topics: keep only these topics (bag names); ``None`` keeps all.
    :param exclude: drop the topics any of these regular expressions matches (re.search).
    :raises BagError: when the bag is missing, truncated or corrupt.
    """

    def __init__(self, path: Path | str, *, topics: Iterable[str] | None = None,
                 exclude: Sequence[str] = (), check: bool = True) -> None:
        self.path = Path(path)
        self.info = read_info(self.path, check=check)
        chosen = choose_topics([t.name for t in self.info.topics], topics=topics,
                               exclude=exclude)
        self.topics = tuple(t for t in self.info.topics if t.name in chosen)

    def messages(self, start_ns: int | None = None) -> Iterator[tuple[str, int, bytes]]:
        """(topic, timestamp [ns], raw CDR bytes) at or after ``start_ns``.

        :raises BagError: when a record cannot be read.
        """
        names = {t.name for t in self.topics}
        with _reading(self.path, lambda e: f'bag {self.path}: cannot read a message: {e}'
                      ) as reader:
            conns = [c for c in reader.connections if c.topic in names]
            if not conns:
                return
            for conn, t, raw in reader.messages(connections=conns, start=start_ns):
                yield conn.topic, t, bytes(raw)


def _stamp(ns: int) -> str:
    when = datetime.fromtimestamp(ns / _NS, tz=timezone.utc)
    return f'{when:%b %d %Y %H:%M:%S}.{ns % _NS:09d} UTC ({ns // _NS}.{ns % _NS:09d})'


def _size(n: int) -> str:
    if n < 1024:
        return f'{n} B'
    size = n / 1024
    for unit in ('KiB', 'MiB'):
        if size < 1024:
            return f'{size:.1f} {unit}'
        size /= 1024
    return f'{size:.1f} GiB'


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
            ', reliable' if is_reliable(t.offered_qos) else ', best effort')
        lines.append(f'  Topic: {t.name:{width}s} | Type: {t.msgtype:{twidth}s} | '
                     f'Count: {t.count} | Serialization Format: {t.serialization_format} | '
                     f'QoS: {qos}')
    return '\n'.join(lines)
