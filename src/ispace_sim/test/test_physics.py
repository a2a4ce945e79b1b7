"""The pure simulator: the analytic arc, walls, the watchdog (eq. (1): ispace_common)."""

import dataclasses
import math

import pytest
from ispace_sim.physics import SimConfig, Simulation
from ispace_sim.world import World, load_world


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
