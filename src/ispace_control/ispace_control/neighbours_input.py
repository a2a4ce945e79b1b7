"""Control's ``other_robots`` input for the safety filter: glue, no algorithm.

Subscribes ``other_robots`` (visualization_msgs/MarkerArray from perception: a cylinder per
other robot sensed, id = marker id, scale = diameter), keeps the newest list with each
robot's velocity (:class:`ispace_common.other_robots.MotionEstimate`) as
:class:`~ispace_control.safety_filter.Neighbour` and the capture stamp of their frame. A list
with a bad stamp or pose is refused on the node's :class:`~ispace_common.input_guard.InputGuard`
and the last one kept.
"""

from __future__ import annotations

from typing import Any

from ispace_common.conversions import stamped_robots
from ispace_common.other_robots import MotionEstimate
from ispace_common.qos import LATCHED_QOS
from ispace_common.validation import InvalidInputError
from visualization_msgs.msg import MarkerArray

from ispace_control.safety_filter import Neighbour


class NeighboursInput:
    """The other robots a control node's safety filter keeps clear of.

    :param node: the control node (its subscriptions and ``guard``).
    """

    def __init__(self, node: Any) -> None:
        self.node = node
        self.motion = MotionEstimate()
        self.robots: list[Neighbour] = []
        self.stamp = 0.0  # [s] capture time of the frame they were sensed in
        # latched as the planner subscribes it: the newest list is what the filter needs
        node.create_subscription(MarkerArray, 'other_robots', self.on_others, LATCHED_QOS)

    def on_others(self, msg: MarkerArray) -> None:
        """Take the other robots sensed in one frame (the first marker's stamp is its)."""
        try:
            t, robots = stamped_robots(msg)
        except (InvalidInputError, ValueError) as exc:
            self.node.guard.reject('other_robots', 'bad_robots', str(exc))
            return
        v = self.motion.update(t, [(i, x, y) for i, x, y, _, _ in robots])
        self.robots = [Neighbour(x, y, r, *v[i]) for i, x, y, _, r in robots]
        self.stamp = t
