"""Control's ``plan`` input in path-tracking mode (the baseline NC): glue, no algorithm.

Subscribes ``plan`` (nav_msgs/Path, frame ``map``, latched like the guidance field) and
keeps the newest good path as a :class:`~ispace_control.path_tracking.TrackPath`; a path
with a bad stamp or frame, no pose or a point that is not a bounded map point is refused
on the node's :class:`~ispace_common.input_guard.InputGuard` and the last one kept.
"""

from __future__ import annotations

from typing import Any

from ispace_common.conversions import path_to_points, stamp_to_sec
from ispace_common.qos import LATCHED_QOS
from ispace_common.validation import (
    InvalidInputError,
    check_finite_array,
    check_frame,
    check_point,
    check_stamp,
)
from nav_msgs.msg import Path

from ispace_control.path_tracking import TrackPath

# The tracking modes of the control node: on the guidance field, or along a stored path.
MODES = ('goal_seeking', 'path_tracking')


class PlanInput:
    """The newest ``plan`` of a control node and its capture stamp.

    :param node: the control node (its subscriptions and ``guard``).
    """

    def __init__(self, node: Any) -> None:
        self.node = node
        self.path: TrackPath | None = None
        self.stamp = 0.0  # [s] capture time of the map the plan was made on
        self.received = 0
        # latched: a controller that starts after the planner needs its last plan at once
        node.create_subscription(Path, 'plan', self._on_plan, LATCHED_QOS)

    def _on_plan(self, msg: Path) -> None:
        try:
            check_frame('plan', msg.header.frame_id)
            check_stamp('plan', msg.header.stamp.sec, msg.header.stamp.nanosec)
            points = path_to_points(msg)
            if not len(points):
                raise InvalidInputError('empty', 'plan has no pose')
            check_finite_array('plan', points)
            for x, y in (points.min(axis=0), points.max(axis=0)):
                check_point('plan point', float(x), float(y))
        except InvalidInputError as exc:
            self.node.guard.refuse('plan', exc)
            return
        self.path = TrackPath.of(points)
        self.stamp = stamp_to_sec(msg.header.stamp)
        self.received += 1

    def refusal(self, now: float, timeout: float) -> tuple[str, str] | None:
        """(reason, text) of why no step can run on the plan now, or None.

        :param timeout: a plan whose map was captured longer ago than this [s] is stale
            (0: never; a zero stamp is never stale).
        """
        if self.path is None:
            return 'no_plan', 'no plan yet'
        age = now - self.stamp if self.stamp > 0.0 else 0.0
        if 0.0 < timeout < age:
            return 'stale_plan', f'plan is {age:.2f} s old (> {timeout} s): no planner?'
        return None
