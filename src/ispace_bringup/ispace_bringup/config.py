"""What a run is asked to do, and the world it runs on (its start, goals and camera checked).

The robots come from the world's ``robots:`` list; every node's parameters follow from both
(:mod:`ispace_bringup.run_parameters`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml
from ispace_common.calibration import CalibrationFileError, camera_calibration
from ispace_common.other_robots import TRAFFIC_SCHEMES
from ispace_sim.world import World, WorldError, load_world, parse_world, world_path
from ispace_sim.world_camera import check_tag_pixels

from ispace_bringup import timing
from ispace_bringup.camera_array import CameraSpecError, run_array
from ispace_bringup.graph import CAMERA_WIDTH_PX
from ispace_bringup.nc import nc_profile
from ispace_bringup.outputs import OutputExistsError, check_output_folder
from ispace_bringup.placement import GROUPINGS
from ispace_bringup.timing import Commanding, Link, Links

# Keeps the start jitter's random stream apart from any other use of the run's seed.
_JITTER_STREAM = 0x5741


# The ways ``--split`` puts the site and the NC on two hosts.
SPLITS = ('netns',)
DEFAULT_CAMERA_RATE = 5.0  # [Hz] of the camera (paper Table 1)


class RunError(ValueError):
    """A run that cannot start (bad option, world or parameter); exit status 2."""


@dataclass(frozen=True)
class RunConfig:
    """What ``ispace run`` was asked to do; see ``ispace run --help`` for each option.

    ``goal`` and ``start`` replace those of the world's robot.

    :param goal_tolerance: arrival radius of the evaluation [m]; the controller is told to
        stop within half of it, so a UGV that stops where it was told counts as arrived.
    """

    world: str = 'default'
    goal: tuple[float, float] | None = None
    start: tuple[float, float, float] | None = None
    uplink_delay: float = 0.0  # [s]
    downlink_delay: float = 0.0  # [s]
    jitter: float = 0.0  # [s], on each link
    loss: float = 0.0  # probability, on each link
    compensation: str | None = None  # None: the controller's default
    params_file: Path | None = None
    realtime: bool = False
    processes: bool = False
    time_limit: float = 60.0  # [s] of sim time
    seed: int = 0
    out: Path = Path('results/run')
    # [Hz] of the camera; None: the world's camera: rate_hz, else DEFAULT_CAMERA_RATE.
    camera_rate: float | None = None
    goal_tolerance: float = 0.10  # [m]
    transport: str = 'compressed'  # what the uplink carries: 'raw' or 'compressed'
    record: Path | None = None
    domain_id: int | None = None  # processes mode; None: from the process id
    unreachable_hold: float = 3.0  # [s] of sim time watched after 'unreachable'
    # Commands as TwistStamped (stamp = the pose's capture time): the robot drops one that
    # a jittery downlink delivers after a newer one. None: as the NC has them.
    stamped_commands: bool | None = None
    # The robot's playout buffer [s]: each command acts at its pose's capture time + this.
    # None: the links' worst delay (delays + jitters) + PLAYOUT_MARGIN when there is any
    # delay, else 0 (on arrival).
    command_latency: float | None = None
    # Write into a non-empty results folder (files of the same names are replaced).
    overwrite: bool = False
    # Processes mode: start a node process again when it dies (not the sim: the robot).
    respawn: bool = False
    # The camera's sensor noise, Gaussian std [grey levels] (its seed is ``seed``); 0: none;
    # None: the world's camera: noise, else 0.
    camera_noise: float | None = None
    # A calibration of the world's camera (``ispace calibrate``): perception maps its frames
    # onto the floor through it; None: the ideal top-down camera's pixels are the cells.
    calibration: Path | None = None
    # The start position is moved by up to this [m], uniformly in a disc, drawn from ``seed``.
    start_jitter: float = 0.0
    # The network controller (:mod:`ispace_bringup.nc`): 'ispace', 'paper' or 'baseline'.
    nc: str = 'ispace'
    # Each NC keeps only the other robots within this distance of its own [m]; 0: all.
    sensing_radius: float = 0.0
    # How each NC keeps clear of the other robots: one of TRAFFIC_SCHEMES.
    traffic: str = 'rules'
    # An overhead camera array, 'KxL' (K columns, L rows); None: the world's, else one camera.
    cameras: str | None = None
    # The site and the NC on two hosts joined by Zenoh (a processes run): 'netns', two network
    # namespaces of this machine (``ispace_zenoh.split_runner``); None: one host.
    split: str | None = None
    # Perception at the site; the uplink carries the encoded edge map and the pose, not
    # frames (the paper's Sec. VII; the graph's variant, :func:`ispace_bringup.graph.graph`).
    edge_at_site: bool = False
    # How the nodes of a run with processes share them (``ispace_bringup.placement``):
    # 'node' one process each, 'robot' each robot's NC nodes in one, 'host' one per host.
    grouping: str = 'node'

    def __post_init__(self) -> None:
        if self.grouping not in GROUPINGS:
            raise RunError(f'--groups must be one of {", ".join(GROUPINGS)}, '
                           f'got {self.grouping!r}')
        if self.grouping != 'node' and not (self.processes or self.split):
            raise RunError(f'--groups {self.grouping} places node processes: it needs '
                           '--processes or --split')
        if self.split not in (None, *SPLITS):
            raise RunError(f'--split must be one of {", ".join(SPLITS)}, got {self.split!r}')
        if self.split is not None and self.realtime:
            raise RunError('--split runs every node in a process of its own (paced to the '
                           'wall clock): not with --realtime, the in-process run')
        if self.traffic not in TRAFFIC_SCHEMES:
            raise RunError(f'--traffic must be one of {", ".join(TRAFFIC_SCHEMES)}, '
                           f'got {self.traffic!r}')
        if not (math.isfinite(self.sensing_radius) and self.sensing_radius >= 0):
            raise RunError(f'--sensing-radius must be at least 0, got {self.sensing_radius}')
        try:
            nc_profile(self.nc)
        except ValueError as exc:
            raise RunError(str(exc)) from None

    @property
    def camera_hz(self) -> float:
        """The camera's frame rate [Hz] (``camera_rate``, else the default)."""
        return DEFAULT_CAMERA_RATE if self.camera_rate is None else self.camera_rate

    @property
    def camera_noise_std(self) -> float:
        """The camera's sensor noise std [grey levels] (``camera_noise``, else 0)."""
        return 0.0 if self.camera_noise is None else self.camera_noise

    @property
    def commands_stamped(self) -> bool:
        """Whether commands go as TwistStamped (``stamped_commands``, else the NC's choice)."""
        if self.stamped_commands is not None:
            return self.stamped_commands
        return nc_profile(self.nc).stamped_commands

    def links(self) -> Links:
        """Each robot's links as the options set them (one impairment for every robot)."""
        return Links(Link(self.uplink_delay, self.jitter, self.loss),
                     Link(self.downlink_delay, self.jitter, self.loss))

    def commanding(self) -> Commanding:
        """How the run commands its robots (:class:`ispace_bringup.timing.Commanding`)."""
        return Commanding(self.commands_stamped, self.camera_hz, self.command_latency)

    def playout(self) -> float:
        """The command latency the run uses [s] (:func:`ispace_bringup.timing.playout`)."""
        return timing.playout([self.links()], self.commanding())

    def max_command_age(self) -> float:
        """The robot's ``max_command_age`` [s] (:func:`ispace_bringup.timing.max_command_age`)."""
        return timing.max_command_age([self.links()], self.commanding())

    def pose_timeout(self) -> float:
        """Control's ``pose_timeout`` [s] (:func:`ispace_bringup.timing.pose_timeout`)."""
        if not self.camera_hz > 0:
            raise RunError(f'--camera-rate must be above 0, got {self.camera_hz}')
        return timing.pose_timeout(self.links(), self.commanding())

    def field_timeout(self) -> float:
        """Control's ``field_timeout`` [s] (:func:`ispace_bringup.timing.field_timeout`)."""
        return self.pose_timeout() + timing.STALE_MARGIN


