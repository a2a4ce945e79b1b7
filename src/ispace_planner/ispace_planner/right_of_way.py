"""Traffic rules of one UGV's planner among other UGVs: discs, keep right, yield (no ROS).

The edge map shows every other robot as the edges of its body (and its JPEG ringing). With
the other robots' poses and marker ids (perception's ``other_robots``) the planner replaces
those edges by a model it controls, before growing the map by its own size:

- each other robot is a capsule from its measured centre to where its motion (estimated
  from its pose history, :class:`ispace_common.other_robots.MotionEstimate`) takes it over
  ``lead`` seconds (the age of the frame plus a look-ahead: what the link's delay hides),
  of radius its body radius plus ``robot_margin``; so the least distance between two
  centres keeps that margin;
- pass on the right: a short stub on the left side of each near robot as seen from this
  one, so two robots meeting head-on both keep right (it breaks the symmetry of swaps and
  makes antipodal groups circulate like a roundabout);
- yield: a goal covered by another robot's model is replaced by a waypoint beside that robot
  on its right-hand side (free and connected to this UGV), kept until the goal is clear of
  every model by ``goal_hysteresis``.

When the target is not connected to the UGV with the stubs, the stubs are left out; when it
is not connected with the discs either, the plan is ``wait`` (no target), or ``retreat`` (back
off, away from it) when the nearest robot has a lower marker id: the lower id goes first, so
two robots that block each other's way (in a gap) do not both wait. Arrays are
(row, col) grid cells, bottom row first; positions and radii in cells, configuration in
metres. With no other robot the configuration space is the plain one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from ispace_planner.configuration_space import configuration_space, free_disc

Cell = tuple[float, float]  # (row, col), sub-cell

MODES = ('goal', 'yield', 'retreat', 'wait')


@dataclass(frozen=True, kw_only=True)
class OtherRobot:
    """Another robot as this UGV's planner sees it (grid cells).

    :param v_row: its velocity along rows [cells/s]; ``v_col`` along columns.
    """

    marker_id: int
    row: float
    col: float
    radius: float  # body radius [cells]
    v_row: float = 0.0
    v_col: float = 0.0


@dataclass(frozen=True, kw_only=True)
class TrafficConfig:
    """The traffic rules (lengths in metres).

    :param clear_margin: cleared beyond another robot's body radius (its own edges) [m].
    :param robot_margin: another robot's model: its body radius plus this [m].
    :param stub_length: the pass-on-the-right stub beyond the model's rim [m]; 0 = no rule.
    :param stub_range: robots whose centre is within this of the UGV get a stub [m].
    :param goal_hysteresis: a yield ends when the goal is this far outside every model [m].
    """

    clear_margin: float = 0.11
    robot_margin: float = 0.05
    stub_length: float = 0.5
    stub_range: float = 3.0
    goal_hysteresis: float = 0.05

    def __post_init__(self) -> None:
        for name in ('clear_margin', 'robot_margin', 'stub_length', 'stub_range',
                     'goal_hysteresis'):
            if not getattr(self, name) >= 0:
                raise ValueError(f'{name} must be >= 0, got {getattr(self, name)}')


@dataclass(frozen=True, kw_only=True)
class TrafficPlan:
    """What to solve: the configuration space and the target on it.

    :param occupied: the cells the UGV's centre may not take.
    :param target: the goal, a yield waypoint (``mode`` yield), or None (``mode`` wait).
    :param stubs: whether the pass-on-the-right stubs are in ``occupied``.
    :param reachable: wait: whether the goal is reachable once the robots have moved (the
        map without them); otherwise True (the solve tells).
    """

    occupied: NDArray[np.bool_]
    target: tuple[int, int] | None
    mode: str
    stubs: bool = False
    reachable: bool = True


def capsule(mask: NDArray[np.bool_], a: Cell, b: Cell, radius: float) -> None:
    """Set, in place, the cells whose centre is within ``radius`` of segment a-b."""
    h, w = mask.shape
    r0 = max(0, math.floor(min(a[0], b[0]) - radius))
    r1 = min(h, math.ceil(max(a[0], b[0]) + radius) + 1)
    c0 = max(0, math.floor(min(a[1], b[1]) - radius))
    c1 = min(w, math.ceil(max(a[1], b[1]) + radius) + 1)
    if r0 >= r1 or c0 >= c1:
        return
    rr, cc = np.ogrid[r0:r1, c0:c1]
    dr, dc = b[0] - a[0], b[1] - a[1]
    length2 = dr * dr + dc * dc
    t = 0.0 if length2 == 0 else np.clip(((rr - a[0]) * dr + (cc - a[1]) * dc) / length2, 0, 1)
    d2 = (rr - a[0] - t * dr) ** 2 + (cc - a[1] - t * dc) ** 2
    mask[r0:r1, c0:c1] |= d2 <= radius * radius


def segment_distance(p: Cell, a: Cell, b: Cell) -> float:
    """Distance from point p to segment a-b [cells]."""
    dr, dc = b[0] - a[0], b[1] - a[1]
    length2 = dr * dr + dc * dc
    t = 0.0 if length2 == 0 else min(1.0, max(0.0, (
        (p[0] - a[0]) * dr + (p[1] - a[1]) * dc) / length2))
    return math.hypot(p[0] - a[0] - t * dr, p[1] - a[1] - t * dc)


def ahead(other: OtherRobot, lead: float) -> Cell:
    """Where ``other`` is after ``lead`` seconds at its velocity."""
    return other.row + other.v_row * lead, other.col + other.v_col * lead


def left_of(own: Cell, to: Cell) -> Cell | None:
    """The unit vector to the left of the direction own -> to (None when they coincide)."""
    dr, dc = to[0] - own[0], to[1] - own[1]
    n = math.hypot(dr, dc)
    if n < 1e-9:
        return None
    return dc / n, -dr / n  # (row, col) = (y, x): left of (x, y) is (-y, x)


def without_others(edges: NDArray[np.bool_], others: list[OtherRobot], *,
                   margin: float) -> NDArray[np.bool_]:
    """``edges`` with a disc of each other robot's radius plus ``margin`` [cells] cleared."""
    out = edges
    for o in others:
        out = free_disc(out, (o.row, o.col), radius=o.radius + margin)
    return out


