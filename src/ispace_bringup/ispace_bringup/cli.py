"""The ``ispace`` command-line tool: ``ispace demo``, ``ispace worlds``.

Exit status: 0 on success, 1 when the run did not reach its aim, 2 on a usage or
configuration error (with a message on standard error).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import cv2
from ispace_common.params import ParameterError
from ispace_sim.world import WORLD_NAMES, WorldError, load_world

from ispace_bringup.bag_cli import add_commands


def _demo(args: argparse.Namespace) -> int:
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

    _set_discovery(args.visible)
    context = Context()
    rclpy.init(context=context, domain_id=args.domain_id)
    executor = SingleThreadedExecutor(context=context)
    nodes = []
    try:
        sim = SimNode(context=context, parameter_overrides=[
            Parameter('world', value=args.world), Parameter('real_time_factor', value=0.0)])
        camera = CameraNode(context=context, parameter_overrides=[
            Parameter('use_sim_time', value=True)])
        nodes = [sim, camera]
        frames: list[Image] = []
        viewer = rclpy.create_node('demo_viewer', context=context)
        nodes.append(viewer)
        viewer.create_subscription(Image, 'camera/image_raw', frames.append, SENSOR_QOS)
        for node in nodes:
            executor.add_node(node)
        t0 = time.monotonic()
        if not spin_until(executor, lambda: bool(frames), timeout=30.0):
            print('error: no camera frame within 30 s', file=sys.stderr)
            return 1
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        path = out / 'overhead.png'
        cv2.imwrite(str(path), image_to_array(frames[-1], 'bgr8'))
        print(f'world {sim.world.name}: {len(sim.world.obstacles)} obstacles, '
              f'{len(sim.world.robots)} robot(s); first frame after '
              f'{time.monotonic() - t0:.2f} s wall, {sim.sim.time:.2f} s sim')
        print(f'wrote {path}')
        return 0
    except (ParameterError, WorldError) as exc:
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
    for name in WORLD_NAMES:
        w = load_world(name)
        robots = ', '.join(f'{r.id} at ({r.start[0]:.2f}, {r.start[1]:.2f})' for r in w.robots)
        print(f'{name:10s} {w.width:.1f} x {w.height:.1f} m, {len(w.obstacles):2d} obstacles, '
              f'{robots}')
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='ispace', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)
    demo = sub.add_parser('demo', help='start sim and camera, save one overhead frame')
    demo.add_argument('--world', default='default', help='world name or YAML path')
    demo.add_argument('--out', default='results/demo', help='output folder')
    demo.add_argument('--domain-id', type=int, default=int(os.environ.get('ROS_DOMAIN_ID', 0)),
                      help='ROS domain id (0-232; default $ROS_DOMAIN_ID or 0)')
    demo.add_argument('--visible', action='store_true',
                      help='let other processes on this machine see the topics')
    demo.set_defaults(func=_demo)
    worlds = sub.add_parser('worlds', help='list the packaged worlds')
    worlds.set_defaults(func=_worlds)
    add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        sys.exit(args.func(args))
    except WorldError as exc:
        print(f'error: {exc}', file=sys.stderr)
        sys.exit(2)
