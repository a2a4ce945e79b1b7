"""The QoS profiles of the iSpace topics, chosen once (see DESIGN.md's topic table)."""

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

# Images and poses: a late frame is worthless, so best effort and keep only the newest few.
SENSOR_QOS: QoSProfile = qos_profile_sensor_data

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
