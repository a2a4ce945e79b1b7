"""One calibrated camera's frame as a UGV's edge map and the robots' poses (no ROS imports).

(And the ideal top-down camera's frame when the robots carry tags: ``tag_frame``.)

The frame is undistorted and warped onto the floor grid in one ``cv2.remap``
(``floor_warp``) and the edges are found there, one cell of ``calibration.cell_size`` a
pixel; cells the camera does not see, and those within the filters' half support of them
(where the LoG sees the black beyond the image), hold no edge. Robots are found by their
tags on the raw frame at its full resolution (``tags``), the corners mapped to the floor
through the calibration at the marker plane's height. Disc markers are not taken: through a
lens a robot's sides show beside its top, on the side of the camera's nadir, and the dark
disc the disc detector measures is no longer a disc.

A robot on the floor grid covers its footprint and, above it, its top at height h seen
k = Z / (Z - h) times as far from the camera's nadir (Z the camera's height above the floor:
a ray through a point of the marker plane meets the floor k times as far from the nadir):
the own robot is cleared along that whole image (discs of radius ``k (R +
footprint_margin)`` from its pose to its top's image), then as for one ideal camera
(``edge_map.frame_result``). Index convention: the floor grid's rows are top first (row 0
at y = the workspace's height), as the camera's image; ``u``, ``v`` of a detection are
floor-grid pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from ispace_common.calibration import Calibration
from ispace_common.geometry import map_to_pixel, pixel_to_map
from ispace_common.markers import TAG_FAMILIES
from numpy.typing import NDArray

from ispace_perception.edge_map import (
    EdgeMapConfig,
    FrameFeatures,
    FrameResult,
    clear_disc,
    frame_result,
)
from ispace_perception.edges import detect_edges_bgr
from ispace_perception.floor_warp import FloorMaps, floor_maps, warp_to_floor
from ispace_perception.localise import RobotDetection
from ispace_perception.mosaic import border_margin, tag_sightings
from ispace_perception.tags import ToFloor, tag_detector


@dataclass(frozen=True)
class FloorCamera:
    """A calibrated camera over a workspace: its floor maps and where it stands.

    :param usable: the floor cells whose edges count (seen, and away from the unseen).
    :param nadir: the floor point below the camera's centre (x, y) [m].
    :param height: the camera centre's height above the floor [m].
    :param detector: the robots' tag family's detector.
    """

    calibration: Calibration
    maps: FloorMaps
    usable: NDArray[np.bool_]
    nadir: tuple[float, float]
    height: float
    detector: cv2.aruco.ArucoDetector

    @property
    def cell_size(self) -> float:
        """The floor grid's cell [m]."""
        return self.maps.cell_size

    def parallax(self, z: float) -> float:
        """k: how many times as far from the nadir a point at height ``z`` [m] looks."""
        return self.height / (self.height - z)


