"""A ceiling camera's view of a world in 3D: a tilted, distorted lens, parallax, falloff.

No ROS imports. The camera is an ``ispace_common.camera_model.CameraModel``; obstacles are
prisms (a polygon or a circle extruded to its ``height``), each UGV a cylinder of its body
radius up to its ``marker_height``, its top carrying the marker that ``ispace_common.markers``
specifies. Every pixel takes the surface its ray meets first: the floor (its texture, through
the ray's floor point), a face of a prism or a robot (filled by its projected outline, its
depth the exact plane depth along the ray), a robot's top (its marker, through the ray's
point on the marker plane). The floor and the obstacles are static: they are rendered once
per (world, camera), with their depth, and each frame draws only the robots into a copy.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, cast

import cv2
import numpy as np
from ispace_common.camera_model import CameraModel
from ispace_sim.world import CameraSpec, Obstacle, World
from numpy.typing import NDArray

from ispace_camera.render import Pose2D, RenderConfig, apply_camera_effects, draw_robot
from ispace_camera.render import _floor_image as floor_image
from ispace_common import markers

_SHIFT = 4  # sub-pixel bits of cv2.fillPoly
_OUTSIDE_BGR = (70, 70, 70)  # what the camera sees beyond the workspace (the lab's floor)
_CIRCLE_SIDES = 48  # facets of a circle's prism and of a robot's cylinder
_SIDE_SHADE = 0.72  # a vertical face's brightness against a top's (light from above)
_EDGE_STEP = 0.01  # [m] between the points of a projected edge (the lens bends it)
_TOP_TEXELS = 96  # texels across a robot's top (its marker drawn top-down, then mapped)


@dataclass(frozen=True)
class _Face:
    """A planar face: its corners (N x 3) [m], colour, plane (n . p = c) with n to the outside."""

    corners: NDArray[np.float64]
    color_bgr: tuple[int, int, int]
    normal: NDArray[np.float64]
    offset: float


def _face(corners: NDArray[np.float64], color: tuple[int, int, int],
          normal: NDArray[np.float64]) -> _Face:
    n = normal / np.linalg.norm(normal)
    return _Face(corners, color, n, float(n @ corners[0]))


def _sample(picture: NDArray[np.uint8], u: NDArray[Any], v: NDArray[Any],
            border: int = cv2.BORDER_REPLICATE) -> NDArray[np.float32]:
    """``picture`` (BGR) at the sub-pixel points (u, v) (N each), bilinear: N x 3 colours."""
    n = u.size
    cols = 1024
    rows = max(1, -(-n // cols))
    mu = np.zeros(rows * cols, np.float32)
    mv = np.zeros(rows * cols, np.float32)
    mu[:n], mv[:n] = u.ravel(), v.ravel()
    out = cv2.remap(picture, mu.reshape(rows, cols), mv.reshape(rows, cols), cv2.INTER_LINEAR,
                    borderMode=border)
    return out.reshape(-1, 3)[:n].astype(np.float32)


def _shade(color: tuple[int, int, int], k: float) -> tuple[int, int, int]:
    return cast('tuple[int, int, int]', tuple(round(c * k) for c in color))


def _outline(ob: Obstacle) -> NDArray[np.float64]:
    """The obstacle's footprint (N x 2) [m], counter-clockwise."""
    if ob.kind == 'circle':
        a = np.linspace(0.0, 2 * math.pi, _CIRCLE_SIDES, endpoint=False)
        return np.stack([ob.center[0] + ob.radius * np.cos(a),
                         ob.center[1] + ob.radius * np.sin(a)], axis=-1)
    return np.asarray(ob.vertices, dtype=np.float64)


def prism_faces(outline: NDArray[np.float64], height: float,
                color: tuple[int, int, int]) -> list[_Face]:
    """The top and the vertical sides of ``outline`` (counter-clockwise) extruded to ``height``."""
    top = np.concatenate([outline, np.full((len(outline), 1), height)], axis=1)
    faces = [_face(top, color, np.array([0.0, 0.0, 1.0]))]
    if height <= 0:
        return faces
    side = _shade(color, _SIDE_SHADE)
    for i in range(len(outline)):
        a, b = outline[i], outline[(i + 1) % len(outline)]
        quad = np.array([[a[0], a[1], 0.0], [b[0], b[1], 0.0], [b[0], b[1], height],
                         [a[0], a[1], height]])
        d = b - a
        faces.append(_face(quad, side, np.array([d[1], -d[0], 0.0])))  # outward: CCW
    return faces


