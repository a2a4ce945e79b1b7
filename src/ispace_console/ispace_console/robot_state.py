"""What the console knows of one robot, fed by the node's callbacks (no ROS imports).

The node turns messages into plain values and calls the ``on_*`` methods here; the state
message, the goal checks and the ideal path come from this record. Times are ``now``
arguments (monotonic wall seconds) so that a test can drive them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from ispace_common.geometry import map_to_cell
from ispace_planner.right_of_way import OtherRobot, without_others
from numpy.typing import NDArray

from ispace_console.goals import Clearance, GoalCheck, GridModel, check_goal, edges_of
from ispace_console.status import RobotFacts, SpeedMeter, derive_status
from ispace_console.view_data import Trajectory, thin, trace_path

LINKS = ('uplink', 'downlink')
POSE_TIMEOUT = 2.0  # [s] without a pose: no_pose
PATH_WAIT = 3.0  # [s] after a goal, the first field whose path reaches it is waited for


@dataclass
class LinkState:
    """A relay's settings and what its diagnostics measured over their recent window."""

    delay: float = 0.0
    jitter: float = 0.0
    loss: float = 0.0
    measured_delay_ms: float | None = None
    measured_loss: float | None = None

    def as_json(self) -> dict[str, Any]:
        """The link's entry of the state message."""
        return {'delay': self.delay, 'jitter': self.jitter, 'loss': self.loss,
                'measured_delay_ms': self.measured_delay_ms,
                'measured_loss': self.measured_loss}


@dataclass
class RobotState:
    """One robot's grid, pose, goal, field, links and control, as last heard."""

    robot: str
    clearance: Clearance = field(default_factory=Clearance)
    arrive_radius: float = 0.1  # [m]
    robot_clear_margin: float = 0.05  # [m] cleared around another robot (the planner's)
    hold: bool = False
    model: GridModel | None = None
    edges: NDArray[np.bool_] | None = None
    others: list[tuple[float, float, float]] = field(default_factory=list)  # x, y, radius [m]
    pose: tuple[float, float, float] | None = None
    pose_time: float | None = None
    goal: tuple[float, float] | None = None
    goal_time: float = 0.0
    reachable: bool | None = None
    command_time: float | None = None
    path: list[list[float]] = field(default_factory=list)
    path_pending: bool = False
    trajectory: Trajectory = field(default_factory=Trajectory)
    speed: SpeedMeter = field(default_factory=SpeedMeter)
    links: dict[str, LinkState] = field(
        default_factory=lambda: {k: LinkState() for k in LINKS})

    def on_map(self, grid: NDArray[np.int8], model: GridModel) -> bool:
        """A new edge map (stored bottom row first); whether its grid changed."""
        changed = model != self.model
        self.model = model
        self.edges = edges_of(grid, self.clearance.occupied_threshold)
        return changed

    def on_pose(self, x: float, y: float, yaw: float, stamp: float, now: float) -> None:
        """A perceived pose [m, rad] captured at ``stamp`` [s], taken at ``now``."""
        self.pose = (x, y, yaw)
        self.pose_time = now
        self.speed.add(stamp, x, y)
        self.trajectory.add(x, y)

    def on_goal(self, x: float, y: float, now: float) -> None:
        """A goal sent to the planner (by this console or anyone else)."""
        self.goal = (x, y)
        self.goal_time = now
        self.reachable = None
        self.path = []
        self.path_pending = True
        self.trajectory.clear()
        if self.pose is not None:
            self.trajectory.add(self.pose[0], self.pose[1])

    def on_field(self, vx: NDArray[np.float32], vy: NDArray[np.float32], model: GridModel,
                 now: float) -> None:
        """A new guidance field: the ideal path of a new goal is traced on it."""
        if not self.path_pending or self.pose is None or self.goal is None:
            return
        path = trace_path(vx, vy, model, (self.pose[0], self.pose[1]), self.goal)
        end = path[-1]
        reached = math.hypot(end[0] - self.goal[0], end[1] - self.goal[1]) <= 2 * model.resolution
        if reached or now - self.goal_time > PATH_WAIT:
            self.path = thin(path)
            self.path_pending = False

    def on_plan(self, points: NDArray[np.float64]) -> None:
        """The planner's path (``method: fm``): the ideal path of a new goal."""
        if self.path_pending and len(points):
            self.path = thin(points)
            self.path_pending = False

    def on_diagnostics(self, link: str, values: dict[str, str]) -> None:
        """A relay's diagnostics key/values: its recent delay [s] and loss (empty: none)."""
        state = self.links[link]
        delay, loss = _number(values.get('recent_delay_p50')), _number(values.get('recent_loss'))
        if 'recent_delay_p50' in values:
            state.measured_delay_ms = None if delay is None else round(1e3 * delay, 1)
        if 'recent_loss' in values:
            state.measured_loss = None if loss is None else round(loss, 4)

    def check(self, x: float, y: float) -> GoalCheck:
        """Whether a goal at map point (x, y) [m] would be taken (see ``goals``)."""
        if self.model is None or self.edges is None:
            return GoalCheck(False, x, y, f'goal refused: no map of {self.robot} yet')
        edges = self.edges
        if self.others:  # another robot is no obstacle to a goal (the planner yields)
            res, origin = self.model.resolution, self.model.origin
            cells = []
            for i, (ox, oy, radius) in enumerate(self.others):
                row, col = map_to_cell(ox, oy, res, origin=origin)
                cells.append(OtherRobot(marker_id=i, row=float(row), col=float(col),
                                        radius=radius / res))
            edges = without_others(edges, cells, margin=self.robot_clear_margin / res)
        robot = None if self.pose is None else (self.pose[0], self.pose[1])
        return check_goal(x, y, model=self.model, edges=edges, clearance=self.clearance,
                          robot=robot, name=self.robot)

    def status(self, now: float) -> str:
        """The robot's status now (``status.derive_status``)."""
        facts = RobotFacts(
            pose_age=None if self.pose_time is None else now - self.pose_time,
            goal=self.goal, reachable=self.reachable, hold=self.hold,
            pose=None if self.pose is None else (self.pose[0], self.pose[1]))
        return derive_status(facts, arrive_radius=self.arrive_radius, pose_timeout=POSE_TIMEOUT)

    def as_json(self, now: float) -> dict[str, Any]:
        """The robot's entry of the state message."""
        return {
            'status': self.status(now),
            'pose': None if self.pose is None else [round(v, 4) for v in self.pose],
            'speed': round(self.speed.speed, 4),
            'command_age_s': (None if self.command_time is None
                              else round(now - self.command_time, 3)),
            'goal': None if self.goal is None else [round(v, 4) for v in self.goal],
            'reachable': self.reachable,
            'radius': self.clearance.body_radius,
            'trajectory': self.trajectory.as_list(),
            'path': self.path,
            'links': {k: v.as_json() for k, v in self.links.items()},
        }


def _number(text: str | None) -> float | None:
    """A diagnostics value as a finite number (None: empty or not one)."""
    try:
        value = float(text) if text else None
    except ValueError:
        return None
    return value if value is not None and math.isfinite(value) else None
