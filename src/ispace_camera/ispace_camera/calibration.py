"""Calibrating a ceiling camera from a ChArUco board (no ROS): the lens, then the floor.

The intrinsics and distortion come from views of the board at many poses
(``cv2.aruco.CharucoDetector``, ``board.matchImagePoints``, ``cv2.calibrateCamera``); the
camera's pose from one view of the board lying flat on the floor at a known pose
(``cv2.solvePnP``), which gives the homography of every horizontal plane
(``ispace_common.calibration``). A board lying on the floor: its picture face up, its centre
at (x, y) [m] of the map, its first row (left to right in the picture) along ``yaw``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from ispace_common.calibration import DEFAULT_CELL_SIZE, Calibration
from numpy.typing import NDArray

MIN_VIEWS = 10  # usable board views a calibration needs
MIN_CORNERS = 8  # ChArUco corners that make a view usable


class CalibrationFailedError(ValueError):
    """Too few usable views, or no board on the floor: the message says which."""


@dataclass(frozen=True)
class BoardSpec:
    """A ChArUco board: squares across and down, their side and the markers' [m], dictionary.

    Written ``charuco:COLSxROWS:SQUARE:MARKER:DICT`` (``charuco:7x5:0.12:0.09:DICT_5X5_100``,
    the default: 0.84 x 0.60 m).
    """

    columns: int = 7
    rows: int = 5
    square: float = 0.12
    marker: float = 0.09
    dictionary: str = 'DICT_5X5_100'

    @classmethod
    def parse(cls, text: str) -> BoardSpec:
        """A spec from its text form; ValueError naming what is wrong."""
        parts = text.split(':')
        if len(parts) != 5 or parts[0] != 'charuco':
            raise ValueError(f'board {text!r}: expected charuco:COLSxROWS:SQUARE:MARKER:DICT')
        try:
            cols, rows = (int(v) for v in parts[1].split('x'))
            square, marker = float(parts[2]), float(parts[3])
        except ValueError:
            raise ValueError(f'board {text!r}: COLSxROWS are integers, SQUARE and MARKER '
                             'metres') from None
        if not (3 <= cols <= 30 and 3 <= rows <= 30 and 0 < marker < square <= 1.0):
            raise ValueError(f'board {text!r}: 3 to 30 squares a side, 0 < MARKER < SQUARE '
                             '<= 1 m')
        if not hasattr(cv2.aruco, parts[4]) or not parts[4].startswith('DICT_'):
            raise ValueError(f'board {text!r}: {parts[4]} is not an OpenCV aruco dictionary')
        return cls(cols, rows, square, marker, parts[4])

    @property
    def size(self) -> tuple[float, float]:
        """(width, height) [m] of the board's squares."""
        return self.columns * self.square, self.rows * self.square

    def board(self) -> cv2.aruco.CharucoBoard:
        """The OpenCV board."""
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.columns, self.rows), self.square, self.marker,
                                      dictionary)

    def picture(self, px_per_square: int = 80) -> NDArray[np.uint8]:
        """The printed board (grey), exactly its squares (no margin), top row first."""
        size = (self.columns * px_per_square, self.rows * px_per_square)
        image: NDArray[np.uint8] = np.asarray(self.board().generateImage(size, marginSize=0),
                                              np.uint8)
        return image


def board_points(grey: NDArray[np.uint8], spec: BoardSpec) -> tuple[
        NDArray[np.float32], NDArray[np.float32]] | None:
    """The board's corners seen in a frame: (object points N x 3 [m], pixels N x 2), or None.

    Object points are in the board's frame (origin at the picture's top-left corner, x along
    its rows, y down its columns). None when fewer than ``MIN_CORNERS`` are found.
    """
    board = spec.board()
    corners, ids, _, _ = cv2.aruco.CharucoDetector(board).detectBoard(grey)
    if ids is None or len(ids) < MIN_CORNERS:
        return None
    match: Any = board.matchImagePoints  # OpenCV's stubs know no ndarray overload
    obj, img = match(corners, ids)
    return obj.reshape(-1, 3).astype(np.float32), img.reshape(-1, 2).astype(np.float32)


def on_floor(obj: NDArray[np.float32], spec: BoardSpec,
             pose: tuple[float, float, float]) -> NDArray[np.float64]:
    """Map points (N x 3) [m] of board points when the board lies on the floor at ``pose``."""
    x, y, yaw = pose
    w, h = spec.size
    local_x = obj[:, 0] - w / 2
    local_y = -(obj[:, 1] - h / 2)  # the picture's down is the board's -y
    c, s = math.cos(yaw), math.sin(yaw)
    return np.column_stack([x + c * local_x - s * local_y, y + s * local_x + c * local_y,
                            np.zeros(len(obj))])


def calibrate(views: list[NDArray[np.uint8]],
              floors: list[tuple[NDArray[np.uint8], tuple[float, float, float]]],
              spec: BoardSpec, *, marker_height: float = 0.10,
              cell_size: float = DEFAULT_CELL_SIZE) -> Calibration:
    """The calibration of a camera from grey frames of the board and of it on the floor.

    :param views: the board at many poses (at least ``MIN_VIEWS`` usable ones).
    :param floors: frames of the board lying on the floor, each with its pose there (x [m],
        y [m], yaw [rad]); the camera's pose is fitted to all their corners at once (boards
        spread over the floor pin it down better than one).
    :raises CalibrationFailedError: too few usable views, or no board in a floor frame.
    """
    found = [p for p in (board_points(v, spec) for v in views) if p is not None]
    if len(found) < MIN_VIEWS:
        raise CalibrationFailedError(f'{len(found)} usable board views of {len(views)} (a view '
                                f'needs {MIN_CORNERS} ChArUco corners); {MIN_VIEWS} are needed')
    height, width = views[0].shape[:2]
    rms, k, dist, _, _ = cv2.calibrateCamera([o for o, _ in found], [i for _, i in found],
                                             (width, height), None, None)
    world_pts, image_pts = [], []
    for i, (frame, pose) in enumerate(floors):
        on = board_points(frame, spec)
        if on is None:
            raise CalibrationFailedError(f'no board found in floor view {i}')
        world_pts.append(on_floor(on[0], spec, pose))
        image_pts.append(on[1].astype(np.float64))
    if not floors:
        raise CalibrationFailedError('no floor view')
    ok, rvec, tvec = cv2.solvePnP(np.concatenate(world_pts), np.concatenate(image_pts), k,
                                  dist, flags=cv2.SOLVEPNP_ITERATIVE)
    if not ok:
        raise CalibrationFailedError('the floor view gives no camera pose')
    rotation, _ = cv2.Rodrigues(rvec)
    return Calibration(width_px=width, height_px=height, camera_matrix=k.astype(np.float64),
                       distortion=dist.reshape(-1)[:5].astype(np.float64),
                       rotation=rotation.astype(np.float64),
                       translation=tvec.reshape(3).astype(np.float64),
                       marker_height=marker_height, cell_size=cell_size, rms_px=float(rms),
                       views=len(found))
