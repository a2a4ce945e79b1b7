"""What one frame shows every UGV alike, computed once per process (no ROS imports).

A site's UGVs see the same camera frames: the NC of each finds the same edges and the same
robots on a frame, and only its own footprint (and what lies beyond its sensing radius)
differs. When several perception nodes share a process (a run in one process, a process
group holding a site's NCs), :class:`SharedFrames` lets the first that gets a frame
compute its :class:`~ispace_perception.edge_map.FrameFeatures` and the others take them.

A frame is known by its message's bytes, compared in full (a CRC32 only finds the entry),
and by what the features depend on besides (``kind``: the node's camera and detector
settings), so two nodes share only what each would have computed itself. The features are
made read-only before they are shared: no node can change another's.
"""

from __future__ import annotations

import array
import threading
import zlib
from collections import OrderedDict
from collections.abc import Callable, Hashable
from dataclasses import dataclass

from ispace_perception.edge_map import FrameFeatures

# Frames kept: the newest few are what other nodes can still ask for (the NCs of one site
# take each frame within a few callbacks of one another).
DEFAULT_CAPACITY = 4
# A message payload as rclpy gives it (uint8[] is an array.array), or bytes.
Payload = bytes | bytearray | memoryview | array.array  # type: ignore[type-arg]


@dataclass(frozen=True)
class FrameKey:
    """A frame's message bytes and what its features depend on besides.

    :param kind: the settings the features follow from (hashable).
    :param data: the message's payload, as bytes.
    :param crc: its CRC32 (:meth:`of` computes it).
    """

    kind: Hashable
    data: bytes
    crc: int  # zlib.crc32 of data, computed once

    @classmethod
    def of(cls, kind: Hashable, data: Payload) -> FrameKey:
        """The key of a message payload ``data`` under settings ``kind``."""
        payload = bytes(data)
        return cls(kind, payload, zlib.crc32(payload))

    @property
    def slot(self) -> tuple[Hashable, int, int]:
        """Where the entry is looked up (the bytes are then compared in full)."""
        return self.kind, len(self.data), self.crc


class SharedFrames:
    """The newest frames' features, for every perception node of the process.

    Thread-safe: a multi-threaded executor's nodes may ask at once (two that miss together
    both compute; the first stored is kept).

    :param capacity: frames kept, newest last (at least 1).
    """

    def __init__(self, capacity: int = DEFAULT_CAPACITY) -> None:
        if capacity < 1:
            raise ValueError(f'capacity must be >= 1, got {capacity}')
        self.capacity = capacity
        self._entries: OrderedDict[tuple[Hashable, int, int],
                                   tuple[bytes, FrameFeatures]] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: FrameKey) -> FrameFeatures | None:
        """The features stored under ``key``, or None."""
        slot = key.slot
        with self._lock:
            entry = self._entries.get(slot)
            if entry is None or entry[0] != key.data:
                return None
            self._entries.move_to_end(slot)
            return entry[1]

    def put(self, key: FrameKey, features: FrameFeatures) -> FrameFeatures:
        """Store ``features`` (made read-only) under ``key``; returns what is stored."""
        features.freeze()
        slot = key.slot
        with self._lock:
            entry = self._entries.get(slot)
            if entry is not None and entry[0] == key.data:
                return entry[1]
            self._entries[slot] = (key.data, features)
            self._entries.move_to_end(slot)
            while len(self._entries) > self.capacity:
                self._entries.popitem(last=False)
        return features

    def get_or_compute(self, key: FrameKey,
                       compute: Callable[[], FrameFeatures]) -> tuple[FrameFeatures, bool]:
        """The features of ``key``, computed and stored when missing.

        :returns: (features, whether they were taken from another node's computation).
        """
        found = self.get(key)
        if found is not None:
            return found, True
        return self.put(key, compute()), False

    def clear(self) -> None:
        """Forget every frame."""
        with self._lock:
            self._entries.clear()


# The process's one store, shared by its perception nodes.
PROCESS_FRAMES = SharedFrames()
