"""The sim node in-process with real rclpy: commands in, clock and ground truth out."""

from __future__ import annotations

import math
import time
from pathlib import Path

import pytest
import yaml
from geometry_msgs.msg import PointStamped, Twist
from ispace_common.conversions import pose_to_xyyaw, stamp_to_sec
from ispace_common.params import ParameterError
from ispace_common.qos import COMMAND_QOS, EVENT_QOS, LATCHED_QOS
from ispace_common.testing import spin_until
from ispace_sim.sim_node import SimNode
from ispace_sim.world import load_world, world_path
from ispace_sim.world_msgs import markers_to_world
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from visualization_msgs.msg import MarkerArray


def _sim(ros, **params: object) -> SimNode:
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    return ros.add(SimNode(context=ros.context, parameter_overrides=overrides))


class Driver:
    """A test node that sends a constant command every 50 ms of sim time while enabled."""

    def __init__(self, ros, v: float, omega: float) -> None:
        self.node = ros.node('driver', parameter_overrides=[Parameter('use_sim_time', value=True)])
        self.pub = self.node.create_publisher(Twist, 'ugv0/cmd_vel', COMMAND_QOS)
        self.cmd = Twist()
        self.cmd.linear.x, self.cmd.angular.z = v, omega
        self.enabled = True
        self.odom: list[Odometry] = []
        self.node.create_subscription(Odometry, 'ugv0/ground_truth', self.odom.append, 10)
        self.node.create_timer(0.05, self._tick)

    def _tick(self) -> None:
        if self.enabled:
            self.pub.publish(self.cmd)


def test_constant_command_drives_the_analytic_arc(ros, tmp_path: Path) -> None:
    doc = yaml.safe_load(world_path('empty').read_text())
    doc['robots'][0].update(max_wheel_accel=1e5, start=[1.0, 1.0, 0.0])
    world_file = tmp_path / 'arc.yaml'
    world_file.write_text(yaml.safe_dump(doc))
    sim = _sim(ros, world=str(world_file), real_time_factor=0.0)
    v, omega = 0.2, 0.3
    driver = Driver(ros, v, omega)
    assert spin_until(ros.executor, lambda: sim.sim.time >= 5.0, timeout=30.0)
    driver.enabled = False
    x, y, theta = sim.sim.pose('ugv0')
    t = sim.sim.time
    # Commands start on the driver's first tick (sim time 0.05 s at the latest).
    best = min(
        math.hypot(x - (1.0 + v / omega * math.sin(omega * (t - t0))),
                   y - (1.0 + v / omega * (1 - math.cos(omega * (t - t0)))))
        for t0 in (0.0, 0.005, 0.01, 0.05))
    assert best < 0.01, (x, y, theta)
    assert driver.odom, 'no ground truth received'
    last = driver.odom[-1]
    assert last.header.frame_id == 'map'
    assert stamp_to_sec(last.header.stamp) == pytest.approx(t, abs=0.03)


def test_full_speed_into_the_wall_stops_and_reports(ros) -> None:
    sim = _sim(ros, world='barrier', real_time_factor=0.0)
    events: list[PointStamped] = []
    listener = ros.node('listener')
    listener.create_subscription(PointStamped, 'ugv0/collision', events.append, EVENT_QOS)
    Driver(ros, 0.45, 0.0)
    assert spin_until(ros.executor, lambda: sim.sim.time >= 6.0, timeout=40.0)
    x = sim.sim.pose('ugv0')[0]
    assert x == pytest.approx(1.95 - 0.12, abs=0.005)
    assert spin_until(ros.executor, lambda: bool(events), timeout=5.0)
    assert events[0].point.x == pytest.approx(1.95, abs=0.01)


def test_without_commands_the_robot_comes_to_rest(ros) -> None:
    sim = _sim(ros, world='empty', real_time_factor=0.0, cmd_timeout=0.5)
    driver = Driver(ros, 0.4, 0.0)
    assert spin_until(ros.executor, lambda: sim.sim.time >= 1.0, timeout=20.0)
    assert sim.sim.twist('ugv0')[0] > 0.3
    driver.enabled = False
    t_stop = sim.sim.time
    assert spin_until(ros.executor, lambda: sim.sim.time >= t_stop + 1.2, timeout=20.0)
    x1 = sim.sim.pose('ugv0')[0]
    assert sim.sim.twist('ugv0')[0] == pytest.approx(0.0, abs=1e-6)
    assert spin_until(ros.executor, lambda: sim.sim.time >= t_stop + 1.5, timeout=20.0)
    assert sim.sim.pose('ugv0')[0] == pytest.approx(x1, abs=1e-6)


@pytest.mark.host
def test_real_time_factor_one_paces_to_the_wall_clock(ros) -> None:
    sim = _sim(ros, world='default', real_time_factor=1.0)
    clocks: list[float] = []
    ros.node('clock_listener').create_subscription(
        Clock, '/clock', lambda m: clocks.append(stamp_to_sec(m.clock)), 10)
    start_wall, start_sim = time.monotonic(), sim.sim.time
    spin_until(ros.executor, lambda: time.monotonic() - start_wall >= 3.0, timeout=4.0)
    elapsed = sim.sim.time - start_sim
    ahead = (sim.sim.time - sim._sim0) - (time.monotonic() - sim._wall0)
    wall = time.monotonic() - start_wall
    # Never ahead of the wall clock since the sim's own start (exact: a step is taken only
    # when its time has come); behind it only as far as a loaded machine holds it back (the
    # sim catches up at most 0.1 s of sim time per tick).
    assert ahead <= 1e-9, ahead
    assert elapsed >= 0.85 * wall, (elapsed, wall)
    # /clock follows the physics: the copy of the step the run stopped at arrives (it may
    # still be in flight when the spin above ends, so wait for it; a /clock every 5 ms)
    t_stop = sim.sim.time
    assert spin_until(ros.executor, lambda: bool(clocks) and clocks[-1] >= t_stop - 0.0051,
                      timeout=2.0), (clocks[-3:], t_stop)


