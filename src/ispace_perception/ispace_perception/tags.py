"""Robots found by their fiducial tags (no ROS): ids, sub-pixel corners, poses on the floor.

OpenCV's ``cv2.aruco.ArucoDetector`` finds the tags of a family (``ispace_common.markers``)
in a grey frame at its full resolution and refines their corners to a fraction of a pixel.
A tag's corners come top-left, top-right, bottom-right, bottom-left of the tag as printed;
the tag's top edge faces the robot's heading. The pose is the corners' centre on the marker
plane and the heading that both pairs of opposite edges give (bottom to top, and left to
right turned a quarter to the left), after the corners
are mapped to the floor frame by ``to_floor`` (the camera's calibration at the marker plane's
height; here a function, so this module needs no camera model).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
from ispace_common.markers import TAG_FAMILIES
from numpy.typing import NDArray

# image corners (N x 2, u right v down [px]) -> map points (N x 2) [m] on the marker plane
ToFloor = Callable[[NDArray[np.float64]], NDArray[np.float64]]


@dataclass(frozen=True)
class TagSighting:
    """One tag in a frame: its id and its four corners [px], in the detector's order."""

    marker_id: int
    corners: NDArray[np.float64]  # (4, 2)


def tag_detector(kind: str) -> cv2.aruco.ArucoDetector:
    """The detector of a family, with sub-pixel corner refinement."""
    dictionary = cv2.aruco.getPredefinedDictionary(TAG_FAMILIES[kind][0])
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    params.cornerRefinementWinSize = 3
    params.cornerRefinementMaxIterations = 50
    params.cornerRefinementMinAccuracy = 0.01
    return cv2.aruco.ArucoDetector(dictionary, params)


def find_tags(grey: NDArray[np.uint8], detector: cv2.aruco.ArucoDetector) -> list[TagSighting]:
    """Every tag the detector finds in a grey frame, one sighting per id (the largest)."""
    corners, ids, _ = detector.detectMarkers(grey)
    best: dict[int, TagSighting] = {}
    if ids is None:
        return []
    for c, i in zip(corners, ids.ravel(), strict=True):
        pts = c.reshape(4, 2).astype(np.float64)
        sighting = TagSighting(int(i), pts)
        old = best.get(int(i))
        if old is None or _area(pts) > _area(old.corners):
            best[int(i)] = sighting
    return [best[k] for k in sorted(best)]


def _area(corners: NDArray[np.float64]) -> float:
    return float(abs(cv2.contourArea(corners.astype(np.float32))))


def tag_pose(corners_m: NDArray[np.float64]) -> tuple[float, float, float]:
    """(x [m], y [m], heading [rad]) of a tag from its four corners on the floor.

    :param corners_m: top-left, top-right, bottom-right, bottom-left (4 x 2) [m].
    """
    centre = corners_m.mean(axis=0)
    ahead = (corners_m[0] + corners_m[1]) / 2 - (corners_m[2] + corners_m[3]) / 2
    right = (corners_m[1] + corners_m[2]) / 2 - (corners_m[0] + corners_m[3]) / 2
    d = ahead + np.array([-right[1], right[0]])  # right turned a quarter left: ahead
    return float(centre[0]), float(centre[1]), math.atan2(float(d[1]), float(d[0]))


def tag_poses(grey: NDArray[np.uint8], detector: cv2.aruco.ArucoDetector,
              to_floor: ToFloor) -> dict[int, tuple[float, float, float]]:
    """Each found tag's pose on the floor, by id."""
    return {s.marker_id: tag_pose(to_floor(s.corners)) for s in find_tags(grey, detector)}
