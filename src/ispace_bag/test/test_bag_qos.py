"""QoS between rclpy and bags, and the profiles the recorder and the player choose."""

from __future__ import annotations

from ispace_bag.qos import (
    is_latched,
    is_reliable,
    playback_qos,
    qos_from_bag,
    qos_to_bag,
    subscription_qos,
)
from ispace_common.qos import COMMAND_QOS, LATCHED_QOS, SENSOR_QOS
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosbags.interfaces import QosDurability, QosHistory, QosReliability


def test_a_profile_survives_the_round_trip_through_the_bag() -> None:
    profile = QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=7,
        reliability=ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
        deadline=Duration(seconds=1, nanoseconds=250_000_000),
        lifespan=Duration(nanoseconds=3),
        liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
        liveliness_lease_duration=Duration(seconds=2),
        avoid_ros_namespace_conventions=True)
    bag = qos_to_bag(profile)
    assert bag.reliability == QosReliability.BEST_EFFORT
    assert bag.durability == QosDurability.TRANSIENT_LOCAL
    assert (bag.deadline.sec, bag.deadline.nsec) == (1, 250_000_000)
    assert qos_from_bag(bag) == profile


def test_an_offered_profile_of_unknown_history_and_no_depth_reads_back_as_keep_last_1() -> None:
    bag = qos_to_bag(COMMAND_QOS)._replace(history=QosHistory.UNKNOWN, depth=0)
    back = qos_from_bag(bag)
    assert back.history == HistoryPolicy.KEEP_LAST and back.depth == 1
    assert back.reliability == ReliabilityPolicy.RELIABLE


def test_the_recorder_asks_only_what_every_publisher_offers() -> None:
    latched = subscription_qos([LATCHED_QOS, qos_to_bag(LATCHED_QOS)])
    assert latched.reliability == ReliabilityPolicy.RELIABLE
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL and latched.depth == 100
    mixed = subscription_qos([LATCHED_QOS, SENSOR_QOS], depth=5)
    assert mixed.reliability == ReliabilityPolicy.BEST_EFFORT
    assert mixed.durability == DurabilityPolicy.VOLATILE and mixed.depth == 5


def test_the_player_offers_the_recorded_policies_and_depth() -> None:
    grid = playback_qos([qos_to_bag(LATCHED_QOS)])
    assert grid.durability == DurabilityPolicy.TRANSIENT_LOCAL and grid.depth == 1
    assert grid.reliability == ReliabilityPolicy.RELIABLE
    unknown_depth = qos_to_bag(SENSOR_QOS)._replace(history=QosHistory.UNKNOWN)
    images = playback_qos([unknown_depth])
    assert images.reliability == ReliabilityPolicy.BEST_EFFORT and images.depth == 10
    deep = playback_qos([qos_to_bag(COMMAND_QOS), qos_to_bag(QoSProfile(depth=30))])
    assert deep.depth == 30 and deep.durability == DurabilityPolicy.VOLATILE


def test_latched_and_reliable_need_every_recorded_publisher() -> None:
    latched, sensor = qos_to_bag(LATCHED_QOS), qos_to_bag(SENSOR_QOS)
    assert is_latched([latched]) and is_reliable([latched])
    assert not is_latched([latched, sensor]) and not is_reliable([latched, sensor])
    assert not is_latched([]) and not is_reliable([])