def start_offset(seed: int, radius: float, robot: int = 0) -> tuple[float, float]:
    """The start jitter of a seed: a point uniform in the disc of ``radius`` [m].

    Its own generator (not the links' or the camera's), so the same seed moves the start
    the same way whatever else the run changes; each robot of a world (its index) has a
    stream of its own.
    """
    key = [seed, _JITTER_STREAM] if robot == 0 else [seed, _JITTER_STREAM, robot]
    rng = np.random.default_rng(key)
    r = radius * math.sqrt(rng.random())
    angle = 2.0 * math.pi * rng.random()
    return r * math.cos(angle), r * math.sin(angle)


def prepare_out(config: RunConfig) -> Path:
    """The results folder, created (the rule: :mod:`ispace_bringup.outputs`).

    :raises RunError: before anything is written, when ``out`` may not be written (a file,
        or a non-empty folder without ``overwrite``) or the ``record`` bag exists.
    """
    try:
        out = check_output_folder(config.out, overwrite=config.overwrite)
    except OutputExistsError as exc:
        raise RunError(str(exc)) from exc
    if config.record is not None and (Path(config.record).exists()
                                      or Path(config.record).is_symlink()):
        raise RunError(f'--record {config.record}: exists already: not overwriting it')
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunError(f'--out {out}: cannot create the folder: {exc}') from exc
    return out


