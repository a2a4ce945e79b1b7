"""The planner's ``other_robots`` input and traffic parameters: glue, no algorithm.

Subscribes ``other_robots`` (visualization_msgs/MarkerArray from perception: a cylinder per
other robot sensed, id = marker id, scale = diameter), keeps the newest list with each
robot's velocity (:class:`ispace_common.other_robots.MotionEstimate`) and gives them to
the planner in grid cells (``right_of_way.OtherRobot``). A list with a bad stamp or pose
is refused on the node's :class:`~ispace_common.input_guard.InputGuard` and the last one kept.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from ispace_common.conversions import field_to_image, stamp_to_sec, stamped_robots
from ispace_common.frames import MAP_FRAME
from ispace_common.geometry import map_to_cell
from ispace_common.markers import MAX_MARKER_ID
from ispace_common.other_robots import STANDING_SPEED, TRAFFIC_SCHEMES, MotionEstimate
from ispace_common.params import Param
from ispace_common.qos import LATCHED_QOS
from ispace_common.validation import InvalidInputError
from nav_msgs.msg import MapMetaData
from numpy.typing import NDArray
from std_msgs.msg import Bool, Header
from visualization_msgs.msg import MarkerArray

from ispace_planner.configuration_space import configuration_space
from ispace_planner.deadlock import Deadlock, DeadlockConfig, blocker_of, yield_cell
from ispace_planner.right_of_way import (
    OtherRobot,
    RightOfWay,
    TrafficConfig,
    connected,
    labels_of,
    standing_discs,
)

OTHERS_MAX_AGE = 1.0  # [s] other robots farther than this from the map's frame are not used
MAX_MAP_AGE = 2.0  # [s] the most map age the other robots' motion is extrapolated over

TRAFFIC_PARAMS = (
    Param('traffic', 'rules', 'How the other robots enter the field: rules (swept discs, '
          'keep right, yield), filter (cleared: the field is the static workspace, control '
          "filters the command) or none (only through the edge map's edges).",
          choices=TRAFFIC_SCHEMES, read_only=True),
    Param('marker_id', 0, 'Marker id of this UGV: blocked by a robot of a lower id, it backs '
          'off (the lower id goes first).', low=0, high=MAX_MARKER_ID, read_only=True),
    Param('robot_margin', TrafficConfig.robot_margin, 'Another robot (other_robots) is an '
          'obstacle disc of its radius plus this [m], swept along its motion over robot_lead '
          'plus the age of the map.', low=0.0, high=1.0),
    Param('robot_lead', 0.2, "Beyond the age of the map, how far ahead the other robots' "
          'motion (estimated from their poses) is taken [s].', low=0.0, high=5.0),
    Param('robot_clear_margin', TrafficConfig.clear_margin, 'Cleared beyond another '
          "robot's radius around its pose, its own edges, before its disc is drawn [m].",
          low=0.0, high=1.0),
    Param('keep_right_stub', TrafficConfig.stub_length, 'Pass on the right: a stub this long '
          "[m] on each near robot's left side as seen from this UGV; 0 = no rule.",
          low=0.0, high=2.0),
    Param('keep_right_range', TrafficConfig.stub_range, 'Robots within this distance of the '
          'UGV get the pass-on-the-right stub [m].', low=0.0, high=100.0),
    Param('goal_hysteresis', TrafficConfig.goal_hysteresis, 'A goal covered by another '
          "robot's disc is replaced by a waypoint on its right until the goal is this far "
          'outside every disc [m].', low=0.0, high=1.0),
)


def traffic_config(values: Mapping[str, Any]) -> TrafficConfig:
    """The traffic rules' configuration from the node's parameter values."""
    return TrafficConfig(
        clear_margin=values['robot_clear_margin'], robot_margin=values['robot_margin'],
        stub_length=values['keep_right_stub'], stub_range=values['keep_right_range'],
        goal_hysteresis=values['goal_hysteresis'])


class OthersInput:
    """The newest ``other_robots`` of a planner node, with velocities, and the rules' state.

    :param node: the planner node (its subscriptions, publishers, map, pose and ``guard``).
    """

    def __init__(self, node: Any) -> None:
        self.node = node
        self.scheme: str = node.values['traffic']
        self.traffic = RightOfWay(traffic_config(node.values))
        self.deadlock = Deadlock(DeadlockConfig())  # traffic filter: who gives way
        self.mode = 'goal'  # the traffic plan of the last solve (right_of_way.MODES)
        self.waits = 0  # maps on which the robots blocked every way (zero field)
        self.motion = MotionEstimate()
        # (marker id, x, y, radius, vx, vy) [m, m/s] and their frame's stamp [s]
        self.robots: list[tuple[int, float, float, float, float, float]] = []
        self.stamp = -1.0
        self._planned: list[tuple[int, float, float, float, float, float]] = []  # last used
        self.received = 0
        node.create_subscription(MarkerArray, 'other_robots', self.on_others, LATCHED_QOS)

    def on_others(self, msg: MarkerArray) -> None:
        """Take the other robots sensed in one frame (the first marker's stamp is its)."""
        try:
            t, robots = stamped_robots(msg)
        except (InvalidInputError, ValueError) as exc:
            self.node.guard.reject('other_robots', 'bad_robots', str(exc))
            return
        self.received += 1
        v = self.motion.update(t, [(i, x, y) for i, x, y, _, _ in robots])
        self.robots = [(i, x, y, r, *v[i]) for i, x, y, _, r in robots]
        self.stamp = t

    def unchanged(self) -> bool:
        """Whether the robots are those of the last plan (and it was not a wait).

        With traffic ``none`` they never matter.
        """
        return self.scheme == 'none' or (self.robots == self._planned and self.mode != 'wait')

    def cells(self, info: MapMetaData, map_stamp: float) -> list[OtherRobot]:
        """The other robots on a map of ``info`` captured at ``map_stamp`` [s], in cells.

        Empty when none were sensed within ``OTHERS_MAX_AGE`` of the map's frame, and with
        traffic ``none`` (the edge map as it is).
        """
        if (self.scheme == 'none' or not self.robots
                or abs(map_stamp - self.stamp) > OTHERS_MAX_AGE):
            return []
        res = info.resolution
        origin = (info.origin.position.x, info.origin.position.y)
        out = []
        for marker_id, x, y, radius, vx, vy in self.robots:
            row, col = map_to_cell(x, y, res, origin=origin)
            out.append(OtherRobot(marker_id=marker_id, row=float(row), col=float(col),
                                  radius=radius / res, v_row=vy / res, v_col=vx / res))
        return out

    def _standing(self, goal: tuple[int, int]) -> NDArray[np.bool_]:
        """Traffic ``filter``: the robots that stand are obstacles of the field.

        Parked robots, or robots stopped by others: the field leads round them; the moving
        ones are the safety filter's. When they close every way to the goal, they are left
        out (the goal is not unreachable: they will move).

        :returns: the edges the field is solved on.
        """
        n = self.node
        static: NDArray[np.bool_] = n.static_edges
        others = n._other_robots()
        if not others:
            return static
        res = n.map_msg.info.resolution
        growth, footprint = n._sizes()
        edges = standing_discs(static, others, margin=n.values['robot_margin'] / res,
                               speed=STANDING_SPEED / res, goal=goal, keep_clear=growth + 1.0)
        if edges is static:
            return static
        own = n._robot_cell()
        occupied = configuration_space(edges, growth=growth, robot=own, footprint=footprint)
        if own is not None and not connected(labels_of(occupied), own, goal):
            return static  # they close every way: the filter's to wait for
        n.occupied = occupied
        return edges

    def _unlock(self, goal: tuple[int, int], edges: NDArray[np.bool_]) -> tuple[int, int]:
        """Traffic ``filter``: the goal, or a yield waypoint while deadlocked.

        Deadlocked next to a robot of a lower marker id, this one gives way
        (``ispace_planner.deadlock``).

        :param edges: the edges the field is solved on (:meth:`_standing`).
        """
        n = self.node
        own = n._robot_cell()
        if own is None:
            return goal
        res = n.map_msg.info.resolution
        t = stamp_to_sec(n.map_msg.header.stamp)
        distance = math.hypot(own[0] - goal[0], own[1] - goal[1]) * res
        dl, others = self.deadlock, n._other_robots()
        if dl.waypoint is not None:
            if not (dl.release(t, own, others, res) or n.occupied[dl.waypoint]):
                return dl.waypoint
            dl.restart(t, distance)
            self._say('goal', goal, goal)
            return goal
        if not dl.update(t, distance, goal):
            return goal
        blocker = blocker_of(own, n.values['marker_id'], others, resolution=res,
                             reach=dl.config.blocker_range)
        if blocker is None:
            return goal
        growth, footprint = n._sizes()
        # where to: not where the others are (standing or not), the blocker's way aside
        drawn = standing_discs(edges, [o for o in others if o is not blocker],
                               margin=n.values['robot_margin'] / res, speed=math.inf,
                               goal=None, keep_clear=0.0)
        free = ~configuration_space(drawn, growth=growth)  # no footprint freed
        cell = yield_cell(free, own, blocker, own_radius=footprint,
                          margin=dl.config.margin / res, ahead=dl.config.clear_ahead / res)
        if cell is None:
            return goal
        dl.waypoint, dl.blocker, dl.yielded_at = cell, blocker.marker_id, t
        self._say('yield', cell, goal)
        return cell

    def _say(self, mode: str, target: tuple[int, int] | None, goal: tuple[int, int]) -> None:
        """Log a change of the traffic plan's mode (and its target when not the goal)."""
        if mode != self.mode:
            self.node.get_logger().info(f'traffic: {self.mode} -> {mode}' + (
                f' (waypoint cell {target})' if target != goal else ''))
            self.mode = mode

    def target(self, goal: tuple[int, int]) -> tuple[int, int] | None:
        """The traffic rules' target (goal or yield waypoint); sets the node's ``occupied``.

        Traffic ``filter`` and ``none``: the goal on the map without the rules.

        None: wait (the robots block every way to the goal): a zero field goes out (no plan
        with ``method: fm``), with ``goal_reachable`` true unless the goal is unreachable
        even without the robots.
        """
        n = self.node
        if self.scheme != 'rules':  # the static workspace (filter) or the edge map (none)
            self._planned = list(self.robots)
            n.occupied = n.static_occupied
            if self.scheme == 'filter':
                return self._unlock(goal, self._standing(goal))
            return goal
        others = n._other_robots()
        growth, footprint = n._sizes()
        now = n.get_clock().now().nanoseconds * 1e-9
        age = min(max(0.0, now - stamp_to_sec(n.map_msg.header.stamp)), MAX_MAP_AGE)
        self._planned = list(self.robots)
        plan = self.traffic.plan(
            n.edges if others else n.static_edges, own=n._robot_cell(), goal=goal,
            others=others, lead=age + n.values['robot_lead'],
            resolution=n.map_msg.info.resolution, growth=growth, footprint=footprint,
            own_id=n.values['marker_id'])
        n.occupied = plan.occupied
        self._say(plan.mode, plan.target, goal)
        if plan.target is not None:
            return plan.target
        self.waits += 1
        if not n.fm:  # no field: the robot waits where it is
            n.field = None
            header = Header(stamp=n.map_msg.header.stamp, frame_id=MAP_FRAME)
            zero = np.zeros(n.edges.shape, np.float32)
            n.field_pub.publish(field_to_image(zero, zero, header=header))
            n.info_pub.publish(n.map_msg.info)
        if plan.reachable != n.reachable:
            n.reachable = plan.reachable
            n.reach_pub.publish(Bool(data=plan.reachable))
        return None
