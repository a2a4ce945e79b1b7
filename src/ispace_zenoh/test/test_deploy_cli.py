"""``ispace site`` and ``ispace nc`` on loopback: the robot moves toward its goal.

Two ROS domains of this machine, TLS on 127.0.0.1 between their bridges.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
from ispace_zenoh.certs import make_set, write_set
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

ISPACE = str(Path(sys.executable).parent / 'ispace')
START, GOAL = (0.45, 0.45), (3.5, 2.55)  # the default world's
DEADLINE = 90.0  # [s] for the robot to come 0.3 m closer to its goal


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


def test_site_and_nc_on_two_domains_move_the_robot_toward_its_goal(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')  # as the nodes have it
    certs = tmp_path / 'certs'
    write_set(certs, make_set('lab', 'nc', ['127.0.0.1']))
    base = 150 + os.getpid() % 40
    site_domain, nc_domain = base, base + 41
    port = _free_port()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    common = ['--certs', str(certs), '--site', 'lab', '--delay', '0.2']
    procs = []
    try:
        with open(tmp_path / 'nc.out', 'w') as fh:
            procs.append(subprocess.Popen(
                [ISPACE, 'nc', '--listen', f'tls/127.0.0.1:{port}', *common,
                 '--domain-id', str(nc_domain), '--logs', str(tmp_path / 'nc')],
                env=env, stdout=fh, stderr=subprocess.STDOUT))
        with open(tmp_path / 'site.out', 'w') as fh:
            procs.append(subprocess.Popen(
                [ISPACE, 'site', '--connect', f'tls/127.0.0.1:{port}', *common,
                 '--domain-id', str(site_domain), '--logs', str(tmp_path / 'site')],
                env=env, stdout=fh, stderr=subprocess.STDOUT))
        context = Context()
        rclpy.init(args=[], context=context, domain_id=site_domain)
        try:
            node = rclpy.create_node('watch', context=context)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            closest = [math.dist(START, GOAL)]

            def on_truth(msg: Odometry) -> None:
                p = msg.pose.pose.position
                closest[0] = min(closest[0], math.dist((p.x, p.y), GOAL))

            node.create_subscription(Odometry, '/ugv0/ground_truth', on_truth, 10)
            deadline = time.monotonic() + DEADLINE
            while (closest[0] > math.dist(START, GOAL) - 0.3 and time.monotonic() < deadline
                   and all(p.poll() is None for p in procs)):
                executor.spin_once(timeout_sec=0.1)
            node.destroy_node()
        finally:
            rclpy.shutdown(context=context)
        outs = {n: (tmp_path / f'{n}.out').read_text() for n in ('nc', 'site')}
        assert all(p.poll() is None for p in procs), outs
        assert closest[0] <= math.dist(START, GOAL) - 0.3, (closest[0], outs)
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
    assert [p.returncode for p in procs] == [0, 0], outs