def standing_discs(edges: NDArray[np.bool_], others: list[OtherRobot], *, margin: float,
                   speed: float, goal: Cell | None, keep_clear: float) -> NDArray[np.bool_]:
    """``edges`` with a disc of radius + ``margin`` [cells] for each other robot that stands.

    A robot stands when its speed is below ``speed`` [cells/s] (parked at its goal, or
    stopped by another); one whose disc comes within ``keep_clear`` [cells] of ``goal`` is
    left out (it will move off, and the goal stays a goal).
    """
    out = edges
    for o in others:
        if math.hypot(o.v_row, o.v_col) >= speed:
            continue
        rim = o.radius + margin
        if goal is not None and math.hypot(o.row - goal[0], o.col - goal[1]) <= rim + keep_clear:
            continue
        if out is edges:
            out = edges.copy()
        capsule(out, (o.row, o.col), (o.row, o.col), rim)
    return out


def model_mask(shape: tuple[int, int], own: Cell | None, others: list[OtherRobot], *,
               lead: float, margin: float, stub: float, stub_range: float,
               stubs: bool) -> NDArray[np.bool_]:
    """The other robots' models (capsules, and their stubs with ``stubs``); cells."""
    mask = np.zeros(shape, dtype=bool)
    for o in others:
        end = ahead(o, lead)
        rim = o.radius + margin
        capsule(mask, (o.row, o.col), end, rim)
        if not (stubs and stub > 0 and own is not None):
            continue
        if math.hypot(end[0] - own[0], end[1] - own[1]) > stub_range:
            continue
        left = left_of(own, end)
        if left is None:
            continue
        a = (end[0] + left[0] * rim, end[1] + left[1] * rim)
        b = (end[0] + left[0] * (rim + stub), end[1] + left[1] * (rim + stub))
        capsule(mask, a, b, 1.0)
    return mask