def test_world_markers_describe_the_world(ros) -> None:
    _sim(ros, world='default', real_time_factor=0.0)
    got: list[MarkerArray] = []
    ros.node('viewer').create_subscription(MarkerArray, 'world_markers', got.append, LATCHED_QOS)
    assert spin_until(ros.executor, lambda: bool(got), timeout=5.0)
    world, decoded = load_world('default'), markers_to_world(got[0])
    assert len(decoded.obstacles) == len(world.obstacles)
    for a, b in zip(world.obstacles, decoded.obstacles, strict=True):
        assert a.kind == b.kind and a.color_bgr == b.color_bgr
        assert a.height == pytest.approx(b.height)  # the camera draws them in 3-D
        if a.kind == 'circle':
            assert a.radius == pytest.approx(b.radius)
        else:
            assert b.vertices == pytest.approx(a.vertices, abs=1e-9)
    assert decoded.robots[0].id == 'ugv0'
    assert decoded.robots[0].marker_height == pytest.approx(world.robots[0].marker_height)
    robot = next(m for m in got[0].markers if m.ns == 'robots')
    assert pose_to_xyyaw(robot.pose)[:2] == pytest.approx(world.robots[0].start[:2])
    assert decoded.markers == 'discs'


def test_bad_world_file_refuses_to_start_and_names_the_field(ros, tmp_path: Path) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text('workspace: {width: 4.0}\nrobots: []\n')
    with pytest.raises(ParameterError, match=r'workspace\.height: missing'):
        SimNode(context=ros.context, parameter_overrides=[Parameter('world', value=str(bad))])


def test_bad_parameter_is_refused(ros) -> None:
    with pytest.raises(ParameterError, match='time_step'):
        SimNode(context=ros.context, parameter_overrides=[Parameter('time_step', value=5.0)])


def test_stamped_commands_wait_in_the_playout_buffer_in_stamp_order(ros) -> None:
    from geometry_msgs.msg import TwistStamped
    from ispace_common.conversions import sec_to_stamp

    sim = _sim(ros, world='empty', lockstep=True, use_stamped_cmd_vel=True,
               command_latency=0.5, cmd_timeout=5.0)
    pub = ros.node('nc').create_publisher(TwistStamped, 'ugv0/cmd_vel', COMMAND_QOS)

    def send(stamp: float, v: float) -> None:
        msg = TwistStamped()
        msg.header.stamp = sec_to_stamp(stamp)
        msg.twist.linear.x = v
        pub.publish(msg)
        spin_until(ros.executor, lambda: False, timeout=0.05)

    send(0.0, 0.3)  # due at 0.5 s
    sim.advance(90)  # 0.45 s: not yet
    assert sim.sim.robots['ugv0'].command == (0.0, 0.0)
    sim.advance(20)  # 0.55 s
    assert sim.sim.robots['ugv0'].command == (0.3, 0.0)
    send(0.3, 0.1)  # due at 0.8 s
    send(0.3, 0.1)  # a redundant copy: kept once, not counted stale
    assert len(sim._pending['ugv0']) == 1 and sim.stale_commands == 0
    send(0.2, 0.2)  # after a newer one but before its due time (0.7 s): takes its place
    assert [q[1] for q in sim._pending['ugv0']] == [0.2, 0.1] and sim.stale_commands == 0
    sim.advance(40)  # 0.75 s
    assert sim.sim.robots['ugv0'].command == (0.2, 0.0)
    sim.advance(20)  # 0.85 s
    assert sim.sim.robots['ugv0'].command == (0.1, 0.0)
    send(0.1, 0.4)  # older than the command acting: stale, dropped
    assert sim.stale_commands == 1
    send(0.31, 0.25)  # due at 0.81 s, already past: applied at once, counted late
    assert sim.late_commands == 1 and sim.sim.robots['ugv0'].command == (0.25, 0.0)


def test_playout_needs_stamped_commands(ros) -> None:
    with pytest.raises(ParameterError, match='command_latency'):
        SimNode(context=ros.context, parameter_overrides=[
            Parameter('command_latency', value=0.5)])
    sim = _sim(ros, world='empty', lockstep=True)
    # set while running: refused the same way, the buffer stays off
    result = sim.set_parameters([Parameter('command_latency', value=0.5)])[0]
    assert not result.successful and 'use_stamped_cmd_vel' in result.reason
    assert sim._latency_ns == 0


def test_playout_changes_while_running(ros) -> None:
    from geometry_msgs.msg import TwistStamped
    from ispace_common.conversions import sec_to_stamp

    sim = _sim(ros, world='empty', lockstep=True, use_stamped_cmd_vel=True, cmd_timeout=5.0)
    assert sim.set_parameters([Parameter('command_latency', value=0.3),
                               Parameter('max_command_age', value=0.2)])[0].successful
    pub = ros.node('nc').create_publisher(TwistStamped, 'ugv0/cmd_vel', COMMAND_QOS)
    msg = TwistStamped()
    msg.header.stamp = sec_to_stamp(0.0)
    msg.twist.linear.x = 0.2
    pub.publish(msg)
    spin_until(ros.executor, lambda: bool(sim._pending['ugv0']), timeout=2.0)
    sim.advance(50)  # 0.25 s: the new latency holds it
    assert sim.sim.robots['ugv0'].command == (0.0, 0.0)
    sim.advance(20)  # 0.35 s
    assert sim.sim.robots['ugv0'].command == (0.2, 0.0)
