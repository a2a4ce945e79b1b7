"""``ispace site`` and ``ispace nc`` on loopback: who can move the robot.

Each side is the shipped command on a ROS domain of its own, TLS on 127.0.0.1 between their
bridges, with the certificates of one ``ispace certs`` deployment (sites ``lab`` and
``intruder``, NC ``nc``). The site's own certificate moves both robots of a two-robot world
toward their goals, each side's nodes in process groups (the positive control); a site
presenting another certificate of the same CA under lab's keys, and a listener holding lab's
certificate posing as the NC, move it 0 cm in 20 s.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

import pytest
import rclpy
import yaml
from ispace_common.calibration import Calibration, write_calibration_file
from ispace_sim.world import load_world, world_path
from ispace_zenoh.certs import make_deployment, write_deployment
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

pytestmark = pytest.mark.host

ISPACE = str(Path(sys.executable).parent / 'ispace')
START, GOAL = (0.45, 0.45), (3.5, 2.55)  # the default world's
DEADLINE = 120.0  # [s] for the robot to come 0.3 m closer to its goal (a busy machine)
START_WAIT = 90.0  # [s] for the site's simulator to publish (a busy machine)
REFUSED_WINDOW = 20.0  # [s] of a running site in which a refused NC moves it 0 cm
STILL = 0.005  # [m]: the simulator's robot at rest moves less than this


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope='module')
def deployment(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp('certs')
    write_deployment(out, make_deployment(['lab', 'intruder'], ['nc'], hosts=['127.0.0.1']))
    return out


class Side:
    """A started ``ispace site`` or ``ispace nc`` and its output file."""

    def __init__(self, tmp: Path, name: str, argv: list[str], domain: int) -> None:
        self.out = tmp / f'{name}.out'
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
        link = [] if '--jitter' in argv else ['--delay', '0.2']
        with open(self.out, 'w') as fh:
            self.proc = subprocess.Popen(
                [ISPACE, *argv, *link, '--domain-id', str(domain), '--logs',
                 str(tmp / name)], env=env, stdout=fh, stderr=subprocess.STDOUT)

    def text(self) -> str:
        return self.out.read_text()[-3000:]

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait()


@pytest.fixture(autouse=True)
def _localhost_discovery(monkeypatch: pytest.MonkeyPatch) -> None:
    """The watch hears the site's processes as they hear each other (not OFF, as others)."""
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


