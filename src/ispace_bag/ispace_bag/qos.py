"""QoS profiles between rclpy and rosbag2 bags, and the recorder's and player's choice.

The enum values of rclpy's and rosbags' policies are the rmw ones on both sides, so a
policy converts by value. Which reliability and durability to ask of (or offer to) a
topic's publishers is the one rule of ``ispace_common.qos.mirrored_policies``.
"""

from __future__ import annotations

from collections.abc import Sequence

from ispace_common.qos import keep_last, mirrored_policies
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

_NS = 1_000_000_000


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
    """The rclpy profile of a recorded one.

    History UNKNOWN, as publishers report it, becomes KEEP_LAST, and a depth of 0 becomes 1.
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


def subscription_qos(offered: Sequence[Qos | QoSProfile], depth: int = 100) -> QoSProfile:
    """The profile a recorder subscribes with, compatible with every offered profile.

    Reliable and transient local only if every publisher is (so latched grids and fields
    arrive at once); the deep history absorbs bursts while the bag is written.
    """
    reliable, latched = mirrored_policies(offered)
    return keep_last(depth, reliable=reliable, latched=latched)


def playback_qos(recorded: Sequence[Qos]) -> QoSProfile:
    """The profile a player publishes a recorded topic with.

    Reliability and durability are the recorded ones (the strictest every recorded publisher
    offered, as ``ros2 bag play`` does); deadline, lifespan and liveliness are left at the
    defaults. Publishers report no history depth, so a latched topic keeps the last message
    (depth 1, the latched pattern) and any other topic keeps 10.
    """
    reliable, latched = mirrored_policies(recorded)
    depths = [q.depth for q in recorded if q.history.value in (1, 2) and q.depth > 0]
    depth = max(depths) if depths else (1 if latched else 10)
    return keep_last(depth, reliable=reliable, latched=latched)


def is_latched(recorded: Sequence[Qos]) -> bool:
    """Whether every recorded publisher of a topic offered transient local durability."""
    return mirrored_policies(recorded)[1]


def is_reliable(recorded: Sequence[Qos]) -> bool:
    """Whether every recorded publisher of a topic offered reliable delivery."""
    return mirrored_policies(recorded)[0]
