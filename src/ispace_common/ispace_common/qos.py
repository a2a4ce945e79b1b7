"""The QoS profiles of the iSpace topics, chosen once (see DESIGN.md's topic table).

Also the one rule for a relay, recorder or player that must match whatever a topic's
publishers offer (:func:`mirrored_policies`, :func:`keep_last`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

# Reading images and poses: a late frame is worthless, so best effort and the newest few.
SENSOR_QOS: QoSProfile = qos_profile_sensor_data

# Publishing them (REP-2003: a driver offers reliable): a best-effort reader still matches and
# gets best effort, a reliable one (RViz's default) gets the frames at all.
SENSOR_PUBLISHER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# A sensor publisher's profile by the value of its ``reliability`` parameter.
_SENSOR_PUBLISHERS = {'reliable': SENSOR_PUBLISHER_QOS, 'best_effort': SENSOR_QOS}
SENSOR_RELIABILITIES = tuple(_SENSOR_PUBLISHERS)

# The NC's camera input: the newest frame only, never stale ones queued behind a slow callback.
NEWEST_FRAME_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)

# Edge maps, guidance fields, world markers: a late joiner needs the last one at once.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

# Velocity commands: each one matters to the watchdog, and a short queue bounds latency.
COMMAND_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# Operator goals and events: delivered reliably, but nobody wants yesterday's goal on join.
EVENT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def sensor_publisher_qos(reliability: str) -> QoSProfile:
    """The profile a sensor topic is published with: ``reliable`` or ``best_effort``.

    :raises KeyError: another value (the nodes' parameters allow only these).
    """
    return _SENSOR_PUBLISHERS[reliability]


def _policy_value(policy: Any) -> int:
    """The rmw value of a policy enum of rclpy (an IntEnum) or of rosbags (an Enum)."""
    return int(getattr(policy, 'value', policy))


def mirrored_policies(offered: Sequence[Any]) -> tuple[bool, bool]:
    """(reliable, transient_local) that a subscriber can ask of every offered profile.

    Like ``ros2 bag record`` and ``topic_tools relay``: reliable only if every publisher is,
    transient local only if every publisher is, so no publisher is refused and latched topics
    stay latched. ``offered`` holds rclpy profiles or rosbags ``Qos`` records (anything with
    ``reliability`` and ``durability``); an empty sequence gives (False, False).
    """
    reliable = bool(offered) and all(
        _policy_value(p.reliability) == ReliabilityPolicy.RELIABLE.value for p in offered)
    latched = bool(offered) and all(
        _policy_value(p.durability) == DurabilityPolicy.TRANSIENT_LOCAL.value for p in offered)
    return reliable, latched


def keep_last(depth: int, *, reliable: bool, latched: bool) -> QoSProfile:
    """A keep-last profile of ``depth``: reliable or best effort, transient local or volatile."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE),
    )
