"""Overhead view of a world: floor, obstacles, UGV markers, lighting and sensor effects.

No ROS imports. Images are BGR uint8, top row first (pixel (u, v), ``u`` right, ``v`` down);
a map point (x, y) [m] is drawn at ``ispace_common.geometry.map_to_pixel``. Shapes are drawn
anti-aliased with sub-pixel vertices, so a marker's centroid is at its true position to a
small fraction of a pixel. The UGV marker is the one ``ispace_common.markers`` specifies.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, cast

import cv2
import numpy as np
from ispace_common.geometry import map_to_pixel
from ispace_sim.world import World
from numpy.typing import NDArray

from ispace_common import markers

_SHIFT = 4  # sub-pixel bits for OpenCV drawing
_SCALE = 1 << _SHIFT

Pose2D = tuple[float, float, float]  # x [m], y [m], theta [rad]


@dataclass(frozen=True, kw_only=True)
class RenderConfig:
    """What the camera sees and how (paper Table 1 and Case 5).

    :param gain: multiplies the brightness (Case 5: 0.5 to 1.5).
    :param gamma: output = input ** gamma on [0, 1] (Case 5: 0.6 to 1.6).
    :param gradient: left-to-right brightness change: the gain goes from
        ``1 - gradient / 2`` at the left edge to ``1 + gradient / 2`` at the right.
    :param blur_sigma: Gaussian blur of the optics [px], 0 = none.
    :param noise_std: additive Gaussian sensor noise [grey levels].
    :param seed: seed of the noise when no generator is passed to the renderer.
    """

    width_px: int = 320
    height_px: int = 240
    gain: float = 1.0
    gamma: float = 1.0
    gradient: float = 0.0
    blur_sigma: float = 0.0
    noise_std: float = 0.0
    seed: int = 0


def resolution_of(world: World, config: RenderConfig) -> float:
    """Metres per pixel (G_D); the workspace fills the image."""
    return world.width / config.width_px


def _to_fixed(points_m: NDArray[np.float64], world: World,
              config: RenderConfig) -> NDArray[np.int32]:
    u, v = map_to_pixel(points_m[..., 0], points_m[..., 1], resolution_of(world, config),
                        config.height_px)
    return np.rint(np.stack([u, v], axis=-1) * _SCALE).astype(np.int32)


def _fill_circle(img: NDArray[np.uint8], center_m: tuple[float, float], radius_m: float,
                 color: tuple[int, int, int], world: World, config: RenderConfig) -> None:
    c = _to_fixed(np.asarray(center_m, dtype=float), world, config)
    r = round(radius_m / resolution_of(world, config) * _SCALE)
    cv2.circle(img, (int(c[0]), int(c[1])), r, color, -1, cv2.LINE_AA, _SHIFT)


def _floor(world: World, config: RenderConfig) -> NDArray[np.uint8]:
    return _floor_image(world.floor_bgr, world.floor_texture, config.width_px, config.height_px,
                        resolution_of(world, config))


@lru_cache(maxsize=8)
def _floor_image(floor_bgr: tuple[int, int, int], texture: float, w: int, h: int,
                 resolution: float) -> NDArray[np.uint8]:
    """The floor with its texture: smooth blotches, no lines (a lab's vinyl floor)."""
    rng = np.random.default_rng(12345)
    base = np.empty((h, w, 3), np.float32)
    base[:] = floor_bgr
    if texture > 0:
        # Texture scale is fixed in metres so it looks the same at every resolution.
        cell = max(1, round(0.15 / resolution))
        coarse = rng.standard_normal((h // cell + 2, w // cell + 2)).astype(np.float32)
        blotch = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
        fine = cv2.GaussianBlur(rng.standard_normal((h, w)).astype(np.float32), (0, 0), 1.0)
        tex = 0.75 * blotch / max(1e-6, float(blotch.std())) + 0.25 * fine / float(fine.std())
        base *= (1.0 + texture * tex)[..., None]
    return np.clip(base, 0, 255).astype(np.uint8)


def draw_scene(world: World, poses: Mapping[str, Pose2D], *,
               config: RenderConfig) -> NDArray[np.uint8]:
    """The ideal overhead image (no lighting effects, no noise) of the world and robots."""
    img: NDArray[np.uint8] = _floor(world, config).copy()
    for ob in world.obstacles:
        if ob.kind == 'circle':
            _fill_circle(img, ob.center, ob.radius, ob.color_bgr, world, config)
        else:
            pts = _to_fixed(ob.vertices, world, config)
            cv2.fillPoly(img, [pts], ob.color_bgr, cv2.LINE_AA, _SHIFT)
    for robot in world.robots:
        if robot.id in poses:
            draw_robot(img, poses[robot.id], body_radius=robot.body_radius,
                       marker_id=robot.marker_id, world=world, config=config,
                       kind=world.markers)
    return img


def draw_robot(img: NDArray[np.uint8], pose: Pose2D, *, body_radius: float, marker_id: int,
               world: World, config: RenderConfig, kind: str = 'discs') -> None:
    """Draw one UGV top marker (ispace_common.markers, of family ``kind``) into ``img``."""
    x, y, theta = pose
    heading = np.array([np.cos(theta), np.sin(theta)])
    r = body_radius
    _fill_circle(img, (x, y), r, markers.BODY_BGR, world, config)
    if kind != 'discs':
        _draw_plate(img, pose, markers.TAG_SIDE * 2 * r, kind, marker_id, world, config)
        return
    id_c = np.array([x, y]) + markers.ID_OFFSET * r * heading
    _fill_circle(img, (float(id_c[0]), float(id_c[1])), markers.ID_RADIUS * r,
                 markers.MARKER_PALETTE_BGR[marker_id], world, config)
    hd_c = np.array([x, y]) + markers.HEADING_OFFSET * r * heading
    _fill_circle(img, (float(hd_c[0]), float(hd_c[1])), markers.HEADING_RADIUS * r,
                 markers.HEADING_BGR, world, config)


def _draw_plate(img: NDArray[np.uint8], pose: Pose2D, side: float, kind: str, marker_id: int,
                world: World, config: RenderConfig) -> None:
    """A tag robot's plate (``markers.tag_plate``), its top row toward the heading."""
    x, y, theta = pose
    n = 8 * (markers.tag_modules(kind) + 2)
    plate = cv2.cvtColor(markers.tag_plate(kind, marker_id, n), cv2.COLOR_GRAY2BGR)
    c, s = np.cos(theta), np.sin(theta)

    def pixel_of(pu: float, pv: float) -> list[float]:
        lx, ly = side / 2 - pv * side / n, side / 2 - pu * side / n  # ahead, left [m]
        u, v = map_to_pixel(x + c * lx - s * ly, y + s * lx + c * ly,
                            resolution_of(world, config), config.height_px)
        return [float(u), float(v)]

    src = np.array([[0.0, 0.0], [n, 0.0], [0.0, n]], np.float32)  # the plate's corners
    dst = np.array([pixel_of(*p) for p in src], np.float32)
    warp = cv2.getAffineTransform(src - 0.5, dst)
    size = (img.shape[1], img.shape[0])
    drawn = cv2.warpAffine(plate, warp, size, flags=cv2.INTER_LINEAR)
    cover = cv2.warpAffine(np.full((n, n), 255, np.uint8), warp, size, flags=cv2.INTER_LINEAR)
    alpha = (cover.astype(np.float32) / 255.0)[..., None]
    img[...] = (alpha * drawn + (1 - alpha) * img).astype(np.uint8)


@lru_cache(maxsize=16)
def _lighting_lut(gain: float, gamma: float) -> NDArray[np.uint8]:
    x = np.arange(256, dtype=np.float64) / 255.0
    lut: NDArray[np.uint8] = np.clip(255.0 * gain * x**gamma, 0, 255).round().astype(np.uint8)
    return lut


@lru_cache(maxsize=8)
def _gradient_profile(width: int, gradient: float) -> NDArray[np.float32]:
    return np.linspace(1.0 - gradient / 2, 1.0 + gradient / 2, width, dtype=np.float32)


def apply_camera_effects(img: NDArray[np.uint8], config: RenderConfig, *,
                         rng: np.random.Generator | None = None) -> NDArray[np.uint8]:
    """Lighting (gain, gamma, gradient), optical blur and sensor noise, in that order."""
    out: NDArray[Any] = img
    if config.gain != 1.0 or config.gamma != 1.0:
        out = cv2.LUT(out, _lighting_lut(config.gain, config.gamma))
    if config.gradient != 0.0:
        prof = _gradient_profile(out.shape[1], config.gradient)
        out = np.clip(out * prof[None, :, None], 0, 255).astype(np.uint8)
    if config.blur_sigma > 0:
        out = cv2.GaussianBlur(out, (0, 0), config.blur_sigma)
    if config.noise_std > 0:
        rng = rng if rng is not None else np.random.default_rng(config.seed)
        noise = _noise_window(rng, out.size).reshape(out.shape)
        out = cv2.scaleAdd(noise, config.noise_std, out.astype(np.float32))
        out = np.clip(out, 0, 255).astype(np.uint8)
    return cast('NDArray[np.uint8]', out)  # every branch above ends in uint8


_NOISE_POOL: dict[int, NDArray[np.float32]] = {}


def _noise_window(rng: np.random.Generator, size: int) -> NDArray[np.float32]:
    """``size`` unit Gaussian samples: a window at a random offset into a pool of four frames.

    Drawing fresh samples would take most of the render budget; a random window of a fixed
    pool is white within a frame and differs from frame to frame.
    """
    pool = _NOISE_POOL.get(size)
    if pool is None:
        pool = np.random.default_rng(2010).standard_normal(4 * size, dtype=np.float32)
        _NOISE_POOL[size] = pool
    start = int(rng.integers(0, 3 * size))
    return pool[start:start + size]


def render_overhead(world: World, poses: Mapping[str, Pose2D], *, config: RenderConfig,
                    rng: np.random.Generator | None = None) -> NDArray[np.uint8]:
    """One camera frame: ``draw_scene`` then ``apply_camera_effects``."""
    return apply_camera_effects(draw_scene(world, poses, config=config), config, rng=rng)


def obstacle_mask(world: World, config: RenderConfig) -> NDArray[np.bool_]:
    """True where an obstacle covers at least half of the pixel (image rows, top first)."""
    mask = np.zeros((config.height_px, config.width_px), np.uint8)
    for ob in world.obstacles:
        if ob.kind == 'circle':
            _fill_circle(mask, ob.center, ob.radius, (255, 255, 255), world, config)
        else:
            cv2.fillPoly(mask, [_to_fixed(ob.vertices, world, config)], 255, cv2.LINE_AA, _SHIFT)
    return mask >= 128


def robot_mask(world: World, poses: Mapping[str, Pose2D], *, config: RenderConfig,
               only: str | None = None) -> NDArray[np.bool_]:
    """True on the body discs of the robots in ``poses`` (or of robot ``only``)."""
    mask = np.zeros((config.height_px, config.width_px), np.uint8)
    for robot in world.robots:
        if robot.id in poses and (only is None or robot.id == only):
            x, y, _ = poses[robot.id]
            _fill_circle(mask, (x, y), robot.body_radius, (255, 255, 255), world, config)
    return mask >= 128


def boundary_pixels(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """The pixels of ``mask`` with a 4-neighbour outside it, and the image-border ones."""
    m = mask.astype(np.uint8)
    inner = cv2.erode(m, np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], np.uint8),
                      borderType=cv2.BORDER_CONSTANT, borderValue=0)
    edge: NDArray[np.bool_] = mask & (inner == 0)
    return edge
