"""The run graph as one table: every node of the loop, what it is and how it is wired.

Site nodes (the simulator, the overhead camera) run once, at the root namespace; NC nodes
run once per UGV of the world's ``robots:`` list, in the robot's namespace (``/ugv0``). An
entry names the node's class (``module:Class``, imported only when a runner builds it), its
console script, its topics, how its parameters follow from the run's options, and the
callbacks that do its stage's work (what the latency accounting times). The runners, the
monitor and the latency accounting read this table, so adding a node to the loop is one
entry here.

Topic names are templates: ``{ns}`` is a robot's namespace (``/ugv0``) and ``{image}`` the
uplink's transport suffix (``/compressed`` or nothing). A site node's ``{ns}`` topic exists
once for every robot (the simulator takes each robot's ``cmd_vel``). The entries' own
types are :mod:`ispace_bringup.entries` (also importable from here).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from ispace_bringup.entries import (
    IMAGE_SUFFIX,
    Builder,
    Entry,
    NodeSetup,
    Parameters,
    Placed,
    topic_name,
)
from ispace_bringup.timing import COMMAND_COPIES

# /clock every 10 ms of sim time: timers and link releases are exact to 10 ms, and the
# executor has half the clock callbacks to run as with one every 5 ms physics step.
CLOCK_PERIOD = 0.01  # [s]
# The relays' diagnostics period in processes mode [s].
DIAGNOSTICS_PERIOD = 0.5
# Width of the camera image [px]; its height follows the workspace's aspect ratio.
CAMERA_WIDTH_PX = 320
# The evaluation node of the run (never part of the NC), in the driven robot's namespace.
MONITOR_NAME = 'run_monitor'
# Topics the run itself publishes for each robot (the monitor is their only writer).
RUN_OUTPUTS = {'goal_pose': '{ns}/goal_pose', 'overlay': '{ns}/overlay'}


def _sim(s: NodeSetup) -> Parameters:
    c = s.config
    return {'world': str(s.world_file),
            # Processes talk over DDS, which no lockstep can order: they pace to the wall.
            'real_time_factor': 1.0 if s.sim_time else 0.0, 'lockstep': not s.sim_time,
            'clock_period': CLOCK_PERIOD, 'use_stamped_cmd_vel': c.commands_stamped,
            'command_latency': c.playout(), 'max_command_age': c.max_command_age()}


def _camera(s: NodeSetup) -> Parameters:
    params: Parameters = {
        'use_sim_time': s.sim_time, 'rate': float(s.config.camera_hz), 'seed': s.config.seed,
        'noise_std': float(s.config.camera_noise_std), 'width_px': CAMERA_WIDTH_PX,
        'height_px': round(CAMERA_WIDTH_PX * s.world.height / s.world.width)}
    spec = s.world.camera
    if spec is not None:  # the world's lens and sensor; --camera-rate/--camera-noise win
        m = spec.model
        params.update({'width_px': m.width_px, 'height_px': m.height_px,
                       'position': [float(v) for v in m.position],
                       'look_at': [float(v) for v in m.look_at], 'fov_deg': float(m.fov_deg),
                       'distortion': [float(v) for v in m.distortion],
                       'blur_sigma': float(spec.blur_px), 'vignetting': float(spec.vignetting),
                       'exposure_flicker': float(spec.exposure_flicker)})
    return params


def _link(s: NodeSetup, *, delay: float, seed: int, message_type: str) -> Parameters:
    c = s.config
    return {'use_sim_time': s.sim_time, 'input_topic': s.topic('input'),
            'output_topic': s.topic('output'), 'message_type': message_type,
            'delay': float(delay), 'jitter': float(c.jitter),
            'distribution': 'uniform',  # netem's default with a jitter
            'loss': float(c.loss), 'seed': seed,
            # Processes: the run reads the drop counters from the diagnostics when it ends.
            'diagnostics_period': DIAGNOSTICS_PERIOD if c.processes else 1.0}


def _uplink(s: NodeSetup) -> Parameters:
    c = s.config
    image_type = ('sensor_msgs/msg/CompressedImage' if IMAGE_SUFFIX[c.transport]
                  else 'sensor_msgs/msg/Image')
    return _link(s, delay=c.uplink_delay, seed=2 * c.seed + 1, message_type=image_type)


def _downlink(s: NodeSetup) -> Parameters:
    c = s.config
    cmd_type = ('geometry_msgs/msg/TwistStamped' if c.commands_stamped
                else 'geometry_msgs/msg/Twist')
    return _link(s, delay=c.downlink_delay, seed=2 * c.seed + 2, message_type=cmd_type)


def _perception(s: NodeSetup) -> Parameters:
    params: Parameters = {
        'use_sim_time': s.sim_time, 'workspace_width': s.world.width,
        'workspace_height': s.world.height, 'marker_id': s.ugv.marker_id,
        'body_radius': s.ugv.body_radius, 'transport': s.config.transport}
    ids = {r.marker_id: r.body_radius for r in s.world.robots}
    if any(r != s.ugv.body_radius for r in ids.values()):  # the others' own sizes
        params['robot_radii'] = [ids.get(k, 0.0) for k in range(max(ids) + 1)]
    if s.world.markers != 'discs':
        params['markers'] = s.world.markers
    if s.config.calibration is not None:
        params['calibration'] = str(Path(s.config.calibration).resolve())
    if s.config.sensing_radius > 0:
        params['sensing_radius'] = float(s.config.sensing_radius)
    return params


def _planner(s: NodeSetup) -> Parameters:
    # the configuration space: edges grown by the robot's own size
    return {'use_sim_time': s.sim_time, 'body_radius': s.ugv.body_radius,
            'marker_id': s.ugv.marker_id,  # its priority in the traffic rules
            'traffic': s.config.traffic}


def _control(s: NodeSetup) -> Parameters:
    c, robot = s.config, s.ugv
    params: Parameters = {
        'use_sim_time': s.sim_time, 'goal_tolerance': c.goal_tolerance / 2,
        'downlink_delay': float(c.downlink_delay), 'wheel_radius': robot.wheel_radius,
        'track_width': robot.track_width, 'max_wheel_speed': robot.max_wheel_speed,
        'max_wheel_accel': robot.max_wheel_accel,
        # the robot's watchdog, for the predictor (the sim's own value)
        'cmd_timeout': float(entry('sim').default('cmd_timeout')),
        'max_linear_speed': robot.max_wheel_speed * robot.wheel_radius,
        'traffic': c.traffic, 'body_radius': robot.body_radius}
    if c.compensation is not None:
        params['compensation'] = c.compensation
    params['use_stamped_cmd_vel'] = c.commands_stamped
    params['command_latency'] = c.playout()
    params['pose_timeout'] = round(c.pose_timeout(), 3)
    params['field_timeout'] = round(c.field_timeout(), 3)
    if c.commands_stamped and c.loss > 0:
        params['command_copies'] = COMMAND_COPIES
    return params


def _lifecycle_manager(s: NodeSetup) -> Parameters:
    managed = [e.name for e in graph(edge_at_site=s.config.edge_at_site)
               if e.managed and e.scope == 'ugv']
    return {'use_sim_time': s.sim_time, 'node_names': ','.join(managed)}


# The relays take their input in the run's executor: one thread, so lockstep runs stay
# reproducible.
_RELAY_IN_PROCESS = {'input_thread': False}

# In the order the executor visits them (the order of ready callbacks of one step).
GRAPH: tuple[Entry, ...] = (
    Entry('sim', 'ispace_sim.sim_node:SimNode', 'ispace-sim', 'site', _sim,
          inputs={'cmd_vel': '{ns}/cmd_vel'},
          outputs={'clock': '/clock', 'world_markers': '/world_markers',
                   'ground_truth': '{ns}/ground_truth', 'collision': '{ns}/collision',
                   'collision_count': '{ns}/collision_count',
                   'robot_collision_count': '{ns}/robot_collision_count'}),
    Entry('camera', 'ispace_camera.camera_node:CameraNode', 'ispace-camera', 'site', _camera,
          inputs={'world_markers': '/world_markers', 'ground_truth': '{ns}/ground_truth'},
          outputs={'image_raw': '/camera/image_raw',
                   'compressed': '/camera/image_raw/compressed'},
          work=('timer',)),
    Entry('uplink', 'ispace_delay.delay_node:DelayNode', 'ispace-delay', 'ugv', _uplink,
          inputs={'input': '/camera/image_raw{image}'},
          outputs={'output': '{ns}/nc/camera/image_raw{image}'},
          # a relay's work is taking a message in and releasing it
          work=('compressed', 'image_raw', 'timer'), in_process=_RELAY_IN_PROCESS,
          takes_name=True, managed=True),
    Entry('perception', 'ispace_perception.perception_node:PerceptionNode',
          'ispace-perception', 'ugv', _perception,
          inputs={'image': '{ns}/nc/camera/image_raw{image}'},
          outputs={'edge_map': '{ns}/edge_map', 'ugv_pose': '{ns}/ugv_pose',
                   'other_robots': '{ns}/other_robots'},
          work=('compressed', 'image_raw')),
    Entry('control', 'ispace_control.control_node:ControlNode', 'ispace-control', 'ugv',
          _control,
          inputs={'ugv_pose': '{ns}/ugv_pose', 'guidance_field': '{ns}/guidance_field',
                  'guidance_field/info': '{ns}/guidance_field/info',
                  'goal_pose': '{ns}/goal_pose', 'plan': '{ns}/plan',
                  'other_robots': '{ns}/other_robots'},
          outputs={'cmd_vel': '{ns}/nc/cmd_vel'},
          work=('ugv_pose',), managed=True),
    Entry('planner', 'ispace_planner.planner_node:PlannerNode', 'ispace-planner', 'ugv',
          _planner,
          inputs={'edge_map': '{ns}/edge_map', 'goal_pose': '{ns}/goal_pose',
                  'ugv_pose': '{ns}/ugv_pose', 'other_robots': '{ns}/other_robots'},
          outputs={'guidance_field': '{ns}/guidance_field',
                   'guidance_field/info': '{ns}/guidance_field/info',
                   'goal_reachable': '{ns}/goal_reachable', 'plan': '{ns}/plan'},
          # control runs on the newest field it has, so the solve is off the command's path:
          # in one process the planner takes its turn when no other callback is ready
          work=('edge_map',), command_path=False, managed=True),
    Entry('downlink', 'ispace_delay.delay_node:DelayNode', 'ispace-delay', 'ugv', _downlink,
          inputs={'input': '{ns}/nc/cmd_vel'}, outputs={'output': '{ns}/cmd_vel'},
          work=('cmd_vel', 'timer'), in_process=_RELAY_IN_PROCESS, takes_name=True,
          managed=True),
    Entry('lifecycle_manager', 'ispace_common.lifecycle_manager:LifecycleManagerNode',
          'ispace-lifecycle-manager', 'ugv', _lifecycle_manager, command_path=False,
          manager=True),
)


def _site_perception(s: NodeSetup) -> Parameters:
    # at the site: the camera's own raw frames, the outputs on the site's side of the uplink
    return {**_perception(s), 'transport': 'raw', 'image_topic': '/camera/image_raw',
            'output_namespace': 'site', 'edge_map_encoding': EDGE_MAP_ENCODING}


def _uplink_of(message_type: str) -> Builder:
    # Every uplink relay has the frame uplink's delay and seed: each carries one message per
    # frame, so they drop and delay alike while every frame gives a pose.
    def build(s: NodeSetup) -> Parameters:
        return _link(s, delay=s.config.uplink_delay, seed=2 * s.config.seed + 1,
                     message_type=message_type)
    return build


def _decoder(s: NodeSetup) -> Parameters:
    return {'use_sim_time': s.sim_time}


# The edge map's lossless encoding on an edge-only uplink (ispace_common.edge_msg): the
# 1-bit PNG (3.7 KB/s with the pose, bench/bench_uplink_bytes.py), decoded by OpenCV.
EDGE_MAP_ENCODING = 'png'


def _relay(name: str, message_type: str, source: str, target: str, *,
           work: tuple[str, ...] = ()) -> Entry:
    return Entry(name, 'ispace_delay.delay_node:DelayNode', 'ispace-delay', 'ugv',
                 _uplink_of(message_type), inputs={'input': source},
                 outputs={'output': target}, work=work, in_process=_RELAY_IN_PROCESS,
                 takes_name=True, managed=True)


# --edge-at-site (the paper's Sec. VII): perception at the site on the raw frames; the
# uplink carries the encoded edge map, the pose and the other robots (a relay each) instead
# of frames; at the NC edge_decoder gives back the edge map: planner and control as ever.
_EDGE_AT_SITE: tuple[Entry, ...] = (
    GRAPH[0], GRAPH[1],
    Entry('perception', 'ispace_perception.perception_node:PerceptionNode',
          'ispace-perception', 'ugv', _site_perception,
          inputs={'image': '/camera/image_raw'},
          outputs={'edge_map/compressed': '{ns}/site/edge_map/compressed',
                   'ugv_pose': '{ns}/site/ugv_pose', 'other_robots': '{ns}/site/other_robots'},
          work=('image_raw',), host='site'),
    _relay('uplink', 'sensor_msgs/msg/CompressedImage', '{ns}/site/edge_map/compressed',
           '{ns}/nc/edge_map/compressed', work=('compressed', 'timer')),
    _relay('uplink_pose', 'geometry_msgs/msg/PoseStamped', '{ns}/site/ugv_pose',
           '{ns}/ugv_pose'),
    _relay('uplink_others', 'visualization_msgs/msg/MarkerArray', '{ns}/site/other_robots',
           '{ns}/other_robots'),
    Entry('edge_decoder', 'ispace_perception.edge_decoder:EdgeDecoderNode',
          'ispace-edge-decoder', 'ugv', _decoder,
          inputs={'edge_map/compressed': '{ns}/nc/edge_map/compressed'},
          outputs={'edge_map': '{ns}/edge_map'}),
    *GRAPH[4:],
)

STAGES = tuple(entry.name for entry in GRAPH if entry.work)


def graph(*, edge_at_site: bool = False) -> tuple[Entry, ...]:
    """The entries of a run: the table, or its ``--edge-at-site`` variant."""
    return _EDGE_AT_SITE if edge_at_site else GRAPH


def entry(name: str, *, edge_at_site: bool = False) -> Entry:
    """The table's entry of a node name (in the ``--edge-at-site`` variant: :func:`graph`)."""
    return next(e for e in graph(edge_at_site=edge_at_site) if e.name == name)


