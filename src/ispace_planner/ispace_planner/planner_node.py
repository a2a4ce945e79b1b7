"""ROS 2 node ``planner``: edge map + goal -> harmonic guidance field (thin glue).

Subscribes ``edge_map`` (nav_msgs/OccupancyGrid, 0 free / 100 edge, bottom row first),
``goal_pose`` (geometry_msgs/PoseStamped, frame ``map``) and, optionally, ``ugv_pose`` (to
say whether the goal is reachable from the robot). Publishes ``guidance_field``
(sensor_msgs/Image 32FC2, stored like the grid: bottom row first, channel 0 = map x,
channel 1 = map y), ``guidance_field/info`` (the edge map's MapMetaData) and
``goal_reachable`` (std_msgs/Bool). The info goes out again for every edge map taken, even
one that changes nothing: its ``map_load_time`` (the map's capture stamp) tells control
how fresh the field is.

The field is solved on the configuration space (``ispace_planner.configuration_space``):
the edge map's edges and the map's outside grown by ``body_radius + clearance_margin``,
with a disc of ``body_radius`` around the newest ``ugv_pose`` kept free. A goal on an edge
or within that growth of one is refused and reported unreachable.

With ``method: fm`` (the baseline NC, paper Sec. V.C) the node solves no field: on each new
edge map (its occupied cells) or goal it computes the fast marching travel time from the goal
on the same configuration space and publishes the path descended from the robot's newest
pose on ``plan`` (nav_msgs/Path, frame ``map``, latched, stamped with the map's capture; a
byte-identical map sends the last plan again with its stamp), ``goal_reachable`` as for the
field. Control in path-tracking mode needs no field, and a field of -grad(T) would not be the
paper's baseline. With ``fm_replan: goal`` (the paper's baseline) the path is planned once
per goal, from the first pose, and every later map sends that same path again with the
map's stamp: what the map shows afterwards changes nothing.

With other robots (``other_robots``: poses and marker ids) the configuration space and the
target come from the traffic rules (``right_of_way``, glue in ``traffic_input``): swept
discs, pass on the right, a yield waypoint while a robot stands on the goal, a wait (zero
field, ``goal_reachable`` true) or a back-off while the robots block every way.

The node counts how each new edge map was solved (``HarmonicField.kind``), the maps it
skipped and every solve's time; they go out with the refusals on ``diagnostics``
(:meth:`PlannerNode.solve_stats`), where a run with one process per node reads them.
"""

from __future__ import annotations

import sys
import time
from array import array
from collections import Counter
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from ispace_common.conversions import (
    field_to_image,
    occupancy_grid_to_array,
    points_to_path,
    same_grid,
    stamp_to_sec,
)
from ispace_common.frames import MAP_FRAME
from ispace_common.geometry import cell_to_map, map_to_cell
from ispace_common.input_guard import InputGuard
from ispace_common.lifecycle import ManagedNode
from ispace_common.node_main import run_node
from ispace_common.params import NodeParams, declare_params, refusal_of
from ispace_common.qos import EVENT_QOS, LATCHED_QOS, SENSOR_QOS
from ispace_common.validation import InvalidInputError, check_frame, check_point, check_stamp
from nav_msgs.msg import MapMetaData, OccupancyGrid, Path
from sensor_msgs.msg import Image
from std_msgs.msg import Bool, Header

from ispace_planner.configuration_space import configuration_space
from ispace_planner.fast_marching import plan_on
from ispace_planner.field import KINDS
from ispace_planner.harmonic import HarmonicField, solve, warm_up
from ispace_planner.planner_params import FM, PARAMS, solver_config
from ispace_planner.right_of_way import OtherRobot, without_others
from ispace_planner.traffic_input import OthersInput, traffic_config


