"""World files: the workspace, its static obstacles and its robots (no ROS imports).

A world file is YAML (see README.md, "World files"). Lengths are metres, angles radians,
colours RGB 0-255 in the file and BGR in memory (OpenCV's order). ``load_world`` validates
every field and raises ``WorldError`` naming the first bad one, so nothing starts half-built.
"""

from __future__ import annotations

import math
from dataclasses import KW_ONLY, dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np
import yaml
from ispace_common.camera_array import CalibrationError, CameraArray, parse_cameras
from ispace_common.markers import MARKER_KINDS, marker_ids
from numpy.typing import NDArray

from ispace_sim.world_camera import CameraSpec as CameraSpec  # re-exported: a World's camera
from ispace_sim.world_camera import check_tag_pixels, parse_camera
from ispace_sim.world_fields import Fields, as_number, as_point, short
from ispace_sim.world_fields import WorldError as WorldError  # re-exported: load_world's error

WORLDS_DIR = Path(__file__).resolve().parent.parent / 'worlds'
# The single-robot worlds (every one-UGV experiment and test runs these) and the
# multi-robot scenario worlds (paper Sec. VI.F; README 'World files').
WORLD_NAMES = ('default', 'barrier', 'cluttered', 'corridor', 'empty')
SCENARIO_NAMES = ('antipodal2', 'antipodal4', 'antipodal5', 'crossing', 'corridor2', 'fig28',
                  'hall')
# The longest side of a workspace [m]: the camera renders it into a few thousand pixels.
MAX_SIDE = 1000.0



@dataclass(frozen=True)
class Obstacle:
    """A static obstacle: a convex or concave polygon, or a circle (``radius`` > 0).

    :param vertices: polygon corners [m], counter-clockwise, shape (N, 2); empty for circles.
    """

    kind: str  # 'rectangle', 'polygon' or 'circle'
    color_bgr: tuple[int, int, int]
    _: KW_ONLY
    vertices: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    center: tuple[float, float] = (0.0, 0.0)  # [m]
    radius: float = 0.0  # [m], circles only
    height: float = 0.2  # [m] above the floor (the camera sees its top and sides)


class Shove(NamedTuple):
    """A scripted push of a robot (the paper's Fig. 17: off its path near an obstacle).

    When the robot's centre first comes within ``SHOVE_REACH`` of ``at``, the simulator
    displaces it ``left`` metres to its left (negative: right), once.
    """

    at: tuple[float, float]  # [m]
    left: float  # [m]


# [m] how near a robot's centre comes to a shove's place for the shove to happen
SHOVE_REACH = 0.1
MAX_SHOVE = 1.0  # [m] the largest scripted shove


@dataclass(frozen=True)
class RobotSpec:
    """A differential-drive UGV (paper Fig. 5, eq. 1)."""

    id: str
    marker_id: int
    start: tuple[float, float, float]  # x [m], y [m], theta [rad]
    _: KW_ONLY
    body_radius: float = 0.12  # [m]
    wheel_radius: float = 0.03  # r [m]
    track_width: float = 0.2  # W [m]
    max_wheel_speed: float = 15.0  # [rad/s]
    max_wheel_accel: float = 40.0  # [rad/s^2]
    mass: float = 2.0  # [kg]
    goal: tuple[float, float] | None = None  # a default goal for runs [m]
    marker_height: float = 0.10  # [m] of the top that carries the marker, above the floor
    shoves: tuple[Shove, ...] = ()  # the pushes the simulator gives it, in order


