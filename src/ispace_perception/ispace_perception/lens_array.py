"""An array of calibrated cameras (lens, tilt) fused onto one floor grid (no ROS imports).

Each view of the array is a calibrated camera (``ispace_common.camera_array``: a camera's
calibration per tile, tiles row-major). Its tile is undistorted and warped onto the
workspace's floor grid in one remap (``floor_frame.FloorCamera``, cells of the grid), its
edges are found there and kept where that view sees the floor away from its border
(``usable``), and the views' edges are OR-ed. The own robot is cleared from each view's edges
along its image in that view (each view sees its top with its own parallax) before the OR.
Robots are found by their tags on each raw tile and mapped to the floor through that view's
calibration at the marker plane's height; one id seen in several views is merged as on an
array of ideal views (``mosaic.merge_detections``), a sighting's inset from its tile's border
measured in body radii from the tag's own size in the tile (its side is ``TAG_SIDE`` x 2 R).
Index convention: the floor grid's rows are top first (row 0 at y = the workspace's height).
"""

from __future__ import annotations

from dataclasses import replace
from functools import partial

import numpy as np
from ispace_common.camera_array import CameraArray
from numpy.typing import NDArray

from ispace_perception.edge_map import EdgeMapConfig, FrameFeatures, FrameResult, frame_result
from ispace_perception.edges import detect_edges_bgr
from ispace_perception.floor_frame import FloorCamera, clear_robot_image, floor_camera
from ispace_perception.floor_warp import warp_to_floor
from ispace_perception.localise import RobotDetection
from ispace_perception.mosaic import WorkspaceGrid, merge_detections, tag_sightings


def lens_cameras(array: CameraArray, grid: WorkspaceGrid, *, markers: str,
                 config: EdgeMapConfig) -> tuple[FloorCamera, ...]:
    """The floor camera of every view of a calibrated array, on ``grid``'s cells.

    :raises ValueError: an array of ideal views, disc markers, or a view not above the
        marker plane (``floor_frame.floor_camera``'s refusals, naming the view).
    """
    if not array.calibrated:
        raise ValueError('the camera array has no calibrated views (homographies alone): '
                         'its frames are fused by mosaic.array_frame')
    cams = []
    for view in array.views:
        assert view.calibration is not None
        cal = replace(view.calibration, cell_size=grid.resolution)
        try:
            cams.append(floor_camera(cal, grid.width, grid.height, markers=markers,
                                     config=config))
        except ValueError as exc:
            raise ValueError(f'view {view.name}: {exc}') from None
    return tuple(cams)


def lens_array_frame(tiled: NDArray[np.uint8], array: CameraArray,
                     cams: tuple[FloorCamera, ...], grid: WorkspaceGrid, *, marker_id: int,
                     config: EdgeMapConfig, last_seen: RobotDetection | None = None,
                     merge: str = 'mean') -> FrameResult:
    """``edge_map.process_frame`` for a tiled frame of a calibrated array, on ``grid``.

    :param cams: ``lens_cameras(array, grid, ...)``, computed once.
    :param last_seen: the UGV's last detection (grid pixels), cleared when it is not seen.
    """
    features = lens_array_features(tiled, array, cams, grid, config=config, merge=merge)
    return lens_array_result(features, cams, grid, marker_id=marker_id, config=config,
                             last_seen=last_seen)


def lens_array_features(tiled: NDArray[np.uint8], array: CameraArray,
                        cams: tuple[FloorCamera, ...], grid: WorkspaceGrid, *,
                        config: EdgeMapConfig, merge: str = 'mean') -> FrameFeatures:
    """Each view's edges on ``grid`` (``views``; ``edges`` their OR) and the merged robots."""
    tiles = array.split(tiled)
    found = [d for tile, cam in zip(tiles, cams, strict=True)
             for d in tag_sightings(tile, cam.detector, partial(
                 cam.calibration.to_plane, z=cam.calibration.marker_height))]
    robots = merge_detections(found, grid=grid, body_radius=config.markers.body_radius,
                              merge=merge)
    views = tuple(detect_edges_bgr(warp_to_floor(tile, cam.maps), config.edges) & cam.usable
                  for tile, cam in zip(tiles, cams, strict=True))
    edges = np.zeros(grid.shape, np.bool_)
    for seen in views:
        edges |= seen
    return FrameFeatures(edges, tuple(robots), views)


def lens_array_result(features: FrameFeatures, cams: tuple[FloorCamera, ...],
                      grid: WorkspaceGrid, *, marker_id: int, config: EdgeMapConfig,
                      last_seen: RobotDetection | None = None) -> FrameResult:
    """UGV ``marker_id``'s result of a calibrated array's frame features, on ``grid``.

    :param last_seen: as in :func:`lens_array_frame`.
    """
    robots = features.robots
    own = next((r for r in robots if r.marker_id == marker_id), last_seen)
    edges = features.edges
    if own is not None:
        edges = np.zeros(grid.shape, np.bool_)
        for seen, cam in zip(features.views, cams, strict=True):
            edges |= clear_robot_image(seen, own, cam, config)
    return frame_result(edges, robots, resolution=grid.resolution, marker_id=marker_id,
                        config=config, last_seen=last_seen)
