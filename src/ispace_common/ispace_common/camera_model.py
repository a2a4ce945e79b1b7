"""A ceiling camera as a pinhole with lens distortion: where it is, where it looks, its lens.

No ROS imports. Frames: ``map`` (x right, y up, z up from the floor, metres) and OpenCV's
camera frame (x right, y down, z along the optical axis). The camera has no roll: the image's
up axis points toward +y of the map as far as the tilt allows, so a camera looking straight
down sees the map as the ideal top-down camera does (u along +x, v along -y). Pixel (u, v) is
the pixel's centre, (0, 0) the top-left pixel's. Distortion is OpenCV's model
``[k1, k2, p1, p2, k3]`` (``cv2.projectPoints``, ``cv2.undistortPoints``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

Distortion = tuple[float, float, float, float, float]
NO_DISTORTION: Distortion = (0.0, 0.0, 0.0, 0.0, 0.0)


# OpenCV's default five iterations leave tenths of a pixel at the corners of a wide, strongly
# distorted lens (0.65 px at 80 deg, k1 = -0.25).
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-10)


def undistort_points(pixels: ArrayLike, matrix: NDArray[np.float64],
                     distortion: NDArray[np.float64], *,
                     to_pixels: bool = False) -> NDArray[np.float64]:
    """The ideal points (N x 2) of raw pixels (N x 2), undistorted to 1e-10.

    :param to_pixels: give pixels of the same camera matrix without the lens, else
        normalised image points (x/z, y/z).
    """
    pix = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
    if not np.any(distortion) and not to_pixels:
        ideal: NDArray[np.float64] = (pix.reshape(-1, 2) - matrix[:2, 2]) / matrix[0, 0]
        return ideal
    out = cv2.undistortPoints(pix, matrix, distortion, None, matrix if to_pixels else None,
                              None, UNDISTORT_CRITERIA)
    result: NDArray[np.float64] = out.reshape(-1, 2).astype(np.float64)
    return result


@dataclass(frozen=True, kw_only=True)
class CameraModel:
    """A camera's pose and lens.

    :param width_px: image width [px].
    :param height_px: image height [px].
    :param position: the optical centre (x, y, z) [m] in frame map.
    :param look_at: the floor point (x, y) [m] on the optical axis.
    :param fov_deg: horizontal field of view [deg] of the undistorted pinhole.
    :param distortion: OpenCV's ``[k1, k2, p1, p2, k3]``.
    """

    width_px: int
    height_px: int
    position: tuple[float, float, float]
    look_at: tuple[float, float]
    fov_deg: float
    distortion: Distortion = NO_DISTORTION

    def __post_init__(self) -> None:
        if not (self.width_px >= 2 and self.height_px >= 2):
            raise ValueError(f'image size {self.width_px} x {self.height_px}: expected >= 2 px')
        if not 1.0 <= self.fov_deg <= 170.0:
            raise ValueError(f'fov_deg {self.fov_deg}: expected 1 to 170 degrees')
        if not self.position[2] > 0.0:
            raise ValueError(f'position z {self.position[2]} m: the camera must be above the '
                             'floor')
        if not all(math.isfinite(v) for v in (*self.position, *self.look_at,
                                              *self.distortion)):
            raise ValueError('position, look_at and distortion must be finite')

    @cached_property
    def matrix(self) -> NDArray[np.float64]:
        """The intrinsic matrix K (square pixels, principal point at the image centre)."""
        f = (self.width_px / 2) / math.tan(math.radians(self.fov_deg) / 2)  # [px]
        return np.array([[f, 0.0, (self.width_px - 1) / 2], [0.0, f, (self.height_px - 1) / 2],
                         [0.0, 0.0, 1.0]])

    @cached_property
    def dist_coeffs(self) -> NDArray[np.float64]:
        """The distortion coefficients as OpenCV takes them."""
        return np.array(self.distortion, dtype=np.float64)

    @cached_property
    def rotation(self) -> NDArray[np.float64]:
        """R (3 x 3): a map vector's components in the camera frame are R @ v."""
        centre = np.array(self.position, dtype=np.float64)
        forward = np.array([self.look_at[0], self.look_at[1], 0.0]) - centre
        forward /= np.linalg.norm(forward)
        up = np.array([0.0, 1.0, 0.0]) - forward[1] * forward  # +y, square to the axis
        if np.linalg.norm(up) < 1e-9:
            raise ValueError('the camera looks along the map y axis: its up is undefined')
        up /= np.linalg.norm(up)
        down = -up
        right = np.cross(down, forward)
        return np.stack([right, down, forward])

    @cached_property
    def tvec(self) -> NDArray[np.float64]:
        """t: a map point P is R @ P + t in the camera frame."""
        return -self.rotation @ np.array(self.position, dtype=np.float64)

    @property
    def tilt_deg(self) -> float:
        """The angle between the optical axis and the vertical [deg]."""
        return math.degrees(math.acos(min(1.0, max(-1.0, -float(self.rotation[2, 2])))))

    @property
    def distorted(self) -> bool:
        """Whether the lens bends lines (any distortion coefficient not zero)."""
        return any(c != 0.0 for c in self.distortion)

    def project(self, points: ArrayLike) -> NDArray[np.float64]:
        """The pixels (N x 2: u, v) of map points (N x 3) [m], through the lens."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        rvec, _ = cv2.Rodrigues(self.rotation)
        uv, _ = cv2.projectPoints(pts, rvec, self.tvec, self.matrix, self.dist_coeffs)
        out: NDArray[np.float64] = uv.reshape(-1, 2).astype(np.float64)
        return out

    def depth(self, points: ArrayLike) -> NDArray[np.float64]:
        """The distance along the optical axis [m] of map points (N x 3)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        depth: NDArray[np.float64] = pts @ self.rotation[2] + self.tvec[2]
        return depth

    def undistort(self, pixels: ArrayLike) -> NDArray[np.float64]:
        """The ideal normalised image points (N x 2: x/z, y/z) of pixels (N x 2)."""
        return undistort_points(pixels, self.matrix, self.dist_coeffs)

    @cached_property
    def rays(self) -> NDArray[np.float32]:
        """Every pixel's viewing ray in frame map (height x width x 3).

        Each ray's camera-frame z is 1, so a point's distance along it is its depth.
        """
        u, v = np.meshgrid(np.arange(self.width_px, dtype=np.float64),
                           np.arange(self.height_px, dtype=np.float64))
        pix = np.stack([u.ravel(), v.ravel()], axis=-1).reshape(-1, 1, 2)
        norm = self.undistort(pix.reshape(-1, 2))
        cam = np.concatenate([norm, np.ones((norm.shape[0], 1))], axis=1)
        world = cam @ self.rotation  # R^T applied to each row
        return world.reshape(self.height_px, self.width_px, 3).astype(np.float32)

    def to_plane(self, pixels: ArrayLike, z: float) -> NDArray[np.float64]:
        """The map points (N x 2: x, y) [m] on the plane at height ``z`` [m] seen at pixels.

        NaN where a pixel's ray does not meet the plane in front of the camera.
        """
        ideal = self.undistort(pixels)
        rays = np.concatenate([ideal, np.ones((len(ideal), 1))], axis=1) @ self.rotation
        with np.errstate(divide='ignore', invalid='ignore'):
            s = (z - self.position[2]) / rays[:, 2]
        s = np.where(s > 0, s, np.nan)
        out: NDArray[np.float64] = np.array(self.position[:2]) + s[:, None] * rays[:, :2]
        return out

    def plane_points(self, z: float) -> tuple[NDArray[np.float32], NDArray[np.float32],
                                              NDArray[np.bool_]]:
        """Where every pixel's ray meets the horizontal plane at height ``z`` [m].

        :returns: x [m], y [m] (height x width each) and whether the ray meets the plane in
            front of the camera.
        """
        rays = self.rays
        dz = rays[..., 2]
        hit = dz < -1e-9 if self.position[2] > z else dz > 1e-9
        s = np.where(hit, (z - self.position[2]) / np.where(hit, dz, -1.0), 0.0)
        x = (self.position[0] + s * rays[..., 0]).astype(np.float32)
        y = (self.position[1] + s * rays[..., 1]).astype(np.float32)
        return x, y, hit


def top_down(width_m: float, height_m: float, width_px: int, height_px: int, *,
             z: float = 3.0) -> CameraModel:
    """A camera straight above the workspace centre whose image holds the workspace width.

    :param z: the camera's height [m].
    """
    fov = 2 * math.degrees(math.atan((width_m / 2) / z))
    return CameraModel(width_px=width_px, height_px=height_px,
                       position=(width_m / 2, height_m / 2, z),
                       look_at=(width_m / 2, height_m / 2), fov_deg=fov)