def nearest(goal: Cell, others: list[OtherRobot], *, lead: float) -> tuple[OtherRobot, float]:
    """The other robot whose capsule's rim is nearest ``goal``, and that distance [cells]."""
    return min(((o, segment_distance(goal, (o.row, o.col), ahead(o, lead)) - o.radius)
                for o in others), key=lambda pair: pair[1])


def covering(goal: Cell, others: list[OtherRobot], *, lead: float,
             reach: float) -> OtherRobot | None:
    """The other robot nearest ``goal`` if its capsule's rim is within ``reach`` of it."""
    if not others:
        return None
    other, d = nearest(goal, others, lead=lead)
    return other if d <= reach else None


def labels_of(occupied: NDArray[np.bool_]) -> NDArray[np.int32]:
    """Connected components (4-neighbour) of the free cells; 0 on occupied cells."""
    _, labels = cv2.connectedComponents((~occupied).astype(np.uint8), connectivity=4)
    return labels.astype(np.int32, copy=False)


def _cell(p: Cell, shape: tuple[int, ...]) -> tuple[int, int] | None:
    r, c = round(p[0]), round(p[1])
    if 0 < r < shape[0] - 1 and 0 < c < shape[1] - 1:
        return r, c
    return None


def connected(labels: NDArray[np.int32], a: Cell, b: Cell) -> bool:
    """Whether cells a and b are free and in one component of ``labels``."""
    ca, cb = _cell(a, labels.shape), _cell(b, labels.shape)
    return (ca is not None and cb is not None and labels[ca] != 0
            and labels[ca] == labels[cb])


# Directions tried for a retreat, from straight away from the blocker (negative: right) [deg].
RETREAT_ANGLES = (0, -30, 30, -60, 60, -90, 90)
# Directions tried for a yield waypoint, from the blocker's right-hand side [deg].
YIELD_ANGLES = (0, 30, -30, 60, -60, 90, -90, 120, -120, 150, -150, 180)


def yield_waypoint(labels: NDArray[np.int32], own: Cell, centre: Cell, *, rim: float,
                   depth: float) -> tuple[int, int] | None:
    """A free cell beside ``centre`` on its right as seen from ``own``, connected to ``own``.

    Tried from the right-hand side round both ways, at distances from ``rim`` to ``rim +
    depth`` [cells] from ``centre``; None when no such cell is free and connected.
    """
    left = left_of(own, centre) or (1.0, 0.0)
    base = math.atan2(-left[0], -left[1])  # the right-hand direction, angle in (row, col)
    steps = max(1, math.ceil(depth))
    for angle in YIELD_ANGLES:
        a = base + math.radians(angle)
        for k in range(steps + 1):
            d = rim + k
            p = (centre[0] + d * math.sin(a), centre[1] + d * math.cos(a))
            if connected(labels, own, p):
                cell = _cell(p, labels.shape)
                assert cell is not None
                return cell
    return None


