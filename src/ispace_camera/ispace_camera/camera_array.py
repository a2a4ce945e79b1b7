"""The simulated camera array: every view rendered through its homography, tiled (no ROS).

The scene is drawn once top-down (``render.draw_scene``) at ``SUPERSAMPLE`` times the finest
view's resolution; each view is that image warped through its homography onto a grid of
``SUPERSAMPLE`` x its pixels and box-filtered down (``cv2.INTER_AREA``), so a pixel is the
mean of the scene over its footprint and marker centroids stay true to a fraction of a
pixel. Each view then gets the camera effects of ``render.apply_camera_effects`` (its own
lighting gradient and noise: one camera each) and the views are tiled
(``ispace_common.camera_array.CameraArray.tile``): all from one set of poses, one instant.
The model of an array (views, homographies, calibration files) is
``ispace_common.camera_array``, shared with perception.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import cast

import cv2
import numpy as np
from ispace_common.camera_array import CameraArray, CameraView
from ispace_sim.world import World
from numpy.typing import NDArray

from ispace_camera.render import Pose2D, RenderConfig, apply_camera_effects, draw_scene

SUPERSAMPLE = 2  # scene pixels per view pixel along each axis (at the finest view)


def scene_config(world: World, array: CameraArray) -> RenderConfig:
    """The size of the top-down scene image that every view is warped from."""
    res = min(v.resolution() for v in array.views) / SUPERSAMPLE  # [m/px]
    width = math.ceil(world.width / res)
    return RenderConfig(width_px=width, height_px=max(1, round(world.height * width /
                                                              world.width)))


def scene_homography(world: World, config: RenderConfig) -> NDArray[np.float64]:
    """Map [m] -> scene pixel, as ``ispace_common.geometry.map_to_pixel`` draws."""
    res = world.width / config.width_px
    return np.array([[1 / res, 0.0, -0.5], [0.0, -1 / res, config.height_px - 0.5],
                     [0.0, 0.0, 1.0]])


def warp_view(scene: NDArray[np.uint8], scene_h: NDArray[np.float64],
              view: CameraView) -> NDArray[np.uint8]:
    """One view of a top-down scene image whose map -> pixel homography is ``scene_h``."""
    s = SUPERSAMPLE
    # view pixel (u, v) -> supersampled view pixel (s (u + 1/2) - 1/2, ...)
    up = np.array([[s, 0.0, (s - 1) / 2], [0.0, s, (s - 1) / 2], [0.0, 0.0, 1.0]])
    m = up @ view.h @ np.linalg.inv(scene_h)  # scene pixel -> supersampled view pixel
    fine = cv2.warpPerspective(scene, m, (view.width_px * s, view.height_px * s),
                               flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    out = cv2.resize(fine, (view.width_px, view.height_px), interpolation=cv2.INTER_AREA)
    return cast('NDArray[np.uint8]', out)  # uint8 in, uint8 out


def draw_array(world: World, poses: Mapping[str, Pose2D],
               array: CameraArray) -> list[NDArray[np.uint8]]:
    """The ideal images (no lighting effects, no noise) of every view."""
    config = scene_config(world, array)
    scene = draw_scene(world, poses, config=config)
    scene_h = scene_homography(world, config)
    return [warp_view(scene, scene_h, view) for view in array.views]


def render_array(world: World, poses: Mapping[str, Pose2D], array: CameraArray, *,
                 config: RenderConfig,
                 rng: np.random.Generator | None = None) -> NDArray[np.uint8]:
    """One frame of the array: every view with the camera effects of ``config``, tiled.

    ``config``'s lighting, blur and noise apply to each view; its size is unused (the
    views' sizes are the calibration's).
    """
    rng = rng if rng is not None else np.random.default_rng(config.seed)
    views = [apply_camera_effects(img, config, rng=rng)
             for img in draw_array(world, poses, array)]
    tiled: NDArray[np.uint8] = array.tile(views)
    return tiled
