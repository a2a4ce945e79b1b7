"""A camera's calibration: its lens, and where the floor and the marker plane are in its image.

No ROS imports. One YAML file per camera (``ispace calibrate`` writes it):

- ``width_px``, ``height_px``: the image size the calibration is for;
- ``camera_matrix`` (3 x 3) and ``distortion`` (OpenCV's ``[k1, k2, p1, p2, k3]``);
- ``floor_homography`` (3 x 3): floor metres (x, y on the map, z = 0) to *undistorted* pixels,
  ``[u, v, 1] ~ H [x, y, 1]``; ``marker_homography`` the same for the plane at
  ``marker_height`` [m] (where the robots' markers are);
- ``rotation`` (3 x 3) and ``translation`` (3): the camera's pose (map point P is
  ``R P + t`` in the camera frame), from which both homographies follow;
- ``cell_size`` [m]: the floor grid's cell (perception's edges are computed on it);
- ``rms_px``: the calibration's RMS reprojection error; ``views``: the board views it used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml
from numpy.typing import ArrayLike, NDArray

from ispace_common.camera_model import CameraModel, undistort_points

DEFAULT_CELL_SIZE = 4.0 / 320  # [m]: the ideal camera's cell on a 4 m wide workspace


class CalibrationFileError(ValueError):
    """A calibration file that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class Calibration:
    """A calibrated camera (see the module docstring for the fields)."""

    width_px: int
    height_px: int
    camera_matrix: NDArray[np.float64]
    distortion: NDArray[np.float64]
    rotation: NDArray[np.float64]
    translation: NDArray[np.float64]
    marker_height: float = 0.10
    cell_size: float = DEFAULT_CELL_SIZE
    rms_px: float = 0.0
    views: int = 0

    @classmethod
    def of_model(cls, model: CameraModel, *, marker_height: float = 0.10) -> Calibration:
        """The calibration a perfect ``ispace calibrate`` would give of a camera model."""
        return cls(width_px=model.width_px, height_px=model.height_px,
                   camera_matrix=model.matrix, distortion=model.dist_coeffs,
                   rotation=model.rotation, translation=model.tvec,
                   marker_height=marker_height)

    def homography(self, z: float) -> NDArray[np.float64]:
        """Plane at height ``z`` [m] (map x, y) -> undistorted pixels: K [r1 r2 z r3 + t]."""
        r, t = self.rotation, self.translation
        h: NDArray[np.float64] = self.camera_matrix @ np.column_stack(
            [r[:, 0], r[:, 1], z * r[:, 2] + t])
        out: NDArray[np.float64] = h / h[2, 2]
        return out

    def undistort(self, pixels: ArrayLike) -> NDArray[np.float64]:
        """Undistorted pixel coordinates (N x 2) of raw pixels (N x 2)."""
        return undistort_points(pixels, self.camera_matrix, self.distortion, to_pixels=True)

    def to_plane(self, pixels: ArrayLike, z: float) -> NDArray[np.float64]:
        """The map points (N x 2) [m] on the plane at height ``z`` seen at raw pixels."""
        u = self.undistort(pixels)
        h_inv = np.linalg.inv(self.homography(z))
        p = np.column_stack([u, np.ones(len(u))]) @ h_inv.T
        out: NDArray[np.float64] = p[:, :2] / p[:, 2:3]
        return out

    def project(self, points: ArrayLike) -> NDArray[np.float64]:
        """The raw pixels (N x 2) of map points (N x 3) [m], through the lens."""
        rvec, _ = cv2.Rodrigues(self.rotation)
        uv, _ = cv2.projectPoints(np.asarray(points, np.float64).reshape(-1, 3), rvec,
                                  self.translation, self.camera_matrix, self.distortion)
        out: NDArray[np.float64] = uv.reshape(-1, 2).astype(np.float64)
        return out


def calibration_document(cal: Calibration) -> dict[str, Any]:
    """The YAML document of a calibration (what :func:`write_calibration_file` writes)."""
    def rows(a: NDArray[np.float64]) -> list[list[float]]:
        return [[float(v) for v in row] for row in a]

    return {'width_px': cal.width_px, 'height_px': cal.height_px,
            'camera_matrix': rows(cal.camera_matrix),
            'distortion': [float(v) for v in cal.distortion],
            'floor_homography': rows(cal.homography(0.0)),
            'marker_homography': rows(cal.homography(cal.marker_height)),
            'marker_height': cal.marker_height,
            'rotation': rows(cal.rotation), 'translation': [float(v) for v in cal.translation],
            'cell_size': cal.cell_size, 'rms_px': cal.rms_px, 'views': cal.views}