def _densify(corners: NDArray[np.float64]) -> NDArray[np.float64]:
    """The closed polygon with points every ``_EDGE_STEP`` along its edges."""
    out = []
    for i in range(len(corners)):
        a, b = corners[i], corners[(i + 1) % len(corners)]
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / _EDGE_STEP))
        t = np.arange(n)[:, None] / n
        out.append(a + t * (b - a))
    return np.concatenate(out)


class _Canvas:
    """An image with its depth buffer [m along the optical axis]; faces drawn by depth test."""

    def __init__(self, model: CameraModel, image: NDArray[np.uint8],
                 depth: NDArray[np.float32]) -> None:
        self.model, self.image, self.depth = model, image, depth

    def face(self, face: _Face, *, texture: Any = None) -> None:
        """Draw a face where it is nearer than what is there (skipped when seen from behind).

        :param texture: ``f(points) -> colours`` (N x 3 map points on the face's plane [m]
            -> N x 3 BGR) for a textured face's pixels, else the face's flat colour.
        """
        m = self.model
        centre = np.array(m.position)
        if face.normal @ centre - face.offset <= 0:
            return  # the camera is behind the face's plane
        pts = _densify(face.corners)
        pts = pts[m.depth(pts) > 1e-3]
        if len(pts) < 3:
            return
        uv = m.project(pts)
        h, w = self.depth.shape
        u0, v0 = np.floor(uv.min(axis=0)).astype(int) - 1
        u1, v1 = np.ceil(uv.max(axis=0)).astype(int) + 2
        u0, v0, u1, v1 = max(u0, 0), max(v0, 0), min(u1, w), min(v1, h)
        if u0 >= u1 or v0 >= v1:
            return
        mask = np.zeros((v1 - v0, u1 - u0), np.uint8)
        fixed = np.rint((uv - [u0, v0]) * (1 << _SHIFT)).astype(np.int32)
        cv2.fillPoly(mask, [fixed], 255, cv2.LINE_AA, _SHIFT)
        rays = m.rays[v0:v1, u0:u1]
        denom = rays @ face.normal.astype(np.float32)
        with np.errstate(divide='ignore', invalid='ignore'):
            s = (face.offset - float(face.normal @ centre)) / denom
        s = np.where(np.isfinite(s) & (s > 0), s, np.inf).astype(np.float32)
        region = self.depth[v0:v1, u0:u1]
        nearer = (mask > 0) & (s < region + 1e-4)
        if not nearer.any():
            return
        rows, cols = np.nonzero(nearer)
        if texture is not None:
            colour = texture(centre + s[rows, cols, None].astype(np.float64) * rays[rows, cols])
        else:
            colour = np.array(face.color_bgr, np.float32)
        alpha = (mask[rows, cols].astype(np.float32) / 255.0)[:, None]
        img = self.image[v0:v1, u0:u1]
        img[rows, cols] = np.clip(alpha * colour + (1 - alpha) * img[rows, cols], 0,
                                  255).astype(np.uint8)
        solid = mask[rows, cols] >= 128
        region[rows[solid], cols[solid]] = s[rows[solid], cols[solid]]


_STATIC: dict[tuple[int, CameraModel], tuple[World, NDArray[np.uint8], NDArray[np.float32]]] = {}


def _static(world: World, model: CameraModel) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
    """The floor and obstacles as the camera sees them, and their depth (kept per world)."""
    kept = _STATIC.get((id(world), model))
    if kept is not None and kept[0] is world:
        return kept[1], kept[2]
    if len(_STATIC) >= 4:
        _STATIC.pop(next(iter(_STATIC)))
    x, y, hit = model.plane_points(0.0)
    res = min(0.005, world.width / (2 * model.width_px))  # [m] per texel of the floor
    tw, th = max(2, round(world.width / res)), max(2, round(world.height / res))
    floor = floor_image(world.floor_bgr, world.floor_texture, tw, th, world.width / tw)
    map_x = x / (world.width / tw) - 0.5
    map_y = (world.height - y) / (world.height / th) - 0.5
    image: NDArray[np.uint8] = cv2.remap(floor, map_x, map_y, cv2.INTER_LINEAR,
                                         borderMode=cv2.BORDER_CONSTANT,
                                         borderValue=_OUTSIDE_BGR).astype(np.uint8)
    image[~hit] = 0
    dz = model.rays[..., 2]
    depth = np.where(hit, -model.position[2] / np.where(hit, dz, -1.0), np.inf)
    canvas = _Canvas(model, image, depth.astype(np.float32))
    faces = [f for ob in world.obstacles for f in prism_faces(_outline(ob), ob.height,
                                                               ob.color_bgr)]
    centre = np.array(model.position)
    faces.sort(key=lambda f: -float(np.linalg.norm(f.corners.mean(axis=0) - centre)))
    for face in faces:
        canvas.face(face)
    _STATIC[id(world), model] = (world, canvas.image, canvas.depth)
    return canvas.image, canvas.depth


