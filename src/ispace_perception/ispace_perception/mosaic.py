"""A camera array's tiled frame fused into one workspace grid (no ROS imports).

Per view (``ispace_common.camera_array``): edges by ``edges.detect_edges_bgr`` and robots by
``edge_map.detect_fleet`` (each marker at its own size), in the view's pixels. The edge maps
are resampled onto the workspace grid (cell ``grid.resolution`` metres, image rows top
first, the map origin at the grid's bottom-left corner) with ``cv2.warpPerspective``
(nearest neighbour; a view coarser than the grid is dilated first so a thin edge keeps no
gap) and OR-ed. A view draws only
where its image is more than ``margin`` pixels (the filters' half support) from its
border, where the LoG sees the image's edge; where no view is that far in (the workspace's
own border) the view deepest in draws, as one camera would. A cell that no view
sees holds no edge. Robots are mapped to metres through the inverse homography (their
heading too) and one marker id seen in several views is merged (``merge``): a mean
weighted by how far inside its view each detection lies, the weight rising from 0 at
``1.5 R`` from the border (the detector's window) to 1 at ``2 R``. The own footprint is then
cleared in grid space by ``edge_map.frame_result``, as for one camera.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache, partial
from typing import TypeVar, cast

import cv2
import numpy as np
from ispace_common.camera_array import CameraArray, CameraView
from ispace_common.markers import TAG_SIDE
from numpy.typing import NDArray

from ispace_perception.edge_map import (
    EdgeMapConfig,
    FrameFeatures,
    FrameResult,
    detect_fleet,
    frame_result,
)
from ispace_perception.edges import EdgeConfig, detect_edges_bgr, kernel_size
from ispace_perception.localise import RobotDetection
from ispace_perception.tags import ToFloor, find_tags, tag_pose

MERGES = ('mean', 'farthest')
WINDOW, RAMP = 1.5, 0.5  # [R] the detector's window beyond the centre; the weight's ramp
DEFAULT_CONFIG = EdgeMapConfig()
_T = TypeVar('_T', np.uint8, np.float32)


@dataclass(frozen=True, kw_only=True)
class WorkspaceGrid:
    """The grid of the fused edge map: ``width`` x ``height`` metres in square cells.

    The lower-left cell's corner is the map origin; a cell is ``resolution`` metres.
    """

    width: float  # [m]
    height: float  # [m]
    resolution: float  # [m/cell]

    def __post_init__(self) -> None:
        if not (self.width > 0 and self.height > 0 and self.resolution > 0):
            raise ValueError(f'grid {self.width} x {self.height} m at {self.resolution} m: '
                             'every value must be > 0')

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns) of the grid."""
        return (max(1, round(self.height / self.resolution)),
                max(1, round(self.width / self.resolution)))

    def homography(self) -> NDArray[np.float64]:
        """Map [m] -> grid image pixel (u = column, v = row from the top)."""
        r = self.resolution
        return np.array([[1 / r, 0.0, -0.5], [0.0, -1 / r, self.shape[0] - 0.5],
                         [0.0, 0.0, 1.0]])


def border_margin(config: EdgeConfig) -> int:
    """Pixels along a view's border whose edges are not used: the filters' half support."""
    return kernel_size(config.sigma, config.ksize) // 2 + 1


@dataclass(frozen=True)
class _Plan:
    """Per view: grid pixel -> view pixel, the cells it draws, its pre-dilation [px]."""

    warps: tuple[NDArray[np.float64], ...]
    use: tuple[NDArray[np.bool_], ...]
    dilation: tuple[int, ...]


def _sample(image: NDArray[_T], warp: NDArray[np.float64], shape: tuple[int, int],
            interpolation: int = cv2.INTER_NEAREST,
            border: int = cv2.BORDER_CONSTANT) -> NDArray[_T]:
    """``image`` resampled at the grid cells, ``warp`` mapping a cell to its pixel.

    Outside the image: 0 (``BORDER_CONSTANT``), or the nearest pixel (``BORDER_REPLICATE``).
    """
    out = cv2.warpPerspective(image, warp, (shape[1], shape[0]),
                              flags=interpolation | cv2.WARP_INVERSE_MAP,
                              borderMode=border, borderValue=0)
    return cast('NDArray[_T]', out)  # warpPerspective keeps the type


