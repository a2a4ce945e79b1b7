"""The ``ispace`` command-line tool: run, snapshot, worlds, record, replay, bag, experiment.

Exit status: 0 on success, 1 when the run did not reach its aim, 2 on a usage or
configuration error (with a message on standard error).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from ispace_common.image_codec import write_image_file
from ispace_common.params import ParameterError
from ispace_sim.world import SCENARIO_NAMES, WORLD_NAMES, WorldError, load_world

from ispace_bringup import gsm_tune
from ispace_bringup.bag import BagError
from ispace_bringup.bag_cli import add_commands
from ispace_bringup.experiment_cli import add_experiment_command
from ispace_bringup.nc import NC_NAMES
from ispace_bringup.outputs import OutputExistsError, check_output_folder
from ispace_bringup.signals import exit_status, received_signal, stop_on_signals


def _snapshot(args: argparse.Namespace) -> int:
    """Start the simulator and the camera on a world; save one overhead frame."""
    import rclpy
    from ispace_camera.camera_node import CameraNode
    from ispace_common.conversions import image_to_array
    from ispace_common.qos import SENSOR_QOS
    from ispace_common.testing import spin_until
    from ispace_sim.sim_node import SimNode
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Image

    load_world(args.world)  # a bad world file: exit 2 (main) before the folder is looked at
    try:
        out = check_output_folder(args.out, overwrite=args.overwrite)
    except OutputExistsError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    _set_discovery(args.visible)
    context = Context()
    rclpy.init(args=[], context=context, domain_id=args.domain_id)
    executor = SingleThreadedExecutor(context=context)
    nodes = []
    try:
        sim = SimNode(context=context, parameter_overrides=[
            Parameter('world', value=args.world), Parameter('real_time_factor', value=0.0)])
        camera = CameraNode(context=context, parameter_overrides=[
            Parameter('use_sim_time', value=True)])
        nodes = [sim, camera]
        frames: list[Image] = []
        viewer = rclpy.create_node('snapshot_viewer', context=context)
        nodes.append(viewer)
        viewer.create_subscription(Image, 'camera/image_raw', frames.append, SENSOR_QOS)
        for node in nodes:
            executor.add_node(node)
        t0 = time.monotonic()
        if not spin_until(executor, lambda: bool(frames), timeout=30.0):
            print('error: no camera frame within 30 s', file=sys.stderr)
            return 1
        out.mkdir(parents=True, exist_ok=True)
        path = out / 'overhead.png'
        write_image_file(path, image_to_array(frames[-1], 'bgr8'))
        print(f'world {sim.world.name}: {len(sim.world.obstacles)} obstacles, '
              f'{len(sim.world.robots)} robot(s); first frame after '
              f'{time.monotonic() - t0:.2f} s wall, {sim.sim.time:.2f} s sim')
        print(f'wrote {path}')
        return 0
    except (ParameterError, WorldError, OSError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    finally:
        executor.shutdown()
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.shutdown(context=context)


def _set_discovery(visible: bool) -> None:
    """Keep a one-process run deaf and mute to the network unless it should be seen.

    rmw reads the variable at ``rclpy.init``; OFF means two runs on one machine never
    hear each other, LOCALHOST lets a viewer on this machine (Foxglove, rqt) subscribe.
    """
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST' if visible else 'OFF'


def _worlds(args: argparse.Namespace) -> int:
    """List the packaged worlds."""
    for name in WORLD_NAMES + SCENARIO_NAMES:
        w = load_world(name)
        robots = ', '.join(f'{r.id} at ({r.start[0]:.2f}, {r.start[1]:.2f})' for r in w.robots)
        print(f'{name:10s} {w.width:.1f} x {w.height:.1f} m, {len(w.obstacles):2d} obstacles, '
              f'{robots}')
    return 0


def _run(args: argparse.Namespace) -> int:
    """Run the whole loop on a world; print the summary (JSON last with --json)."""
    from ispace_bringup.params_file import ParamsFileError
    from ispace_bringup.system import RunConfig, RunError, run

    up = args.uplink_delay if args.uplink_delay is not None else args.delay / 2
    down = args.downlink_delay if args.downlink_delay is not None else args.delay / 2
    for name, value in (('--delay', args.delay), ('--uplink-delay', up),
                        ('--downlink-delay', down), ('--jitter', args.jitter),
                        ('--time-limit', args.time_limit),
                        ('--command-latency', args.command_latency or 0.0),
                        ('--camera-noise', args.camera_noise),
                        ('--start-jitter', args.start_jitter)):
        if not (value >= 0.0):
            print(f'error: {name} must be at least 0, got {value}', file=sys.stderr)
            return 2
    if args.respawn and not args.processes:
        print('error: --respawn needs --processes (it starts node processes again)',
              file=sys.stderr)
        return 2
    if not 0.0 <= args.loss <= 1.0:
        print(f'error: --loss must be in [0, 1], got {args.loss}', file=sys.stderr)
        return 2
    config = RunConfig(
        world=args.world, goal=tuple(args.goal) if args.goal else None,
        start=tuple(args.start) if args.start else None, uplink_delay=up, downlink_delay=down,
        jitter=args.jitter, loss=args.loss, compensation=args.compensation,
        params_file=Path(args.params) if args.params else None, realtime=args.realtime,
        processes=args.processes, time_limit=args.time_limit, seed=args.seed,
        out=Path(args.out), camera_rate=args.camera_rate, goal_tolerance=args.goal_tolerance,
        transport=args.transport, record=Path(args.record) if args.record else None,
        command_latency=args.command_latency, overwrite=args.overwrite,
        respawn=args.respawn, camera_noise=args.camera_noise, start_jitter=args.start_jitter,
        nc=args.nc, sensing_radius=args.sensing_radius, cameras=args.cameras)
    log = (lambda s: print(s, file=sys.stderr)) if args.json else print
    try:
        # SIGINT/SIGTERM end the run between two steps: results and bag are written.
        with stop_on_signals():
            summary = run(config, log=log)
            signum = received_signal()
    except (RunError, ParamsFileError, ParameterError, WorldError, BagError, OSError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(summary))
    else:
        keys = ['reached', 'reason', 'total_time_s', 'mean_error_cm', 'max_error_cm',
                'collisions', 'frames', 'commands', 'dropped_uplink', 'dropped_downlink',
                'latency_ms', 'out']
        if len(summary['robots']) > 1:
            keys[1:1] = ['arrived', 'makespan_s', 'min_robot_distance_cm', 'robot_collisions',
                         'obstacle_collisions', 'stalls']
        for key in keys:
            print(f'{key:18s} {summary.get(key)}')
        out = summary['out']
        print(f'{"pictures":18s} {out}/overlay.png {out}/error.png {out}/overhead.png')
    if signum is not None:
        print(f'interrupted by signal {signum}', file=sys.stderr)
        return exit_status(signum)
    return 0 if summary['reached'] else 1


def build_parser() -> argparse.ArgumentParser:
    """The parser of every ``ispace`` command."""
    parser = argparse.ArgumentParser(prog='ispace', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)
    demo = sub.add_parser('snapshot', help='start sim and camera, save one overhead frame')
    demo.add_argument('--world', default='default', help='world name or YAML path')
    demo.add_argument('--out', default='results/snapshot', help='output folder')
    demo.add_argument('--overwrite', action='store_true',
                      help='write into an output folder that is not empty')
    demo.add_argument('--domain-id', type=int, default=int(os.environ.get('ROS_DOMAIN_ID', 0)),
                      help='ROS domain id (0-232; default $ROS_DOMAIN_ID or 0)')
    demo.add_argument('--visible', action='store_true',
                      help='let other processes on this machine see the topics')
    demo.set_defaults(func=_snapshot)
    runp = sub.add_parser('run', help='drive a UGV to a goal through the whole loop')
    runp.add_argument('--world', default='default', help='world name or YAML path')
    runp.add_argument('--goal', nargs=2, type=float, metavar=('X', 'Y'),
                      help="goal [m] (default: the world file's)")
    runp.add_argument('--start', nargs=3, type=float, metavar=('X', 'Y', 'THETA'),
                      help="start pose [m, m, rad] (default: the world file's)")
    runp.add_argument('--delay', type=float, default=0.0,
                      help='total loop delay [s], split evenly between uplink and downlink')
    runp.add_argument('--uplink-delay', type=float, help='camera -> NC delay [s]')
    runp.add_argument('--downlink-delay', type=float, help='NC -> robot delay [s]')
    runp.add_argument('--jitter', type=float, default=0.0, help='delay jitter on each link [s]')
    runp.add_argument('--loss', type=float, default=0.0, help='loss probability on each link')
    runp.add_argument('--nc', choices=NC_NAMES, default='ispace',
                      help="the network controller: this project's (ispace), the paper's "
                           '(paper) or its Sec. V baseline (baseline); a preset of node '
                           'parameters that --params may change')
    runp.add_argument('--compensation', choices=('none', 'gsm', 'predictor'),
                      help="delay compensation (default: the controller's)")
    runp.add_argument('--params', help='ROS 2 parameter YAML for any node')
    runp.add_argument('--realtime', action='store_true',
                      help='pace the sim to the wall clock (--processes always is)')
    runp.add_argument('--processes', action='store_true',
                      help='every node in its own process, over DDS (paced to the wall clock)')
    runp.add_argument('--respawn', action='store_true',
                      help='with --processes: start a node that dies again (not the sim)')
    runp.add_argument('--time-limit', type=float, default=60.0, help='[s] of sim time')
    runp.add_argument('--seed', type=int, default=0, help='seed of noise and link models')
    runp.add_argument('--out', default='results/run', help='results folder')
    runp.add_argument('--overwrite', action='store_true',
                      help='write into a results folder that is not empty')
    runp.add_argument('--json', action='store_true',
                      help='print the summary as one JSON object on the last line')
    runp.add_argument('--camera-rate', type=float, default=5.0, help='camera frames per s')
    runp.add_argument('--goal-tolerance', type=float, default=0.10,
                      help='arrival radius of the evaluation [m]')
    runp.add_argument('--transport', choices=('compressed', 'raw'), default='compressed',
                      help="what the uplink carries: JPEG (the paper's ~6 KB) or raw bgr8")
    runp.add_argument('--record', help='also record every topic to this rosbag2 (MCAP)')
    runp.add_argument('--command-latency', type=float,
                      help='the robot acts on each command at its frame capture time + S '
                           "(playout buffer; default: the links' worst delay + 0.05 s)")
    runp.add_argument('--camera-noise', type=float, default=0.0, metavar='STD',
                      help='camera sensor noise, Gaussian std [grey levels] (seeded by '
                           '--seed; the Case 5 noise: 4; default 0)')
    runp.add_argument('--start-jitter', type=float, default=0.0, metavar='M',
                      help='move the start by up to M [m], uniform in a disc drawn from '
                           '--seed (default 0); every robot by a stream of its own')
    runp.add_argument('--sensing-radius', type=float, default=0.0, metavar='R',
                      help='each NC keeps only the other robots within R [m] of its own in '
                           'its edge map (nearest-neighbour awareness; default 0: all)')
    runp.add_argument('--cameras', metavar='KxL',
                      help="an array of K x L overhead cameras whose edge maps are OR-ed "
                           "(default: the world's cameras, else one camera)")
    runp.set_defaults(func=_run)
    worlds = sub.add_parser('worlds', help='list the packaged worlds')
    worlds.set_defaults(func=_worlds)
    add_commands(sub)
    tune = sub.add_parser('gsm-tune', help="tune the GSM gain table on the paper NC's loop")
    gsm_tune.add_arguments(tune)
    tune.set_defaults(func=gsm_tune.run)
    add_experiment_command(sub)
    return parser


def main(argv: list[str] | None = None) -> None:
    """Run one ``ispace`` command and exit with its status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        sys.exit(args.func(args))
    except WorldError as exc:
        print(f'error: {exc}', file=sys.stderr)
        sys.exit(2)
