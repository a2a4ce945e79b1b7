"""ROS glue of the overhead camera: renders the sim's world state, or reads a real camera.

The sim's world is one view of the workspace or, with ``calibration``, a camera array's
views tiled into one image (``ispace_camera.camera_array``).
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from typing import Any, cast

import cv2
import numpy as np
from ispace_common.camera_array import CalibrationError, CameraArray, load_calibration
from ispace_common.camera_model import CameraModel, Distortion
from ispace_common.conversions import array_to_image, pose_to_xyyaw, stamp_to_sec
from ispace_common.frames import CAMERA_FRAME
from ispace_common.image_codec import encode_jpeg
from ispace_common.input_guard import InputGuard
from ispace_common.node_main import run_node
from ispace_common.params import NodeParams, Param, ParameterError, declare_params
from ispace_common.qos import LATCHED_QOS, SENSOR_RELIABILITIES, sensor_publisher_qos
from ispace_common.validation import (
    MAX_COORDINATE,
    InvalidInputError,
    check_bounded,
    check_frame,
    check_stamp,
    unit_quaternion,
)
from ispace_sim.world import CameraSpec, World
from ispace_sim.world_msgs import markers_to_world
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.subscription import Subscription
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from ispace_camera.camera_array import render_array
from ispace_camera.perspective import render_camera
from ispace_camera.render import RenderConfig, render_overhead
from ispace_camera.sources import open_source

PARAMS = (
    Param('rate', 5.0, 'Frames per second [Hz of ROS time] (paper Table 1: 5)',
          low=0.1, high=240.0, read_only=True),
    Param('width_px', 320, 'Image width [px]', low=16, high=4096, read_only=True),
    Param('height_px', 240, 'Image height [px]', low=16, high=4096, read_only=True),
    Param('gain', 1.0, 'Lighting gain (paper Case 5: 0.5 to 1.5)', low=0.0, high=10.0),
    Param('gamma', 1.0, 'Lighting gamma (paper Case 5: 0.6 to 1.6)', low=0.05, high=10.0),
    Param('gradient', 0.0, 'Left-to-right brightness change, as a fraction of the gain',
          low=-2.0, high=2.0),
    Param('blur_sigma', 0.0, 'Optical blur, Gaussian sigma [px]', low=0.0, high=20.0),
    Param('noise_std', 0.0, 'Sensor noise, Gaussian std [grey levels]', low=0.0, high=128.0),
    Param('jpeg_quality', 65,
          'JPEG quality of camera/image_raw/compressed (65: ~6 KB at 320 x 240, as Table 1)',
          low=1, high=100),
    Param('publish_raw', True, 'Publish camera/image_raw (bgr8)', read_only=True),
    Param('publish_compressed', True, 'Publish camera/image_raw/compressed (jpeg)',
          read_only=True),
    Param('reliability', 'reliable', 'QoS reliability of the image topics (REP-2003: '
          'reliable; best-effort readers match either)', choices=SENSOR_RELIABILITIES,
          read_only=True),
    Param('frame_id', CAMERA_FRAME, 'header.frame_id of the images', read_only=True),
    Param('seed', 0, 'Seed of the sensor noise', low=0, high=2**31 - 1, read_only=True),
    Param('source', '', 'Empty: render the simulated world. Else a V4L2 device index, a video '
          'file, an image folder or a stream URL read with cv2.VideoCapture', read_only=True),
    Param('loop', True, 'Restart a video file or image folder at its end', read_only=True),
    Param('calibration', '', "Empty: one camera. Else a camera array's calibration file "
          '(README.md, "Camera array"): every view rendered and published tiled, row-major; '
          'width_px and height_px are then unused', read_only=True),
    Param('position', [0.0, 0.0, 0.0], 'The simulated lens: its optical centre [x, y, z] [m] '
          'in frame map; z = 0: the ideal top-down camera (the workspace fills the image, one '
          'pixel per cell, no lens, no parallax). The world file key camera sets it',
          check=lambda v: _finite(v, 3) and (v[2] == 0.0 or 0.3 <= v[2] <= 50.0),
          check_text='3 finite numbers, z 0 or in [0.3, 50]', read_only=True),
    Param('look_at', [0.0, 0.0], 'The floor point [x, y] [m] on the optical axis',
          check=lambda v: _finite(v, 2), check_text='2 finite numbers', read_only=True),
    Param('fov_deg', 60.0, 'Horizontal field of view of the lens [deg]', low=5.0, high=170.0,
          read_only=True),
    Param('distortion', [0.0, 0.0, 0.0, 0.0, 0.0], "The lens distortion, OpenCV's "
          '[k1, k2, p1, p2, k3]', check=lambda v: _finite(v, 5) and max(map(abs, v)) <= 10.0,
          check_text='5 finite numbers within +-10', read_only=True),
    Param('vignetting', 0.0, 'Brightness lost in the image corners (0-1)', low=0.0, high=1.0),
    Param('exposure_flicker', 0.0, 'Std of a per-frame exposure gain around 1', low=0.0,
          high=0.5),
)


def _finite(values: Any, n: int) -> bool:
    return len(values) == n and all(math.isfinite(float(v)) for v in values)


def lens_of(p: NodeParams | dict[str, Any]) -> CameraSpec | None:
    """The simulated lens of the parameters (``position`` z above 0), else ``None``.

    :raises ParameterError: a lens that looks along the map's y axis or above the floor.
    """
    x, y, z = (float(v) for v in p['position'])
    if z == 0.0:
        return None
    try:
        model = CameraModel(width_px=p['width_px'], height_px=p['height_px'], position=(x, y, z),
                            look_at=(float(p['look_at'][0]), float(p['look_at'][1])),
                            fov_deg=p['fov_deg'],
                            distortion=cast('Distortion', tuple(float(c)
                                                                for c in p['distortion'])))
        _ = model.rotation
    except ValueError as exc:
        raise ParameterError(f"parameter 'position': {exc}") from exc
    return CameraSpec(model=model, vignetting=p['vignetting'],
                      exposure_flicker=p['exposure_flicker'])


def _render_config(p: NodeParams) -> RenderConfig:
    """The rendering settings of the current values (lighting may change while running)."""
    return RenderConfig(
        width_px=p['width_px'], height_px=p['height_px'], gain=p['gain'], gamma=p['gamma'],
        gradient=p['gradient'], blur_sigma=p['blur_sigma'], noise_std=p['noise_std'])


class CameraNode(Node):
    """Publishes the overhead image at ``rate``, stamped with its capture time."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('camera', **kwargs)
        p = declare_params(self, PARAMS, on_change=self._on_params)
        self.p = p
        self.render_config = _render_config(p)
        self.frames = 0
        self.world: World | None = None
        self._odom: dict[str, Odometry] = {}
        self._subscribed: dict[str, Subscription] = {}  # robot id -> its ground truth's
        self.guard = InputGuard(self)  # refused input, counted on diagnostics
        self._rng = np.random.default_rng(p['seed'])
        self._source = None
        self.array: CameraArray | None = None
        self.lens = lens_of(p)
        if self.lens is not None and (p['calibration'] or p['source']):
            raise ParameterError("parameter 'position': a simulated lens renders one camera; "
                                 "it takes neither 'calibration' nor 'source'")
        if p['calibration']:
            if p['source']:
                raise ParameterError("parameter 'calibration': renders a simulated array; "
                                     "with 'source' the frames come as they are")
            try:
                self.array = load_calibration(p['calibration'])
            except CalibrationError as exc:
                raise ParameterError(f"parameter 'calibration': {exc}") from exc
            if self.array.calibrated:
                raise ParameterError("parameter 'calibration': the sim renders an array of "
                                     'ideal views (homographies); a lens is rendered from '
                                     "'position' and its siblings (one camera)")
        if p['source']:
            try:
                self._source = open_source(p['source'], loop=p['loop'])
            except ValueError as exc:
                raise ParameterError(f"parameter 'source': {exc}") from exc
        else:
            # World markers are latched by the sim: a camera started later still gets them.
            self.create_subscription(MarkerArray, 'world_markers', self._on_markers, LATCHED_QOS)
        qos = sensor_publisher_qos(p['reliability'])
        self._raw_pub = (self.create_publisher(Image, 'camera/image_raw', qos)
                         if p['publish_raw'] else None)
        self._jpeg_pub = (
            self.create_publisher(CompressedImage, 'camera/image_raw/compressed', qos)
            if p['publish_compressed'] else None)
        self._timer = self.create_timer(1.0 / p['rate'], self.capture)

    def _on_markers(self, msg: MarkerArray) -> None:
        """A new world: the ground truth subscriptions follow its robots."""
        try:
            world = markers_to_world(msg)
        except ValueError as exc:
            self.guard.reject('world_markers', getattr(exc, 'reason', 'bad_world'), str(exc))
            return
        ids = {robot.id for robot in world.robots}
        for rid in set(self._subscribed) - ids:
            self.destroy_subscription(self._subscribed.pop(rid))
            self._odom.pop(rid, None)
        for rid in sorted(ids - set(self._subscribed)):
            self._subscribed[rid] = self.create_subscription(
                Odometry, f'{rid}/ground_truth',
                lambda m, rid=rid: self._on_ground_truth(rid, m), 10)
        self.world = world

    def _on_ground_truth(self, rid: str, msg: Odometry) -> None:
        """A robot's pose and twist for the next frame; garbage is refused."""
        try:
            check_stamp('ground_truth', msg.header.stamp.sec, msg.header.stamp.nanosec)
            check_frame('ground_truth', msg.header.frame_id)
            pose, twist = msg.pose.pose, msg.twist.twist
            check_bounded('ground_truth position', pose.position.x, pose.position.y,
                          bound=MAX_COORDINATE)
            q = pose.orientation
            pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (
                unit_quaternion('ground_truth', q.x, q.y, q.z, q.w))
            check_bounded('ground_truth twist', twist.linear.x, twist.angular.z, bound=1e3)
        except InvalidInputError as exc:
            self.guard.refuse(f'{rid}/ground_truth', exc)
            return
        self._odom[rid] = msg

    def _on_params(self, p: NodeParams, changed: frozenset[str]) -> None:
        self.render_config = _render_config(p)
        if self.lens is not None:
            self.lens = replace(self.lens, vignetting=p['vignetting'],
                                exposure_flicker=p['exposure_flicker'])

    def poses_at(self, t: float) -> dict[str, tuple[float, float, float]]:
        """Each robot's pose extrapolated from its last ground truth to time ``t`` [s]."""
        poses = {}
        for rid, odom in self._odom.items():
            x, y, theta = pose_to_xyyaw(odom.pose.pose)
            dt = t - stamp_to_sec(odom.header.stamp)
            if 0.0 < dt < 0.5:  # ground truth comes at 50 Hz: bridge the gap to the shutter
                v, omega = odom.twist.twist.linear.x, odom.twist.twist.angular.z
                x += v * dt * math.cos(theta + 0.5 * omega * dt)
                y += v * dt * math.sin(theta + 0.5 * omega * dt)
                theta += omega * dt
            poses[rid] = (x, y, theta)
        return poses

    def capture(self) -> None:
        """Take one frame now and publish it (the timer's callback)."""
        now = self.get_clock().now()
        if self._source is not None:
            frame = self._source.read()
            if frame is None:
                return
            cfg = self.render_config
            if (frame.shape[1], frame.shape[0]) != (cfg.width_px, cfg.height_px):
                frame = cv2.resize(frame, (cfg.width_px, cfg.height_px),
                                   interpolation=cv2.INTER_AREA)
        elif self.world is None:
            return
        elif self.lens is not None:
            frame = render_camera(self.world, self.lens, self.poses_at(now.nanoseconds * 1e-9),
                                  config=self.render_config, rng=self._rng)
        elif self.array is not None:  # every view from the same poses: one instant
            frame = render_array(self.world, self.poses_at(now.nanoseconds * 1e-9), self.array,
                                 config=self.render_config, rng=self._rng)
        else:
            frame = render_overhead(self.world, self.poses_at(now.nanoseconds * 1e-9),
                                    config=self.render_config, rng=self._rng)
        header = Header(stamp=now.to_msg(), frame_id=self.p['frame_id'])
        self.publish_frame(frame, header)

    def publish_frame(self, frame: np.ndarray, header: Header) -> None:
        """Publish a BGR frame on the raw and the compressed topic."""
        if self._raw_pub is not None:
            self._raw_pub.publish(array_to_image(frame, 'bgr8', header=header))
        if self._jpeg_pub is not None:
            msg = CompressedImage(header=header, format='jpeg')
            msg.data = encode_jpeg(frame, self.p['jpeg_quality'])
            self._jpeg_pub.publish(msg)
        self.frames += 1

    def destroy_node(self) -> None:
        """Release the real camera, if any, then destroy the node."""
        if self._source is not None:
            self._source.release()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Console entry point ``ispace-camera``."""
    sys.exit(run_node(CameraNode, args))