def prepare_world(config: RunConfig, out: Path) -> tuple[World, Path]:
    """The world with the run's starts and goals, written to ``out/world.yaml``.

    ``--start`` and ``--goal`` are the first robot's; ``start_jitter`` moves every robot's
    start (each by a stream of its own).

    :raises RunError: an unreadable world, one without a robot or with more than
        :data:`~ispace_common.markers.MAX_ROBOTS`, robots that cannot all run (a shared
        marker id, a start inside an obstacle or another robot), or a goal that is missing
        or outside the workspace.
    """
    try:
        src = world_path(config.world)
        load_world(src)  # the file as given: a message names it and its first bad field
        doc = yaml.safe_load(src.read_text())
        robots = doc.get('robots') or []  # a list of mappings (load_world checked)
        if not robots:
            raise RunError(f'world {src}: no robot')
        if config.start is not None:
            robots[0]['start'] = [float(v) for v in config.start]
        if config.start_jitter > 0:
            if config.seed < 0:
                raise RunError(f'--seed must be at least 0, got {config.seed}')
            for k, robot in enumerate(robots):
                x, y, *rest = (float(v) for v in robot['start'])
                dx, dy = start_offset(config.seed, config.start_jitter, k)
                robot['start'] = [x + dx, y + dy, *rest]
        if config.goal is not None:
            robots[0]['goal'] = [float(v) for v in config.goal]
        try:
            parse_world(doc, default_name=src.stem)
        except WorldError as exc:
            raise RunError(f'world {src} with --start/--goal/--start-jitter: {exc}') from None
        path = out / 'world.yaml'
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
        world = load_world(path)
    except (WorldError, OSError, yaml.YAMLError) as exc:
        raise RunError(str(exc)) from exc
    check_camera(config, world)
    for spec in world.robots:
        if spec.goal is None:
            hint = 'give --goal X Y' if spec is world.robots[0] else 'give it one in the file'
            raise RunError(f'no goal for {spec.id}: {hint} (world {config.world})')
        gx, gy = spec.goal
        if not (0.0 <= gx <= world.width and 0.0 <= gy <= world.height):
            raise RunError(f'the goal ({gx}, {gy}) of {spec.id} is outside the {world.width} '
                           f'x {world.height} m workspace')
    return world, path


def check_camera(config: RunConfig, world: World) -> None:
    """Refuse a camera that perception could not read: a lens without its calibration.

    :raises RunError: a world with ``camera:`` and no ``--calibration``; a calibration that
        is not a camera's or not of the frames the camera sends; ``--calibration`` or tags
        with ``--cameras``.
    """
    if config.cameras is not None and world.camera is not None and config.calibration is None:
        raise RunError(f'--cameras: an array of ideal top-down views in place of the camera of '
                       f'world {config.world} (camera:, a lens): not both')
    if world.markers != 'discs' and config.cameras is not None:
        try:
            check_tag_pixels(world.markers, world.robots, None, world.width, world.height,
                             cameras=run_array(config.cameras, world))
        except (WorldError, CameraSpecError) as exc:
            raise RunError(f'--cameras {config.cameras}: {exc}') from None
    if world.markers == 'discs' and (world.camera is not None
                                     or config.calibration is not None):
        raise RunError(f'world {config.world}: markers discs: perception reads disc markers on '
                       "the ideal top-down camera only (through a lens a robot's sides show "
                       'beside its top): give the world markers: aruco_4x4_50 or apriltag_36h11'
                       + ('' if world.camera is None else ', and run it with --calibration'))
    if config.calibration is None:
        if world.camera is not None:
            lens = world.camera.model
            raise RunError(
                f'world {config.world}: its camera (camera:, tilted {lens.tilt_deg:.1f} deg'
                f'{", distorted" if lens.distorted else ""}, {lens.width_px} x '
                f'{lens.height_px} px) needs a calibration for perception to map its frames '
                f'onto the floor: run ispace calibrate --world {config.world} --out cal.yaml, '
                'then give --calibration cal.yaml')
        return
    if config.cameras is not None:
        raise RunError("--calibration is one camera's: not with --cameras (an array of "
                       'ideal cameras, computed from the world)')
    try:
        cal = camera_calibration(config.calibration)
    except CalibrationFileError as exc:
        raise RunError(f'--calibration: {exc}') from None
    if cal is None:
        raise RunError(f"--calibration {config.calibration}: not a camera's calibration (no "
                       'camera_matrix; ispace calibrate writes one). An array of calibrated '
                       "cameras is read by perception's calibration parameter; the sim "
                       "renders arrays of ideal views only (--cameras, a world's cameras)")
    if world.camera is not None:
        size = (world.camera.model.width_px, world.camera.model.height_px)
    else:
        size = (CAMERA_WIDTH_PX, round(CAMERA_WIDTH_PX * world.height / world.width))
    if (cal.width_px, cal.height_px) != size:
        raise RunError(f'--calibration {config.calibration}: it is of a {cal.width_px} x '
                       f"{cal.height_px} px camera, the world's sends {size[0]} x {size[1]}")


def with_world_camera(config: RunConfig, world: World) -> RunConfig:
    """The config with the camera settings it leaves open taken from the world's camera.

    ``--camera-rate`` and ``--camera-noise`` win over the world's ``camera:``; without
    either, the defaults (5 Hz, no noise).
    """
    spec = world.camera
    rate = config.camera_rate if config.camera_rate is not None else (
        spec.rate_hz if spec is not None else DEFAULT_CAMERA_RATE)
    noise = config.camera_noise if config.camera_noise is not None else (
        spec.noise if spec is not None else 0.0)
    return replace(config, camera_rate=rate, camera_noise=noise)
