"""The baseline's obstacle map: discs of r_safe around template-matched centres (no ROS).

The ``templates`` detector of the perception node (paper Sec. V.A): the obstacle centres
of ``templates.obstacle_centres`` each become a filled disc of ``safety_radius`` in the
grid, the same OccupancyGrid cells (0 free, 100 obstacle, bottom row first) as the edge
map, and the UGV's pose comes from ``templates.locate_ugv``. The UGV's own body (a disc of
``body_radius + footprint_margin`` around its pose) is no object pixel, so it never becomes
an obstacle of its own; other robots do. The planner grows the discs by the UGV's size like
edges: r_safe is the obstacle's extent as the NC guesses it, not the body radius.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from ispace_common.geometry import map_to_pixel
from numpy.typing import NDArray

from ispace_perception.edge_map import FrameResult, clear_disc, occupancy_cells
from ispace_perception.localise import RobotDetection
from ispace_perception.templates import TemplateConfig, locate_ugv, obstacle_centres

# The own body's anti-aliased rim and JPEG ringing reach about two pixels beyond it.
DEFAULT_BODY_MARGIN = 0.03  # [m]


@dataclass(frozen=True, kw_only=True)
class DiscMapConfig:
    """How the baseline's obstacle map is made.

    :param templates: the matching (template size, thresholds, ``safety_radius``).
    :param footprint_margin: beyond the body radius, the own body's pixels that are never
        object pixels [m].
    """

    templates: TemplateConfig = field(default_factory=TemplateConfig)
    footprint_margin: float = DEFAULT_BODY_MARGIN  # [m]

    def __post_init__(self) -> None:
        if not self.footprint_margin >= 0:
            raise ValueError(f'footprint_margin must be >= 0, got {self.footprint_margin}')
        if not self.templates.safety_radius > 0:
            raise ValueError(f'safety_radius must be > 0, got {self.templates.safety_radius}')


def disc_image(shape: tuple[int, int], u: NDArray[np.float64], v: NDArray[np.float64], *,
               radius_px: float) -> NDArray[np.bool_]:
    """True on the pixels within ``radius_px`` of some centre (u, v) (image rows).

    The centres are taken at their nearest pixel and the discs are one exact Euclidean
    distance transform (OpenCV's), so the cost does not grow with their number.

    :param shape: (height, width) of the image [px].
    """
    h, w = shape
    if not len(u):
        return np.zeros((h, w), dtype=bool)
    free = np.ones((h, w), np.uint8)
    free[np.clip(np.rint(v).astype(np.intp), 0, h - 1),
         np.clip(np.rint(u).astype(np.intp), 0, w - 1)] = 0
    dist = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    discs: NDArray[np.bool_] = dist <= np.float32(radius_px) * np.float32(1 + 1e-6)
    return discs


def own_body(shape: tuple[int, int], own: RobotDetection | None, *, resolution: float,
             config: DiscMapConfig) -> NDArray[np.bool_] | None:
    """The pixels of the UGV's own body and its margin, or None when it is not seen."""
    if own is None:
        return None
    radius = (config.templates.body_radius + config.footprint_margin) / resolution
    return ~clear_disc(np.ones(shape, dtype=bool), own.u, own.v, radius_px=radius)


def template_frame(bgr: NDArray[np.uint8], resolution: float, *, marker_id: int,
                   config: DiscMapConfig = DiscMapConfig(),
                   last_seen: RobotDetection | None = None) -> FrameResult:
    """The UGV's pose and its disc map of one BGR frame (``FrameResult`` like the edges').

    :param resolution: metres per pixel (workspace width / image width).
    :param last_seen: where the UGV was last seen; its body is left out there when it is not
        found in this frame (else the own body would be an obstacle on top of it).
    """
    pose = locate_ugv(bgr, resolution, marker_id=marker_id, config=config.templates)
    own = None
    if pose is not None:
        u, v = map_to_pixel(pose[0], pose[1], resolution, bgr.shape[0])
        own = RobotDetection(marker_id=marker_id, x=pose[0], y=pose[1], theta=pose[2],
                             u=float(u), v=float(v), score=1.0)
    shape = (bgr.shape[0], bgr.shape[1])
    keep_out = own_body(shape, own if own is not None else last_seen, resolution=resolution,
                        config=config)
    cu, cv, _ = obstacle_centres(bgr, config=config.templates, keep_out=keep_out)
    discs = disc_image(shape, cu, cv, radius_px=config.templates.safety_radius / resolution)
    return FrameResult(edge_map=discs, cells=occupancy_cells(discs),
                       robots=[own] if own is not None else [], own=own)
