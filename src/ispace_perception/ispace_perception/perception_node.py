"""The ``perception`` node: camera frame in, the UGV's edge map and pose out.

Glue only: the algorithm is ``ispace_perception.edge_map.process_frame`` (``detector:
edges``) or ``ispace_perception.obstacle_discs.template_frame`` (``detector: templates``, the
baseline: discs of ``safety_radius`` around template-matched obstacle centres, in the same
grid, and the pose by marker templates). At the site (``--edge-at-site``) it takes the
camera's own frames (``image_topic``), publishes under ``output_namespace`` and sends the edge
map encoded (``edge_map_encoding``, decoded at the NC by ``edge_decoder``). Every output
carries the frame's capture stamp (the image header's). A bad frame (wrong encoding, size
not matching ``step``, a side outside [16, 4096] px or not the workspace's aspect ratio, a
bad stamp, a JPEG that does not decode) is skipped, counted by the node's
:class:`~ispace_common.input_guard.InputGuard` (on ``diagnostics``) and logged, throttled;
a frame where the UGV is not found gives an edge map but no pose, counted. Counters are
attributes (``frames_received``, ``frames_processed``, ``frames_bad``, ``pose_missing``),
go out on ``diagnostics`` with the refusals and are logged every ``stats_period`` seconds.
Only the newest frame waits for the callback (``NEWEST_FRAME_QOS``): one that arrives
while a frame is processed replaces the one waiting. The other robots sensed (all, or those
within ``sensing_radius``; the farther ones are cleared from the edge map) go out on
``other_robots`` (visualization_msgs/MarkerArray, id = marker id) just before each edge map.
With ``calibration`` a camera's calibration (``ispace calibrate``), the frame is warped onto
the floor grid by ``ispace_perception.floor_frame.floor_frame``; a camera array's, its
tiled views are fused onto the workspace grid by ``ispace_perception.mosaic.array_frame``
(ideal views) or ``ispace_perception.lens_array.lens_array_frame`` (calibrated views: the
grid's cell is theirs unless ``grid_resolution`` says otherwise); frames of another size are
refused either way. Robots carrying tags (``markers``) are
found on the raw frame.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
from geometry_msgs.msg import PoseArray, PoseStamped
from ispace_common.calibration import CalibrationFileError, camera_calibration
from ispace_common.camera_array import CalibrationError, CameraArray, load_calibration
from ispace_common.conversions import (
    array_to_occupancy_grid,
    image_to_array,
    make_pose_stamped,
    robots_to_markers,
    stamp_to_sec,
    xyyaw_to_pose,
)
from ispace_common.edge_msg import grid_to_compressed
from ispace_common.frames import MAP_FRAME
from ispace_common.image_codec import decode_bgr, peek_size
from ispace_common.input_guard import InputGuard
from ispace_common.node_main import run_node
from ispace_common.params import NodeParams, ParameterError, declare_params
from ispace_common.qos import LATCHED_QOS, NEWEST_FRAME_QOS, sensor_publisher_qos
from ispace_common.validation import (
    BAD_SIZE,
    UNDECODABLE,
    InvalidInputError,
    check_encoding,
    check_image_size,
    check_stamp,
)
from nav_msgs.msg import OccupancyGrid
from numpy.typing import NDArray
from rclpy.node import Node
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from ispace_common import markers
from ispace_perception.edge_map import FrameFeatures, frame_features, frame_result
from ispace_perception.floor_frame import (
    FloorCamera,
    floor_camera,
    floor_features,
    floor_result,
    tag_features,
)
from ispace_perception.kernels import warm_up
from ispace_perception.lens_array import lens_array_features, lens_array_result, lens_cameras
from ispace_perception.localise import RobotDetection
from ispace_perception.mosaic import WorkspaceGrid, array_features
from ispace_perception.obstacle_discs import template_frame
from ispace_perception.perception_params import PARAMS, config_refusal, detector_configs
from ispace_perception.shared_frames import PROCESS_FRAMES, FrameKey, Payload
from ispace_perception.tags import tag_detector

RAW_ENCODINGS = ('bgr8', 'rgb8', 'mono8')  # converted to BGR
# A frame's features (edges and robots), or the frame itself for the baseline's detector.
_Features = FrameFeatures | NDArray[np.uint8]
MIN_SIDE, MAX_SIDE = 16, 4096  # [px] the frames taken (the camera's width_px range)


class PerceptionNode(Node):
    """LoG edge map (``edge_map``) and UGV pose (``ugv_pose``) from the NC's camera frames."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('perception', **kwargs)
        self.values = declare_params(self, PARAMS, on_change=self._on_params,
                                     extra_check=config_refusal)
        self.config, self.disc_config = detector_configs(self.values)
        # the camera array (and, calibrated, its views' floor cameras) or the one calibrated
        # camera of ``calibration``
        self.array, self.grid, self.floor, self.lens = self._cameras()
        # tags on the ideal camera's frame (a calibrated camera holds its own detector)
        self.tags = (tag_detector(str(self.values['markers']))
                     if self.values['markers'] != 'discs' and self.floor is None
                     and self.lens is None else None)
        self.frames_received = 0
        self.frames_processed = 0
        self.frames_bad = 0
        self.pose_missing = 0
        self.frames_shared = 0  # frames whose features another node of the process computed
        self._last_own: RobotDetection | None = None  # the UGV's last detection
        self._last_own_t = 0.0  # its frame's capture stamp [s]
        self.last_process_time = 0.0  # [s] wall time of the last frame's callback
        warm_up()  # compile (or load) the numba kernels now, not on the first frame
        # refused frames and the frame counters, on diagnostics
        self.guard = InputGuard(self, extra=self.counters)
        out = f"{self.values['output_namespace'].strip('/')}/".lstrip('/')
        self.encoding = str(self.values['edge_map_encoding'])
        # Edge maps: a planner that joins late needs the last one at once (latched); encoded
        # for the uplink when perception runs at the site.
        self.edge_pub = (self.create_publisher(CompressedImage, f'{out}edge_map/compressed',
                                               LATCHED_QOS) if self.encoding else
                         self.create_publisher(OccupancyGrid, f'{out}edge_map', LATCHED_QOS))
        # Poses: sensor data, offered reliably; the controller reads best effort (the newest).
        sensor = sensor_publisher_qos(str(self.values['reliability']))
        self.pose_pub = self.create_publisher(PoseStamped, f'{out}ugv_pose', sensor)
        # The other robots sensed, with their marker ids (the planner's traffic rules, and
        # viewers); latched like the edge map they go with, sent just before it.
        self.others_pub = self.create_publisher(MarkerArray, f'{out}other_robots', LATCHED_QOS)
        self.robots_pub = (self.create_publisher(PoseArray, '~/robots', sensor)
                           if self.values['publish_robots'] else None)
        # Camera frames: a late frame is worthless (best effort, and only the newest waits).
        self.image_topic = str(self.values['image_topic'])
        if self.values['transport'] == 'compressed':
            self.image_topic += '/compressed'
            self.create_subscription(CompressedImage, self.image_topic,
                                     self.on_compressed, NEWEST_FRAME_QOS)
        else:
            self.create_subscription(Image, self.image_topic, self.on_image,
                                     NEWEST_FRAME_QOS)
        if self.values['stats_period'] > 0:
            self.create_timer(float(self.values['stats_period']), self._log_stats)

    def _cameras(self) -> tuple[CameraArray | None, WorkspaceGrid | None, FloorCamera | None,
                                tuple[FloorCamera, ...] | None]:
        """The camera array or the calibrated camera of ``calibration``, checked.

        :returns: (array, its grid, the one calibrated camera, a calibrated array's views'
            floor cameras); None where there is none.
        """
        v = self.values
        kind, marker_id = str(v['markers']), int(v['marker_id'])
        if marker_id >= markers.marker_ids(kind):
            raise ParameterError(f"parameter 'marker_id': {marker_id} is not an id of markers "
                                 f'{kind} (0 to {markers.marker_ids(kind) - 1})')
        if kind != 'discs' and v['detector'] != 'edges':
            raise ParameterError(f"parameter 'markers': {kind} needs detector 'edges'")
        if not v['calibration']:
            if v['grid_resolution']:
                raise ParameterError("parameter 'grid_resolution': needs a camera array's "
                                     'calibration (one camera: the image pixel is the cell)')
            return None, None, None, None
        if v['detector'] != 'edges':
            raise ParameterError("parameter 'calibration': needs detector 'edges'")
        width, height = float(v['workspace_width']), float(v['workspace_height'])
        try:
            cal = camera_calibration(v['calibration'])
            if cal is not None:
                if v['grid_resolution']:
                    raise ParameterError("parameter 'grid_resolution': a camera's calibration "
                                         'gives the cell (its cell_size): must be 0')
                return None, None, floor_camera(cal, width, height, markers=kind,
                                                config=self.config), None
            array = load_calibration(v['calibration'])
            if array.calibrated:  # tags only (floor_camera's refusals), cells of the views'
                first = array.views[0].calibration
                assert first is not None
                res = float(v['grid_resolution']) or first.cell_size
                grid = WorkspaceGrid(width=width, height=height, resolution=res)
                return array, grid, None, lens_cameras(array, grid, markers=kind,
                                                       config=self.config)
        except (CalibrationError, CalibrationFileError, ValueError) as exc:
            raise ParameterError(f"parameter 'calibration': {exc}") from exc
        res = float(v['grid_resolution']) or width / array.tiled_size[0]
        return array, WorkspaceGrid(width=width, height=height, resolution=res), None, None

    def _on_params(self, values: NodeParams, changed: frozenset[str]) -> None:
        self.config, self.disc_config = detector_configs(values)

    def counters(self) -> dict[str, object]:
        """The frame counters, for the node's ``diagnostics``."""
        return {'frames_received': self.frames_received,
                'frames_processed': self.frames_processed, 'frames_bad': self.frames_bad,
                'pose_missing': self.pose_missing, 'frames_shared': self.frames_shared}

    def _log_stats(self) -> None:
        self.get_logger().info(
            f'frames: {self.frames_received} received, {self.frames_processed} processed, '
            f'{self.frames_bad} bad; pose missing in {self.pose_missing}; last callback '
            f'{self.last_process_time * 1e3:.1f} ms')

    def _refuse(self, topic: str, exc: InvalidInputError) -> None:
        self.frames_bad += 1
        self.guard.refuse(topic, exc)

    def _check_frame(self, width: int, height: int, header: Header) -> None:
        """Refuse a frame size outside the range or off the workspace's aspect, a bad stamp."""
        check_stamp('camera frame', header.stamp.sec, header.stamp.nanosec)
        if self.floor is not None:
            cal = self.floor.calibration
            if (width, height) != (cal.width_px, cal.height_px):
                raise InvalidInputError(BAD_SIZE, f'image {width} x {height} is not the '
                                                  f'calibrated {cal.width_px} x {cal.height_px}')
            return
        if self.array is not None:
            if (width, height) != self.array.tiled_size:
                w, h = self.array.tiled_size
                raise InvalidInputError(BAD_SIZE, f'image {width} x {height} is not the '
                                                  f"camera array's tiled {w} x {h}")
            return
        aspect = float(self.values['workspace_width']) / float(self.values['workspace_height'])
        check_image_size(width, height, low=MIN_SIDE, high=MAX_SIDE, aspect=aspect)

    def on_image(self, msg: Image) -> None:
        """A raw frame (bgr8; rgb8 and mono8 are converted)."""
        start = time.perf_counter()
        self.frames_received += 1
        try:
            check_encoding(msg.encoding, RAW_ENCODINGS)
            pixels = image_to_array(msg)
            self._check_frame(int(msg.width), int(msg.height), msg.header)
        except InvalidInputError as exc:
            self._refuse(self.image_topic, exc)
            return

        def bgr() -> NDArray[np.uint8]:
            if msg.encoding == 'rgb8':
                return cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR)
            if msg.encoding == 'mono8':
                return cv2.cvtColor(pixels, cv2.COLOR_GRAY2BGR)
            return pixels

        key = self._frame_key((msg.encoding, int(msg.width), int(msg.height), int(msg.step)),
                              msg.data)
        self._process(self._features_of(key, bgr), msg.header)
        self.last_process_time = time.perf_counter() - start

    def on_compressed(self, msg: CompressedImage) -> None:
        """A compressed frame (JPEG or PNG; the header's size is checked before decoding)."""
        start = time.perf_counter()
        self.frames_received += 1
        topic = self.image_topic
        try:
            try:
                self._check_frame(*peek_size(msg.data), msg.header)
                key = self._frame_key(('compressed',), msg.data)
                features = PROCESS_FRAMES.get(key) if key is not None else None
                self.frames_shared += features is not None
                pixels = decode_bgr(msg.data) if features is None else None
            except InvalidInputError:
                raise
            except ValueError as exc:
                raise InvalidInputError(UNDECODABLE, f'compressed image (format '
                                                     f'{msg.format!r}): {exc}') from None
            if pixels is not None:
                self._check_frame(pixels.shape[1], pixels.shape[0], msg.header)
                features = self._features_of(key, lambda: pixels)
        except InvalidInputError as exc:
            self._refuse(topic, exc)
            return
        self._process(features, msg.header)
        self.last_process_time = time.perf_counter() - start

    def _frame_key(self, kind: tuple[object, ...], data: Payload) -> FrameKey | None:
        """The frame's key in the process's store, or None when this node does not share.

        :param kind: what besides the payload ``data`` says how it decodes (the raw
            encoding and size).
        """
        if not self.values['share_frames'] or self.values['detector'] != 'edges':
            return None
        return FrameKey.of((*kind, self._settings()), data)

    def _features_of(self, key: FrameKey | None,
                     bgr: Callable[[], NDArray[np.uint8]]) -> _Features:
        """The frame's features: shared when another node of the process computed them.

        :param key: the frame's ``_frame_key``; ``bgr`` gives the decoded frame when the
            features are computed here.
        """
        if self.values['detector'] != 'edges':  # the baseline's map is the UGV's own
            return bgr()
        if key is None:
            return self._features(bgr())
        features, shared = PROCESS_FRAMES.get_or_compute(key, lambda: self._features(bgr()))
        self.frames_shared += shared
        return features

    def _settings(self) -> tuple[object, ...]:
        """What a frame's features follow from besides the frame (see ``shared_frames``)."""
        v, c = self.values, self.config
        return (v['calibration'], v['workspace_width'], v['workspace_height'],
                v['grid_resolution'], v['merge'], v['markers'], c.edges, c.markers,
                c.robot_radii)

    def _features(self, bgr: NDArray[np.uint8]) -> FrameFeatures:
        """What the frame shows every UGV alike: edges and robots, on the edge map's grid."""
        if self.floor is not None:
            return floor_features(bgr, self.floor, config=self.config)
        if self.lens is not None and self.array is not None and self.grid is not None:
            return lens_array_features(bgr, self.array, self.lens, self.grid,
                                       config=self.config, merge=str(self.values['merge']))
        if self.array is not None and self.grid is not None:
            return array_features(bgr, self.array, self.grid, config=self.config,
                                  merge=str(self.values['merge']), tags=self.tags)
        resolution = float(self.values['workspace_width']) / bgr.shape[1]
        if self.tags is not None:
            return tag_features(bgr, resolution, self.tags, config=self.config)
        return frame_features(bgr, resolution, config=self.config)

    def _process(self, frame: _Features, header: Header) -> None:
        """This UGV's edge map and poses from a frame's features (the baseline: its frame)."""
        now = stamp_to_sec(header.stamp)
        hold = float(self.values['footprint_hold'])
        last = self._last_own if (self._last_own is not None
                                  and 0.0 <= now - self._last_own_t <= hold) else None
        marker_id = int(self.values['marker_id'])
        if not isinstance(frame, FrameFeatures):
            resolution = float(self.values['workspace_width']) / frame.shape[1]
            result = template_frame(frame, resolution, marker_id=marker_id,
                                    config=self.disc_config, last_seen=last)
        elif self.floor is not None:
            resolution = self.floor.cell_size
            result = floor_result(frame, self.floor, marker_id=marker_id, config=self.config,
                                  last_seen=last)
        elif self.lens is not None and self.grid is not None:
            resolution = self.grid.resolution
            result = lens_array_result(frame, self.lens, self.grid, marker_id=marker_id,
                                       config=self.config, last_seen=last)
        else:
            resolution = (self.grid.resolution if self.grid is not None else
                          float(self.values['workspace_width']) / frame.edges.shape[1])
            result = frame_result(frame.edges, frame.robots, resolution=resolution,
                                  marker_id=marker_id, config=self.config, last_seen=last)
        if result.own is not None:
            self._last_own, self._last_own_t = result.own, now
        out_header = Header(frame_id=MAP_FRAME, stamp=header.stamp)
        self.others_pub.publish(robots_to_markers(
            [(r.marker_id, r.x, r.y, r.theta) for r in result.others],
            radius=float(self.values['body_radius']), header=out_header,
            radii={r.marker_id: self.config.radius_of(r.marker_id) for r in result.others}))
        grid = array_to_occupancy_grid(result.cells, resolution, header=out_header,
                                       stamp=header.stamp)
        self.edge_pub.publish(grid_to_compressed(grid, self.encoding) if self.encoding
                              else grid)
        if result.own is not None:
            own = result.own
            self.pose_pub.publish(make_pose_stamped(own.x, own.y, own.theta, out_header))
        else:
            self.pose_missing += 1
            self.get_logger().warning(
                f'UGV marker {self.values["marker_id"]} not found in the frame '
                f'({self.pose_missing} frames so far)', throttle_duration_sec=5.0)
        if self.robots_pub is not None:
            arr = PoseArray(header=out_header)
            arr.poses = [xyyaw_to_pose(r.x, r.y, r.theta) for r in result.robots]
            self.robots_pub.publish(arr)
        self.frames_processed += 1


# OpenCV threads of the perception process: a 320 x 240 frame's filters gain little from a
# second thread, and on cores the other nodes share the hand-offs wait for a busy core.
OPENCV_THREADS = 1


def main(args: list[str] | None = None) -> None:
    """Console entry point ``ispace-perception``."""
    cv2.setNumThreads(OPENCV_THREADS)
    sys.exit(run_node(lambda: PerceptionNode(), args))
