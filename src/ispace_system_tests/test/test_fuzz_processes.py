"""Black box: byte-level garbage on the real topics of the node processes; all survive.

``ispace-sim``, ``ispace-perception``, ``ispace-planner``, ``ispace-control`` and
``ispace-delay`` run as processes (each in a namespace of its own, so that one's output is
not another's input) on a private ROS domain. Every subscribed topic gets the byte-level
cases of a valid message; then each process must be alive and answer a valid input with
its normal output, control must never have sent a non-finite or over-limit command, and
each must count and log what it refuses.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, Twist
from ispace_common.conversions import (
    array_to_image,
    array_to_occupancy_grid,
    field_to_image,
    make_map_info,
    make_pose_stamped,
)
from ispace_common.fuzzing import byte_cases
from ispace_common.processes import stop_processes
from ispace_common.qos import COMMAND_QOS, EVENT_QOS, LATCHED_QOS, SENSOR_QOS
from ispace_common.testing import spin_for, spin_until
from nav_msgs.msg import MapMetaData, OccupancyGrid, Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import Header

pytestmark = pytest.mark.host

N_CASES = 300  # per topic
H, W, RES = 30, 40, 0.1
V_MAX, W_MAX = 0.45, 3.0

# (script, node name, namespace, parameters)
PROCESSES = (
    ('ispace-sim', 'sim', '', {'world': 'default'}),
    ('ispace-perception', 'perception', 'p', {'stats_period': 0.0}),
    ('ispace-planner', 'planner', 'q', {}),
    ('ispace-control', 'control', 'c', {'max_linear_speed': V_MAX,
                                        'max_angular_speed': W_MAX,
                                        'compensation': 'none'}),
    ('ispace-delay', 'delay', 'd', {'message_type': 'geometry_msgs/msg/Twist'}),
)


def _start(tmp: Path, env: dict[str, str]) -> dict[str, subprocess.Popen[bytes]]:
    procs = {}
    for script, name, ns, params in PROCESSES:
        fqn = f'/{ns}/{name}' if ns else f'/{name}'
        file = tmp / f'{name}.yaml'
        file.write_text(yaml.safe_dump({fqn: {'ros__parameters': params}}))
        cmd = [str(Path(sys.executable).parent / script), '--ros-args', '-r', f'__node:={name}',
               '--params-file', str(file)]
        if ns:
            cmd += ['-r', f'__ns:=/{ns}']
        with open(tmp / f'{name}.log', 'w') as log:
            procs[name] = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT)
    return procs


def _header(sec: int = 0, frame: str = 'map') -> Header:
    header = Header(frame_id=frame)
    header.stamp.sec = sec
    return header


def _frame() -> np.ndarray:
    bgr = np.full((H, W, 3), 200, np.uint8)
    bgr[10:20, 25:28] = 30
    return bgr


def _grid(sec: int, wall: int = 20) -> OccupancyGrid:
    cells = np.zeros((H, W), np.int8)
    cells[5:25, wall] = 100
    return array_to_occupancy_grid(cells, RES, header=_header(sec), stamp=_header(sec).stamp)


def _twist(v: float = 0.3, omega: float = 0.5) -> Twist:
    twist = Twist()
    twist.linear.x, twist.angular.z = v, omega
    return twist


def _field() -> Image:
    return field_to_image(np.ones((H, W), np.float32), np.zeros((H, W), np.float32),
                          header=_header())


def test_every_process_survives_garbage_on_its_topics(tmp_path: Path, monkeypatch) -> None:
    domain = 120 + (os.getpid() % 25)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    procs = _start(tmp_path, dict(os.environ, RCUTILS_LOGGING_BUFFERED_STREAM='0'))
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('fuzzer', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        now = node.get_clock().now
        # (topic, type, QoS, a valid message): every subscription of every process
        targets = [
            ('/ugv0/cmd_vel', Twist, COMMAND_QOS, _twist()),
            ('/p/nc/camera/image_raw', Image, SENSOR_QOS,
             array_to_image(_frame(), 'bgr8', header=_header(7, 'camera'))),
            ('/q/edge_map', OccupancyGrid, LATCHED_QOS, _grid(7)),
            ('/q/goal_pose', PoseStamped, EVENT_QOS, make_pose_stamped(3.5, 1.5, 0, _header())),
            ('/q/ugv_pose', PoseStamped, SENSOR_QOS, make_pose_stamped(0.5, 1.5, 0, _header())),
            ('/c/ugv_pose', PoseStamped, SENSOR_QOS,
             make_pose_stamped(1.0, 1.5, 0.0, Header(frame_id='map', stamp=now().to_msg()))),
            ('/c/guidance_field', Image, LATCHED_QOS, _field()),
            ('/c/guidance_field/info', MapMetaData, LATCHED_QOS, make_map_info(H, W, RES)),
            ('/c/goal_pose', PoseStamped, EVENT_QOS, make_pose_stamped(3.8, 1.5, 0, _header())),
            ('/d/input', Twist, COMMAND_QOS, _twist()),
        ]
        pubs = {topic: node.create_publisher(kind, topic, qos)
                for topic, kind, qos, _ in targets}
        commands: list[Twist] = []
        node.create_subscription(Twist, '/c/nc/cmd_vel', commands.append, COMMAND_QOS)
        assert spin_until(executor, lambda: all(p.get_subscription_count() > 0
                                                for p in pubs.values()), 60.0), \
            {t: p.get_subscription_count() for t, p in pubs.items()}
        sent = 0
        for seed, (topic, _, _, base) in enumerate(targets):
            for _, raw in byte_cases(serialize_message(base), N_CASES, seed=60 + seed):
                try:
                    pubs[topic].publish(raw)
                    sent += 1
                except _rclpy.RCLError:  # more bytes than a bounded type holds: not sent
                    pass
                time.sleep(0.0005)  # paced: the sensor-data queues (depth 5) keep up
        assert sent > len(targets) * N_CASES // 2
        spin_for(executor, 1.0)
        dead = {name: p.poll() for name, p in procs.items() if p.poll() is not None}
        assert not dead, (dead, {n: (tmp_path / f'{n}.log').read_text()[-1500:] for n in dead})

        # Each still works: a valid input gives its normal output.
        got: dict[str, list] = {'odom': [], 'edge': [], 'field': [], 'relayed': []}
        node.create_subscription(Odometry, '/ugv0/ground_truth', got['odom'].append, 10)
        node.create_subscription(OccupancyGrid, '/p/edge_map', got['edge'].append, LATCHED_QOS)
        node.create_subscription(Image, '/q/guidance_field', got['field'].append, LATCHED_QOS)
        node.create_subscription(Twist, '/d/output', got['relayed'].append, COMMAND_QOS)
        pubs['/q/edge_map'].publish(_grid(99, wall=15))  # a new map: not skipped
        pubs['/c/guidance_field'].publish(_field())
        pubs['/c/guidance_field/info'].publish(make_map_info(H, W, RES))
        pubs['/c/goal_pose'].publish(make_pose_stamped(3.8, 1.5, 0.0, _header()))
        go = _twist(0.3, 0.0)
        deadline = time.monotonic() + 20.0
        checks = {
            'sim': lambda: any(o.twist.twist.linear.x > 0.05 for o in got['odom']),
            'perception': lambda: any(m.header.stamp.sec == 99 for m in got['edge']),
            'planner': lambda: any(f.header.stamp.sec == 99 for f in got['field']),
            'control': lambda: any(c.linear.x > 0.1 for c in commands[-5:]),
            'delay': lambda: any(r.linear.x == 0.3 for r in got['relayed']),
        }
        while not all(c() for c in checks.values()) and time.monotonic() < deadline:
            pubs['/ugv0/cmd_vel'].publish(go)
            pubs['/d/input'].publish(go)
            pubs['/p/nc/camera/image_raw'].publish(
                array_to_image(_frame(), 'bgr8', header=_header(99, 'camera')))
            pubs['/q/goal_pose'].publish(make_pose_stamped(3.5, 2.5, 0.0, _header()))
            pubs['/c/ugv_pose'].publish(make_pose_stamped(
                1.0, 1.5, 0.0, Header(frame_id='map', stamp=now().to_msg())))
            spin_for(executor, 0.1)
        assert all(c() for c in checks.values()), {n: c() for n, c in checks.items()}
        assert all(p.poll() is None for p in procs.values())
        for cmd in commands:
            v, w = cmd.linear.x, cmd.angular.z
            assert math.isfinite(v) and math.isfinite(w) and abs(v) <= V_MAX \
                and abs(w) <= W_MAX, (v, w)

        # Each counts what it refuses on its diagnostics. On a loaded machine a full queue
        # may have dropped every refusable case above, so one known-bad message per node
        # is sent until its count shows.
        rejected: dict[str, int] = {}

        def on_diagnostics(msg: DiagnosticArray) -> None:
            for status in msg.status:
                for kv in status.values:
                    if kv.key == 'rejected':
                        rejected[status.name] = int(kv.value)

        # every node's, whatever its namespace, on the one topic
        node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
        bad_image = array_to_image(_frame(), 'bgr8', header=_header(100, 'camera'))
        bad_image.step = 7  # step * height != len(data)
        bad_grid = _grid(100)
        bad_grid.info.resolution = math.nan
        bad = [('/ugv0/cmd_vel', _twist(math.nan, 0.0)), ('/p/nc/camera/image_raw', bad_image),
               ('/q/edge_map', bad_grid)]
        names = ('/sim', '/p/perception', '/q/planner', '/c/control')
        deadline = time.monotonic() + 20.0
        while not all(rejected.get(n, 0) > 0 for n in names) and time.monotonic() < deadline:
            for topic, msg in bad:
                pubs[topic].publish(msg)
            pubs['/c/ugv_pose'].publish(make_pose_stamped(
                math.nan, 1.5, 0.0, Header(frame_id='map', stamp=now().to_msg())))
            spin_for(executor, 0.2)
        assert all(rejected.get(n, 0) > 0 for n in names), rejected
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
        stop_processes(list(procs.values()), sig=signal.SIGINT, timeout=10.0)
    # and each logged refusals (the relay passes bytes on untouched)
    for name in ('sim', 'perception', 'planner', 'control'):
        assert ' refused: ' in (tmp_path / f'{name}.log').read_text(), name
