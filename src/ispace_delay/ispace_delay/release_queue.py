"""The relay's copies in flight, released in time order; no ROS, no clock of its own.

A :class:`ReleaseQueue` holds (release time [ns], sequence, payload) in a heap, so the
earliest release comes first and copies due at the same time leave in the order they were
pushed. It also keeps the epoch, the caller's clock reading that the link model's ``t = 0``
stands for (model times are seconds since it). When the caller's clock goes backwards (a
simulation restart), the queue is reset: every copy in it is discarded, the epoch is
forgotten (the next :meth:`ReleaseQueue.model_time` starts a new one) and :attr:`resets`
counts up. Changing the link's settings does not touch the queue: queued copies keep their
release times.

The caller serialises access (the relay holds its lock); :meth:`ReleaseQueue.next_release`
and ``len`` are safe to peek at without it.
"""

from __future__ import annotations

import heapq
from typing import Generic, TypeVar

P = TypeVar('P')


class ReleaseQueue(Generic[P]):
    """Payloads waiting for their release time [ns], earliest first; ties in push order."""

    def __init__(self) -> None:
        self._heap: list[tuple[int, int, P]] = []
        self._sequence = 0
        self._last_now_ns: int | None = None
        self.epoch_ns: int | None = None  # the clock reading of the model's t = 0
        self.resets = 0  # how often the clock went backwards

    def __len__(self) -> int:
        return len(self._heap)

    def observe(self, now_ns: int) -> int | None:
        """Note the caller's clock; reset the queue if it went backwards since the last call.

        :returns: the number of copies discarded by the reset (possibly 0), or ``None`` when
            the clock did not go backwards.
        """
        last, self._last_now_ns = self._last_now_ns, now_ns
        if last is None or now_ns >= last:
            return None
        return self.reset()

    def reset(self) -> int:
        """Discard every copy and forget the epoch; :returns: how many were discarded."""
        discarded = len(self._heap)
        self._heap.clear()
        self.epoch_ns = None
        self.resets += 1
        return discarded

    def model_time(self, now_ns: int) -> float:
        """``now_ns`` as model time [s] since the epoch, which starts at ``now_ns`` if unset."""
        if self.epoch_ns is None:
            self.epoch_ns = now_ns
        return (now_ns - self.epoch_ns) * 1e-9

    def release_ns(self, model_s: float) -> int:
        """The clock reading [ns] of model time ``model_s`` [s] (after :meth:`model_time`).

        :raises RuntimeError: when no epoch is set.
        """
        if self.epoch_ns is None:
            raise RuntimeError('no epoch: call model_time first')
        return self.epoch_ns + round(model_s * 1e9)

    def push(self, release_ns: int, payload: P) -> None:
        """Queue ``payload`` for release at ``release_ns``."""
        heapq.heappush(self._heap, (release_ns, self._sequence, payload))
        self._sequence += 1

    def due(self, now_ns: int) -> list[tuple[int, P]]:
        """Remove and return (release [ns], payload) of every copy due at ``now_ns``.

        A copy is due when its release time is at or before ``now_ns``; the list is in
        release order, copies of one release time in push order.
        """
        heap = self._heap
        out: list[tuple[int, P]] = []
        while heap and heap[0][0] <= now_ns:
            release_ns, _, payload = heapq.heappop(heap)
            out.append((release_ns, payload))
        return out

    def next_release(self) -> int | None:
        """The earliest release time [ns] queued, or ``None`` when the queue is empty."""
        heap = self._heap
        return heap[0][0] if heap else None
