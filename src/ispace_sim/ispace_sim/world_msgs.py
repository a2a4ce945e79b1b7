"""World <-> visualization_msgs/MarkerArray, the form in which the sim shares its world.

Encoding (frame ``map``, z up; the heights are the camera's as well as 3-D viewers'):

- ns ``floor``, id 0: CUBE covering the workspace (scale x, y = width, height [m]), colour
  the floor's; ``text`` holds the floor texture amplitude.
- ns ``obstacles``, id = index: a circle is a CYLINDER (scale x = y = diameter), a
  rectangle a CUBE (pose = centre and yaw, scale = size), scale z the obstacle's height; a
  polygon a closed LINE_STRIP of its vertices at z = its height.
- ns ``robots``, id = marker id: a CYLINDER at the start pose, scale x = y = body diameter,
  scale z the marker plane's height, colour the id colour, ``text`` the robot id.
- ns ``markers``, id 0: TEXT_VIEW_FACING above the workspace, ``text`` the robots' marker
  family (``discs`` or a tag family).
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from ispace_common.conversions import pose_to_xyyaw, xyyaw_to_pose
from ispace_common.frames import MAP_FRAME
from ispace_common.markers import MARKER_KINDS, MARKER_PALETTE_BGR, marker_ids
from ispace_common.validation import (
    MAX_COORDINATE,
    OUT_OF_RANGE,
    InvalidInputError,
    check_bounded,
    check_finite,
)
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ispace_sim.world import Obstacle, RobotSpec, World, rectangle_vertices


def _rgba(bgr: tuple[int, int, int]) -> ColorRGBA:
    return ColorRGBA(r=bgr[2] / 255.0, g=bgr[1] / 255.0, b=bgr[0] / 255.0, a=1.0)


def _bgr(c: ColorRGBA) -> tuple[int, int, int]:
    check_finite('marker colour', c.r, c.g, c.b)
    b, g, r = (round(min(max(v, 0.0), 1.0) * 255) for v in (c.b, c.g, c.r))
    return b, g, r


def _check_world(world: World) -> World:
    """Refuse a world no sim would send: what the camera draws must be sane numbers.

    :raises InvalidInputError: a workspace side outside [0.1, 1000] m, a shape outside three
        times the workspace, too many robots, or a bad robot id, marker id or body.
    """
    w, h = world.width, world.height
    check_bounded('workspace size', w, h, bound=1000.0)
    if not (w >= 0.1 and h >= 0.1):
        raise InvalidInputError(OUT_OF_RANGE, f'workspace {w} x {h} m is below 0.1 m')
    check_finite('floor texture', world.floor_texture)
    for ob in world.obstacles:
        pts = np.vstack([ob.vertices.reshape(-1, 2), [ob.center]])
        check_finite('obstacle', *pts.ravel(), ob.radius, ob.height)
        if not 0.0 <= ob.height <= 10.0:
            raise InvalidInputError(OUT_OF_RANGE, f'an obstacle {ob.height} m tall')
        if not (np.all(np.abs(pts - (w / 2, h / 2)) <= (1.5 * w, 1.5 * h))
                and 0.0 <= ob.radius <= max(w, h)):
            raise InvalidInputError(OUT_OF_RANGE, 'an obstacle lies far outside the workspace')
    if world.markers not in MARKER_KINDS:
        raise InvalidInputError(OUT_OF_RANGE, f'marker family {world.markers[:40]!r}')
    ids = marker_ids(world.markers)
    if len(world.robots) > ids:
        raise InvalidInputError(OUT_OF_RANGE, f'{len(world.robots)} robots (> {ids})')
    if len({r.id for r in world.robots}) < len(world.robots):
        raise InvalidInputError(OUT_OF_RANGE, 'robot ids are not unique')
    for r in world.robots:
        if not (r.id.isascii() and r.id.isidentifier() and 0 <= r.marker_id < ids):
            raise InvalidInputError(OUT_OF_RANGE, f'robot {r.id!r} marker {r.marker_id} is not '
                                                  'a valid robot')
        check_bounded('robot start', *r.start, r.body_radius, bound=MAX_COORDINATE)
        if not 0.0 < r.body_radius <= 1.0:
            raise InvalidInputError(OUT_OF_RANGE, f'robot body radius {r.body_radius} m')
        check_finite('robot marker height', r.marker_height)
        if not 0.0 <= r.marker_height <= 2.0:
            raise InvalidInputError(OUT_OF_RANGE, f'robot marker height {r.marker_height} m')
    return world


def world_to_markers(world: World, stamp: Time) -> MarkerArray:
    """The MarkerArray of a world (see the module docstring for the encoding)."""
    out = MarkerArray()

    def marker(ns: str, mid: int, mtype: int) -> Marker:
        m = Marker(ns=ns, id=mid, type=mtype, action=Marker.ADD)
        m.header.frame_id = MAP_FRAME
        m.header.stamp = stamp
        m.frame_locked = True
        out.markers.append(m)
        return m

    floor = marker('floor', 0, Marker.CUBE)
    floor.pose = xyyaw_to_pose(world.width / 2, world.height / 2, 0.0)
    floor.pose.position.z = -0.005
    floor.scale.x, floor.scale.y, floor.scale.z = world.width, world.height, 0.01
    floor.color = _rgba(world.floor_bgr)
    floor.text = repr(world.floor_texture)
    for i, ob in enumerate(world.obstacles):
        if ob.kind == 'circle':
            m = marker('obstacles', i, Marker.CYLINDER)
            m.pose = xyyaw_to_pose(*ob.center, 0.0)
            m.scale.x = m.scale.y = 2 * ob.radius
        elif ob.kind == 'rectangle':
            m = marker('obstacles', i, Marker.CUBE)
            v = ob.vertices
            sx = float(np.linalg.norm(v[1] - v[0]))
            sy = float(np.linalg.norm(v[2] - v[1]))
            yaw = math.atan2(v[1][1] - v[0][1], v[1][0] - v[0][0])
            m.pose = xyyaw_to_pose(*ob.center, yaw)
            m.scale.x, m.scale.y = sx, sy
        else:
            m = marker('obstacles', i, Marker.LINE_STRIP)
            m.pose.orientation.w = 1.0
            m.points = [Point(x=float(x), y=float(y), z=ob.height) for x, y in ob.vertices]
            m.points.append(m.points[0])
            m.scale.x = 0.01
        if m.type != Marker.LINE_STRIP:
            m.pose.position.z = ob.height / 2
            m.scale.z = ob.height
        m.color = _rgba(ob.color_bgr)
    for robot in world.robots:
        m = marker('robots', robot.marker_id, Marker.CYLINDER)
        m.pose = xyyaw_to_pose(*robot.start)
        m.scale.x = m.scale.y = 2 * robot.body_radius
        m.pose.position.z = robot.marker_height / 2
        m.scale.z = robot.marker_height
        m.color = _rgba(MARKER_PALETTE_BGR[robot.marker_id % len(MARKER_PALETTE_BGR)])
        m.text = robot.id
    label = marker('markers', 0, Marker.TEXT_VIEW_FACING)
    label.pose = xyyaw_to_pose(world.width / 2, world.height / 2, 0.0)
    label.pose.position.z = 0.5
    label.scale.z = 0.1
    label.color = _rgba((255, 255, 255))
    label.text = world.markers
    return out


def markers_to_world(msg: MarkerArray, name: str = 'world') -> World:
    """The World a MarkerArray from ``world_to_markers`` describes (robots: geometry only).

    :raises ValueError: when there is no floor marker, a value is not finite or the world
        is not one a sim would send (``InvalidInputError``, see ``_check_world``).
    """
    floor = next((m for m in msg.markers if m.ns == 'floor'), None)
    if floor is None:
        raise ValueError('world markers have no floor marker (ns "floor")')
    obstacles: list[Obstacle] = []
    robots: list[RobotSpec] = []
    for m in sorted(msg.markers, key=lambda m: (m.ns, m.id)):
        if m.ns == 'obstacles':
            color = _bgr(m.color)
            x, y, yaw = pose_to_xyyaw(m.pose)
            if m.type == Marker.CYLINDER:
                obstacles.append(Obstacle('circle', color, center=(x, y), radius=m.scale.x / 2,
                                          height=m.scale.z))
            elif m.type == Marker.CUBE:
                corners = rectangle_vertices((x, y), (m.scale.x, m.scale.y), yaw=yaw)
                obstacles.append(Obstacle('rectangle', color, vertices=corners, center=(x, y),
                                          height=m.scale.z))
            elif m.type == Marker.LINE_STRIP and len(m.points) >= 4:
                verts = np.array([[p.x, p.y] for p in m.points[:-1]])
                centre = verts.mean(axis=0)
                obstacles.append(Obstacle('polygon', color, vertices=verts,
                                          center=(float(centre[0]), float(centre[1])),
                                          height=m.points[0].z))
        elif m.ns == 'robots':
            robots.append(RobotSpec(id=m.text, marker_id=m.id, start=pose_to_xyyaw(m.pose),
                                    body_radius=m.scale.x / 2, marker_height=m.scale.z))
    label = next((m for m in msg.markers if m.ns == 'markers'), None)
    return _check_world(World(name=name, width=floor.scale.x, height=floor.scale.y,
                              floor_bgr=_bgr(floor.color), floor_texture=float(floor.text or 0),
                              obstacles=tuple(obstacles), robots=tuple(robots),
                              markers=label.text if label is not None else 'discs'))
