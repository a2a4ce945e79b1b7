"""Writing a rosbag2 atomically: a hidden sibling folder renamed into place when complete.

A failed or interrupted record never leaves a half-written bag at the output path.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Sequence
from pathlib import Path

from rclpy.qos import QoSProfile
from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import Writer

from ispace_bag.bag import BAG_VERSION, STORAGES, BagError, known_type, typestore
from ispace_bag.qos import qos_to_bag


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
        """Whether messages can still be written (neither closed nor aborted)."""
        return self._writer is not None

    @property
    def topics(self) -> dict[str, str]:
        """Topic -> message type of the topics added so far."""
        return {t: c.msgtype for t, c in self._connections.items()}

    def add_topic(self, topic: str, msgtype: str, *,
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
