"""The ``ispace`` command-line tool: run, snapshot, worlds, record, replay, bag, experiment.

``snapshot``, ``run`` and ``worlds`` are this package's; the others come from the entry
points of :data:`~ispace_bringup.live_cli.COMMANDS_GROUP` of their own packages
(``ispace record``, ``replay``, ``bag``: ``ispace_bag``; ``ispace experiment``,
``gsm-tune``: ``ispace_experiments``; ``ispace console``, ``ispace foxglove``, ...).

Exit status: 0 on success, 1 when the run did not reach its aim, 2 on a usage or
configuration error (with a message on standard error).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from ispace_bag.bag import BagError
from ispace_common.image_codec import write_image_file
from ispace_common.params import ParameterError
from ispace_common.signals import exit_status, received_signal, stop_on_signals
from ispace_sim.world import SCENARIO_NAMES, WORLD_NAMES, WorldError, load_world

from ispace_bringup.live_cli import add_loop_arguments, add_plugin_commands, loop_config
from ispace_bringup.outputs import OutputExistsError, check_output_folder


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
    from ispace_bringup.system import RunError, run

    if args.respawn and not (args.processes or args.split):
        print('error: --respawn needs --processes (it starts node processes again)',
              file=sys.stderr)
        return 2
    try:
        config = loop_config(args)
    except RunError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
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
    add_loop_arguments(runp)
    runp.set_defaults(func=_run)
    worlds = sub.add_parser('worlds', help='list the packaged worlds')
    worlds.set_defaults(func=_worlds)
    # record, replay, bag (ispace_bag); experiment, gsm-tune (ispace_experiments); console,
    # foxglove, certs, site, nc: each from its own package
    add_plugin_commands(sub)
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