class Watch:
    """The robots' ground truth on a site's domain: how far each came toward its goal.

    :param goals: each robot's goal [m] (default: the default world's one robot).
    """

    def __init__(self, domain: int, goals: dict[str, tuple[float, float]] | None = None
                 ) -> None:
        self.context = Context()
        rclpy.init(args=[], context=self.context, domain_id=domain)
        self.node = rclpy.create_node('watch', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.goals = goals or {'ugv0': GOAL}
        self.starts: dict[str, tuple[float, float]] = {}
        self.gained = dict.fromkeys(self.goals, 0.0)  # [m] closer to its goal than at first
        self.farthest = 0.0  # [m] from its first seen position (the first robot)
        for rid in self.goals:
            self.node.create_subscription(Odometry, f'/{rid}/ground_truth',
                                          lambda m, rid=rid: self._on_truth(rid, m), 10)

    @property
    def first(self) -> tuple[float, float] | None:
        """Where the first robot was first seen."""
        return self.starts.get(next(iter(self.goals)))

    def _on_truth(self, robot: str, msg: Odometry) -> None:
        p = (msg.pose.pose.position.x, msg.pose.pose.position.y)
        first = self.starts.setdefault(robot, p)
        goal = self.goals[robot]
        self.gained[robot] = max(self.gained[robot],
                                 math.dist(first, goal) - math.dist(p, goal))
        if robot == next(iter(self.goals)):
            self.farthest = max(self.farthest, math.dist(p, first))

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@contextmanager
def _pair(tmp: Path, nc_args: list[str], site_args: list[str], base: int,
          codes: tuple[int, int] = (0, 0),
          goals: dict[str, tuple[float, float]] | None = None
          ) -> Iterator[tuple[Side, Side, Watch]]:
    """An NC and a site (domains ``base + 41`` and ``base``) and a watch on the site's."""
    port = _free_port()
    sides = [Side(tmp, 'nc', ['nc', '--listen', f'tls/127.0.0.1:{port}', '--site', 'lab',
                              *nc_args], base + 41),
             Side(tmp, 'site', ['site', '--connect', f'tls/127.0.0.1:{port}', '--site', 'lab',
                                *site_args], base)]
    watch = Watch(base, goals)
    try:
        yield sides[0], sides[1], watch
    finally:
        watch.close()
        got = tuple(s.stop() for s in sides)
        assert got == codes, {s.out.name: s.text() for s in sides}


def _base() -> int:
    return 150 + os.getpid() % 40


LINK = ['--uplink-delay', '0.15', '--downlink-delay', '0.1', '--jitter', '0.02', '--loss',
        '0.05']  # the link options of ispace run, the same on both ends


def test_the_site_s_own_certificate_moves_every_robot_toward_its_goal(
        tmp_path: Path, deployment: Path) -> None:
    world = load_world('crossing')
    goals = {r.id: (r.goal[0], r.goal[1]) for r in world.robots if r.goal is not None}
    assert len(goals) == 2
    figures = tmp_path / 'figures'
    common = [*LINK, '--world', 'crossing', '--groups', 'robot']
    with _pair(tmp_path, ['--certs', str(deployment / 'nc'), *common],
               ['--certs', str(deployment / 'lab'), *common, '--out', str(figures)],
               _base(), goals=goals) as (nc, site, watch):
        deadline = time.monotonic() + DEADLINE
        while (min(watch.gained.values()) < 0.3 and time.monotonic() < deadline
               and nc.proc.poll() is None and site.proc.poll() is None):
            watch.spin(0.2)
        assert nc.proc.poll() is None and site.proc.poll() is None, (nc.text(), site.text())
        assert min(watch.gained.values()) >= 0.3, (watch.gained, nc.text(), site.text())
    # the NC's nodes of each robot in one process, the site's in another
    assert 'nodes in 2 process(es)' in nc.text() and 'nodes in 1 process(es)' in site.text()
    # the site's figures, written when it stopped, from its ground truth
    summary = json.loads((figures / 'summary.json').read_text())
    for rid, goal in goals.items():
        robot = summary['robots'][rid]
        assert robot['path_length_m'] >= 0.25 and robot['samples'] > 10, robot
        start = watch.starts[rid]
        assert robot['distance_to_goal_m'] <= math.dist(start, goal) - 0.25, robot
    assert (figures / 'trajectory.csv').read_text().startswith('robot,t,x,y,theta')


def test_ends_with_other_link_settings_refuse_to_run_and_say_where_they_differ(
        tmp_path: Path, deployment: Path) -> None:
    with _pair(tmp_path, ['--certs', str(deployment / 'nc'), '--jitter', '0.1'],
               ['--certs', str(deployment / 'lab'), '--jitter', '0.0'], _base() + 2,
               codes=(2, 2)) as (nc, site, _):
        deadline = time.monotonic() + START_WAIT
        while (nc.proc.poll() is None or site.proc.poll() is None) and \
                time.monotonic() < deadline:
            time.sleep(0.2)
    assert 'uplink jitter: here 0.0, there 0.1' in site.text(), site.text()
    assert 'downlink jitter: here 0.1, there 0.0' in nc.text(), nc.text()


def test_another_name_of_the_ca_and_the_site_s_certificate_as_a_listener_move_it_0_cm(
        tmp_path: Path, deployment: Path) -> None:
    # Both attacks at once (two pairs on four domains), each watched for 20 s of a running
    # site: an intruder site under lab's keys at the real NC; the real site dialling a
    # listener that holds lab's own certificate.
    (tmp_path / 'a').mkdir()
    (tmp_path / 'b').mkdir()
    one = ['--groups', 'host']  # each side's nodes in one process: what is attacked is the link
    with _pair(tmp_path / 'a', ['--certs', str(deployment / 'nc'), *one],
               ['--certs', str(deployment / 'intruder'), *one],
               _base()) as (nc_a, site_a, watch_a), \
            _pair(tmp_path / 'b', ['--certs', str(deployment / 'lab'), *one],
                  ['--certs', str(deployment / 'lab'), *one],
                  _base() + 1) as (nc_b, site_b, watch_b):
        deadline = time.monotonic() + START_WAIT
        while (watch_a.first is None or watch_b.first is None) and time.monotonic() < deadline:
            watch_a.spin(0.1)
            watch_b.spin(0.1)
        assert watch_a.first and watch_b.first, (site_a.text(), site_b.text())
        end = time.monotonic() + REFUSED_WINDOW
        while time.monotonic() < end:
            watch_a.spin(0.1)
            watch_b.spin(0.1)
        procs = [nc_a, site_a, nc_b, site_b]
        assert all(s.proc.poll() is None for s in procs), [s.text() for s in procs]
        assert watch_a.farthest < STILL, ('intruder', watch_a.farthest, nc_a.text())
        assert watch_b.farthest < STILL, ('listener with the site certificate',
                                          watch_b.farthest, nc_b.text())
        assert 'not of the site' in site_a.text()  # the intruder was told why


def test_a_host_folder_holding_the_ca_key_is_refused(tmp_path: Path,
                                                     deployment: Path) -> None:
    done = subprocess.run([ISPACE, 'site', '--connect', 'tls/127.0.0.1:1', '--certs',
                           str(deployment / 'ca'), '--logs', str(tmp_path)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and 'ca.key' in done.stderr, done.stderr


def test_both_ends_refuse_a_lens_without_its_calibration(tmp_path: Path,
                                                         deployment: Path) -> None:
    # a world whose camera has a lens: each end refuses it before it starts, naming ispace
    # calibrate; with a calibration of another camera, naming both sizes
    doc = yaml.safe_load(world_path('default').read_text())
    doc['camera'] = {'width_px': 1280, 'height_px': 960, 'position': [2.0, 0.41, 3.0],
                     'look_at': [2.0, 1.5], 'fov_deg': 75.0}
    doc['markers'] = 'aruco_4x4_50'
    world = tmp_path / 'lens.yaml'
    world.write_text(yaml.safe_dump(doc))
    model = load_world(world).camera.model
    other = tmp_path / 'other.yaml'
    write_calibration_file(other, replace(Calibration.of_model(model), width_px=640,
                                          height_px=480))
    ends = {'nc': ['nc', '--listen', f'tls/127.0.0.1:{_free_port()}', '--certs',
                   str(deployment / 'nc')],
            'site': ['site', '--connect', f'tls/127.0.0.1:{_free_port()}', '--certs',
                     str(deployment / 'lab')]}
    for end, argv in ends.items():
        for extra, text in (([], 'ispace calibrate --world'),
                            (['--calibration', str(other)], 'it is of a 640 x 480 px camera')):
            done = subprocess.run([ISPACE, *argv, '--world', str(world), *extra, '--logs',
                                   str(tmp_path / end)], capture_output=True, text=True,
                                  timeout=60)
            assert done.returncode == 2 and text in done.stderr, (end, extra, done.stderr)
