"""The perception node's parameters and the detector configs they give (no node here)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from ispace_common.params import Param, refusal_of
from ispace_common.qos import SENSOR_RELIABILITIES

from ispace_common import markers
from ispace_perception.edge_map import DEFAULT_FOOTPRINT_MARGIN, EdgeMapConfig
from ispace_perception.edges import CHANNEL_MODES, DEFAULT_CONTRAST, DEFAULT_SIGMA, EdgeConfig
from ispace_perception.localise import MarkerConfig
from ispace_perception.mosaic import MERGES
from ispace_perception.obstacle_discs import DEFAULT_BODY_MARGIN, DiscMapConfig
from ispace_perception.templates import TemplateConfig

# The obstacle and pose detectors: the paper's LoG edges and marker centroids, or its Sec. V
# baseline's template matching (obstacles as discs of safety_radius).
DETECTORS = ('edges', 'templates')


def _radii(values: Any) -> bool:
    return len(values) <= markers.MAX_MARKER_ID + 1 and all(
        math.isfinite(float(r)) and (float(r) == 0.0 or 0.01 <= float(r) <= 2.0)
        for r in values)


PARAMS = (
    Param('workspace_width', 4.0, 'Workspace width seen by the image [m]; resolution = '
          'workspace_width / image width.', low=0.1, high=1000.0, read_only=True),
    Param('workspace_height', 3.0, 'Workspace height seen by the image [m] (checked against '
          'the image aspect ratio).', low=0.1, high=1000.0, read_only=True),
    Param('marker_id', 0, "Marker id of this UGV: a disc's palette index (< 5) or a tag's id.",
          low=0, high=markers.MAX_MARKER_ID, read_only=True),
    Param('markers', 'discs', 'How the robots are marked: disc markers, or a tag family found '
          "on the raw frame (cv2.aruco; a camera array's: in each view).",
          choices=markers.MARKER_KINDS, read_only=True),
    Param('transport', 'raw', 'Input: raw = image_topic (sensor_msgs/Image bgr8), '
          'compressed = image_topic/compressed (JPEG).', choices=('raw', 'compressed'),
          read_only=True),
    Param('image_topic', 'nc/camera/image_raw', 'The raw frames topic (compressed adds '
          "'/compressed'): the NC's relayed copy, or /camera/image_raw when perception runs "
          'at the site (--edge-at-site).', read_only=True),
    Param('output_namespace', '', "Where edge_map, ugv_pose and other_robots go: '' = the "
          "node's namespace, else this sub-namespace (site: the site's side of the uplink).",
          read_only=True),
    Param('edge_map_encoding', '', "'' = edge_map (nav_msgs/OccupancyGrid); png or rle = "
          'edge_map/compressed instead (sensor_msgs/CompressedImage, ispace_common.edge_msg: '
          'the lossless codec, the grid info in format).', choices=('', 'png', 'rle'),
          read_only=True),
    Param('body_radius', 0.12, 'UGV body (marker) radius [m].', low=0.01, high=2.0),
    Param('footprint_margin', DEFAULT_FOOTPRINT_MARGIN, 'Cleared beyond the body radius '
          'around the own pose in the edge map [m].', low=0.0, high=1.0),
    Param('sigma', DEFAULT_SIGMA, 'Gaussian scale of the LoG and gradient kernels [px].',
          low=0.3, high=5.0),
    Param('contrast', DEFAULT_CONTRAST, 'zeta: least Gaussian-gradient magnitude of an '
          'edge [grey levels / px].', low=0.0, high=255.0),
    Param('kernel_size', 0, 'LoG / gradient kernel side [px], odd; 0 = 6 sigma + 1 (7 at '
          "sigma 1, the paper's).", low=0, high=31,
          check=lambda k: k == 0 or (k >= 3 and k % 2 == 1), check_text='0 or odd >= 3'),
    Param('channels', 'max', 'Edges on each of B, G, R (max) or on luminance only (gray).',
          choices=CHANNEL_MODES),
    Param('reliability', 'reliable', 'QoS reliability of ugv_pose and ~/robots (REP-2003: '
          'reliable; best-effort readers match either)', choices=SENSOR_RELIABILITIES,
          read_only=True),
    Param('publish_robots', True, 'Also publish every robot seen on ~/robots '
          '(geometry_msgs/PoseArray, sorted by marker id).', read_only=True),
    Param('sensing_radius', 0.0, 'Nearest-neighbour awareness: the other robots farther '
          'than this from the own pose are cleared from the edge map and left out of '
          'other_robots [m]; 0 = every robot.', low=0.0, high=1000.0),
    Param('robot_radii', [0.0], 'The body radius [m] of the robot with marker id k at index '
          'k: the size its disc marker is looked for at, of each other robot on other_robots '
          '(the planner keeps clear of it) and of its clearing beyond sensing_radius; 0, or an '
          'id past the end, is body_radius.',
          check=_radii, check_text=f'at most {markers.MAX_MARKER_ID + 1} numbers, each 0 or in '
          '[0.01, 2.0]'),
    Param('footprint_hold', 1.0, 'When the UGV is not found, its footprint is cleared at '
          'its last seen pose for this long [s of ROS time]; 0 = never.',
          low=0.0, high=60.0),
    Param('detector', 'edges', 'Obstacles and pose: edges (LoG edge map, marker centroids) or '
          'templates (the baseline: 20 x 20 disc templates, obstacles as discs of '
          'safety_radius, the pose by marker templates).', choices=DETECTORS, read_only=True),
    Param('safety_radius', TemplateConfig.safety_radius, 'templates: r_safe, the disc drawn '
          'as obstacle around each matched obstacle centre [m] (the planner adds the body).',
          low=0.0125, high=1.0),
    Param('template_footprint_margin', DEFAULT_BODY_MARGIN, 'templates: beyond the body '
          'radius, the own body that is never an obstacle [m].', low=0.0, high=1.0),
    Param('stats_period', 10.0, 'Period of the counters log line [s]; 0 = never.',
          low=0.0, high=3600.0, read_only=True),
    Param('calibration', '', "Empty: the ideal top-down camera (a pixel is a cell). Else a "
          "camera's calibration file (ispace calibrate: the frame is warped onto its floor "
          "grid) or a camera array's (the frame is its tiled views, fused into one grid; "
          'views with a lens are calibrations, their robots carry tags); detector edges only '
          '(docs/perception.md).', read_only=True),
    Param('grid_resolution', 0.0, "With a camera array's calibration: cell size of the fused "
          'edge map [m]; 0 = workspace_width / tiled image width (calibrated views: their '
          "cell_size). Otherwise must be 0 (a pixel is a cell, or the camera calibration's "
          'cell_size).',
          low=0.0, high=10.0, read_only=True),
    Param('share_frames', True, "Compute a frame's edges and robots once for every "
          'perception node of the process that gets the same frame with the same camera and '
          "detector settings (a site's NCs in one process); each still clears its own "
          'footprint. detector edges only.'),
    Param('merge', 'mean', 'Camera array: a marker seen in several views is their mean '
          'weighted by how far inside each view it is (mean), or the farthest inside '
          '(farthest).', choices=MERGES),
)


def edge_map_config(values: Mapping[str, Any]) -> EdgeMapConfig:
    """The edge detector's and edge map's config of the node's parameter values."""
    return EdgeMapConfig(
        edges=EdgeConfig(sigma=float(values['sigma']), contrast=float(values['contrast']),
                         ksize=int(values['kernel_size']), channels=str(values['channels'])),
        markers=MarkerConfig(body_radius=float(values['body_radius'])),
        footprint_margin=float(values['footprint_margin']),
        sensing_radius=float(values['sensing_radius']),
        robot_radii=tuple(float(r) for r in values['robot_radii']),
    )


def disc_map_config(values: Mapping[str, Any]) -> DiscMapConfig:
    """The template baseline's config of the node's parameter values."""
    return DiscMapConfig(
        templates=TemplateConfig(safety_radius=float(values['safety_radius']),
                                 body_radius=float(values['body_radius'])),
        footprint_margin=float(values['template_footprint_margin']))


def detector_configs(values: Mapping[str, Any]) -> tuple[EdgeMapConfig, DiscMapConfig]:
    """Both detectors' configs (raises ``ValueError`` on values they refuse)."""
    return edge_map_config(values), disc_map_config(values)


# The extra_check of the node: why would-be values make no detector config, or None.
config_refusal = refusal_of(detector_configs)

