"""The edge map one UGV plans on, and the whole per-frame pipeline (no ROS imports).

The edge map of a UGV is the image's edge pixels (``edges.detect_edges_bgr``) minus its
own footprint (a disc of body radius plus a margin around its detected pose): the raw
edges, which the planner grows by the UGV's size (its configuration space). Other robots
are not removed: to this UGV they are obstacles. Index convention: image arrays are top
row first; ``occupancy_cells`` returns grid rows, bottom row first
(``ispace_common.geometry.image_to_grid``). With a sensing radius, the other robots
beyond it are cleared like the own footprint (nearest-neighbour awareness, paper Fig. 29).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from ispace_common.geometry import image_to_grid
from numpy.typing import NDArray

from ispace_perception.edges import EdgeConfig, detect_edges_bgr
from ispace_perception.localise import MarkerConfig, RobotDetection, detect_robots

OCCUPIED = 100  # OccupancyGrid value of an edge cell
FREE = 0

# A UGV's own edges (its rim, and JPEG ringing in the colour channels around it) reach up to
# 10 cm beyond its body radius, by its heading (README.md gives the measurement); grown by the
# planner, one left over would block the cells next to the UGV.
DEFAULT_FOOTPRINT_MARGIN = 0.11  # [m]


@dataclass(frozen=True, kw_only=True)
class EdgeMapConfig:
    """How a UGV's edge map is made.

    :param footprint_margin: cleared beyond the body radius around the own pose [m], and
        around the other robots left out by ``sensing_radius``.
    :param sensing_radius: the other robots whose centre is farther than this from the own
        pose are cleared from the edge map and left out of ``FrameResult.others`` [m];
        0 keeps every robot.
    :param robot_radii: the body radius [m] of the robot with marker id k at index k; 0, or
        an id past the end, has the own ``markers.body_radius``.
    """

    edges: EdgeConfig = field(default_factory=EdgeConfig)
    markers: MarkerConfig = field(default_factory=MarkerConfig)
    footprint_margin: float = DEFAULT_FOOTPRINT_MARGIN  # [m]
    sensing_radius: float = 0.0  # [m], 0 = every robot
    robot_radii: tuple[float, ...] = ()  # [m] by marker id

    def __post_init__(self) -> None:
        if not self.footprint_margin >= 0:
            raise ValueError(f'footprint_margin must be >= 0, got {self.footprint_margin}')
        if not self.sensing_radius >= 0:
            raise ValueError(f'sensing_radius must be >= 0, got {self.sensing_radius}')
        if not all(r == 0.0 or 0.01 <= r <= 2.0 for r in self.robot_radii):
            raise ValueError(f'robot_radii must be 0 or in [0.01, 2.0] m, got '
                             f'{list(self.robot_radii)}')

    def radius_of(self, marker_id: int) -> float:
        """The body radius [m] of the robot with ``marker_id``."""
        radii = self.robot_radii
        if 0 <= marker_id < len(radii) and radii[marker_id] > 0:
            return float(radii[marker_id])
        return self.markers.body_radius


def clear_disc(mask: NDArray[np.bool_], u: float, v: float, *,
               radius_px: float) -> NDArray[np.bool_]:
    """A copy of ``mask`` with False on pixels whose centre is within ``radius_px`` of (u, v)."""
    out: NDArray[np.bool_] = mask.copy()
    h, w = mask.shape
    r = radius_px
    v0, v1 = max(0, math.floor(v - r)), min(h, math.ceil(v + r) + 1)
    u0, u1 = max(0, math.floor(u - r)), min(w, math.ceil(u + r) + 1)
    if v0 >= v1 or u0 >= u1:
        return out
    vv, uu = np.ogrid[v0:v1, u0:u1]
    out[v0:v1, u0:u1] &= (uu - u) ** 2 + (vv - v) ** 2 > r * r
    return out


def robot_edge_map(edges: NDArray[np.bool_], own: RobotDetection | None, *, resolution: float,
                   config: EdgeMapConfig) -> NDArray[np.bool_]:
    """The edge map of one UGV: ``edges`` minus its footprint (image rows).

    :param own: the UGV's detection; ``None`` (not seen) leaves every edge in.
    """
    out = edges
    if own is not None:
        radius = (config.markers.body_radius + config.footprint_margin) / resolution
        out = clear_disc(out, own.u, own.v, radius_px=radius)
    return out


def sensed(robots: list[RobotDetection], centre: RobotDetection | None, *,
           marker_id: int, sensing_radius: float) -> tuple[list[RobotDetection],
                                                           list[RobotDetection]]:
    """The other robots within ``sensing_radius`` [m] of ``centre``, and those beyond it.

    ``sensing_radius`` 0, or no ``centre`` (the UGV never seen), senses every other robot.
    """
    others = [r for r in robots if r.marker_id != marker_id]
    if sensing_radius <= 0 or centre is None:
        return others, []
    near = [r for r in others
            if math.hypot(r.x - centre.x, r.y - centre.y) <= sensing_radius]
    return near, [r for r in others if r not in near]


def occupancy_cells(edge_image: NDArray[np.bool_]) -> NDArray[np.int8]:
    """OccupancyGrid data (0 free, 100 edge) of an image-row edge map, bottom row first."""
    cells = np.where(image_to_grid(edge_image), np.int8(OCCUPIED), np.int8(FREE))
    return np.ascontiguousarray(cells, dtype=np.int8)


@dataclass(frozen=True, kw_only=True)
class FrameResult:
    """What one camera frame gives one UGV.

    :param edge_map: its edge map, image rows (top first).
    :param cells: the same as OccupancyGrid data, grid rows (bottom first), 0 / 100.
    :param robots: every robot seen, sorted by marker id.
    :param own: this UGV's detection, or ``None`` when it is not seen.
    :param others: the other robots sensed (within ``sensing_radius``), by marker id.
    """

    edge_map: NDArray[np.bool_]
    cells: NDArray[np.int8]
    robots: list[RobotDetection]
    own: RobotDetection | None
    others: list[RobotDetection] = field(default_factory=list)


@dataclass(frozen=True)
class FrameFeatures:
    """What one frame shows every UGV alike: its edges and every robot on it.

    :param edges: the edge pixels, rows top first (the image's, or a floor grid's).
    :param robots: every robot found, by marker id; ``u``, ``v`` are pixels of ``edges``.
    :param views: a calibrated camera array's edges per view on the grid (each view clears
        the own robot along its own parallax before they are OR-ed); else empty.
    """

    edges: NDArray[np.bool_]
    robots: tuple[RobotDetection, ...]
    views: tuple[NDArray[np.bool_], ...] = ()

    def freeze(self) -> None:
        """Make the arrays read-only (before other UGVs' nodes take them)."""
        for a in (self.edges, *self.views):
            a.flags.writeable = False


def frame_features(bgr: NDArray[np.uint8], resolution: float, *,
                   config: EdgeMapConfig = EdgeMapConfig()) -> FrameFeatures:
    """The edges and the disc-marked robots of one BGR frame of the ideal camera.

    :param resolution: metres per pixel (workspace width / image width).
    """
    return FrameFeatures(detect_edges_bgr(bgr, config.edges),
                         tuple(detect_fleet(bgr, resolution, config=config)))


def process_frame(bgr: NDArray[np.uint8], resolution: float, *, marker_id: int,
                  config: EdgeMapConfig = EdgeMapConfig(),
                  last_seen: RobotDetection | None = None) -> FrameResult:
    """Edges, robot poses and the edge map of UGV ``marker_id`` for one BGR frame.

    :param resolution: metres per pixel (workspace width / image width).
    :param last_seen: where the UGV was last seen, cleared instead when it is not found in
        this frame: its own outline would otherwise enclose it and make every goal look
        unreachable to the planner.
    """
    f = frame_features(bgr, resolution, config=config)
    return frame_result(f.edges, f.robots, resolution=resolution, marker_id=marker_id,
                        config=config, last_seen=last_seen)


def detect_fleet(bgr: NDArray[np.uint8], resolution: float, *,
                 config: EdgeMapConfig) -> list[RobotDetection]:
    """Every robot's disc marker, sorted by id, each looked for at its own size.

    The disc detector looks for markers of one body radius (a body's blob must span 1.4 to
    2.6 R); with ``robot_radii`` of several sizes it runs once per size and keeps, of each
    pass, the ids of that size.
    """
    sizes = {config.radius_of(k) for k in range(len(config.robot_radii))}
    sizes.add(config.markers.body_radius)
    if len(sizes) == 1:
        return detect_robots(bgr, resolution, config=config.markers)
    found: dict[int, RobotDetection] = {}
    for radius in sorted(sizes):
        for d in detect_robots(bgr, resolution,
                               config=replace(config.markers, body_radius=radius)):
            if config.radius_of(d.marker_id) == radius:
                found[d.marker_id] = d
    return [found[k] for k in sorted(found)]


def frame_result(edges: NDArray[np.bool_], robots: Sequence[RobotDetection], *,
                 resolution: float, marker_id: int, config: EdgeMapConfig,
                 last_seen: RobotDetection | None = None) -> FrameResult:
    """The FrameResult of UGV ``marker_id`` from a frame's edges and robots.

    :param robots: their ``u``, ``v`` are pixels of ``edges`` (image rows), each
        ``resolution`` metres; ``last_seen`` as in :func:`process_frame`.
    """
    robots = list(robots)
    own = next((r for r in robots if r.marker_id == marker_id), None)
    centre = own if own is not None else last_seen
    edge_map = robot_edge_map(edges, centre, resolution=resolution, config=config)
    others, far = sensed(robots, centre, marker_id=marker_id,
                         sensing_radius=config.sensing_radius)
    for r in far:  # beyond the sensing radius: not an obstacle to this UGV
        edge_map = clear_disc(edge_map, r.u, r.v, radius_px=(
            config.radius_of(r.marker_id) + config.footprint_margin) / resolution)
    return FrameResult(edge_map=edge_map, cells=occupancy_cells(edge_map), robots=robots,
                       own=own, others=others)