class RightOfWay:
    """The traffic rules with their state: whether the UGV yields, and its waypoint."""

    def __init__(self, config: TrafficConfig = TrafficConfig()) -> None:
        self.config = config
        self.waypoint: tuple[int, int] | None = None  # set while yielding
        self.retreat_point: tuple[int, int] | None = None  # set while backing off

    def plan(self, edges: NDArray[np.bool_], *, own: Cell | None, goal: tuple[int, int],
             others: list[OtherRobot], lead: float, resolution: float, growth: float,
             footprint: float, own_id: int = 0) -> TrafficPlan:
        """The configuration space and target of one solve.

        :param edges: the edge map's obstacle cells (the other robots' edges in them).
        :param own: the UGV's position, or None before its first pose.
        :param lead: how far ahead the others' motion is taken [s].
        :param resolution: metres per cell.
        :param growth: the UGV's body radius plus margin [cells]; ``footprint`` its body
            radius [cells], freed around ``own``.
        :param own_id: the UGV's marker id: blocked by a robot of a lower one, it backs off.
        """
        if not others:
            self.waypoint = None
            return TrafficPlan(occupied=configuration_space(
                edges, growth=growth, robot=own, footprint=footprint), target=goal,
                mode='goal')
        cfg = self.config
        base = without_others(edges, others, margin=cfg.clear_margin / resolution)
        margin = cfg.robot_margin / resolution
        rim = margin + growth  # an other's model grown: beyond its body radius [cells]
        # a goal this close to a model's rim is covered (one cell more than the growth's
        # rounding); a yield ends only beyond it by the hysteresis
        reach = rim + 1.0 + (cfg.goal_hysteresis / resolution if self.waypoint else 0.0)
        yielding = covering(goal, others, lead=lead, reach=reach) is not None
        for stubs in ((True, False) if cfg.stub_length > 0 else (False,)):
            occupied = configuration_space(
                base | model_mask(edges.shape, own, others, lead=lead, margin=margin,
                                  stub=cfg.stub_length / resolution,
                                  stub_range=cfg.stub_range / resolution, stubs=stubs),
                growth=growth, robot=own, footprint=footprint)
            labels = labels_of(occupied)
            if not yielding:
                if own is None or connected(labels, own, goal):
                    self.waypoint = self.retreat_point = None
                    return TrafficPlan(occupied=occupied, target=goal, mode='goal',
                                       stubs=stubs)
                continue
            if own is None:
                break
            waypoint = self.waypoint
            if waypoint is None or not connected(labels, own, waypoint):
                blocker, _ = nearest(goal, others, lead=lead)
                waypoint = yield_waypoint(labels, own, ahead(blocker, lead),
                                          rim=blocker.radius + rim + 1.0,
                                          depth=0.5 / resolution)
            if waypoint is not None:
                self.waypoint = waypoint
                return TrafficPlan(occupied=occupied, target=waypoint, mode='yield',
                                   stubs=stubs)
        if not yielding:
            self.waypoint = None
        static = configuration_space(base, growth=growth, robot=own, footprint=footprint)
        reachable = own is None or connected(labels_of(static), own, goal)
        retreat = self._retreat(labels, own, others, own_id=own_id, depth=0.8 / resolution,
                                rim=rim)
        if retreat is not None and reachable:
            return TrafficPlan(occupied=occupied, target=retreat, mode='retreat')
        return TrafficPlan(occupied=occupied, target=None, mode='wait', reachable=reachable)

    def _retreat(self, labels: NDArray[np.int32], own: Cell | None,
                 others: list[OtherRobot], *, own_id: int, depth: float,
                 rim: float) -> tuple[int, int] | None:
        """Where to back off to when blocked by a robot of a lower marker id (or None).

        The lower id goes first: blocked next to it, this UGV backs away from it (the
        direction away, then turned right, then left) up to ``depth`` cells, and keeps that
        point while it stays free.
        """
        if own is None:
            return None
        blocker = min(others, key=lambda o: math.hypot(o.row - own[0], o.col - own[1]))
        if blocker.marker_id >= own_id or math.hypot(
                blocker.row - own[0], blocker.col - own[1]) > blocker.radius + rim + depth:
            self.retreat_point = None
            return None
        if self.retreat_point is not None and connected(labels, own, self.retreat_point):
            return self.retreat_point
        away = math.atan2(own[0] - blocker.row, own[1] - blocker.col)
        for angle in RETREAT_ANGLES:
            a = away + math.radians(angle)
            for k in range(math.ceil(depth), math.ceil(depth / 3), -2):
                p = (own[0] + k * math.sin(a), own[1] + k * math.cos(a))
                if connected(labels, own, p):
                    self.retreat_point = _cell(p, labels.shape)
                    return self.retreat_point
        self.retreat_point = None
        return None