@dataclass(frozen=True, kw_only=True)
class World:
    """A workspace of ``width`` x ``height`` metres, origin at its bottom-left corner."""

    name: str
    width: float  # [m]
    height: float  # [m]
    floor_bgr: tuple[int, int, int]
    floor_texture: float  # relative amplitude of the floor's texture, 0 = plain
    obstacles: tuple[Obstacle, ...]
    robots: tuple[RobotSpec, ...]
    cameras: CameraArray | None = None  # the world's camera array; None: one camera
    camera: CameraSpec | None = None  # the world's one camera; None: the ideal top-down one
    markers: str = 'discs'  # the robots' top markers: discs or a tag family (MARKER_KINDS)

    def robot(self, robot_id: str) -> RobotSpec:
        """The robot with this id; KeyError if there is none."""
        for r in self.robots:
            if r.id == robot_id:
                return r
        raise KeyError(f'world {self.name!r} has no robot {robot_id!r}')


def world_path(name_or_path: str | Path) -> Path:
    """The file of a packaged world name (``default``, ...) or the path given."""
    p = Path(name_or_path)
    if p.suffix in ('.yaml', '.yml') or p.exists():
        return p
    for directory in _world_dirs():
        candidate = directory / f'{name_or_path}.yaml'
        if candidate.exists():
            return candidate
    packaged = ', '.join(WORLD_NAMES + SCENARIO_NAMES)
    raise WorldError(f'no world named {name_or_path!r} (packaged: {packaged})')


def _world_dirs() -> list[Path]:
    dirs = [WORLDS_DIR]
    try:  # an installed colcon workspace keeps the worlds in share/
        from ament_index_python.packages import get_package_share_directory

        dirs.append(Path(get_package_share_directory('ispace_sim')) / 'worlds')
    except Exception:
        pass
    return dirs