def topic(node: str, role: str, *, robot: str, transport: str = 'compressed') -> str:
    """The name of a node's input or output ``role`` for ``robot`` (see :func:`entry`)."""
    return topic_name(entry(node).template(role), robot=robot, transport=transport)


def expand(robots: Sequence[str], *, edge_at_site: bool = False) -> tuple[Placed, ...]:
    """Every node of a run: the site's, the shared ones, then each robot's, in table order.

    :param edge_at_site: the ``--edge-at-site`` variant of the table (:func:`graph`).
    """
    entries = graph(edge_at_site=edge_at_site)
    site = [Placed(e, None) for e in entries if e.scope == 'site']
    shared = [Placed(e, None) for e in entries if e.scope == 'shared']
    ugv = [Placed(e, rid) for rid in robots for e in entries if e.per_robot]
    return (*site, *shared, *ugv)


def place(name: str, *, robot: str) -> Placed:
    """The node ``name`` of the graph as placed for ``robot`` (site nodes have no robot)."""
    e = entry(name)
    return Placed(e, robot if e.per_robot else None)


# The message type of every topic template of the table, of the run's own topics and of the
# nodes' diagnostics: what a bridge republishes a linked topic as (never the type a far end
# claims). The images of '{image}' and the commands depend on the run: see topic_types.
_IMAGE = 'sensor_msgs/msg/{image}'
_COMMAND = 'geometry_msgs/msg/{command}'
TOPIC_TYPES: Mapping[str, str] = {
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/world_markers': 'visualization_msgs/msg/MarkerArray',
    '{ns}/ground_truth': 'nav_msgs/msg/Odometry',
    '{ns}/cmd_vel': _COMMAND,
    '{ns}/collision': 'geometry_msgs/msg/PointStamped',
    '{ns}/collision_count': 'std_msgs/msg/UInt32',
    '{ns}/robot_collision_count': 'std_msgs/msg/UInt32',
    '/camera/image_raw': 'sensor_msgs/msg/Image',
    '/camera/image_raw/compressed': 'sensor_msgs/msg/CompressedImage',
    '/camera/image_raw{image}': _IMAGE,
    '{ns}/nc/camera/image_raw{image}': _IMAGE,
    '{ns}/edge_map': 'nav_msgs/msg/OccupancyGrid',
    '{ns}/ugv_pose': 'geometry_msgs/msg/PoseStamped',
    '{ns}/other_robots': 'visualization_msgs/msg/MarkerArray',
    '{ns}/nc/cmd_vel': _COMMAND,
    '{ns}/guidance_field': 'sensor_msgs/msg/Image',
    '{ns}/guidance_field/info': 'nav_msgs/msg/MapMetaData',
    '{ns}/goal_pose': 'geometry_msgs/msg/PoseStamped',
    '{ns}/goal_reachable': 'std_msgs/msg/Bool',
    '{ns}/plan': 'nav_msgs/msg/Path',
    '{ns}/overlay': 'sensor_msgs/msg/Image',
    '{ns}/site/edge_map/compressed': 'sensor_msgs/msg/CompressedImage',
    '{ns}/nc/edge_map/compressed': 'sensor_msgs/msg/CompressedImage',
    '{ns}/site/ugv_pose': 'geometry_msgs/msg/PoseStamped',
    '{ns}/site/other_robots': 'visualization_msgs/msg/MarkerArray',
    '{ns}/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}


def topic_types(robot: str, *, transport: str = 'compressed',
                stamped: bool = False) -> dict[str, str]:
    """Every topic of ``robot``'s run (site topics too) -> its message type.

    :param transport: what the uplink carries (the relayed image's type).
    :param stamped: commands are TwistStamped (else Twist).
    """
    image = 'CompressedImage' if IMAGE_SUFFIX[transport] else 'Image'
    command = 'TwistStamped' if stamped else 'Twist'
    return {topic_name(t, robot=robot, transport=transport): v.format(image=image,
                                                                     command=command)
            for t, v in TOPIC_TYPES.items()}