@lru_cache(maxsize=64)
def _top_texture(body_radius: float, marker_id: int) -> NDArray[np.uint8]:
    """A robot's top seen from straight above, heading along +x (``_TOP_TEXELS`` square)."""
    side = 2 * body_radius
    tiny = World(name='top', width=side, height=side, floor_bgr=(0, 0, 0), floor_texture=0.0,
                 obstacles=(), robots=())
    img = np.zeros((_TOP_TEXELS, _TOP_TEXELS, 3), np.uint8)
    draw_robot(img, (body_radius, body_radius, 0.0), body_radius=body_radius,
               marker_id=marker_id, world=tiny,
               config=RenderConfig(width_px=_TOP_TEXELS, height_px=_TOP_TEXELS))
    return img


def _robot_top(pose: Pose2D, body_radius: float, marker_id: int) -> Any:
    """The texture function of a robot's top: map points -> its marker's colours."""
    texture = _top_texture(body_radius, marker_id)
    px, py, theta = pose
    c, s = math.cos(theta), math.sin(theta)
    texel = 2 * body_radius / _TOP_TEXELS

    def colours(points: NDArray[np.float64]) -> NDArray[np.float32]:
        dx, dy = points[:, 0] - px, points[:, 1] - py
        lx, ly = c * dx + s * dy, -s * dx + c * dy  # in the robot's frame
        return _sample(texture, (lx + body_radius) / texel - 0.5,
                       (body_radius - ly) / texel - 0.5)

    return colours


@lru_cache(maxsize=64)
def _plate_texture(kind: str, marker_id: int) -> NDArray[np.uint8]:
    """A tag robot's plate (BGR), its top row toward the heading."""
    plate = markers.tag_plate(kind, marker_id, 8 * (markers.tag_modules(kind) + 2))
    bgr: NDArray[np.uint8] = np.asarray(cv2.cvtColor(plate, cv2.COLOR_GRAY2BGR), np.uint8)
    return bgr


def _plate(pose: Pose2D, side: float, height: float, kind: str,
           marker_id: int) -> tuple[_Face, Any]:
    """The face of a tag robot's plate and its texture function."""
    px, py, theta = pose
    c, s = math.cos(theta), math.sin(theta)
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], np.float64) * side / 2
    corners = np.stack([px + c * local[:, 0] - s * local[:, 1],
                        py + s * local[:, 0] + c * local[:, 1],
                        np.full(4, height)], axis=-1)
    texture = _plate_texture(kind, marker_id)
    texel = side / texture.shape[0]

    def colours(points: NDArray[np.float64]) -> NDArray[np.float32]:
        dx, dy = points[:, 0] - px, points[:, 1] - py
        lx, ly = c * dx + s * dy, -s * dx + c * dy  # ahead, to the left [m]
        return _sample(texture, (side / 2 - ly) / texel - 0.5, (side / 2 - lx) / texel - 0.5)

    return _face(corners, (255, 255, 255), np.array([0.0, 0.0, 1.0])), colours


@dataclass(frozen=True)
class Sheet:
    """A flat printed sheet in the scene (a calibration board): its picture, where it lies.

    :param corners: the picture's top-left, top-right, bottom-right and bottom-left corners
        (4 x 3) [m] in frame map, a rectangle.
    :param image: the picture (grey or BGR), its top row first.
    """

    corners: NDArray[np.float64]
    image: NDArray[np.uint8]