class PlannerNode(ManagedNode):
    """Solves the harmonic field when the goal or the edge map changes.

    Managed: inactive, it keeps taking maps, goals and poses but publishes nothing; on
    activation it solves for what it has.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('planner', **kwargs)
        self.values = declare_params(self, PARAMS, on_change=self._on_params,
                                     extra_check=refusal_of(solver_config))
        self.config = solver_config(self.values)
        warm_up()  # compile (or load) the numba kernels now, not on the first map
        # latched: the controller may start after the planner and needs the last field now
        self.field_pub = self.create_publisher(Image, 'guidance_field', LATCHED_QOS)
        self.info_pub = self.create_publisher(MapMetaData, 'guidance_field/info', LATCHED_QOS)
        self.reach_pub = self.create_publisher(Bool, 'goal_reachable', LATCHED_QOS)
        # fm's path (the publisher exists in every method, as the graph table says), latched
        # like the field: a controller that joins late needs the last one at once
        self.plan_pub = self.create_publisher(Path, 'plan', LATCHED_QOS)
        self.plan_msg: Path | None = None  # the last plan published
        self.plan_goal: tuple[int, int] | None = None  # the goal cell it leads to
        self.travel: np.ndarray | None = None  # fm: the last travel time [cells]
        self.plans = 0
        # edge maps are latched by perception; goals are events. The other robots come just
        # before the edge map of their frame: subscribed first, they are taken first.
        self.others = OthersInput(self)
        self.create_subscription(OccupancyGrid, 'edge_map', self.on_map, LATCHED_QOS)
        self.create_subscription(PoseStamped, 'goal_pose', self.on_goal, EVENT_QOS)
        self.create_subscription(PoseStamped, 'ugv_pose', self.on_pose, SENSOR_QOS)
        self.map_msg: OccupancyGrid | None = None
        self.map_bytes: bytes | None = None
        self.edges: np.ndarray | None = None  # the edge map's obstacle cells
        # the same without the other robots, and its configuration space (goal checks)
        self.static_edges: np.ndarray | None = None
        self.static_occupied: np.ndarray | None = None
        self.occupied: np.ndarray | None = None  # the configuration space of the last solve
        self.goal_xy: tuple[float, float] | None = None
        self.robot_xy: tuple[float, float] | None = None
        self.field: HarmonicField | None = None
        self.reachable: bool | None = None
        self.solves = 0
        self.skipped_maps = 0
        # how each solve of a new edge map went (HarmonicField.kind), and every solve's time
        self.map_solves: Counter[str] = Counter({kind: 0 for kind in KINDS})
        self.solve_seconds = array('d')
        self.guard = InputGuard(self, extra=self.solve_stats)  # refused input, solve figures
        self.start_lifecycle(self.values['autostart'])

    def activated(self) -> None:
        """Active again: publish a field (or plan) for the map and goal taken meanwhile."""
        self.reachable = None
        if self.fm:
            self.plan_msg = None
        self.replan('goal_pose')

    @property
    def fm(self) -> bool:
        """Whether the method is fm (a path on ``plan``, no field)."""
        return bool(self.values['method'] == FM)

    def _on_params(self, values: NodeParams, changed: frozenset[str]) -> None:
        """Rebuild the solver's configuration after an accepted parameter change."""
        self.config = solver_config(values)
        self.others.traffic.config = traffic_config(values)

    def solve_stats(self) -> dict[str, object]:
        """The solve figures of the node's ``diagnostics``: what a run's summary reports.

        ``maps_skipped`` (byte-identical edge maps, not solved), ``maps_<kind>`` (new edge
        maps solved, by ``HarmonicField.kind``), ``solves``, ``solve_ms_p50`` and
        ``solve_ms_p90`` (every solve's time; empty before the first).
        """
        stats: dict[str, object] = {'maps_skipped': self.skipped_maps, 'solves': self.solves}
        stats.update({f'maps_{kind}': n for kind, n in self.map_solves.items()})
        times = np.frombuffer(self.solve_seconds, dtype=np.float64) * 1e3
        for name, q in (('solve_ms_p50', 0.5), ('solve_ms_p90', 0.9)):
            stats[name] = f'{np.quantile(times, q):.3f}' if len(times) else ''
        return stats

    @property
    def rejected(self) -> int:
        """Inputs refused so far (every topic and reason)."""
        return self.guard.total

    def _grid_point(self, x: float, y: float) -> tuple[float, float]:
        """Sub-cell grid coordinates (row, col) of map point (x, y) on the current map."""
        info = self.map_msg.info
        row, col = map_to_cell(x, y, info.resolution,
                               origin=(info.origin.position.x, info.origin.position.y))
        return float(row), float(col)

    def _cell(self, x: float, y: float) -> tuple[int, int] | None:
        """Grid cell (row, col) of map point (x, y), None outside the grid (or not finite)."""
        info = self.map_msg.info
        row, col = self._grid_point(x, y)
        r, c = float(np.rint(row)), float(np.rint(col))  # bounds first: int(inf) raises
        if 0 <= r < info.height and 0 <= c < info.width:
            return int(r), int(c)
        return None

    def on_map(self, msg: OccupancyGrid) -> None:
        """Take a new edge map (byte-identical ones are skipped) and re-solve."""
        try:
            check_frame('edge_map', msg.header.frame_id)
            check_stamp('edge_map', msg.header.stamp.sec, msg.header.stamp.nanosec)
            check_stamp('edge_map map_load_time', msg.info.map_load_time.sec,
                        msg.info.map_load_time.nanosec)
            cells = occupancy_grid_to_array(msg)
        except InvalidInputError as exc:
            self.guard.refuse('edge_map', exc)
            return
        data = bytes(msg.data)
        if self.active and self.map_msg is not None and data == self.map_bytes and same_grid(
                msg.info, self.map_msg.info) and self.others.unchanged():
            self.skipped_maps += 1
            if self.field is not None:  # the field is this map's: say so (control's freshness)
                self.info_pub.publish(msg.info)
            if self.plan_msg is not None:  # likewise the plan, stamped with this map's capture
                self.plan_msg.header.stamp = msg.header.stamp
                self.plan_pub.publish(self.plan_msg)
            return
        self.map_msg = msg
        self.map_bytes = data
        self.edges = cells >= self.values['occupied_threshold']
        self._static_space()
        self.replan('edge_map')

    def _other_robots(self) -> list[OtherRobot]:
        """The other robots sensed in the current map's frame, in cells."""
        return self.others.cells(self.map_msg.info, stamp_to_sec(self.map_msg.header.stamp))

    def _sizes(self) -> tuple[float, float]:
        """The growth (body radius + margin) and the own footprint radius [cells]."""
        res = self.map_msg.info.resolution
        radius = self.values['body_radius']
        return (radius + self.values['clearance_margin']) / res, radius / res

    def _robot_cell(self) -> tuple[float, float] | None:
        return self._grid_point(*self.robot_xy) if self.robot_xy is not None else None

    def _static_space(self) -> None:
        """The edge map without the other robots and its configuration space (goal checks)."""
        growth, footprint = self._sizes()
        others = self._other_robots()
        margin = self.values['robot_clear_margin'] / self.map_msg.info.resolution
        self.static_edges = (without_others(self.edges, others, margin=margin) if others
                             else self.edges)
        self.static_occupied = configuration_space(
            self.static_edges, growth=growth, robot=self._robot_cell(), footprint=footprint)
        self.occupied = self.static_occupied

    def on_goal(self, msg: PoseStamped) -> None:
        """Take a new goal and re-solve; a goal the map cannot take keeps the last field."""
        x, y = msg.pose.position.x, msg.pose.position.y
        try:
            check_frame('goal_pose', msg.header.frame_id)
            check_point('goal_pose position', x, y)
        except InvalidInputError as exc:
            self.guard.refuse('goal_pose', exc)
            return
        if self.map_msg is not None and not self._goal_ok(x, y, 'goal_pose'):
            return
        self.goal_xy = (x, y)
        self.replan('goal_pose')

    def on_pose(self, msg: PoseStamped) -> None:
        """Track the robot's position, for its footprint and ``goal_reachable``."""
        x, y = msg.pose.position.x, msg.pose.position.y
        try:
            check_frame('ugv_pose', msg.header.frame_id)
            check_point('ugv_pose position', x, y)
        except InvalidInputError as exc:
            self.guard.refuse('ugv_pose', exc)
            return
        self.robot_xy = (x, y)
        if self.fm and self.travel is not None and self.plan_msg is None:
            self.replan('ugv_pose')  # planned before any pose: the path starts here
            return
        if self.others.mode == 'wait' or (self.others.mode == 'yield'
                                          and self.others.traffic.waypoint is None):
            self.replan('ugv_pose')  # waiting for the robots (or for the first pose)
            return
        if self.field is None and self.travel is None:
            return
        cell = self._cell(x, y)
        if cell is not None and self.occupied[cell]:
            # the UGV left the footprint the last solve kept free, into the grown edges:
            # solve again with its footprint where it is now
            self._static_space()
            self.replan('ugv_pose')
        else:
            self.publish_reachable()

    def _goal_ok(self, x: float, y: float, topic: str) -> bool:
        """Whether map point (x, y) is a free interior cell of the map (else refused).

        :param topic: the input that brought the goal or the map it is checked on.
        """
        cell = self._cell(x, y)
        info = self.map_msg.info
        if cell is None or not (0 < cell[0] < info.height - 1 and 0 < cell[1] < info.width - 1):
            self.guard.reject(topic, 'goal_off_map', f'goal ({x:.3f}, {y:.3f}) m is outside '
                              'the map interior; keeping the previous field')
            return False
        if self.static_edges[cell]:
            self.guard.reject(topic, 'goal_occupied', f'goal ({x:.3f}, {y:.3f}) m is on an '
                              f'occupied cell {cell}: unreachable; keeping the previous field')
            self._say_unreachable()
            return False
        if self.static_occupied[cell]:
            grown = self.values['body_radius'] + self.values['clearance_margin']
            self.guard.reject(topic, 'goal_in_clearance', f'goal ({x:.3f}, {y:.3f}) m is within '
                              f'body_radius + clearance_margin ({grown:.3f} m) of an edge: '
                              'unreachable for this UGV; keeping the previous field')
            self._say_unreachable()
            return False
        return True

    def _say_unreachable(self) -> None:
        """Publish ``goal_reachable`` false (once) for a goal the map cannot take."""
        if self.reachable is not False and self.active:
            self.reachable = False
            self.reach_pub.publish(Bool(data=False))

    def replan(self, topic: str = 'goal_pose') -> None:
        """Solve toward the goal (warm from the last field) and publish the field.

        :param topic: the input that asked for it (a refused goal is counted on it).
        """
        if self.map_msg is None or self.goal_xy is None or not self.active:
            return
        if not self._goal_ok(*self.goal_xy, topic):
            return
        goal = self.others.target(self._cell(*self.goal_xy))  # the traffic rules'
        if goal is None:
            return
        if self.fm:
            if (self.values['fm_replan'] == 'goal' and self.plan_msg is not None
                    and self.plan_goal == goal):  # planned once for this goal: kept
                if topic == 'edge_map':  # the plan stands for this map too (freshness)
                    self.plan_msg.header.stamp = self.map_msg.header.stamp
                    self.plan_pub.publish(self.plan_msg)
                self.publish_reachable()
                return
            self._plan_fm(goal, topic)
            return
        warm = self.field if self.field is not None and self.field.goal == goal else None
        hf = solve(self.occupied, goal, warm=warm, config=self.config)
        self.field = hf
        self.solves += 1
        self.solve_seconds.append(hf.seconds)
        if topic == 'edge_map':
            self.map_solves[hf.kind] += 1
        header = Header(stamp=self.map_msg.header.stamp, frame_id=MAP_FRAME)
        self.field_pub.publish(field_to_image(hf.vx.astype(np.float32),
                                              hf.vy.astype(np.float32), header=header))
        self.info_pub.publish(self.map_msg.info)
        self.get_logger().debug(
            f'field solved in {hf.seconds * 1e3:.1f} ms ({hf.method}, {hf.iterations} it, '
            f'{hf.stalls} stalls, {hf.fallback_cells} fallback cells)')
        self.publish_reachable(force=True)

    def _plan_fm(self, goal: tuple[int, int], topic: str) -> None:
        """The fast marching path from the robot to ``goal``, published on ``plan``."""
        start = self._grid_point(*self.robot_xy) if self.robot_xy is not None else None
        t0 = time.perf_counter()
        self.travel, path_rc = plan_on(self.occupied, goal, start)
        self.solves += 1
        self.solve_seconds.append(time.perf_counter() - t0)
        if topic == 'edge_map':
            self.map_solves[FM] += 1
        if len(path_rc):
            info = self.map_msg.info
            xs, ys = cell_to_map(path_rc[:, 0], path_rc[:, 1], info.resolution,
                                 origin=(info.origin.position.x, info.origin.position.y))
            header = Header(stamp=self.map_msg.header.stamp, frame_id=MAP_FRAME)
            self.plan_msg = points_to_path(np.column_stack([xs, ys]), header)
            self.plan_goal = goal
            self.plan_pub.publish(self.plan_msg)
            self.plans += 1
        self.publish_reachable(force=True)

    def publish_reachable(self, force: bool = False) -> None:
        """Publish whether the robot's cell reaches the goal, when it changed or ``force``."""
        if (self.travel if self.fm else self.field) is None or not self.active:
            return  # nothing planned by the method in use yet (it was changed)
        if self.fm:
            reach = np.isfinite(self.travel)
            reachable = True
        else:
            reach = self.field.reachable
            reachable = self.field.reachable_goal
        if self.robot_xy is not None:
            cell = self._cell(*self.robot_xy)
            reachable = cell is not None and bool(reach[cell])
        if force or reachable != self.reachable:
            if not reachable:
                self.get_logger().warning('goal is unreachable: the field is zero around the '
                                          'robot, which will stay where it is',
                                          throttle_duration_sec=1.0)
            self.reachable = reachable
            self.reach_pub.publish(Bool(data=reachable))


def main(args: list[str] | None = None) -> None:
    """Console script ``ispace-planner``."""
    sys.exit(run_node(lambda: PlannerNode(), args))


__all__ = ['FM', 'PARAMS', 'PlannerNode', 'main', 'solver_config']
