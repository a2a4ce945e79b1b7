"""Bad commands on the sim's cmd_vel: refused before pymunk, which never sees a NaN."""

from __future__ import annotations

import math

from geometry_msgs.msg import Twist, TwistStamped
from hypothesis import HealthCheck, given, settings
from ispace_common.conversions import sec_to_stamp
from ispace_common.fuzzing import FuzzStats
from ispace_common.testing import DiagnosticsProbe, fuzz_callback, spin_until
from ispace_sim.sim_node import SimNode
from rclpy.parameter import Parameter

from ispace_common import strategies

N_BYTES, N_STRUCTURED = 2000, 500
SETTINGS = settings(max_examples=N_STRUCTURED, derandomize=True, deadline=None, database=None,
                    suppress_health_check=list(HealthCheck))


def _sim(ros, stamped: bool) -> SimNode:
    return ros.add(SimNode(context=ros.context, parameter_overrides=[
        Parameter('world', value='empty'), Parameter('lockstep', value=True),
        Parameter('use_stamped_cmd_vel', value=stamped)]))


def _command(v: float, omega: float, stamped: bool, t: float) -> Twist | TwistStamped:
    twist = Twist()
    twist.linear.x, twist.angular.z = v, omega
    if not stamped:
        return twist
    msg = TwistStamped(twist=twist)
    msg.header.stamp = sec_to_stamp(t)
    return msg


def _assert_physics_finite(sim: SimNode) -> None:
    for robot in sim.sim.robots.values():
        for body in (robot.body, robot.control):
            values = (*body.position, *body.velocity, body.angle, body.angular_velocity)
            assert all(math.isfinite(v) for v in values), values
        assert all(math.isfinite(w) for w in robot.wheels)


def _assert_still_drives(sim: SimNode, stamped: bool) -> None:
    sim.advance(300)  # past every stamp the fuzz may have left (at most 1 s ahead)
    x0, y0, theta = sim.sim.pose('ugv0')
    for _ in range(60):
        sim._on_cmd('ugv0', _command(0.2, 0.0, stamped, sim.sim.time))
        sim.advance(1)
    x1, y1, _ = sim.sim.pose('ugv0')
    assert (x1 - x0) * math.cos(theta) + (y1 - y0) * math.sin(theta) > 0.01, (x0, y0, x1, y1)


def _fuzz_both(ros, stamped: bool, seed: int) -> None:
    sim = _sim(ros, stamped)
    calls = [0]

    def on_cmd(msg) -> None:
        sim._on_cmd('ugv0', msg)
        calls[0] += 1
        if calls[0] % 20 == 0:
            sim.advance(1)  # the accepted commands act on the physics

    base = _command(0.2, 0.5, stamped, 0.0)
    stats = fuzz_callback(on_cmd, base, n=N_BYTES, seed=seed)
    assert not stats.problems(min_called=N_BYTES // 2), stats.problems()

    structured = FuzzStats()

    @SETTINGS
    @given(msg=strategies.twists(stamped=stamped, now=0.0))
    def run(msg) -> None:
        structured.timed(on_cmd, msg)

    run()
    structured.sample_rss()
    assert not structured.problems(), structured.problems()
    _assert_physics_finite(sim)
    assert sim.guard.counts_of('ugv0/cmd_vel') > 0
    if stamped:  # a garbage stamp far ahead must not make later commands stale
        assert sim.guard.by_reason()['out_of_range'] > 0
    _assert_still_drives(sim, stamped)
    _assert_physics_finite(sim)
    probe = DiagnosticsProbe(ros.node('probe'))
    assert spin_until(ros.executor, lambda: probe.rejected('/sim') >= sim.guard.total, 3.0)


def test_twist_cases(ros) -> None:
    _fuzz_both(ros, stamped=False, seed=10)


def test_twist_stamped_cases(ros) -> None:
    _fuzz_both(ros, stamped=True, seed=11)