def load_world(name_or_path: str | Path) -> World:
    """Read and validate a world file (a packaged name or a path).

    :raises WorldError: naming the file and the first missing or bad field.
    """
    path = world_path(name_or_path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise WorldError(f'world {path}: cannot read: {exc}') from exc
    try:
        return parse_world(data, default_name=path.stem)
    except WorldError as exc:
        raise WorldError(f'world {path}: {exc}') from None


def parse_world(data: Any, *, default_name: str = 'world') -> World:
    """Validate a world document (the parsed YAML) into a World."""
    doc = Fields(data, '')
    name = doc.get('name', str, default_name)
    ws = doc.section('workspace')
    width = ws.number('width', low=0.1, high=MAX_SIDE)
    height = ws.number('height', low=0.1, high=MAX_SIDE)
    floor = doc.section('floor', optional=True)
    floor_bgr = floor.color('color', (200, 195, 185))
    texture = floor.number('texture', low=0.0, high=1.0, default=0.04)

    obstacles = tuple(
        _parse_obstacle(item, f'obstacles[{i}]', width, height)
        for i, item in enumerate(doc.get('obstacles', list, []))
    )
    kind = doc.get('markers', str, 'discs')
    if kind not in MARKER_KINDS:
        raise WorldError(f'markers: {short(kind)} is not one of {", ".join(MARKER_KINDS)}')
    ids = marker_ids(kind)
    robots_doc = doc.get('robots', list, [])
    if len(robots_doc) > ids:
        raise WorldError(f'robots: {len(robots_doc)} robots, but markers {kind} tell at most '
                         f'{ids} apart')
    robots = tuple(
        _parse_robot(item, f'robots[{i}]', i, width, height, ids)
        for i, item in enumerate(robots_doc)
    )
    check_placements(robots, obstacles)
    cameras = None
    if doc.get('cameras', dict, None) is not None:
        try:
            cameras = parse_cameras(doc.data['cameras'], width, height)
        except CalibrationError as exc:
            raise WorldError(str(exc)) from None
        if cameras.calibrated:
            raise WorldError('cameras.views: the sim renders an array of ideal top-down views '
                             '(homographies); a view with a lens is rendered as camera: (one '
                             'camera)')
    camera = None
    if doc.get('camera', dict, None) is not None:
        if cameras is not None:
            raise WorldError('camera: a world has one camera (camera) or an array (cameras), '
                             'not both')
        camera = parse_camera(doc.section('camera'), width, height)
    if kind != 'discs':
        check_tag_pixels(kind, robots, camera, width, height, cameras=cameras)
    doc.reject_unknown()
    return World(name=name, width=width, height=height, floor_bgr=floor_bgr,
                 floor_texture=texture, obstacles=obstacles, robots=robots, cameras=cameras,
                 camera=camera, markers=kind)


def check_placements(robots: tuple[RobotSpec, ...], obstacles: tuple[Obstacle, ...]) -> None:
    """Refuse robots that cannot all run together, naming both robots or the obstacle.

    A shared id or marker id (the camera tells robots apart only by their marker), a start
    inside an obstacle or another robot, or two goals closer than the two bodies.
    """
    for j, b in enumerate(robots):
        for i, a in enumerate(robots[:j]):
            if a.id == b.id:
                raise WorldError(f"robots[{j}].id: {b.id!r} is also robots[{i}]'s id")
            if a.marker_id == b.marker_id:
                raise WorldError(f'robots[{j}].marker_id: {b.id} has marker {b.marker_id}, '
                                 f'as {a.id} has: the camera could not tell them apart')
            gap = math.dist(a.start[:2], b.start[:2]) - a.body_radius - b.body_radius
            if gap < 0:
                raise WorldError(f'robots[{j}].start: {b.id} starts inside {a.id} '
                                 f'({-gap * 100:.1f} cm overlap)')
            if a.goal is not None and b.goal is not None and (
                    math.dist(a.goal, b.goal) < a.body_radius + b.body_radius):
                raise WorldError(f"robots[{j}].goal: {b.id}'s goal is closer to {a.id}'s "
                                 'than their two body radii: both cannot arrive')
    for j, r in enumerate(robots):
        for k, ob in enumerate(obstacles):
            depth = _depth_in(ob, r.start[:2]) + r.body_radius
            if depth > 0:
                raise WorldError(f'robots[{j}].start: {r.id} starts inside obstacles[{k}] '
                                 f'(a {ob.kind}, {depth * 100:.1f} cm overlap)')


def _depth_in(ob: Obstacle, point: tuple[float, float]) -> float:
    """How far ``point`` [m] lies inside the obstacle (negative: its distance outside)."""
    if ob.kind == 'circle':
        return ob.radius - math.dist(point, ob.center)
    contour = ob.vertices.astype(np.float32).reshape(-1, 1, 2)
    return float(cv2.pointPolygonTest(contour, (float(point[0]), float(point[1])), True))


def _parse_obstacle(item: Any, where: str, width: float, height: float) -> Obstacle:
    f = Fields(item, where)
    kind = f.get('type', str)
    color = f.color('color')
    if kind == 'circle':
        cx, cy = f.point('center')
        radius = f.number('radius', low=1e-3)
        tall = f.number('height', low=0.0, high=10.0, default=0.2)
        f.reject_unknown()
        return Obstacle('circle', color, center=(cx, cy), radius=radius, height=tall)
    if kind == 'rectangle':
        cx, cy = f.point('center')
        size = f.point('size', low=1e-3)
        yaw = f.number('yaw', default=0.0)
        tall = f.number('height', low=0.0, high=10.0, default=0.2)
        f.reject_unknown()
        return Obstacle('rectangle', color, vertices=rectangle_vertices((cx, cy), size, yaw=yaw),
                        center=(cx, cy), height=tall)
    if kind == 'polygon':
        pts = f.get('points', list)
        if len(pts) < 3:
            raise WorldError(f'{where}.points: a polygon needs at least 3 points')
        verts = np.array([as_point(p, f'{where}.points[{i}]') for i, p in enumerate(pts)])
        tall = f.number('height', low=0.0, high=10.0, default=0.2)
        f.reject_unknown()
        # Shoelace area: make the winding counter-clockwise, as pymunk and the docs expect.
        x, y = verts[:, 0], verts[:, 1]
        area = 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
        if abs(area) < 1e-9:
            raise WorldError(f'{where}.points: the polygon has no area')
        if area < 0:
            verts = verts[::-1].copy()
        centre = verts.mean(axis=0)
        return Obstacle('polygon', color, vertices=verts,
                        center=(float(centre[0]), float(centre[1])), height=tall)
    raise WorldError(f'{where}.type: {short(kind)} is not one of circle, rectangle, polygon')


def rectangle_vertices(center: tuple[float, float], size: tuple[float, float], *,
                       yaw: float) -> NDArray[np.float64]:
    """The corners [m] of a rectangle of ``size`` turned by ``yaw``, counter-clockwise."""
    sx, sy = size
    c, s = math.cos(yaw), math.sin(yaw)
    corners = np.array([[-sx, -sy], [sx, -sy], [sx, sy], [-sx, sy]]) / 2.0
    rot = np.array([[c, -s], [s, c]])
    vertices: NDArray[np.float64] = corners @ rot.T + center
    return vertices


def _parse_robot(item: Any, where: str, index: int, width: float, height: float,
                 ids: int) -> RobotSpec:
    f = Fields(item, where)
    robot_id = f.get('id', str)
    if not robot_id.isidentifier():
        raise WorldError(f'{where}.id: {short(robot_id)} is not a valid ROS name '
                         '(letters, digits, _)')
    marker_id = f.get('marker_id', int, index)
    if not 0 <= marker_id < ids:
        raise WorldError(f'{where}.marker_id: {marker_id} is not in 0..{ids - 1}')
    start = f.get('start', list)
    if len(start) != 3:
        raise WorldError(f'{where}.start: expected [x, y, theta], got {short(start)}')
    sx, sy, st = (as_number(v, f'{where}.start') for v in start)
    radius = f.number('body_radius', low=0.01, high=1.0, default=0.12)
    if not (radius <= sx <= width - radius and radius <= sy <= height - radius):
        raise WorldError(f'{where}.start: ({sx}, {sy}) puts the body outside the workspace')
    goal = f.get('goal', list, None)
    goal_xy = None if goal is None else as_point(goal, f'{where}.goal')
    if goal_xy is not None and not (0.0 <= goal_xy[0] <= width and 0.0 <= goal_xy[1] <= height):
        raise WorldError(f'{where}.goal: {goal_xy} is outside the {width} x {height} m workspace')
    spec = RobotSpec(
        id=robot_id,
        marker_id=marker_id,
        start=(sx, sy, st),
        body_radius=radius,
        wheel_radius=f.number('wheel_radius', low=1e-3, high=1.0, default=0.03),
        track_width=f.number('track_width', low=1e-3, high=2.0, default=0.2),
        max_wheel_speed=f.number('max_wheel_speed', low=0.01, high=1e3, default=15.0),
        max_wheel_accel=f.number('max_wheel_accel', low=0.01, high=1e5, default=40.0),
        mass=f.number('mass', low=0.01, high=1e3, default=2.0),
        goal=goal_xy,
        marker_height=f.number('marker_height', low=0.0, high=2.0, default=0.10),
        shoves=_parse_shoves(f.get('shoves', list, []), f'{where}.shoves', width, height),
    )
    f.reject_unknown()
    return spec


def _parse_shoves(items: list[Any], where: str, width: float,
                  height: float) -> tuple[Shove, ...]:
    out = []
    for k, item in enumerate(items):
        f = Fields(item, f'{where}[{k}]')
        at = as_point(f.get('at', list), f'{where}[{k}].at')
        if not (0.0 <= at[0] <= width and 0.0 <= at[1] <= height):
            raise WorldError(f'{where}[{k}].at: {at} is outside the {width} x {height} m '
                             'workspace')
        left = f.number('left', low=-MAX_SHOVE, high=MAX_SHOVE)
        if left == 0.0:
            raise WorldError(f'{where}[{k}].left: 0 moves nothing')
        f.reject_unknown()
        out.append(Shove(at, left))
    return tuple(out)


