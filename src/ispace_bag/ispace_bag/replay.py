"""The player node: a bag's raw CDR bytes published again, paced like the recording.

Glue around :class:`ispace_bag.reader.BagMessages`. The bag is checked in full when the
player is made (a truncated or corrupt bag raises :class:`BagError` before anything is
published). Each chosen topic gets a publisher of the recorded type with the recorded
reliability and durability (latched topics stay latched); :meth:`Player.start` plays the
messages from a thread, message ``i`` at wall time ``t0 + (t_i - t_start) / rate``, where
``t_start`` is the bag's start plus ``start_offset``. With ``clock_hz`` the player also
publishes ``/clock`` (the bag time of the current wall instant) at that wall rate, so nodes
with ``use_sim_time`` run on the bag's time, like ``ros2 bag play --clock``.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.publisher import Publisher
from rosgraph_msgs.msg import Clock as ClockMsg

from ispace_bag.bag import BagError, absolute_topic, import_message_class
from ispace_bag.qos import playback_qos
from ispace_bag.reader import BagMessages

_NS = 1_000_000_000
CLOCK_TOPIC = '/clock'
DEFAULT_CLOCK_HZ = 40.0  # ros2 bag play --clock's default


def parse_remaps(items: Sequence[str]) -> dict[str, str]:
    """``['old:=new', ...]`` as {'/old': '/new'}.

    :raises BagError: on an item without ``:=`` or with an empty side.
    """
    out: dict[str, str] = {}
    for item in items:
        old, sep, new = item.partition(':=')
        if not sep or not old or not new:
            raise BagError(f"bad remap {item!r}: expected 'old:=new'")
        out[absolute_topic(old)] = absolute_topic(new)
    return out


class Player(Node):
    """Publishes the messages of ``bag`` (call :meth:`start`; spin the node's executor too).

    :param bag: the bag folder.
    :param rate: playback speed factor (2: twice as fast), > 0.
    :param loop: restart from the start (plus offset) after the last message, until stopped.
    :param topics: bag topics to play (``None``: all); ``exclude``: regular expressions
        (re.search) of topics not to play.
    :param start_offset: seconds of bag time skipped at the start.
    :param clock_hz: publish ``/clock`` at this wall rate [Hz] (``None``: no clock; a
        recorded ``/clock`` is then not replayed).
    :param remap: bag topic -> published topic.
    :param check: check every message of the bag first.
    :raises BagError: on a bad argument, a missing, corrupt or truncated bag, or a type that
        is not installed.
    """

    def __init__(self, bag: Path | str, *, rate: float = 1.0, loop: bool = False,
                 topics: Sequence[str] | None = None, exclude: Sequence[str] = (),
                 start_offset: float = 0.0, clock_hz: float | None = None,
                 remap: Mapping[str, str] | None = None, check: bool = True,
                 node_name: str = 'ispace_player', **node_kwargs: Any) -> None:
        if not rate > 0.0:
            raise BagError(f'--rate must be > 0, got {rate}')
        if not start_offset >= 0.0:
            raise BagError(f'--start-offset must be >= 0, got {start_offset}')
        if clock_hz is not None and not clock_hz > 0.0:
            raise BagError(f'--clock must be > 0 Hz, got {clock_hz}')
        self.source = BagMessages(bag, topics=topics, exclude=exclude, check=check)
        if clock_hz is not None:
            self.source.topics = tuple(t for t in self.source.topics if t.name != CLOCK_TOPIC)
        remap = {absolute_topic(k): absolute_topic(v) for k, v in (remap or {}).items()}
        classes = {t.name: import_message_class(t.msgtype) for t in self.source.topics}
        super().__init__(node_name, **node_kwargs)
        self.rate = rate
        self.loop = loop
        self.clock_hz = clock_hz
        info = self.source.info
        self.start_ns = info.start_ns + round(start_offset * _NS)
        self.end_ns = info.end_ns
        self._pubs: dict[str, Publisher] = {}
        for t in self.source.topics:
            out = remap.get(t.name, t.name)
            self._pubs[t.name] = self.create_publisher(classes[t.name], out,
                                                       playback_qos(t.offered_qos))
        # /clock: ROS default QoS, as simulators and ros2 bag play publish it.
        self._clock_pub = (self.create_publisher(ClockMsg, CLOCK_TOPIC, 10)
                           if clock_hz is not None else None)
        self.published: dict[str, int] = {t.name: 0 for t in self.source.topics}
        self.bytes_published = 0
        self.loops_done = 0
        self.clock_ticks = 0
        self.error: BagError | None = None
        self._stop = threading.Event()
        self.finished = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def topics(self) -> list[str]:
        """The bag topics played."""
        return list(self._pubs)

    def output_topic(self, bag_topic: str) -> str:
        """The name ``bag_topic`` is published on (after remapping)."""
        return self._pubs[bag_topic].topic_name

    def start(self) -> None:
        """Start playing (once) from a background thread."""
        if self._thread is not None:
            raise BagError('the player was started already')
        self._thread = threading.Thread(target=self._run, name='ispace_player', daemon=True)
        self._thread.start()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait until playing ends; :returns: whether it did."""
        return self.finished.wait(timeout)

    def stop(self) -> None:
        """Stop playing and join the thread."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def destroy_node(self) -> None:
        """Stop playing, then destroy the node."""
        self.stop()
        super().destroy_node()

    def _publish_clock(self, bag_ns: int) -> None:
        msg = ClockMsg()
        msg.clock.sec, msg.clock.nanosec = divmod(max(bag_ns, 0), _NS)
        self._clock_pub.publish(msg)
        self.clock_ticks += 1

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self._play_once()
                if not self.loop or self._stop.is_set():
                    break
                self.loops_done += 1
        except BagError as exc:
            self.error = exc
            self.get_logger().error(str(exc))
        except Exception as exc:
            self.error = BagError(f'playback failed: {type(exc).__name__}: {exc}')
            self.get_logger().error(str(self.error))
        finally:
            self.finished.set()

    def _play_once(self) -> None:
        t0 = time.monotonic()
        period = 1.0 / self.clock_hz if self.clock_hz else None
        next_tick = t0
        scale = 1.0 / (self.rate * _NS)  # [s wall per ns bag]

        def bag_now() -> int:
            return self.start_ns + int((time.monotonic() - t0) * self.rate * _NS)

        def wait_until(due: float) -> bool:
            nonlocal next_tick
            while True:
                now = time.monotonic()
                if period is not None and next_tick <= now:
                    self._publish_clock(bag_now())
                    # the next tick on the grid after now: late ticks are skipped, not burst
                    next_tick += period * (1 + math.floor((now - next_tick) / period))
                    continue
                if now >= due:
                    return True
                wake = due if period is None else min(due, next_tick)
                if self._stop.wait(max(0.0, wake - now)):
                    return False

        for topic, t, raw in self.source.messages(self.start_ns):
            if not wait_until(t0 + (t - self.start_ns) * scale):
                return
            self._pubs[topic].publish(raw)
            self.published[topic] += 1
            self.bytes_published += len(raw)
