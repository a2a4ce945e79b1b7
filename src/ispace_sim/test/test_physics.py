"""The pure simulator: the analytic arc, walls, the watchdog (eq. (1): ispace_common)."""

import dataclasses
import math

import pytest
from ispace_sim.physics import SimConfig, Simulation
from ispace_sim.world import SHOVE_REACH, Shove, World, load_world


def _empty_world(**robot_changes: object) -> World:
    world = load_world('empty')
    robot = dataclasses.replace(world.robots[0], **robot_changes)
    return dataclasses.replace(world, robots=(robot,))


def test_constant_command_follows_the_analytic_arc() -> None:
    sim = Simulation(_empty_world(max_wheel_accel=1e5, start=(1.0, 1.0, 0.3)))
    v, omega = 0.25, 0.4
    while sim.time < 5.0 - 1e-9:
        sim.set_command('ugv0', v=v, omega=omega)
        sim.step()
    x, y, theta = sim.pose('ugv0')
    r, t0 = v / omega, 0.3
    xe = 1.0 + r * (math.sin(t0 + omega * sim.time) - math.sin(t0))
    ye = 1.0 - r * (math.cos(t0 + omega * sim.time) - math.cos(t0))
    assert math.hypot(x - xe, y - ye) < 0.01
    assert theta == pytest.approx(t0 + omega * 5.0, abs=0.01)


def test_full_speed_into_a_wall_stops_at_it() -> None:
    world = load_world('barrier')  # wall face at x = 1.95 m
    sim = Simulation(world)
    while sim.time < 5.0:
        sim.set_command('ugv0', v=1.0, omega=0.0)  # more than the wheels can do: clipped
        sim.step()
    x, _, _ = sim.pose('ugv0')
    assert x == pytest.approx(1.95 - world.robots[0].body_radius, abs=0.005)
    assert sim.events and sim.events[0].other == 'obstacle 0'


def test_watchdog_brakes_to_rest() -> None:
    sim = Simulation(_empty_world(), SimConfig(cmd_timeout=0.5))
    while sim.time < 1.0:
        sim.set_command('ugv0', v=0.4, omega=0.0)
        sim.step()
    assert sim.twist('ugv0')[0] == pytest.approx(0.4, abs=0.01)
    sim.step(round(1.0 / sim.config.time_step))  # 0.5 s timeout + braking
    assert sim.wheel_speeds_of('ugv0') == (0.0, 0.0)
    x_rest = sim.pose('ugv0')[0]
    sim.step(100)
    assert sim.pose('ugv0')[0] == pytest.approx(x_rest, abs=1e-6)


def test_acceleration_limit_ramps_the_wheels() -> None:
    sim = Simulation(_empty_world(max_wheel_accel=10.0))
    sim.set_command('ugv0', v=0.3, omega=0.0)  # 10 rad/s wheels: 1 s to get there
    sim.step(100)  # 0.5 s
    assert sim.wheel_speeds_of('ugv0')[0] == pytest.approx(5.0, abs=0.1)


def test_non_finite_command_is_refused() -> None:
    sim = Simulation(_empty_world())
    with pytest.raises(ValueError, match='non-finite'):
        sim.set_command('ugv0', v=math.nan, omega=0.0)


def test_a_shove_moves_the_robot_sideways_and_stops_short_of_what_it_would_hit() -> None:
    world = load_world('barrier')  # wall face at x = 1.95 m
    robot = dataclasses.replace(world.robots[0], start=(1.0, 1.5, math.pi / 2))  # facing +y
    sim = Simulation(dataclasses.replace(world, robots=(robot,)))
    x0, y0, theta0 = sim.pose('ugv0')
    ev = sim.shove('ugv0', -0.2)  # to its right: +x
    x, y, theta = sim.pose('ugv0')
    assert (x, y, theta) == pytest.approx((x0 + 0.2, y0, theta0), abs=1e-9)
    assert ev.moved == pytest.approx(-0.2) and ev.end == pytest.approx((x, y))
    ev = sim.shove('ugv0', -2.0)  # toward the barrier: set down before touching it
    face = 1.95 - robot.body_radius
    assert face - 0.002 <= sim.pose('ugv0')[0] <= face
    assert -2.0 < ev.moved < -0.5 and ev.asked == -2.0
    sim.step(20)
    assert sim.collision_count == 0
    ev = sim.shove('ugv0', 5.0)  # back left: stops at the workspace's wall, jumps nothing
    assert sim.pose('ugv0')[0] == pytest.approx(robot.body_radius, abs=0.002)
    with pytest.raises(ValueError, match='non-finite'):
        sim.shove('ugv0', math.nan)


def test_the_world_s_shoves_happen_once_where_the_robot_comes() -> None:
    robot = dataclasses.replace(load_world('empty').robots[0], start=(0.5, 1.0, 0.0),
                                shoves=(Shove((1.0, 1.0), 0.15), Shove((3.0, 2.9), 0.1)))
    sim = Simulation(dataclasses.replace(load_world('empty'), robots=(robot,)))
    while sim.time < 2.5:
        sim.set_command('ugv0', v=0.3, omega=0.0)
        sim.step()
    assert len(sim.shoves) == 1  # the second place is never reached
    ev = sim.shoves[0]
    assert math.dist(ev.start, (1.0, 1.0)) <= SHOVE_REACH + 0.002
    assert ev.end[1] - ev.start[1] == pytest.approx(0.15, abs=1e-3)
    assert sim.pose('ugv0')[1] == pytest.approx(1.15, abs=0.01)