@lru_cache(maxsize=8)
def plan(array: CameraArray, grid: WorkspaceGrid, margin: int) -> _Plan:
    """The resampling of every view onto ``grid`` (cached: an array's plan is fixed)."""
    to_map = np.linalg.inv(grid.homography())
    warps = tuple(view.h @ to_map for view in array.views)
    depths = []  # per view: each cell's distance from the view's border [px], 0 = unseen
    for view, warp in zip(array.views, warps, strict=True):
        u = np.arange(view.width_px, dtype=np.float32)
        v = np.arange(view.height_px, dtype=np.float32)[:, None]
        depth = np.minimum(np.minimum(u + 1, view.width_px - u),
                           np.minimum(v + 1, view.height_px - v))
        depths.append(_sample(depth.astype(np.float32), warp, grid.shape))
    depth = np.stack(depths)
    deep = depth > margin
    # where no view is deeper in than the margin, the deepest one draws (ties: the first)
    shallow = ~deep.any(axis=0) & (depth.max(axis=0) > 0)
    best = depth.argmax(axis=0)
    use = tuple(deep[k] | (shallow & (best == k)) for k in range(len(array.views)))
    dilation = tuple(max(1, 2 * math.ceil((grid.resolution / v.resolution() - 1) / 2 - 1e-6) + 1)
                     for v in array.views)
    return _Plan(warps=warps, use=use, dilation=dilation)


def fuse_edges(view_edges: list[NDArray[np.bool_]], array: CameraArray, grid: WorkspaceGrid,
               *, margin: int) -> NDArray[np.bool_]:
    """The OR of the views' edge maps on ``grid`` (image rows, top first)."""
    p = plan(array, grid, margin)
    out = np.zeros(grid.shape, np.bool_)
    for edges, warp, use, k in zip(view_edges, p.warps, p.use, p.dilation, strict=True):
        src = edges.view(np.uint8)
        if k > 1:
            src = cast('NDArray[np.uint8]', cv2.dilate(src, np.ones((k, k), np.uint8)))
        out |= (_sample(src, warp, grid.shape) > 0) & use
    return out


@dataclass(frozen=True, kw_only=True)
class ViewDetection:
    """A marker found in one view, in map coordinates.

    :param inset: the centre's distance from the view's border [R].
    """

    marker_id: int
    x: float  # [m]
    y: float  # [m]
    theta: float  # [rad], frame map
    score: float
    inset: float  # [R]


def view_robots(bgr: NDArray[np.uint8], view: CameraView,
                config: EdgeMapConfig) -> list[ViewDetection]:
    """The markers in one view's image (each at its own size), mapped to the map."""
    res = view.resolution()
    out = []
    for d in detect_fleet(bgr, res, config=config):
        x, y = view.to_map(d.u, d.v)
        r_px = config.radius_of(d.marker_id) / res
        out.append(ViewDetection(marker_id=d.marker_id, x=float(x), y=float(y),
                                 theta=view.heading_to_map(d.u, d.v, d.theta), score=d.score,
                                 inset=view.border_distance(d.u, d.v) / r_px))
    return out


def tag_sightings(image: NDArray[np.uint8], detector: cv2.aruco.ArucoDetector,
                  to_floor: ToFloor) -> list[ViewDetection]:
    """The tags in one view's BGR image, their corners mapped to the floor by ``to_floor``.

    :param to_floor: a tag's corners [px] (4 x 2) to map points [m] (4 x 2).
    A sighting's ``inset`` is its centre's distance from the image's border in R, R in
    pixels taken from the tag's side in the image (``TAG_SIDE`` x 2 R).
    """
    grey = np.asarray(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), np.uint8)
    h, w = grey.shape
    out = []
    for s in find_tags(grey, detector):
        x, y, theta = tag_pose(to_floor(s.corners))
        side_px = float(np.linalg.norm(np.diff(s.corners, axis=0, append=s.corners[:1]),
                                       axis=1).mean())
        u, v = s.corners.mean(axis=0)
        border = min(u + 0.5, v + 0.5, w - 0.5 - u, h - 0.5 - v)  # [px]
        out.append(ViewDetection(marker_id=s.marker_id, x=x, y=y, theta=theta, score=1.0,
                                 inset=float(border) / (side_px / (2 * TAG_SIDE))))
    return out