def floor_camera(cal: Calibration, width_m: float, height_m: float, *, markers: str,
                 config: EdgeMapConfig) -> FloorCamera:
    """The floor camera of a calibration over a ``width_m`` x ``height_m`` workspace [m].

    :raises ValueError: disc markers, or a camera not above the marker plane.
    """
    if markers not in TAG_FAMILIES:
        raise ValueError(f'markers {markers}: a camera seen through its calibration finds '
                         'robots by their tags only (markers: '
                         f'{" or ".join(TAG_FAMILIES)}); disc markers are read on the ideal '
                         'top-down camera')
    centre = -cal.rotation.T @ cal.translation  # [m], the camera centre in frame map
    if not centre[2] > cal.marker_height + 0.05:
        raise ValueError(f'the calibrated camera is {centre[2]:.3f} m above the floor: it must '
                         f'be above the marker plane ({cal.marker_height} m)')
    maps = floor_maps(cal, width_m, height_m)
    margin = border_margin(config.edges)
    side = 2 * margin + 1
    usable = cv2.erode(maps.seen.view(np.uint8), np.ones((side, side), np.uint8),
                       borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(np.bool_)
    return FloorCamera(cal, maps, usable, (float(centre[0]), float(centre[1])),
                       float(centre[2]), tag_detector(markers))


def tag_robots(frame: NDArray[np.uint8], detector: cv2.aruco.ArucoDetector, to_floor: ToFloor,
               cell: float, rows: int) -> list[RobotDetection]:
    """The robots of the tags in a raw BGR frame, sorted by id; ``u``, ``v`` on the grid.

    :param to_floor: a tag's corners [px] to the marker plane [m] (frame map).
    :param cell: the grid's cell [m]; ``rows`` its rows (row 0 at the top).
    """
    out = []
    for s in tag_sightings(frame, detector, to_floor):
        u, v = map_to_pixel(s.x, s.y, cell, rows)
        out.append(RobotDetection(marker_id=s.marker_id, x=s.x, y=s.y, theta=s.theta,
                                  u=float(u), v=float(v), score=s.score))
    return out


def tag_frame(frame: NDArray[np.uint8], resolution: float, detector: cv2.aruco.ArucoDetector,
              *, marker_id: int, config: EdgeMapConfig,
              last_seen: RobotDetection | None = None) -> FrameResult:
    """``edge_map.process_frame`` for the ideal top-down camera with tags on the robots.

    :param resolution: metres per pixel; a pixel is a cell of the edge map.
    """
    f = tag_features(frame, resolution, detector, config=config)
    return frame_result(f.edges, f.robots, resolution=resolution, marker_id=marker_id,
                        config=config, last_seen=last_seen)


def tag_features(frame: NDArray[np.uint8], resolution: float,
                 detector: cv2.aruco.ArucoDetector, *, config: EdgeMapConfig) -> FrameFeatures:
    """The edges and the tagged robots of one frame of the ideal top-down camera.

    :param resolution: metres per pixel; a pixel is a cell of the edge map.
    """
    rows = frame.shape[0]

    def to_floor(corners: NDArray[np.float64]) -> NDArray[np.float64]:
        x, y = pixel_to_map(corners[:, 0], corners[:, 1], resolution, rows)
        return np.column_stack([x, y])

    return FrameFeatures(detect_edges_bgr(frame, config.edges),
                         tuple(tag_robots(frame, detector, to_floor, resolution, rows)))


def clear_robot_image(edges: NDArray[np.bool_], robot: RobotDetection, cam: FloorCamera,
                      config: EdgeMapConfig) -> NDArray[np.bool_]:
    """``edges`` without the robot's image on the floor grid: its footprint up to its top."""
    k = cam.parallax(cam.calibration.marker_height)
    cell = cam.cell_size
    radius = k * (config.markers.body_radius + config.footprint_margin) / cell  # [cells]
    nx, ny = cam.nadir
    top_u, top_v = map_to_pixel(nx + (robot.x - nx) * k, ny + (robot.y - ny) * k, cell,
                                edges.shape[0])
    du, dv = float(top_u) - robot.u, float(top_v) - robot.v
    steps = max(1, math.ceil(math.hypot(du, dv) / (radius / 2)))
    out = edges
    for i in range(steps + 1):
        out = clear_disc(out, robot.u + du * i / steps, robot.v + dv * i / steps,
                         radius_px=radius)
    return out


def floor_frame(frame: NDArray[np.uint8], cam: FloorCamera, *, marker_id: int,
                config: EdgeMapConfig,
                last_seen: RobotDetection | None = None) -> FrameResult:
    """``edge_map.process_frame`` for a calibrated camera: the result on its floor grid.

    :param last_seen: the UGV's last detection (floor-grid pixels), cleared when it is not
        seen in this frame.
    """
    return floor_result(floor_features(frame, cam, config=config), cam, marker_id=marker_id,
                        config=config, last_seen=last_seen)


def floor_features(frame: NDArray[np.uint8], cam: FloorCamera, *,
                   config: EdgeMapConfig) -> FrameFeatures:
    """The edges on the floor grid and the tagged robots of one calibrated camera's frame."""
    floor = warp_to_floor(frame, cam.maps)
    edges = detect_edges_bgr(floor, config.edges) & cam.usable
    z = cam.calibration.marker_height
    robots = tag_robots(frame, cam.detector, lambda c: cam.calibration.to_plane(c, z),
                        cam.cell_size, cam.maps.map_u.shape[0])
    return FrameFeatures(edges, tuple(robots))


def floor_result(features: FrameFeatures, cam: FloorCamera, *, marker_id: int,
                 config: EdgeMapConfig,
                 last_seen: RobotDetection | None = None) -> FrameResult:
    """UGV ``marker_id``'s result of a calibrated camera's frame features (floor grid).

    :param last_seen: as in :func:`floor_frame`.
    """
    edges, robots = features.edges, features.robots
    own = next((r for r in robots if r.marker_id == marker_id), last_seen)
    if own is not None:
        edges = clear_robot_image(edges, own, cam, config)
    return frame_result(edges, robots, resolution=cam.cell_size, marker_id=marker_id,
                        config=config, last_seen=last_seen)
