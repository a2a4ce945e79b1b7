"""The all-publishers QoS rule and the keep-last profile builder."""

from __future__ import annotations

from ispace_common.qos import (
    COMMAND_QOS,
    LATCHED_QOS,
    SENSOR_QOS,
    keep_last,
    mirrored_policies,
)
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)


def _bag_qos(reliability: QosReliability, durability: QosDurability) -> Qos:
    zero = QosTime(0, 0)
    return Qos(history=QosHistory.KEEP_LAST, depth=1, reliability=reliability,
               durability=durability, deadline=zero, lifespan=zero,
               liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=zero,
               avoid_ros_namespace_conventions=False)


def test_reliable_and_latched_only_when_every_publisher_is() -> None:
    assert mirrored_policies([LATCHED_QOS]) == (True, True)
    assert mirrored_policies([LATCHED_QOS, COMMAND_QOS]) == (True, False)
    assert mirrored_policies([SENSOR_QOS, COMMAND_QOS]) == (False, False)
    assert mirrored_policies([]) == (False, False)


def test_rosbags_records_follow_the_same_rule() -> None:
    latched = _bag_qos(QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)
    volatile = _bag_qos(QosReliability.BEST_EFFORT, QosDurability.VOLATILE)
    assert mirrored_policies([latched]) == (True, True)
    assert mirrored_policies([latched, volatile]) == (False, False)


def test_keep_last_builds_what_it_is_asked() -> None:
    p = keep_last(7, reliable=True, latched=True)
    assert (p.history, p.depth) == (HistoryPolicy.KEEP_LAST, 7)
    assert p.reliability == ReliabilityPolicy.RELIABLE
    assert p.durability == DurabilityPolicy.TRANSIENT_LOCAL
    p = keep_last(1, reliable=False, latched=False)
    assert p.reliability == ReliabilityPolicy.BEST_EFFORT
    assert p.durability == DurabilityPolicy.VOLATILE