def merge_detections(found: list[ViewDetection], *, grid: WorkspaceGrid, body_radius: float,
                     merge: str = 'mean') -> list[RobotDetection]:
    """One detection per marker id, sorted by id; ``u``, ``v`` are grid image pixels.

    ``farthest`` keeps the detection farthest inside its view; ``mean`` averages those
    within ``body_radius`` of it, weighted by ``clip((inset - 1.5) / 0.5, 0, 1)`` (none has
    weight: the farthest alone).
    """
    if merge not in MERGES:
        raise ValueError(f'merge must be one of {MERGES}, got {merge!r}')
    g = grid.homography()
    out = []
    for marker_id in sorted({d.marker_id for d in found}):
        same = [d for d in found if d.marker_id == marker_id]
        best = max(same, key=lambda d: d.inset)
        x, y, theta = best.x, best.y, best.theta
        near = [d for d in same if math.hypot(d.x - best.x, d.y - best.y) <= body_radius]
        w = np.clip((np.array([d.inset for d in near]) - WINDOW) / RAMP, 0.0, 1.0)
        if merge == 'mean' and w.sum() > 0:
            x = float(np.dot(w, [d.x for d in near]) / w.sum())
            y = float(np.dot(w, [d.y for d in near]) / w.sum())
            theta = math.atan2(float(np.dot(w, np.sin([d.theta for d in near]))),
                               float(np.dot(w, np.cos([d.theta for d in near]))))
        u, v = (float(c) for c in (g @ np.array([x, y, 1.0]))[:2])
        out.append(RobotDetection(marker_id=marker_id, x=x, y=y, theta=theta, u=u, v=v,
                                  score=max(d.score for d in same)))
    return out


def array_frame(tiled: NDArray[np.uint8], array: CameraArray, grid: WorkspaceGrid, *,
                marker_id: int, config: EdgeMapConfig = DEFAULT_CONFIG,
                last_seen: RobotDetection | None = None, merge: str = 'mean',
                tags: cv2.aruco.ArucoDetector | None = None) -> FrameResult:
    """``edge_map.process_frame`` for a tiled frame of ``array``: the result on ``grid``.

    :param last_seen: the UGV's last detection (grid pixels), cleared when it is not seen.
    :param tags: the robots' tag family's detector (None: disc markers).
    """
    f = array_features(tiled, array, grid, config=config, merge=merge, tags=tags)
    return frame_result(f.edges, f.robots, resolution=grid.resolution,
                        marker_id=marker_id, config=config, last_seen=last_seen)


def array_features(tiled: NDArray[np.uint8], array: CameraArray, grid: WorkspaceGrid, *,
                   config: EdgeMapConfig = DEFAULT_CONFIG, merge: str = 'mean',
                   tags: cv2.aruco.ArucoDetector | None = None) -> FrameFeatures:
    """The fused edges on ``grid`` and the merged robots of a tiled frame of ``array``.

    :param tags: as in :func:`array_frame`.
    """
    views = array.split(tiled)
    margin = border_margin(config.edges)
    edges = fuse_edges([detect_edges_bgr(v, config.edges) for v in views], array, grid,
                       margin=margin)
    if tags is None:
        found = [d for img, view in zip(views, array.views, strict=True)
                 for d in view_robots(img, view, config)]
    else:
        found = [d for img, view in zip(views, array.views, strict=True)
                 for d in tag_sightings(img, tags, partial(_view_to_map, view))]
    robots = merge_detections(found, grid=grid, body_radius=config.markers.body_radius,
                              merge=merge)
    return FrameFeatures(edges, tuple(robots))


def _view_to_map(view: CameraView, pixels: NDArray[np.float64]) -> NDArray[np.float64]:
    x, y = view.to_map(pixels[:, 0], pixels[:, 1])
    return np.column_stack([x, y])


def mosaic_image(tiled_bgr: NDArray[np.uint8], views: CameraArray, grid_shape: tuple[int, int],
                 resolution: float) -> NDArray[np.uint8]:
    """The tiled frame warped into one top-down picture of the workspace (for overlays).

    ``grid_shape`` (rows, columns) cells of ``resolution`` metres; where views overlap,
    the later view wins.
    """
    rows, cols = grid_shape
    grid = WorkspaceGrid(width=cols * resolution, height=rows * resolution,
                         resolution=resolution)
    p = plan(views, grid, border_margin(EdgeConfig()))
    out = np.zeros((*grid.shape, 3), np.uint8)
    for img, warp, use in zip(views.split(tiled_bgr), p.warps, p.use, strict=True):
        sampled = _sample(np.ascontiguousarray(img), warp, grid.shape, cv2.INTER_LINEAR,
                          cv2.BORDER_REPLICATE)  # no black blended in at a view's border
        out[use] = sampled[use]
    return out
