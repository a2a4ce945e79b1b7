"""World files: the workspace, its static obstacles and its robots (no ROS imports).

A world file is YAML (see README.md, "World files"). Lengths are metres, angles radians,
colours RGB 0-255 in the file and BGR in memory (OpenCV's order). ``load_world`` validates
every field and raises ``WorldError`` naming the first bad one, so nothing starts half-built.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import KW_ONLY, dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml
from ispace_common.camera_array import CalibrationError, CameraArray, parse_cameras
from ispace_common.camera_model import CameraModel
from ispace_common.markers import (
    MARKER_KINDS,
    MIN_PX_PER_MODULE,
    TAG_SIDE,
    marker_ids,
    tag_modules,
)
from numpy.typing import NDArray

WORLDS_DIR = Path(__file__).resolve().parent.parent / 'worlds'
# The single-robot worlds (every one-UGV experiment and test runs these) and the
# multi-robot scenario worlds (paper Sec. VI.F; README 'World files').
WORLD_NAMES = ('default', 'barrier', 'cluttered', 'corridor', 'empty')
SCENARIO_NAMES = ('antipodal2', 'antipodal4', 'antipodal5', 'crossing', 'corridor2', 'fig28')
# The longest side of a workspace [m]: the camera renders it into a few thousand pixels.
MAX_SIDE = 1000.0

COLOR_NAMES_RGB: dict[str, tuple[int, int, int]] = {
    'red': (200, 40, 40),
    'green': (40, 160, 60),
    'blue': (40, 70, 200),
    'yellow': (220, 200, 40),
    'orange': (230, 130, 30),
    'purple': (120, 50, 160),
    'brown': (120, 80, 40),
    'grey': (110, 110, 110),
    'gray': (110, 110, 110),
    'black': (20, 20, 20),
    'white': (245, 245, 245),
    'teal': (30, 140, 140),
}


class WorldError(ValueError):
    """A world file that cannot be used; the message names the field."""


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


@dataclass(frozen=True, kw_only=True)
class CameraSpec:
    """A world's one camera (its ``camera:`` key): the lens and pose, and the sensor.

    :param noise: sensor noise, Gaussian std [8-bit levels].
    :param blur_px: optical blur, Gaussian sigma [px].
    :param vignetting: brightness lost in the image corners (0-1, a cos^4-like falloff).
    :param exposure_flicker: std of a per-frame gain around 1 (e.g. 0.05).
    """

    model: CameraModel
    rate_hz: float = 5.0
    noise: float = 0.0
    blur_px: float = 0.0
    vignetting: float = 0.0
    exposure_flicker: float = 0.0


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
    doc = _Fields(data, '')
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
        raise WorldError(f'markers: {_short(kind)} is not one of {", ".join(MARKER_KINDS)}')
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
    camera = None
    if doc.get('camera', dict, None) is not None:
        if cameras is not None:
            raise WorldError('camera: a world has one camera (camera) or an array (cameras), '
                             'not both')
        camera = _parse_camera(doc.section('camera'), width, height)
    if kind != 'discs':
        _check_tag_pixels(kind, robots, camera, width, height)
    doc.reject_unknown()
    return World(name=name, width=width, height=height, floor_bgr=floor_bgr,
                 floor_texture=texture, obstacles=obstacles, robots=robots, cameras=cameras,
                 camera=camera, markers=kind)


IDEAL_CAMERA_WIDTH_PX = 320  # the ideal top-down camera of a world without camera:


def _check_tag_pixels(kind: str, robots: tuple[RobotSpec, ...], camera: CameraSpec | None,
                      width: float, height: float) -> None:
    """Refuse tags that the camera sees with fewer than ``MIN_PX_PER_MODULE`` a module.

    The pixels a metre are the fewest over the workspace's corners at each robot's marker
    height (the farthest places from a tilted camera).
    """
    for r in robots:
        modules = tag_modules(kind) + 2  # the tag and its one-module white margin
        module = TAG_SIDE * 2 * r.body_radius / modules  # [m]
        if camera is None:
            px_per_m, where = IDEAL_CAMERA_WIDTH_PX / width, (
                f'the ideal {IDEAL_CAMERA_WIDTH_PX} px wide top-down camera')
        else:
            m = camera.model
            corners = np.array([[0.0, 0.0], [width, 0.0], [width, height], [0.0, height]])
            px_per_m = math.inf
            for x, y in corners:
                uv = m.project([[x, y, r.marker_height], [x + 0.01, y, r.marker_height],
                                [x, y + 0.01, r.marker_height]])
                px_per_m = min(px_per_m, float(np.linalg.norm(uv[1] - uv[0])) / 0.01,
                               float(np.linalg.norm(uv[2] - uv[0])) / 0.01)
            where = f'the camera ({m.width_px} x {m.height_px} px) at the workspace corners'
        px = module * px_per_m
        if px < MIN_PX_PER_MODULE:
            side = TAG_SIDE * 2 * r.body_radius
            raise WorldError(f'markers: the {kind} plate of {r.id} ({side:.3f} m, {modules} '
                             f'modules with its margin) gets {px:.1f} px a module from '
                             f'{where}; it needs {MIN_PX_PER_MODULE:g}: give the world a larger '
                             'camera (camera: width_px, height_px) or bigger robots')


def _parse_camera(f: _Fields, width: float, height: float) -> CameraSpec:
    """The ``camera:`` section: a pinhole with distortion that sees the whole workspace."""
    size = [f.get(k, int, d) for k, d in (('width_px', 320), ('height_px', 240))]
    for key, n in zip(('width_px', 'height_px'), size, strict=True):
        if not 16 <= n <= 4096:
            raise WorldError(f'{f.where}.{key}: {n} is not in [16, 4096] px')
    position = f.get('position', list)
    if len(position) != 3:
        raise WorldError(f'{f.where}.position: expected [x, y, z], got {_short(position)}')
    px, py, pz = (_as_number(v, f'{f.where}.position') for v in position)
    if not 0.3 <= pz <= 50.0:
        raise WorldError(f'{f.where}.position: z {pz} m is not in [0.3, 50] (above the '
                         'floor, over the obstacles)')
    look = f.point('look_at')
    fov = f.number('fov_deg', low=5.0, high=170.0)
    dist = f.get('distortion', list, [0.0] * 5)
    if len(dist) != 5:
        raise WorldError(f'{f.where}.distortion: expected [k1, k2, p1, p2, k3], got '
                         f'{_short(dist)}')
    coeffs = tuple(_as_number(v, f'{f.where}.distortion') for v in dist)
    if max(abs(c) for c in coeffs) > 10.0:
        raise WorldError(f'{f.where}.distortion: coefficients beyond +-10 are not a lens')
    try:
        model = CameraModel(width_px=size[0], height_px=size[1], position=(px, py, pz),
                            look_at=look, fov_deg=fov, distortion=coeffs)  # type: ignore[arg-type]
        _ = model.rotation
    except ValueError as exc:
        raise WorldError(f'{f.where}: {exc}') from None
    spec = CameraSpec(model=model, rate_hz=f.number('rate_hz', low=0.1, high=240.0, default=5.0),
                      noise=f.number('noise', low=0.0, high=128.0, default=0.0),
                      blur_px=f.number('blur_px', low=0.0, high=20.0, default=0.0),
                      vignetting=f.number('vignetting', low=0.0, high=1.0, default=0.0),
                      exposure_flicker=f.number('exposure_flicker', low=0.0, high=0.5,
                                                default=0.0))
    f.reject_unknown()
    corners = np.array([[0.0, 0.0, 0.0], [width, 0.0, 0.0], [width, height, 0.0],
                        [0.0, height, 0.0]])
    in_front = model.depth(corners) > 0
    uv = model.project(corners)
    inside = in_front & (uv[:, 0] >= -0.5) & (uv[:, 0] <= size[0] - 0.5) & (
        uv[:, 1] >= -0.5) & (uv[:, 1] <= size[1] - 0.5)
    if not inside.all():
        k = int(np.argmin(inside))
        raise WorldError(f'{f.where}: the workspace corner ({corners[k, 0]:g}, '
                         f'{corners[k, 1]:g}) is outside the image: widen fov_deg, raise '
                         'the camera or move look_at')
    return spec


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
    f = _Fields(item, where)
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
        verts = np.array([_as_point(p, f'{where}.points[{i}]') for i, p in enumerate(pts)])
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
    raise WorldError(f'{where}.type: {_short(kind)} is not one of circle, rectangle, polygon')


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
    f = _Fields(item, where)
    robot_id = f.get('id', str)
    if not robot_id.isidentifier():
        raise WorldError(f'{where}.id: {_short(robot_id)} is not a valid ROS name '
                         '(letters, digits, _)')
    marker_id = f.get('marker_id', int, index)
    if not 0 <= marker_id < ids:
        raise WorldError(f'{where}.marker_id: {marker_id} is not in 0..{ids - 1}')
    start = f.get('start', list)
    if len(start) != 3:
        raise WorldError(f'{where}.start: expected [x, y, theta], got {_short(start)}')
    sx, sy, st = (_as_number(v, f'{where}.start') for v in start)
    radius = f.number('body_radius', low=0.01, high=1.0, default=0.12)
    if not (radius <= sx <= width - radius and radius <= sy <= height - radius):
        raise WorldError(f'{where}.start: ({sx}, {sy}) puts the body outside the workspace')
    goal = f.get('goal', list, None)
    goal_xy = None if goal is None else _as_point(goal, f'{where}.goal')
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
    )
    f.reject_unknown()
    return spec


def _short(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters, for messages about a whole file's text."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + '...'


def _as_number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise WorldError(f'{where}: expected a finite number, got {_short(value)}')
    return float(value)


def _as_point(value: Any, where: str) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise WorldError(f'{where}: expected [x, y], got {_short(value)}')
    return _as_number(value[0], where), _as_number(value[1], where)


class _Fields:
    """Typed access to one mapping of the world document, with the path for messages."""

    _MISSING = object()

    def __init__(self, data: Any, where: str) -> None:
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise WorldError(f'{where or "document"}: expected a mapping, got {_short(data)}')
        self.data, self.where = data, where
        self.used: set[str] = set()

    def _key(self, key: str) -> str:
        return f'{self.where}.{key}' if self.where else key

    def get(self, key: str, kind: type, default: Any = _MISSING) -> Any:
        self.used.add(key)
        if key not in self.data or self.data[key] is None:
            if default is self._MISSING:
                raise WorldError(f'{self._key(key)}: missing')
            return default
        value = self.data[key]
        if kind is int and (isinstance(value, bool) or not isinstance(value, int)):
            raise WorldError(f'{self._key(key)}: expected an integer, got {_short(value)}')
        if not isinstance(value, kind):
            raise WorldError(f'{self._key(key)}: expected {kind.__name__}, got {_short(value)}')
        return value

    def section(self, key: str, optional: bool = False) -> _Fields:
        value = self.get(key, dict, {} if optional else self._MISSING)
        return _Fields(value, self._key(key))

    def number(
        self,
        key: str,
        *,
        low: float | None = None,
        high: float | None = None,
        default: Any = _MISSING,
    ) -> float:
        self.used.add(key)
        if key not in self.data:
            if default is self._MISSING:
                raise WorldError(f'{self._key(key)}: missing')
            return float(default)
        value = _as_number(self.data[key], self._key(key))
        if (low is not None and value < low) or (high is not None and value > high):
            raise WorldError(f'{self._key(key)}: {value} is not in [{low}, {high}]')
        return value

    def point(self, key: str, low: float | None = None) -> tuple[float, float]:
        value = _as_point(self.get(key, list), self._key(key))
        if low is not None and min(value) < low:
            raise WorldError(f'{self._key(key)}: both values must be at least {low}')
        return value

    def color(self, key: str, default: Any = _MISSING) -> tuple[int, int, int]:
        self.used.add(key)
        if key not in self.data:
            if default is self._MISSING:
                raise WorldError(f'{self._key(key)}: missing')
            rgb = default
        else:
            value = self.data[key]
            if isinstance(value, str):
                if value not in COLOR_NAMES_RGB:
                    names = ', '.join(sorted(COLOR_NAMES_RGB))
                    raise WorldError(f'{self._key(key)}: unknown colour {_short(value)} ({names})')
                rgb = COLOR_NAMES_RGB[value]
            elif (
                isinstance(value, list)
                and len(value) == 3
                and all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255
                        for c in value)
            ):
                rgb = tuple(value)
            else:
                raise WorldError(f'{self._key(key)}: expected a colour name or [r, g, b] 0-255')
        return int(rgb[2]), int(rgb[1]), int(rgb[0])

    def reject_unknown(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise WorldError(f'{self._key(unknown[0])}: unknown field')