def _sheet(sheet: Sheet, camera_at: NDArray[np.float64]) -> tuple[_Face, Any]:
    """The sheet's face (turned toward the camera) and its texture function."""
    c0, c1, _, c3 = sheet.corners
    across, down = c1 - c0, c3 - c0
    normal = np.cross(down, across)
    if normal @ (camera_at - c0) < 0:
        normal = -normal
    picture: NDArray[np.uint8] = np.asarray(
        sheet.image if sheet.image.ndim == 3 else cv2.cvtColor(sheet.image, cv2.COLOR_GRAY2BGR),
        np.uint8)
    h, w = picture.shape[:2]

    def colours(points: NDArray[np.float64]) -> NDArray[np.float32]:
        a = (points - c0) @ across / float(across @ across)
        b = (points - c0) @ down / float(down @ down)
        return _sample(picture, a * w - 0.5, b * h - 0.5)

    return _face(np.asarray(sheet.corners, np.float64), (255, 255, 255), normal), colours


def draw_scene_3d(world: World, model: CameraModel, poses: Mapping[str, Pose2D], *,
                  sheets: tuple[Sheet, ...] = ()) -> NDArray[np.uint8]:
    """The ideal image (no sensor effects) of the world, the robots at ``poses``, the sheets."""
    static, static_depth = _static(world, model)
    canvas = _Canvas(model, static.copy(), static_depth.copy())
    centre = np.array(model.position)
    robots = [r for r in world.robots if r.id in poses]
    robots.sort(key=lambda r: -math.dist(poses[r.id][:2], centre[:2]))
    for robot in robots:
        pose = poses[robot.id]
        a = np.linspace(0.0, 2 * math.pi, _CIRCLE_SIDES, endpoint=False)
        outline = np.stack([pose[0] + robot.body_radius * np.cos(a),
                            pose[1] + robot.body_radius * np.sin(a)], axis=-1)
        tagged = world.markers != 'discs'
        # a tag robot's plate is the marker plane; its body ends a millimetre below
        faces = prism_faces(outline, robot.marker_height - (1e-3 if tagged else 0.0),
                            (40, 40, 40))
        for face in faces[1:]:
            canvas.face(face)
        if not tagged:
            canvas.face(faces[0], texture=_robot_top(pose, robot.body_radius, robot.marker_id))
            continue
        canvas.face(faces[0])
        side = markers.TAG_SIDE * 2 * robot.body_radius
        plate, texture = _plate(pose, side, robot.marker_height, world.markers,
                                robot.marker_id)
        canvas.face(plate, texture=texture)
    for sheet in sorted(sheets, key=lambda q: -float(np.linalg.norm(
            q.corners.mean(axis=0) - centre))):
        face, texture = _sheet(sheet, centre)
        canvas.face(face, texture=texture)
    return canvas.image


@lru_cache(maxsize=8)
def _vignette(width: int, height: int, amount: float) -> NDArray[np.float32]:
    """Each pixel's gain (H x W x 3): 1 at the centre, ``1 - amount`` in the corners (r^2)."""
    u = (np.arange(width, dtype=np.float32) - (width - 1) / 2) / ((width - 1) / 2)
    v = (np.arange(height, dtype=np.float32) - (height - 1) / 2) / ((height - 1) / 2)
    r2 = (u[None, :] ** 2 + v[:, None] ** 2) / 2.0
    gain: NDArray[np.float32] = np.repeat((1.0 - amount * r2).astype(np.float32)[..., None],
                                          3, axis=2)
    return gain


def render_camera(world: World, spec: CameraSpec, poses: Mapping[str, Pose2D], *,
                  config: RenderConfig, rng: np.random.Generator,
                  sheets: tuple[Sheet, ...] = ()) -> NDArray[np.uint8]:
    """One frame of the world's camera.

    The scene, then vignetting and the frame's exposure, then ``apply_camera_effects``
    (lighting, blur and noise of ``config``).
    """
    img = draw_scene_3d(world, spec.model, poses, sheets=sheets)
    gain = 1.0
    if spec.exposure_flicker > 0:
        gain = max(0.0, 1.0 + spec.exposure_flicker * float(rng.standard_normal()))
    if spec.vignetting > 0 or gain != 1.0:  # one pass, rounded and saturated to 8 bits
        img = np.asarray(cv2.multiply(img, _vignette(img.shape[1], img.shape[0],
                                                     spec.vignetting),
                                      scale=gain, dtype=cv2.CV_8U), np.uint8)
    return apply_camera_effects(img, config, rng=rng)