def write_calibration_file(path: str | Path, cal: Calibration) -> None:
    """Write a calibration file (YAML, floats exact to the bit)."""
    Path(path).write_text('# ispace camera calibration (docs/worlds.md, "Calibration")\n'
                          + yaml.safe_dump(calibration_document(cal), sort_keys=False,
                                           default_flow_style=None))


def parse_calibration(doc: Any, where: str = 'calibration') -> Calibration:
    """A calibration from its document, every field checked.

    :raises CalibrationFileError: naming the first missing or bad field.
    """
    if not isinstance(doc, dict):
        raise CalibrationFileError(f'{where}: expected a mapping')
    known = {'width_px', 'height_px', 'camera_matrix', 'distortion', 'floor_homography',
             'marker_homography', 'marker_height', 'rotation', 'translation', 'cell_size',
             'rms_px', 'views'}
    for key in sorted(set(doc) - known):
        raise CalibrationFileError(f'{where}.{key}: unknown field')

    def matrix(key: str, shape: tuple[int, ...]) -> NDArray[np.float64]:
        if key not in doc:
            raise CalibrationFileError(f'{where}.{key}: missing')
        try:
            a = np.array(doc[key], dtype=np.float64)
        except (TypeError, ValueError):
            raise CalibrationFileError(f'{where}.{key}: expected numbers') from None
        if a.shape != shape or not np.isfinite(a).all():
            raise CalibrationFileError(f'{where}.{key}: expected {" x ".join(map(str, shape))} '
                                       'finite numbers')
        return a

    def number(key: str, default: float, low: float, high: float) -> float:
        value = doc.get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                math.isfinite(value) and low <= value <= high):
            raise CalibrationFileError(f'{where}.{key}: expected a number in [{low}, {high}]')
        return float(value)

    size = []
    for key in ('width_px', 'height_px'):
        n = doc.get(key)
        if isinstance(n, bool) or not isinstance(n, int) or not 16 <= n <= 8192:
            raise CalibrationFileError(f'{where}.{key}: expected an integer in [16, 8192]')
        size.append(n)
    k = matrix('camera_matrix', (3, 3))
    if not (k[0, 0] > 0 and k[1, 1] > 0 and k[2, 2] == 1.0):
        raise CalibrationFileError(f'{where}.camera_matrix: not a camera matrix '
                                   '(positive focal lengths, last row 0 0 1)')
    r = matrix('rotation', (3, 3))
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
        raise CalibrationFileError(f'{where}.rotation: not a rotation')
    cal = Calibration(width_px=size[0], height_px=size[1], camera_matrix=k,
                      distortion=matrix('distortion', (5,)), rotation=r,
                      translation=matrix('translation', (3,)),
                      marker_height=number('marker_height', 0.10, 0.0, 2.0),
                      cell_size=number('cell_size', DEFAULT_CELL_SIZE, 1e-4, 1.0),
                      rms_px=number('rms_px', 0.0, 0.0, 1e3),
                      views=int(number('views', 0, 0, 1e6)))
    for key, z in (('floor_homography', 0.0), ('marker_homography', cal.marker_height)):
        if key in doc:
            given = matrix(key, (3, 3))
            if not np.allclose(given / given[2, 2], cal.homography(z), rtol=1e-6, atol=1e-6):
                raise CalibrationFileError(f'{where}.{key}: disagrees with rotation and '
                                           'translation')
    return cal


def _read_document(path: str | Path) -> Any:
    """The YAML document of a calibration file, or CalibrationFileError naming the file."""
    try:
        return yaml.safe_load(Path(path).read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise CalibrationFileError(f'calibration {path}: cannot read: {exc}') from None


def load_calibration_file(path: str | Path) -> Calibration:
    """Read and check a calibration file."""
    return parse_calibration(_read_document(path), f'calibration {path}')


def camera_calibration(path: str | Path) -> Calibration | None:
    """The camera's calibration in ``path``, or None when it is a camera array's file.

    A camera's calibration has a ``camera_matrix``; a camera array's has ``views``
    (``ispace_common.camera_array``).
    """
    doc = _read_document(path)
    if isinstance(doc, dict) and 'camera_matrix' in doc:
        return parse_calibration(doc, f'calibration {path}')
    return None
